"""How the ray executor comes up: a Ray kept running on this machine is joined and said so, a stale address
is not, workers run at the coordinator's priority, and a coordinator stopped while Ray starts in the
background stops as it does otherwise (exit 143, an exact resume)."""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from types import SimpleNamespace

import pytest
from sqlalchemy import create_engine, func, select

from campaign.executors.ray_executor import RayExecutor, kept_ray_address, ray_temp_dir
from campaign.executors.registry import ExecutorSettings, make_executor
from campaign.store.models import Generation


def _free_port() -> int:
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


@pytest.fixture
def ray_tmp(monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """An empty Ray temp folder of this test's own (``RAY_TMPDIR``), so that no other Ray of the machine is
    found; short, because Ray's socket paths under it must stay within the 107 characters of a socket name."""
    folder = Path(tempfile.mkdtemp(prefix="rt", dir="/tmp"))
    monkeypatch.setenv("RAY_TMPDIR", str(folder))
    try:
        yield folder
    finally:
        import shutil

        shutil.rmtree(folder, ignore_errors=True)


def _write_address(ray_tmp: Path, address: str) -> None:
    (ray_tmp / "ray").mkdir(exist_ok=True)
    (ray_tmp / "ray" / "ray_current_cluster").write_text(address)


def test_the_address_of_a_kept_ray_counts_only_while_it_answers(ray_tmp: Path) -> None:
    assert ray_temp_dir() == str(ray_tmp / "ray")
    assert kept_ray_address() is None, "no address file: no kept Ray"
    with socket.socket() as listening:
        listening.bind(("127.0.0.1", 0))
        listening.listen()
        port = listening.getsockname()[1]
        _write_address(ray_tmp, f"127.0.0.1:{port}\n")
        assert kept_ray_address() == f"127.0.0.1:{port}"
    assert kept_ray_address() is None, "a Ray that died without `ray stop` left its address behind"
    _write_address(ray_tmp, "not an address")
    assert kept_ray_address() is None


def test_the_registry_tells_the_executor_where_to_say_which_ray_it_uses() -> None:
    said: list[str] = []
    progress = SimpleNamespace(message=said.append)
    executor = make_executor("ray", ExecutorSettings(progress=progress))
    assert isinstance(executor, RayExecutor)
    assert executor.report is not None
    executor.report("x")
    assert said == ["x"]


def _lowering_permitted() -> bool:
    """Whether this user may lower a niceness (CAP_SYS_NICE, or an RLIMIT_NICE that allows it)."""
    probe = "import os; now = os.nice(5); os.setpriority(os.PRIO_PROCESS, 0, now - 5)"
    return subprocess.run([sys.executable, "-c", probe], capture_output=True).returncode == 0


@pytest.mark.ray
@pytest.mark.usefixtures("ray_local")
def test_workers_of_a_renicing_ray_come_back_to_the_coordinators_priority(helpers, caplog) -> None:
    """The session's shared Ray renices its workers by +15 (Ray's default): each actor lowers its niceness
    back to the coordinator's where the system permits, and the executor says so where it does not."""
    caplog.set_level(logging.WARNING, logger="campaign.executors.ray_executor")
    mine = os.getpriority(os.PRIO_PROCESS, 0)
    with RayExecutor(workers=2) as executor:
        helpers.collect(executor, [helpers.sphere(i, delay_s=0.05) for i in range(8)])
        pids = executor.worker_pids()
        assert len(pids) == 2 and executor.ray_origin == "process"
        niceness = [os.getpriority(os.PRIO_PROCESS, pid) for pid in pids]
    if _lowering_permitted():
        assert niceness == [mine, mine]
        assert "trial workers run at nice" not in caplog.text
    else:
        assert all(n > mine for n in niceness)
        assert "trial workers run at nice" in caplog.text and "worker_niceness" in caplog.text


def _tree(marker: str) -> set[int]:
    """The processes whose command line names ``marker``, and their descendants."""
    parents: dict[int, int] = {}
    keep: set[int] = set()
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            line = Path(f"/proc/{entry}/cmdline").read_bytes()
            stat = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        parents[int(entry)] = int(stat[1])
        if marker.encode() in line:
            keep.add(int(entry))
    grown = True
    while grown:
        more = {pid for pid, parent in parents.items() if parent in keep and pid not in keep}
        keep |= more
        grown = bool(more)
    return keep


@contextlib.contextmanager
def kept_ray(ray_tmp: Path) -> Iterator[str]:
    """``ray start --head`` under the test's Ray folder; its processes alone are ended afterwards
    (``ray stop`` would end every Ray of this user on the machine)."""
    ray = str(Path(sys.executable).with_name("ray"))
    command = [ray, "start", "--head", f"--port={_free_port()}", "--num-cpus=2", "--include-dashboard=false"]
    subprocess.run([*command, "--disable-usage-stats"], check=True, capture_output=True, env=os.environ)
    pids = _tree(str(ray_tmp))
    try:
        yield (ray_tmp / "ray" / "ray_current_cluster").read_text().strip()
    finally:
        pids |= _tree(str(ray_tmp))
        for sig in (signal.SIGTERM, signal.SIGKILL):
            for pid in pids:
                with contextlib.suppress(OSError):
                    os.kill(pid, sig)
            deadline = time.monotonic() + 5
            while any(Path(f"/proc/{pid}").exists() for pid in pids) and time.monotonic() < deadline:
                time.sleep(0.05)


def test_prepare_early_begins_only_a_join_of_a_ray_that_runs_already(
    ray_tmp: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Called before the store opens (the campaign may yet have nothing to run), ``prepare_early`` joins a
    cluster named by address, but leaves starting a Ray of its own (no kept Ray found, or ``local``) to
    ``prepare``."""
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    import ray

    initialised = [False]  # whether this process holds a Ray already (the session's shared one is ignored)
    monkeypatch.setattr(ray, "is_initialized", lambda: initialised[0])
    begun: list[str | None] = []
    monkeypatch.setattr(RayExecutor, "prepare", lambda self: begun.append(self.address))
    for quiet in (RayExecutor(workers=2), RayExecutor(workers=2, address="local")):
        quiet.prepare_early()
        assert not quiet.start_begun
    assert begun == [], "no kept Ray under RAY_TMPDIR: nothing to join early"
    RayExecutor(workers=2, address="10.0.0.1:6379").prepare_early()
    assert begun == ["10.0.0.1:6379"]
    initialised[0] = True
    RayExecutor(workers=2, address="local").prepare_early()
    assert begun == ["10.0.0.1:6379", "local"], "this process's own Ray is joined early, whatever the address"


@pytest.mark.ray
def test_a_ray_kept_running_on_this_machine_is_joined_said_and_left_running(helpers, ray_tmp: Path) -> None:
    import ray

    if ray.is_initialized():
        ray.shutdown()  # the session's shared instance; the next test that needs it starts it again
    with kept_ray(ray_tmp) as address:
        said: list[str] = []
        executor = RayExecutor(workers=2, report=said.append)
        executor.prepare_early()  # a kept Ray is joined before the coordinator opens its store
        assert executor.start_begun
        try:
            got, _ = helpers.collect(executor, [helpers.sphere(i) for i in range(6)])
        finally:
            executor.close()
        assert sorted(got) == list(range(6))
        assert executor.ray_origin == "kept"
        assert len(said) == 1 and f"joined the Ray kept running on this machine at {address}" in said[0]
        assert not ray.is_initialized(), "close() disconnects"
        host, port = address.rsplit(":", 1)
        with socket.create_connection((host, int(port)), timeout=5):
            pass  # the kept Ray is still there for the next campaign


SPEC = """
[campaign]
name = "stopped-early"
seed = 5

[task]
name = "bench.sphere"
dimensions = 2
delay_s = 0.01
hold_dir = "{gate}"

[strategy]
kind = "es"
population = 4
parents = 2

[stop]
generations = 2

[execution]
executor = "ray"
workers = 2
"""


def _generations(url: str) -> int:
    engine = create_engine(url)
    try:
        with engine.connect() as conn:
            return int(conn.execute(select(func.count()).select_from(Generation)).scalar_one())
    except Exception:  # noqa: BLE001 - the store may not exist yet
        return 0
    finally:
        engine.dispose()


@pytest.mark.ray
def test_a_coordinator_stopped_while_ray_starts_stops_cleanly_then_resumes(  # type: ignore[no-untyped-def]
    tmp_path: Path, ray_tmp: Path, snapshot, reference, held_run
) -> None:
    """SIGTERM once the first generation is written, which the coordinator does while Ray starts on the
    executor's thread: the coordinator's own handler still answers it (exit 143, the resume hint), not
    Ray's, and the resume gives the uninterrupted run's store. (SIGINT takes the same path; Ray installs
    nothing for it; tests/cli/test_interrupt.py stops a running campaign with both.) Every trial waits at the
    turnstile (tests/conftest.py) until the coordinator has said it took the signal, so the run cannot end
    first, however fast Ray starts."""
    sig = signal.SIGTERM
    gate = tmp_path / "gate"
    gate.mkdir()
    text = SPEC.replace("{gate}", str(gate))
    path = tmp_path / "c.toml"
    path.write_text(text)
    url = f"sqlite:///{tmp_path / 'store.db'}"
    run = held_run(path, url, gate)
    deadline = time.monotonic() + 120
    while _generations(url) < 1 and run.proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)  # polls the store for the first generation's rows
    assert run.proc.poll() is None and _generations(url) >= 1, run.stderr
    run.proc.send_signal(sig)
    run.wait_for_line(f"stopping ({sig.name})")
    run.release()
    assert run.finish() == 143, run.stderr
    stderr = run.stderr
    assert f"stopped by {sig.name}" in stderr and f"campaign start {path}" in stderr
    command = [sys.executable, "-m", "campaign.cli", "start", str(path), "--store", url]
    resumed = subprocess.run(command, capture_output=True, text=True, timeout=300)
    assert resumed.returncode == 0, resumed.stderr
    assert "ray: started a local Ray for this campaign" in resumed.stdout, "the log says which Ray it used"
    assert snapshot(url) == reference(text)
