"""The dashboard on a campaign of 1,000,000 trials (issue 16): campaign page ready, trial-table page times.

Builds the campaign once per backend (``bench.big_campaign``'s bulk inserts: 200 generations x 1,000
individuals x 5 repeats, 13 parameters, 6 metrics), cached in ``--cache`` (default
``/tmp/dashboard_speed``: ``sqlite-N.db``) and in the PostgreSQL database ``dashboard_speed_N``, reused on
later runs (``--rebuild`` builds again; a cached store behind the schema is upgraded, which builds revision
0007's indexes). Then runs ``campaign dashboard`` on a free loopback port (a process of its own) and measures,
on each backend:

- the campaign page in headless Chromium (Playwright on the system's ``/usr/bin/chromium``): from
  navigation to ``<body data-ready="1">`` (the progress chart, generation table, parallel coordinates,
  importance, scatters and the first trial page drawn). ``cold`` is the first load after the server starts
  (the spread over repeats of every generation computed; the store's pages in the OS cache from the build),
  ``warm`` the median of the next three (the closed generations' spread kept by the server);
- the requests behind it, each alone (median of 3): the page's HTML, ``/live``, ``/figures``, the first
  ``/trials`` page;
- trial-table pages (median of 3, each with its filtered count): by id (first, middle and last page), by
  fitness best first (first and middle page), one generation by fitness, a status filter, a fitness range,
  an unindexed sort (simulated seconds), a metric sort within one generation.

Targets: campaign page ready < 2 s, a trial-table page < 0.5 s. One command:

    python -m bench.dashboard_speed [--trials 1000000] [--no-pg] [--no-browser] [--cache DIR] [--rebuild]

On a busy machine the figures are the load's as much as the code's: the script prints ``uptime`` first.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import signal
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from bench.read_scale import NAME, _build, _expected, _trial_count, pg_admin  # the same cached campaign

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
TARGET_PAGE_S, TARGET_TABLE_S = 2.0, 0.5


def _prepare(url: str, trials: int, rebuild: bool, fresh: Callable[[], None]) -> None:
    """The cached store at ``url`` holding the campaign at head: built (after ``fresh()`` empties it) when
    missing or ``rebuild``, upgraded when behind."""
    from campaign.errors import CampaignError, SchemaBehindError
    from campaign.store import migrate
    from campaign.store.engine import open_store

    def count() -> int | None:
        try:
            open_store(url, create=False).dispose()
        except SchemaBehindError:
            before, after = migrate.upgrade(url)
            print(f"  upgraded the cached store {before} -> {after}", flush=True)
            _settle(url)
        except CampaignError:
            return None  # an empty or unusable store: built below
        return _trial_count(url)

    if rebuild or count() != _expected(trials):
        fresh()
        print(f"  building {trials:,} trials", flush=True)
        _build(url, trials)
        _settle(url)


def _settle(url: str) -> None:
    """PostgreSQL: VACUUM ANALYZE after a bulk load, as autovacuum would in time (index-only scans need the
    visibility map a vacuum writes)."""
    if not url.startswith("postgresql"):
        return
    import psycopg

    with psycopg.connect(url.replace("postgresql+psycopg://", "postgresql://"), autocommit=True) as conn:
        start = time.perf_counter()
        conn.execute("VACUUM ANALYZE")
        print(f"  VACUUM ANALYZE {time.perf_counter() - start:.1f} s", flush=True)


def sqlite_store(cache: Path, trials: int, rebuild: bool) -> str:
    cache.mkdir(parents=True, exist_ok=True)
    path = cache / f"sqlite-{trials}.db"

    def fresh() -> None:
        for stale in (path, Path(f"{path}-wal"), Path(f"{path}-shm")):
            stale.unlink(missing_ok=True)

    url = f"sqlite:///{path}"
    if not path.exists():
        fresh()
        print(f"  building {trials:,} trials in {path}", flush=True)
        _build(url, trials)
    else:
        _prepare(url, trials, rebuild, fresh)
    return url


def pg_store(trials: int, rebuild: bool) -> str | None:
    admin = pg_admin()
    if admin is None:
        return None
    name = f"dashboard_speed_{trials}"
    url = f"postgresql+psycopg://postgres@127.0.0.1:5432/{name}"

    def fresh() -> None:
        admin.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')
        admin.execute(f'CREATE DATABASE "{name}"')

    with admin:
        if admin.execute("SELECT 1 FROM pg_database WHERE datname = %s", (name,)).fetchone() is None:
            fresh()
        _prepare(url, trials, rebuild, fresh)
    return url


# --- serving and timing -------------------------------------------------------------------------------


@contextmanager
def served(url: str) -> Iterator[str]:
    """``campaign dashboard`` on a free loopback port, in a process of its own (as a user runs it: the
    timing client, and Playwright's, do not share its interpreter)."""
    cache = tempfile.mkdtemp(prefix="dashboard-speed-")
    command = [sys.executable, "-m", "campaign.cli", "dashboard", "--store", url, "--port", "0"]
    server = subprocess.Popen(
        [*command, "--cache", cache], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert server.stdout is not None
        line = server.stdout.readline()
        if " at http://" not in line:
            raise SystemExit(
                f"the dashboard did not start: {line}{server.stderr.read() if server.stderr else ''}"
            )
        yield line.split(" at ", 1)[1].split()[0].rstrip("/")
    finally:
        server.send_signal(signal.SIGINT)
        try:
            server.wait(timeout=30)
        except subprocess.TimeoutExpired:
            server.kill()
            server.wait()
        shutil.rmtree(cache, ignore_errors=True)


def fetch(url: str) -> tuple[float, int]:
    start = time.perf_counter()
    with urllib.request.urlopen(url, timeout=120) as response:
        body = response.read()
        if response.status != 200:
            raise SystemExit(f"{url}: HTTP {response.status}")
    return time.perf_counter() - start, len(body)


def median_fetch(url: str, repeat: int = 3) -> tuple[float, int]:
    runs = [fetch(url) for _ in range(repeat)]
    return statistics.median(r[0] for r in runs), runs[0][1]


def browser_ready(base: str, loads: int = 4) -> list[tuple[float, float]] | None:
    """Seconds from navigation to ``data-ready`` of the campaign page (its top: progress, generations,
    importance, first trial page), and to the WebGL charts below drawn as well (each scrolled to, which
    draws it), for ``loads`` loads in a row."""
    if not Path(CHROMIUM).exists():
        print(f"  browser: skipped, no Chromium at {CHROMIUM}")
        return None
    from playwright.sync_api import sync_playwright

    times = []
    with sync_playwright() as playwright:
        browser = playwright.chromium.launch(executable_path=CHROMIUM, headless=True, args=["--no-sandbox"])
        try:
            context = browser.new_context(viewport={"width": 1280, "height": 900})
            page = context.new_page()
            page.goto(base + "/static/plotly.min.js")  # in the browser's cache, as after a first visit
            for _ in range(loads):
                page.goto(base + "/static/dashboard.css")  # from the top of a fresh page, not a restored one
                start = time.perf_counter()
                page.goto(f"{base}/campaign/{NAME}")
                page.wait_for_selector("body[data-ready='1']", state="attached", timeout=120_000)
                ready = time.perf_counter() - start
                marks = page.evaluate(
                    "() => Object.fromEntries([...performance.getEntriesByType('mark')"
                    ".map(m => [m.name.replace('dashboard:', ''), Math.round(m.startTime)]), "
                    "...performance.getEntriesByType('resource').filter(e => e.name.includes('/api/'))"
                    ".map(e => [e.name.split('/').pop().split('?')[0], "
                    "[Math.round(e.startTime), Math.round(e.responseEnd)]])])"
                )
                print(f"    load {len(times) + 1}: ready {ready:.3f} s; the page's own marks (ms): {marks}")
                for chart in ("#parcoords-plot", "#scatter-plot"):
                    page.locator(chart).scroll_into_view_if_needed()
                    page.wait_for_selector(f"{chart}[data-plotted='1']", state="attached", timeout=120_000)
                times.append((ready, time.perf_counter() - start))
        finally:
            browser.close()
    return times


def measure(url: str, backend: str, use_browser: bool) -> dict[str, Any]:
    from campaign.store import repository as repo
    from campaign.store.engine import open_store

    store = open_store(url, create=False)
    info = repo.require_campaign(store, NAME)
    generations = repo.generation_stats(store, info.id)
    store.dispose()
    middle = generations[len(generations) // 2].number
    total = sum(g.trials_total for g in generations)
    out: dict[str, Any] = {"backend": backend}
    with served(url) as base:  # a server of its own: nothing kept yet
        api = f"{base}/api/campaigns/{NAME}"
        quick, _ = fetch(f"{api}/figures?quick=1")
        whole, _ = fetch(f"{api}/figures")
        out["figures_first_quick_s"], out["figures_first_whole_s"] = quick, whole
        print(
            f"  figures, first requests after start: without the spread over repeats {quick:.3f} s, then "
            f"with it (every trial read once) {whole:.3f} s"
        )
    with served(url) as base:
        api = f"{base}/api/campaigns/{NAME}"
        if use_browser:
            loads = browser_ready(base)
            if loads:
                ready, charts = [t[0] for t in loads], [t[1] for t in loads]
                out["page_cold_s"], out["page_warm_s"] = ready[0], statistics.median(ready[1:])
                out["charts_cold_s"], out["charts_warm_s"] = charts[0], statistics.median(charts[1:])
                print(
                    f"  campaign page ready (browser): cold {ready[0]:.3f} s, warm "
                    f"{out['page_warm_s']:.3f} s; with the WebGL charts drawn: cold {charts[0]:.3f} s, "
                    f"warm {out['charts_warm_s']:.3f} s"
                )
        requests = {
            "page HTML": f"{base}/campaign/{NAME}",
            "live": f"{api}/live",
            "figures": f"{api}/figures",
            "first trial page": f"{api}/trials?size=25",
        }
        out["requests"] = {}
        for label, address in requests.items():
            seconds, size = median_fetch(address)
            out["requests"][label] = seconds
            print(f"  {label:<40} {seconds:7.3f} s  ({size:,} bytes)")
        pages = {
            "by id, first page": "sort=id",
            "by id, middle page (offset 500,000)": f"sort=id&page={total // 2 // 50}&size=50",
            "by id, last page": f"sort=id&page={total // 50 - 1}&size=50",
            "by fitness, best first": "sort=fitness&desc=1",
            "by fitness, middle page": f"sort=fitness&desc=1&page={total // 2 // 50}&size=50",
            f"generation {middle}, by fitness": f"sort=fitness&desc=1&generation={middle}",
            "status ok, by id": "status=ok",
            "fitness >= 2, by fitness": "fitness_min=2&sort=fitness&desc=1",
            f"generation {middle}, by sim seconds (no index)": f"sort=sim_seconds&desc=1&generation={middle}",
            f"generation {middle}, by metric speed": f"sort=metric.speed&desc=1&generation={middle}",
        }
        out["table"] = {}
        for label, query in pages.items():
            seconds, _ = median_fetch(f"{api}/trials?{query}")
            out["table"][label] = seconds
            flag = "" if seconds < TARGET_TABLE_S else "  (over 0.5 s)"
            print(f"  table: {label:<48} {seconds:7.3f} s{flag}")
        # an unindexed sort of the whole campaign is refused (one bounded message), not slow
        start = time.perf_counter()
        try:
            urllib.request.urlopen(f"{api}/trials?sort=sim_seconds&desc=1", timeout=120).read()
            refused = "answered (expected a refusal)"
        except urllib.error.HTTPError as exc:
            refused = f"HTTP {exc.code}: {json.loads(exc.read())['error'][:90]}..."
        print(
            f"  table: whole campaign by simulated seconds: {refused} ({time.perf_counter() - start:.3f} s)"
        )
    return out


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--trials", type=int, default=1_000_000)
    parser.add_argument("--cache", type=Path, default=Path("/tmp/dashboard_speed"))
    parser.add_argument("--rebuild", action="store_true")
    parser.add_argument("--no-pg", action="store_true")
    parser.add_argument("--no-browser", action="store_true")
    parser.add_argument("--json", type=Path, help="also write the figures to this file")
    args = parser.parse_args()
    print(f"load: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f} (1, 5, 15 min)")
    stores = [("sqlite", sqlite_store(args.cache, args.trials, args.rebuild))]
    if not args.no_pg:
        url = pg_store(args.trials, args.rebuild)
        if url is not None:
            stores.append(("postgresql", url))
    figures = []
    for backend, url in stores:
        print(f"{backend}: {args.trials:,} trials", flush=True)
        figures.append(measure(url, backend, not args.no_browser))
    if args.json is not None:
        args.json.write_text(json.dumps(figures, indent=2))


if __name__ == "__main__":
    main()
