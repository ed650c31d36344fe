"""kill -9 of the coordinator at named points and at seeded random moments, then a plain restart.

After every restart the final store must equal an uninterrupted run with the same seed (every column but
timestamps and lease bookkeeping), with no trial duplicated or lost and, on SQLite, integrity_check ok.
"""

from __future__ import annotations

import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from sqlalchemy import create_engine, func, inspect, select, text

from campaign.store.models import Base, Trial

HERE = Path(__file__).resolve().parent
SPEC = """
[campaign]
name = "crashy"
seed = 5

[task]
name = "bench.sphere"
dimensions = 3
noise = 0.02
delay_s = 0.003

[strategy]
kind = "es"
population = 6
parents = 2

[evaluation]
repeats = 3
aggregate = "trimmed_mean"

[stop]
generations = 4

[execution]
executor = "inline"
"""
EXPECTED_TRIALS = 4 * 6 * 3
NAMED_POINTS = [
    ("generation_written", 2),
    ("inside_outcome_commit", 1),
    ("inside_outcome_commit", 4),
    ("after_outcome_commit", 2),
    ("inside_tell", 2),
    ("inside_close", 3),
    ("generation_closed", 1),
]


def cli(*args: str, timeout: float = 120) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "campaign.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def check_store(url: str, expected: int = EXPECTED_TRIALS) -> None:
    """Integrity ok, and the schema either absent (killed before its creation committed) or complete."""
    engine = create_engine(url)
    try:
        tables = set(inspect(engine).get_table_names())
        assert tables in (set(), {"alembic_version", *Base.metadata.tables}), tables
        with engine.connect() as conn:
            if url.startswith("sqlite"):
                assert conn.execute(text("PRAGMA integrity_check")).scalar_one() == "ok"
            if tables:
                assert conn.execute(select(func.count()).select_from(Trial)).scalar_one() <= expected
    finally:
        engine.dispose()


@pytest.fixture
def campaign_file(tmp_path: Path) -> Path:
    path = tmp_path / "crashy.toml"
    path.write_text(SPEC)
    return path


@pytest.mark.parametrize(("point", "nth"), NAMED_POINTS, ids=[f"{p}-{n}" for p, n in NAMED_POINTS])
def test_kill_at_named_point_then_restart(
    point: str, nth: int, store_url: str, campaign_file: Path, reference, snapshot
) -> None:  # type: ignore[no-untyped-def]
    crashed = subprocess.run(
        [sys.executable, str(HERE / "crasher.py"), store_url, str(campaign_file), point, str(nth)],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert crashed.returncode == -signal.SIGKILL, crashed.stderr
    check_store(store_url)
    result = cli("start", str(campaign_file), "--store", store_url, "--executor", "inline")
    assert result.returncode == 0, result.stderr
    check_store(store_url)
    assert snapshot(store_url) == reference(SPEC)


def ok_trials(url: str) -> int:
    engine = create_engine(url)
    try:
        if "trials" not in inspect(engine).get_table_names():
            return 0
        with engine.connect() as conn:
            return conn.execute(
                select(func.count()).select_from(Trial).where(Trial.status == "ok")
            ).scalar_one()
    finally:
        engine.dispose()


def test_kill_at_seeded_random_moments(store_url: str, tmp_path: Path, snapshot, reference) -> None:  # type: ignore[no-untyped-def]
    """Ten SIGKILLs at seeded random moments (most in the middle of the work), then a run to the end."""
    path = tmp_path / "longer.toml"
    text = SPEC.replace("generations = 4", "generations = 16").replace("delay_s = 0.003", "delay_s = 0.01")
    path.write_text(text)
    total = 16 * 6 * 3
    rng = random.Random(20261213)
    progress = []
    for _ in range(10):
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "campaign.cli",
                "start",
                str(path),
                "--store",
                store_url,
                "--executor",
                "inline",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        # Once this run has stored a seeded number (1-20) of new trials: the kill then lands wherever the
        # coordinator is in the work that follows (a commit, the strategy, the next generation's rows), and
        # always mid-campaign (10 x 20 < 288), however fast or slow the machine: synchronised on the store,
        # not on time. The deadline only keeps a hung run from hanging the test.
        target, deadline = ok_trials(store_url) + rng.randint(1, 20), time.monotonic() + 120
        while ok_trials(store_url) < target and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.01)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=120)
        assert proc.returncode == -signal.SIGKILL, proc.stderr.read() if proc.stderr else ""
        check_store(store_url, total)
        progress.append(ok_trials(store_url))
        assert target <= progress[-1] < total, (target, progress)
    assert progress == sorted(progress), progress
    result = cli("start", str(path), "--store", store_url, "--executor", "inline")
    assert result.returncode == 0, result.stderr
    check_store(store_url, total)
    assert ok_trials(store_url) == total
    assert snapshot(store_url) == reference(text)


def test_a_second_coordinator_is_refused_then_takes_over_after_a_kill(
    sqlite_url: str, tmp_path: Path, snapshot, reference
) -> None:  # type: ignore[no-untyped-def]
    """Two real coordinator processes on one campaign: exit 5 while the first lives, a clean takeover after.

    The first coordinator stops itself just after an outcome commit (no transaction open, its lease just
    renewed) and waits there, so the second one always meets a live, mid-campaign first however busy the
    machine is; only the lease's own 60 s must not run out before the second has tried.
    """
    path = tmp_path / "slow.toml"
    text = SPEC
    path.write_text(text)
    marker = tmp_path / "paused"
    crasher = Path(__file__).with_name("crasher.py")
    first = subprocess.Popen(
        [
            sys.executable,
            str(crasher),
            sqlite_url,
            str(path),
            "after_outcome_commit",
            "1",
            "inline",
            "--pause",
            str(marker),
        ],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.monotonic() + 120
    while not marker.exists() and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.02)
    assert marker.exists(), first.stderr.read() if first.poll() is not None else "the first never paused"
    second = cli("start", str(path), "--store", sqlite_url, "--executor", "inline")
    assert first.poll() is None, "the first coordinator ended before the second one tried"
    assert second.returncode == 5, second.stderr
    assert f":{first.pid} until" in second.stderr and "held by" in second.stderr
    first.send_signal(signal.SIGKILL)
    first.wait(timeout=30)
    takeover = cli("start", str(path), "--store", sqlite_url, "--executor", "inline")
    assert takeover.returncode == 0, takeover.stderr
    check_store(sqlite_url)
    assert snapshot(sqlite_url) == reference(text)
