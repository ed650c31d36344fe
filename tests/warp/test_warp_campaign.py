"""A whole campaign on the batched executor (Warp's CPU device): the backend recorded with every trial, no
silent mixing of backends, kill -9 in the middle of a batch, replay on the trial's own backend, export."""

from __future__ import annotations

import dataclasses
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from sqlalchemy import create_engine, text

from campaign import replay as rp
from campaign import spec as spec_module
from campaign.errors import UsageError
from campaign.executors import ExecutorSettings, make_executor
from campaign.executors.inline import InlineExecutor
from campaign.export import export_campaign
from campaign.importer import import_campaign
from campaign.loop import CampaignRunner, Interrupted
from campaign.store import repository as repo
from campaign.store.engine import open_store

pytestmark = pytest.mark.usefixtures("warp_cpu")

CRASHER = Path(__file__).resolve().parents[1] / "reliability" / "crasher.py"

#: Two generations of four members, batches of three (a generation is a batch of three and one of one);
#: trials of 0.12 s (60 steps).
SPEC = """
[campaign]
name = "batched"
seed = 11

[task]
name = "cheetah.run"
gait = "trot"
settle_s = 0.04
actuate_s = 0.08

[task.world]
spring_fore = 2100.0
spring_hind = 3500.0
foot_friction = -1.0

[strategy]
kind = "es"
population = 4
parents = 2

[stop]
generations = 2

[execution]
executor = "warp"
device = "cpu"
batch_size = 3
"""


def run(url: str, text_: str = SPEC, executor=None, hooks=None):  # type: ignore[no-untyped-def]
    spec = spec_module.loads(text_, "batched.toml")
    store = open_store(url)
    try:
        with executor or make_executor(spec.execution.executor, ExecutorSettings(spec=spec)) as ex:
            return CampaignRunner(store, spec, ex, hooks=hooks).run()
    finally:
        store.dispose()


def backends(url: str) -> list[tuple]:
    engine = create_engine(url)
    try:
        with engine.connect() as connection:
            query = "SELECT backend, device, count(*) FROM trials GROUP BY backend, device ORDER BY backend"
            return [tuple(r) for r in connection.execute(text(query))]
    finally:
        engine.dispose()


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory) -> str:  # type: ignore[no-untyped-def]
    """The campaign run to its end on the warp executor, uninterrupted."""
    url = f"sqlite:///{tmp_path_factory.mktemp('warp-reference') / 'reference.db'}"
    run(url)
    return url


def test_every_trial_records_the_batched_backend(uninterrupted: str) -> None:
    assert backends(uninterrupted) == [("mujoco_warp", "cpu", 8)]
    store = open_store(uninterrupted, create=False)
    try:
        info = repo.require_campaign(store, "batched")
        assert info.status == "finished"
        assert repo.trial_backends(store, info.id) == [("mujoco_warp", "cpu")]
    finally:
        store.dispose()


