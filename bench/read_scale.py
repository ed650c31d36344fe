"""Reads that scale (issue 17): ``results.trials`` of a million-trial campaign, and the CLI's start-up.

Builds a campaign of ``--trials`` trials (1,000 individuals x 5 repeats per generation, 13 parameters and
6 metrics each: ``bench.big_campaign``'s bulk inserts) once on SQLite and once on PostgreSQL, cached under
``--cache`` (default ``/tmp/read_scale``: ``sqlite-N.db``) and in the PostgreSQL database
``read_scale_N``, and reuses them on later runs (``--rebuild`` builds again). Then, each in a fresh
process, so that its peak memory is its own:

- ``results.trials(name)`` (every column), ``results.trials(name, columns=[...])`` (a few) and
  ``results.iter_trials(name)`` (batches, nothing kept): seconds and peak resident memory (the process's
  ``ru_maxrss``, less what it held before the read), and the frame's own size;
- with ``--before-rev REV``, the same full read by ``campaign/store/frames.py`` as it was at git revision
  REV (the code before the change: ``--before-rev HEAD`` before it is committed), and the command line of
  that revision (its code unpacked under ``--cache``). Without it the issue's figures stand as the before:
  13.4 s and 2.4 GB on SQLite, 15.3 s on PostgreSQL;
- the command line: ``campaign --help``, ``status``, ``show``, ``list`` on the SQLite store, the median
  wall and CPU time of 5 runs each and what ``python -X importtime`` counts for the imports of a run (the
  least of 3, less the interpreter's own start-up imports). On a loaded machine the CPU time and the least
  import count are the figures to trust: a process waiting for a core counts as importing.

    python -m bench.read_scale --trials 1000000 [--no-pg] [--before-rev HEAD] [--cache DIR] [--rebuild]

Targets: the full read under 3 s and 0.5 GB; the read-only commands under 0.3 s of imports.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

NAME = "big"
POPULATION = 1000
REPEATS = 5
PG_ADMIN = "postgresql://postgres@127.0.0.1:5432/test"
#: The issue's figures for the full read before the change (its machine, not necessarily this one).
ISSUE_BEFORE = {"sqlite": "13.4 s, 2.4 GB", "postgresql": "15.3 s"}
FEW_COLUMNS = ["generation", "member", "repeat", "fitness", "param.p00", "metric.speed"]


# --- the stores --------------------------------------------------------------------------------------


def _trial_count(url: str) -> int | None:
    """The cached campaign's trials, or None when the store is not there, not at head, or holds none."""
    from campaign.errors import CampaignError
    from campaign.store import repository as repo
    from campaign.store.engine import open_store

    try:
        store = open_store(url, create=False)
    except CampaignError:
        return None
    try:
        info = repo.get_campaign(store, NAME)
        if info is None:
            return None
        return sum(g.trials_total for g in repo.generations(store, info.id))
    finally:
        store.dispose()


def _build(url: str, trials: int) -> None:
    from bench.big_campaign import build
    from campaign.store.engine import open_store

    generations = max(1, trials // (POPULATION * REPEATS))
    start = time.perf_counter()
    store = open_store(url)
    try:
        count = build(store, generations, POPULATION, REPEATS)
    finally:
        store.dispose()
    print(f"  built {count:,} trials in {time.perf_counter() - start:.0f} s", flush=True)


def sqlite_store(cache: Path, trials: int, rebuild: bool) -> str:
    cache.mkdir(parents=True, exist_ok=True)
    path = cache / f"sqlite-{trials}.db"
    url = f"sqlite:///{path}"
    if rebuild or _trial_count(url) != _expected(trials):
        for stale in (path, Path(f"{path}-wal"), Path(f"{path}-shm")):
            stale.unlink(missing_ok=True)
        print(f"building {path}", flush=True)
        _build(url, trials)
    return url


def pg_admin() -> Any:
    """An autocommit connection to the PostgreSQL server's ``test`` database, or None (said) when no server
    answers there: the benches' PostgreSQL figures are then skipped."""
    try:
        import psycopg

        return psycopg.connect(PG_ADMIN, autocommit=True, connect_timeout=3)
    except Exception as exc:  # noqa: BLE001 - any failure means "no server here"
        print(f"postgresql: skipped, no server at {PG_ADMIN} ({type(exc).__name__})")
        return None


def pg_store(trials: int, rebuild: bool) -> str | None:
    admin = pg_admin()
    if admin is None:
        return None
    name = f"read_scale_{trials}"
    url = f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}"
    with admin:
        exists = admin.execute("SELECT 1 FROM pg_database WHERE datname = %s", (name,)).fetchone()
        if exists and not rebuild and _trial_count(url) == _expected(trials):
            return url
        admin.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
        admin.execute(f'CREATE DATABASE "{name}"')
    print(f"building PostgreSQL database {name}", flush=True)
    _build(url, trials)
    return url


