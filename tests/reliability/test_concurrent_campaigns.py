"""Several campaigns at once on one store, and readers while a coordinator writes.

Two coordinators (two ``python -m campaign.cli start ... --executor inline`` processes) run two campaigns on
the same SQLite file, and on the same PostgreSQL database: both finish, their runs overlap in time, each
campaign's rows equal those of its own uninterrupted run (``reference``), and neither says "database is
locked". A pandas reader (``campaign.results``) looping over the store while a campaign runs gets no error.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from campaign import results

TEMPLATE = """
[campaign]
name = "{name}"
seed = {seed}

[task]
name = "bench.sphere"
dimensions = 4
noise = 0.05
delay_s = 0.004

[strategy]
kind = "es"
population = 8
parents = 3

[evaluation]
repeats = 3
aggregate = "trimmed_mean"

[stop]
generations = {generations}

[execution]
executor = "inline"
"""

SPECS = {
    "conc-a": TEMPLATE.format(name="conc-a", seed=41, generations=6),
    "conc-b": TEMPLATE.format(name="conc-b", seed=42, generations=6),
}


def start(folder: Path, name: str, url: str) -> subprocess.Popen[str]:
    path = folder / f"{name}.toml"
    path.write_text(SPECS[name])
    return subprocess.Popen(
        [sys.executable, "-m", "campaign.cli", "start", str(path), "--store", url, "--executor", "inline"],
        cwd=folder,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "COLUMNS": "120"},
    )


def only(snapshot: dict[str, list[tuple[Any, ...]]], name: str) -> dict[str, list[tuple[Any, ...]]]:
    """One campaign's rows of a store snapshot (every row starts with its campaign's name)."""
    return {table: [row for row in rows if row[0] == name] for table, rows in snapshot.items()}


@pytest.mark.parametrize("backend", ["sqlite_url", pytest.param("pg_url", marks=pytest.mark.postgres)])
def test_two_coordinators_on_one_store(backend: str, request, tmp_path: Path, snapshot, reference) -> None:  # type: ignore[no-untyped-def]
    url = request.getfixturevalue(backend)
    from campaign.store.engine import open_store

    open_store(url).dispose()  # the schema exists before either starts (each would create it otherwise)
    processes = {name: start(tmp_path, name, url) for name in SPECS}
    finished = {name: p.communicate(timeout=300) for name, p in processes.items()}
    for name, (stdout, stderr) in finished.items():
        assert processes[name].returncode == 0, f"{name}: {stderr}\n{stdout}"
        assert "locked" not in stderr + stdout
    with results.open(url) as store:
        campaigns = store.campaigns().set_index("campaign")
    assert set(campaigns.index) == set(SPECS) and set(campaigns["status"]) == {"finished"}
    a, b = campaigns.loc["conc-a"], campaigns.loc["conc-b"]
    assert a["created_at"] < b["finished_at"] and b["created_at"] < a["finished_at"], "the runs overlapped"
    whole = snapshot(url)
    for name, text in SPECS.items():
        assert only(whole, name) == reference(text)


@pytest.mark.parametrize("backend", ["sqlite_url", pytest.param("pg_url", marks=pytest.mark.postgres)])
def test_a_pandas_reader_looping_during_a_run_sees_no_error(backend: str, request, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    url = request.getfixturevalue(backend)
    from campaign.store.engine import open_store

    open_store(url).dispose()
    coordinator = start(tmp_path, "conc-a", url)
    reads, seen, slowest = 0, set(), 0.0
    errors: list[str] = []
    with results.open(url) as store:
        while coordinator.poll() is None:
            began = time.perf_counter()
            try:
                trials = store.trials("conc-a") if "conc-a" in set(store.campaigns()["campaign"]) else None
            except Exception as exc:  # noqa: BLE001 - any error is the failure this test looks for
                errors.append(f"{type(exc).__name__}: {exc}")
                continue
            slowest = max(slowest, time.perf_counter() - began)
            reads += 1
            if trials is not None:
                seen.add(int((trials["status"] == "ok").sum()))
    stdout, stderr = coordinator.communicate(timeout=60)
    assert coordinator.returncode == 0, stderr
    assert not errors, errors[:3]
    assert "locked" not in stderr + stdout
    assert reads >= 10 and len(seen) >= 3, "the reader ran while outcomes were being written"
    assert slowest < 5.0, f"a read waited {slowest:.1f} s for the writer"
