"""Ctrl-C (SIGINT to the whole process group, as a terminal sends it) and SIGTERM in the middle of a run."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from sqlalchemy import create_engine, func, select

from campaign.store.models import Trial

SPEC = """
[campaign]
name = "interrupted"
seed = 21

[task]
name = "bench.sphere"
dimensions = 3
noise = 0.01
delay_s = 0.01
hold_dir = "{gate}"
hold_after = 30

[strategy]
kind = "es"
population = 6
parents = 2

[evaluation]
repeats = 3
aggregate = "trimmed_mean"

[stop]
generations = 6

[execution]
executor = "{executor}"
"""


def finished_trials(url: str) -> int:
    engine = create_engine(url)
    try:
        with engine.connect() as conn:
            return conn.execute(
                select(func.count()).select_from(Trial).where(Trial.status == "ok")
            ).scalar_one()
    except Exception:  # noqa: BLE001 - the store may not exist yet
        return 0
    finally:
        engine.dispose()


def start(path: Path, url: str) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [sys.executable, "-m", "campaign.cli", "start", str(path), "--store", url],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


def interrupt_then_resume(  # type: ignore[no-untyped-def]
    tmp_path: Path, executor: str, sig: signal.Signals, snapshot, reference, held_run, *, group: bool = True
) -> None:
    """``group``: signal the whole process group (a terminal's Ctrl-C); else the coordinator alone, as
    ``docker compose stop`` signals a container's main process.

    The run is signalled while a trial is held at the turnstile (tests/cli/conftest.py), and the held trials
    are released only once the coordinator has said it took the signal: no race with the run's end."""
    gate = tmp_path / "gate"
    gate.mkdir()
    text = SPEC.format(executor=executor, gate=gate)
    path = tmp_path / "c.toml"
    path.write_text(text)
    url = f"sqlite:///{tmp_path / 'store.db'}"
    run = held_run(path, url, gate)
    run.wait_until_held()
    if group:
        os.killpg(run.proc.pid, sig)
    else:
        os.kill(run.proc.pid, sig)
    run.wait_for_line(f"stopping ({sig.name})")
    run.release()
    code = run.finish()
    stderr = run.stderr
    assert code == {signal.SIGINT: 130, signal.SIGTERM: 143}[sig], stderr
    assert f"stopped by {sig.name}" in stderr and f"campaign start {path}" in stderr
    assert 0 < finished_trials(url) < 6 * 6 * 3
    resumed = start(path, url)
    out, err = resumed.communicate(timeout=300)
    assert resumed.returncode == 0, err
    assert "resumed and finished" in out
    assert snapshot(url) == reference(text)


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_interrupt_inline_run_then_resume(
    sig: signal.Signals, tmp_path: Path, snapshot, reference, held_run
) -> None:  # type: ignore[no-untyped-def]
    interrupt_then_resume(tmp_path, "inline", sig, snapshot, reference, held_run)


@pytest.mark.ray
def test_ctrl_c_on_ray_then_resume(tmp_path: Path, snapshot, reference, held_run) -> None:  # type: ignore[no-untyped-def]
    interrupt_then_resume(tmp_path, "ray", signal.SIGINT, snapshot, reference, held_run)


@pytest.mark.ray
def test_sigterm_on_ray_stops_cleanly_then_resumes(tmp_path: Path, snapshot, reference, held_run) -> None:  # type: ignore[no-untyped-def]
    """Ray's own SIGTERM handler used to end the coordinator at once (exit 15 or 134, outcomes lost, the
    campaign left "running"); it must stop as it does inline: exit 143, the resume hint, then an exact
    resume."""
    interrupt_then_resume(tmp_path, "ray", signal.SIGTERM, snapshot, reference, held_run, group=False)