def _expected(trials: int) -> int:
    return max(1, trials // (POPULATION * REPEATS)) * POPULATION * REPEATS


# --- one read, in a process of its own --------------------------------------------------------------


def _maxrss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux: KiB


def _current_rss_mb() -> float:
    with open("/proc/self/statm") as handle:
        return int(handle.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def measure_one(url: str, what: str, before_rev: str | None) -> dict[str, Any]:
    """Run one read here and return its figures (called in a fresh process by ``measure``)."""
    import pandas as pd

    from campaign import results

    reader = results.open(url)
    reader.campaigns()  # the connection and the schema check, outside the timing
    if what == "old":
        read = _old_reader(reader, before_rev)
    elif what == "all":

        def read() -> pd.DataFrame:
            return reader.trials(NAME)
    elif what == "few":

        def read() -> pd.DataFrame:
            return reader.trials(NAME, columns=FEW_COLUMNS)
    else:

        def read() -> pd.DataFrame:
            rows = 0
            for batch in reader.iter_trials(NAME):
                rows += len(batch)
            return pd.DataFrame({"rows": [rows]})

    held = _current_rss_mb()
    start = time.perf_counter()
    frame = read()
    seconds = time.perf_counter() - start
    peak = _maxrss_mb()
    rows = int(frame["rows"].iloc[0]) if what == "iter" else len(frame)
    size = 0.0 if what == "iter" else frame.memory_usage(deep=True).sum() / 2**20
    return {
        "seconds": seconds,
        "peak_mb": peak,
        "read_peak_mb": peak - held,
        "frame_mb": size,
        "rows": rows,
        "columns": frame.shape[1],
    }


def _old_reader(reader: Any, rev: str | None) -> Any:
    """``results.trials(name)`` as ``campaign/store/frames.py`` of git revision ``rev`` built it."""
    import types

    source = subprocess.run(
        ["git", "show", f"{rev}:campaign/store/frames.py"],
        check=True,
        capture_output=True,
        text=True,
        cwd=Path(__file__).resolve().parent.parent,
    ).stdout
    module = types.ModuleType("bench_old_frames")
    exec(compile(source, f"{rev}:campaign/store/frames.py", "exec"), module.__dict__)  # noqa: S102
    return lambda: module.read_frames(reader.store, ["trials"], NAME, None, False)["trials"]


def measure(url: str, what: str, before_rev: str | None = None) -> dict[str, Any]:
    command = [sys.executable, "-m", "bench.read_scale", "--measure", url, "--what", what]
    if before_rev:
        command += ["--before-rev", before_rev]
    done = subprocess.run(command, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed:\n{done.stderr[-3000:]}")
    return json.loads(done.stdout.strip().splitlines()[-1])


# --- the command line --------------------------------------------------------------------------------


def import_seconds(argv: list[str], cwd: Path | None = None) -> float:
    """What ``python -X importtime`` counts for the top-level imports of one run of ``argv``."""
    done = subprocess.run(
        [sys.executable, "-X", "importtime", *argv],
        capture_output=True,
        text=True,
        env=_cli_env(),
        cwd=cwd,
        check=False,
    )
    total = 0
    for line in done.stderr.splitlines():
        if not line.startswith("import time:") or "self [us]" in line:
            continue
        _, cumulative, name = line.split("|", 2)
        if name.startswith(" ") and not name.startswith("  "):  # a top-level import
            total += int(cumulative)
    return total / 1e6


def run_seconds(argv: list[str], cwd: Path | None = None, runs: int = 5) -> tuple[float, float]:
    """(wall, CPU) seconds of ``python ARGV``, the median of ``runs`` each. The CPU time (user + system)
    leaves out what a loaded machine adds: time spent waiting for a core."""
    walls, cpus = [], []
    for _ in range(runs):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        start = time.perf_counter()
        subprocess.run([sys.executable, *argv], capture_output=True, check=False, env=_cli_env(), cwd=cwd)
        walls.append(time.perf_counter() - start)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpus.append(after.ru_utime + after.ru_stime - before.ru_utime - before.ru_stime)
    return statistics.median(walls), statistics.median(cpus)


def _cli_env() -> dict[str, str]:
    return {**os.environ, "COLUMNS": "120"}


def _old_tree(rev: str, into: Path) -> Path:
    """The code of git revision ``rev`` (campaign, workers, models, migrations) in ``into``, to run the
    command line as it was (a module found in the working directory comes before the installed one)."""
    into.mkdir(parents=True, exist_ok=True)
    root = Path(__file__).resolve().parent.parent
    archive = subprocess.run(
        ["git", "archive", rev, "campaign", "workers", "models", "migrations"],
        cwd=root,
        check=True,
        capture_output=True,
    ).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return into


def cli_startup(url: str, before_rev: str | None, cache: Path) -> None:
    base = min(import_seconds(["-c", "pass"]) for _ in range(3))
    trees: dict[str, Path | None] = {"after": None}
    if before_rev:
        trees = {"before": _old_tree(before_rev, cache / f"code-{before_rev}"), "after": None}
    print(
        f"\ncommand line (SQLite store): wall and CPU seconds, median of 5; imports: what -X importtime "
        f"counts, the least of 3, less the interpreter's own {base:.3f} s"
    )
    print(f"{'command':<24}" + "".join(f" {f'{k}: wall   cpu  imports':>30}" for k in trees))
    commands = {
        "import campaign.cli": ["-c", "import campaign.cli"],
        "campaign --help": ["-m", "campaign.cli", "--help"],
        f"campaign status {NAME}": ["-m", "campaign.cli", "status", NAME, "--store", url],
        f"campaign show {NAME}": ["-m", "campaign.cli", "show", NAME, "--store", url],
        "campaign list": ["-m", "campaign.cli", "list", "--store", url],
    }
    for label, argv in commands.items():
        line = f"{label:<24}"
        for cwd in trees.values():
            wall, cpu = run_seconds(argv, cwd)
            imports = min(import_seconds(argv, cwd) for _ in range(3)) - base
            line += f" {wall:14.3f} {cpu:5.2f} {imports:8.3f}"
        print(line, flush=True)


# --- the report --------------------------------------------------------------------------------------


def report(backend: str, url: str, before_rev: str | None) -> None:
    print(f"\n{backend}: results.trials({NAME!r})")
    rows = [(f"before (frames.py of {before_rev})", "old")] if before_rev else []
    rows += [("after: trials(name)", "all"), ("after: trials(name, columns=FEW_COLUMNS)", "few")]
    rows += [("after: iter_trials(name), batches of 100,000", "iter")]
    if not before_rev:
        print(f"  {'before (the issue, its machine)':<46} {ISSUE_BEFORE[backend]}")
    seconds: dict[str, float] = {}
    for label, what in rows:
        got = measure(url, what, before_rev)
        seconds[what] = got["seconds"]
        print(
            f"  {label:<46} {got['seconds']:6.2f} s  peak {got['read_peak_mb']:5.0f} MB over the "
            f"{got['peak_mb'] - got['read_peak_mb']:.0f} MB held before"
            + (f"  (frame {got['frame_mb']:.0f} MB, " if what != "iter" else "  (")
            + f"{got['rows']:,} rows x {got['columns']} columns)",
            flush=True,
        )
    if "old" in seconds:
        print(f"  whole frame {seconds['old'] / seconds['all']:.1f} times as fast as before")
    print(f"  FEW_COLUMNS = {FEW_COLUMNS}")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--trials", type=int, default=1_000_000)
    parser.add_argument("--cache", type=Path, default=Path("/tmp/read_scale"))
    parser.add_argument("--rebuild", action="store_true", help="build the stores again")
    parser.add_argument("--no-pg", action="store_true", help="SQLite only")
    parser.add_argument("--no-cli", action="store_true", help="leave the command line's start-up out")
    parser.add_argument("--no-reads", action="store_true", help="only the command line's start-up")
    parser.add_argument("--build-only", action="store_true", help="build (or find) the stores, nothing else")
    parser.add_argument("--before-rev", help="also time the full read as frames.py of this git revision")
    parser.add_argument("--measure", help=argparse.SUPPRESS)
    parser.add_argument("--what", default="all", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.measure:
        print(json.dumps(measure_one(args.measure, args.what, args.before_rev)))
        return
    stores = {"sqlite": sqlite_store(args.cache, args.trials, args.rebuild)}
    if not args.no_pg:
        url = pg_store(args.trials, args.rebuild)
        if url is not None:
            stores["postgresql"] = url
    if args.build_only:
        return
    print(f"{_expected(args.trials):,} trials per store")
    for backend, url in stores.items():
        if not args.no_reads:
            report(backend, url, args.before_rev)
    if not args.no_cli:
        cli_startup(stores["sqlite"], args.before_rev, args.cache)


if __name__ == "__main__":
    main()
