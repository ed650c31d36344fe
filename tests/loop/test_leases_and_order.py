"""Ownership of a campaign, fencing of stale coordinators, arrival order, and a lost store connection."""

from __future__ import annotations

import random
import socket
import subprocess
import sys
from collections.abc import Iterable, Iterator
from pathlib import Path

import pytest
from sqlalchemy import create_engine, text
from typer.testing import CliRunner

from campaign import spec as spec_module
from campaign.cli import app
from campaign.errors import LeaseHeldError, StaleEpochError
from campaign.executors.base import Executor, Retry
from campaign.executors.inline import InlineExecutor
from campaign.loop import CampaignRunner, SilentProgress, prepare_campaign
from campaign.store import repository as repo
from campaign.store.engine import open_store
from workers.contract import TrialOutcome, TrialSpec

SPEC = """
[campaign]
name = "owned"
seed = 4

[task]
name = "bench.rastrigin"
dimensions = 3
noise = 0.1

[strategy]
kind = "es"
population = 6
parents = 3

[evaluation]
repeats = 3
aggregate = "median"

[stop]
generations = 3

[execution]
executor = "inline"
"""


class ShuffledExecutor(Executor):
    """Runs a generation inline, then hands the outcomes back in a seeded random order."""

    name = "shuffled"

    def __init__(self, seed: int) -> None:
        self.rng = random.Random(seed)

    def run(self, specs: Iterable[TrialSpec]) -> Iterator[TrialOutcome | Retry]:
        outcomes = list(InlineExecutor().run(specs))
        self.rng.shuffle(outcomes)
        yield from outcomes


class Messages(SilentProgress):
    def __init__(self) -> None:
        self.lines: list[str] = []

    def message(self, text: str) -> None:
        self.lines.append(text)


def run(url: str, executor: Executor | None = None, hooks=None, progress=None) -> repo.CampaignInfo:  # type: ignore[no-untyped-def]
    store = open_store(url)
    try:
        spec = spec_module.loads(SPEC, "owned.toml")
        runner = CampaignRunner(store, spec, executor or InlineExecutor(), hooks=hooks, progress=progress)
        return runner.run().campaign
    finally:
        store.dispose()


def test_outcomes_in_shuffled_order_give_the_same_results(tmp_path: Path, snapshot) -> None:  # type: ignore[no-untyped-def]
    ordered, shuffled = f"sqlite:///{tmp_path / 'a.db'}", f"sqlite:///{tmp_path / 'b.db'}"
    run(ordered)
    run(shuffled, ShuffledExecutor(seed=99))
    assert snapshot(ordered) == snapshot(shuffled)


def _created(url: str) -> tuple[object, repo.CampaignInfo]:
    store = open_store(url)
    info, _ = prepare_campaign(store, spec_module.loads(SPEC, "owned.toml"))
    return store, info


def test_a_second_coordinator_is_refused_with_holder_and_expiry(store_url: str) -> None:
    store, info = _created(store_url)
    repo.acquire_lease(store, info.id, "otherhost:4242", ttl_s=60)  # type: ignore[arg-type]
    with pytest.raises(LeaseHeldError) as excinfo:
        run(store_url)
    assert "otherhost:4242" in str(excinfo.value) and "until" in str(excinfo.value)
    store.dispose()  # type: ignore[attr-defined]


def test_cli_exit_code_5_when_held(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 's.db'}"
    store, info = _created(url)
    repo.acquire_lease(store, info.id, "otherhost:4242", ttl_s=60)  # type: ignore[arg-type]
    path = tmp_path / "owned.toml"
    path.write_text(SPEC)
    result = CliRunner().invoke(app, ["start", str(path), "--store", url])
    assert result.exit_code == 5
    assert "held by otherhost:4242" in result.output


def test_an_expired_lease_is_taken_over(store_url: str, tmp_path: Path, snapshot) -> None:  # type: ignore[no-untyped-def]
    store, info = _created(store_url)
    repo.acquire_lease(store, info.id, "otherhost:4242", ttl_s=-1)  # type: ignore[arg-type]
    assert run(store_url).status == "finished"
    reference = f"sqlite:///{tmp_path / 'ref.db'}"
    run(reference)
    assert snapshot(store_url) == snapshot(reference)


def test_a_lease_of_a_dead_local_process_is_taken_over(sqlite_url: str) -> None:
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True, check=True
    )
    store, info = _created(sqlite_url)
    repo.acquire_lease(store, info.id, f"{socket.gethostname()}:{dead.stdout.strip()}", ttl_s=600)  # type: ignore[arg-type]
    assert run(sqlite_url).status == "finished"


def test_writes_with_an_old_epoch_are_rejected(store_url: str) -> None:
    store, info = _created(store_url)
    old = repo.acquire_lease(store, info.id, "first:1", ttl_s=-1)  # type: ignore[arg-type]
    new = repo.acquire_lease(store, info.id, "second:2", ttl_s=60)  # type: ignore[arg-type]
    assert new.epoch == old.epoch + 1
    with pytest.raises(StaleEpochError):
        repo.create_generation(store, old, number=0, ask_state={}, individuals=[])  # type: ignore[arg-type]
    with pytest.raises(StaleEpochError):
        repo.renew_lease(store, old)  # type: ignore[arg-type]
    repo.renew_lease(store, new)  # type: ignore[arg-type]


@pytest.mark.postgres
def test_terminated_database_session_reconnects_and_finishes(pg_url: str, tmp_path: Path, snapshot) -> None:  # type: ignore[no-untyped-def]
    database = pg_url.rsplit("/", 1)[1]
    admin = create_engine(pg_url)
    kills = {"n": 0}

    def terminate_backends() -> None:
        """Kill every session of the coordinator: mid-transaction on the first call, idle on the third."""
        kills["n"] += 1
        if kills["n"] in (1, 3):
            with admin.connect() as conn:
                conn.execute(
                    text(
                        "SELECT pg_terminate_backend(pid) FROM pg_stat_activity "
                        "WHERE datname = :db AND pid <> pg_backend_pid()"
                    ),
                    {"db": database},
                )
                conn.commit()

    hooks = {"inside_outcome_commit": terminate_backends, "generation_closed": terminate_backends}
    messages = Messages()
    assert run(pg_url, hooks=hooks, progress=messages).status == "finished"
    admin.dispose()
    assert kills["n"] >= 3
    assert any("connection lost" in line for line in messages.lines), messages.lines
    reference = f"sqlite:///{tmp_path / 'ref.db'}"
    run(reference)
    assert snapshot(pg_url) == snapshot(reference)