def test_kill_9_in_the_middle_of_a_batch_then_resume_gives_the_uninterrupted_rows(
    uninterrupted: str, sqlite_url: str, tmp_path: Path, snapshot
) -> None:  # type: ignore[no-untyped-def]
    """SIGKILL between two chunks of the second generation's first batch (the crasher counts chunks of 20
    steps: 3 per batch of 60 steps, so the 8th is inside the third batch), then ``campaign start``."""
    path = tmp_path / "batched.toml"
    path.write_text(SPEC)
    crashed = subprocess.run(
        [sys.executable, str(CRASHER), sqlite_url, str(path), "inside_batch", "8", "warp"],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert crashed.returncode == -signal.SIGKILL, crashed.stderr
    engine = create_engine(sqlite_url)
    with engine.connect() as connection:
        statuses = dict(connection.execute(text("SELECT status, count(*) FROM trials GROUP BY status")).all())
    engine.dispose()
    assert statuses == {"ok": 4, "pending": 4}, statuses  # generation 0 recorded, generation 1 not yet
    resumed = subprocess.run(
        [sys.executable, "-m", "campaign.cli", "start", str(path), "--store", sqlite_url],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert resumed.returncode == 0, resumed.stderr
    assert snapshot(sqlite_url) == snapshot(uninterrupted)


def test_a_campaign_does_not_mix_backends_unless_its_file_says_so(sqlite_url: str, tmp_path: Path) -> None:
    def stop_after_the_first_generation() -> None:
        raise Interrupted("test")

    with pytest.raises(Interrupted):
        run(sqlite_url, hooks={"generation_closed": stop_after_the_first_generation})
    cpu_text = SPEC.replace('executor = "warp"\ndevice = "cpu"', 'executor = "inline"')
    with pytest.raises(UsageError) as refused:
        run(sqlite_url, cpu_text, InlineExecutor())
    message = str(refused.value)
    assert message.startswith("batched.toml: execution.mix_backends: ") and "\n" not in message
    assert "mujoco_warp (cpu)" in message and "runs on mujoco (cpu)" in message

    path = tmp_path / "batched.toml"  # the command line: one line, exit code 2
    path.write_text(cpu_text)
    result = subprocess.run(
        [sys.executable, "-m", "campaign.cli", "start", str(path), "--store", sqlite_url],
        capture_output=True,
        text=True,
        timeout=300,
        check=False,
    )
    assert result.returncode == 2, result.stderr
    assert result.stderr.count("\n") == 1 and "execution.mix_backends" in result.stderr
    assert str(path) in result.stderr

    mixed = cpu_text.replace("[execution]\n", "[execution]\nmix_backends = true\n")
    assert run(sqlite_url, mixed, InlineExecutor()).stop_reason is not None
    assert backends(sqlite_url) == [("mujoco", "cpu", 4), ("mujoco_warp", "cpu", 4)]


def test_replay_runs_on_the_trials_own_backend_or_says_it_cannot(uninterrupted: str) -> None:
    store = open_store(uninterrupted, create=False)
    try:
        info = repo.require_campaign(store, "batched")
        spec = rp.campaign_spec(info)
        trial = rp.trials_of(store, info, individual="best")[0]
    finally:
        store.dispose()
    assert (trial.backend, trial.device) == ("mujoco_warp", "cpu")
    own = rp.replay(spec, trial)
    assert own.exact and own.note is None and own.tolerance is None, [d.describe() for d in own.differences]
    assert (own.outcome.backend, own.outcome.device) == ("mujoco_warp", "cpu")

    elsewhere = rp.replay(spec, dataclasses.replace(trial, device="cuda:99"))
    assert elsewhere.note is not None and "cannot replay on mujoco_warp (cuda:99)" in elsewhere.note
    assert "no Warp device 'cuda:99'" in elsewhere.note and "compared within atol" in elsewhere.note
    assert elsewhere.outcome.backend == "mujoco" and elsewhere.tolerance == rp.CROSS_BACKEND_TOLERANCE
    assert elsewhere.exact, [d.describe() for d in elsewhere.differences]
    assert elsewhere.outcome.fitness != trial.fitness  # compared within the tolerance, not bit for bit
    far = dataclasses.replace(trial, device="cuda:99", fitness=(trial.fitness or 0.0) + 0.5)
    assert [d.field for d in rp.replay(spec, far).differences] == ["fitness"]


def test_an_export_carries_the_backend(uninterrupted: str, sqlite_url: str, tmp_path: Path, snapshot) -> None:  # type: ignore[no-untyped-def]
    folder = export_campaign(uninterrupted, "batched", "csv", tmp_path / "out")[-1].parent
    import_campaign(sqlite_url, folder)
    assert backends(sqlite_url) == [("mujoco_warp", "cpu", 8)]
    assert snapshot(sqlite_url) == snapshot(uninterrupted)


def test_an_export_made_before_the_backend_columns_imports_them_as_null(
    uninterrupted: str, sqlite_url: str, tmp_path: Path
) -> None:
    import json

    import pandas as pd

    folder = export_campaign(uninterrupted, "batched", "csv", tmp_path / "out")[-1].parent
    manifest = json.loads((folder / "manifest.json").read_text())
    entry = manifest["tables"]["trials"]
    for key in [k for k, column in entry["stored"].items() if column in ("backend", "device")]:
        del entry["stored"][key]
        del entry["kinds"][key]
        frame = pd.read_csv(folder / entry["file"])
        frame.drop(columns=[key]).to_csv(folder / entry["file"], index=False)
    (folder / "manifest.json").write_text(json.dumps(manifest))
    import_campaign(sqlite_url, folder)
    assert backends(sqlite_url) == [(None, None, 8)]
