"""The dashboard in a real headless browser: Debian's Chromium driven by Playwright (``executable_path``: the
system's browser, no downloaded one).

The pages load and draw their charts (plotly's SVG and WebGL layers hold the traces); a campaign started
during the test shows up in the open list and its generations on the open campaign page as they close, with
no reload; a replay GIF of a physics trial renders and loads; an unknown campaign is a 404 page. Every wait
is on a condition of the page (a selector or a DOM count), with a generous timeout, never a sleep. Skipped,
with the reason, where Chromium or Playwright is missing.
"""

from __future__ import annotations

import math
import shutil
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from campaign import robot
from campaign.store import repository as repo
from campaign.store.engine import open_store

from .conftest import Served, build, fill, serving

CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"
#: How long a page may take to show what the store says (the machine may be busy; the pages poll every
#: 0.3-0.5 s here).
WAIT_MS = 90_000

LIVE = """
[campaign]
name = "live"
seed = 11
[task]
name = "bench.sphere"
dimensions = 2
[strategy]
kind = "es"
population = 3
parents = 1
[stop]
generations = 3
[execution]
executor = "external"
"""


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    if not Path(CHROMIUM).exists():
        pytest.skip(f"browser tests skipped: no headless browser at {CHROMIUM} (apt-get install chromium)")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        pytest.skip("browser tests skipped: Playwright is not installed (pip install '.[test]')")
    with sync_playwright() as playwright:
        chromium = playwright.chromium.launch(executable_path=CHROMIUM, headless=True, args=["--no-sandbox"])
        try:
            yield chromium
        finally:
            chromium.close()


@pytest.fixture
def page(browser: Any) -> Iterator[Any]:
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    tab = context.new_page()
    errors: list[str] = []
    tab.on("pageerror", lambda error: errors.append(str(error)))
    tab.errors = errors
    try:
        yield tab
    finally:
        context.close()


@pytest.fixture(scope="module")
def site(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    url = f"sqlite:///{tmp_path_factory.mktemp('browser') / 'campaigns.db'}"
    fill(url, physics=True)
    with serving(url, tmp_path_factory.mktemp("replays")) as served:
        yield served


def ready(tab: Any, url: str) -> Any:
    response = tab.goto(url)
    tab.wait_for_selector("body[data-ready='1']", state="attached", timeout=WAIT_MS)
    return response


def count(tab: Any, selector: str) -> int:
    return int(tab.evaluate("(s) => document.querySelectorAll(s).length", selector))


def test_the_pages_load_and_draw_their_charts(page: Any, site: Served) -> None:
    ready(page, site.base + "/")
    names = page.eval_on_selector_all("#campaigns tbody tr", "rows => rows.map(r => r.dataset.name)")
    assert names == ["es_noisy", "es_child", "sweep", "nao_short"]

    ready(page, site.base + "/campaign/es_noisy")
    # the progress chart: best so far, generation best and mean, the spread band, as SVG paths with points
    paths = page.eval_on_selector_all(
        "#progress-plot .scatterlayer .trace path.js-line", "ps => ps.map(p => p.getAttribute('d') || '')"
    )
    assert len(paths) >= 3 and all(len(d) > 10 for d in paths), paths
    assert count(page, "#progress-plot .scatterlayer .trace .point") == 4  # generation best: 4 generations
    assert count(page, "#importance-plot .barlayer .point") == 3
    for chart in ("#parcoords-plot", "#scatter-plot"):  # the WebGL charts are drawn once scrolled to
        page.locator(chart).scroll_into_view_if_needed()
        page.wait_for_selector(f"{chart}[data-plotted='1']", state="attached", timeout=WAIT_MS)
    parcoords = page.evaluate(
        "() => { const d = document.getElementById('parcoords-plot'); return [d._fullData.length, "
        "d._fullData[0].dimensions.length, d.querySelectorAll('canvas').length]; }"
    )
    assert parcoords[0] == 1 and parcoords[1] == 5 and parcoords[2] > 0
    assert page.get_attribute("#scatter-plot", "data-traces") == "3"
    assert count(page, "#generations tbody tr") == 4
    assert count(page, "#trials tbody tr") == 25 and "of 72" in page.inner_text("#page-text")
    assert "first <b>look</b>" in page.inner_text("#notes")  # a note, shown as text

    page.click("#trials th[data-sort='fitness']")  # sorted by fitness, best first
    page.wait_for_selector("#trials th.sorted.desc[data-sort='fitness']", timeout=WAIT_MS)
    fitness = page.eval_on_selector_all(
        "#trials tbody tr td:nth-child(6)", "cells => cells.map(c => c.textContent)"
    )
    values = [float(v) for v in fitness]
    assert values == sorted(values, reverse=True)

    ready(page, site.base + "/campaign/sweep")
    page.wait_for_selector("#heatmap-plot .hm image", state="attached", timeout=WAIT_MS)
    heat = page.evaluate("() => document.getElementById('heatmap-plot')._fullData[0].z.length")
    assert heat == 4
    assert count(page, "#thresholds tbody td") == 3  # tested, max, mean (the task declares no thresholds)

    ready(page, site.base + "/compare?c=es_noisy&c=sweep&c=nao_short")
    axes = page.evaluate(
        "() => Object.keys(document.getElementById('compare-plot')._fullLayout)"
        ".filter(k => /^yaxis\\d*$/.test(k)).length"
    )
    assert axes == 3  # one y axis per kind of fitness
    assert count(page, "#settings tr.differs") > 0 and count(page, "#summary tr.differs") > 0
    assert page.errors == []


def test_an_unknown_campaign_is_a_404_page(page: Any, site: Served) -> None:
    response = page.goto(site.base + "/campaign/no_such_campaign")
    assert response.status == 404
    assert "no campaign named 'no_such_campaign'" in page.inner_text("#error-message")
    assert "Traceback" not in page.content()


def test_a_replay_gif_renders_and_loads(page: Any, site: Served) -> None:
    from workers.render import RenderError, open_gl_context

    try:
        context, _ = open_gl_context(8, 8)
    except RenderError as exc:
        pytest.skip(f"no offscreen OpenGL here: {exc}")
    context.free()
    ready(page, site.base + "/campaign/nao_short")
    page.click("#trials tbody tr[data-trial]")
    page.click("#replay-button")
    page.wait_for_selector("img#replay[data-loaded='1']", state="attached", timeout=WAIT_MS * 2)
    size = page.evaluate(
        "() => { const i = document.getElementById('replay'); return [i.naturalWidth, i.naturalHeight]; }"
    )
    assert size == [320, 240]
    assert "bit for bit" in page.inner_text("#replay-verdict")


def _claim_all(url: str, generation: int, deadline: float) -> list[robot.Claim]:
    """Every trial of the open generation ``generation`` of ``live``, claimed (waiting until the coordinator
    has written that generation)."""
    store = open_store(url, create=False)
    try:
        claims: list[robot.Claim] = []
        while time.monotonic() < deadline:
            claim = robot.claim_next(store, "live", "test-robot", lease_s=600)
            if claim is None and claims:
                return claims
            if claim is not None:
                assert claim.generation == generation
                claims.append(claim)
            else:
                time.sleep(0.1)  # the next generation is not written yet: poll the store for it
        raise AssertionError(f"generation {generation} never opened")
    finally:
        store.dispose()


def _report(url: str, claims: list[robot.Claim]) -> None:
    store = open_store(url, create=False)
    try:
        for claim in claims:
            value = math.fsum(v * v for v in claim.params.values())
            robot.report(store, claim.trial_id, {"value": value}, robot="test-robot")
    finally:
        store.dispose()


def test_a_campaign_started_during_the_test_shows_its_generations_live(browser: Any, tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'live.db'}"
    build(url, LIVE.replace('name = "live"', 'name = "done"').replace('"external"', '"inline"'))
    (tmp_path / "live.toml").write_text(LIVE)
    command = [
        sys.executable,
        "-m",
        "campaign.cli",
        "dashboard",
        "--store",
        url,
        "--port",
        "0",
        "--poll",
        "0.4",
    ]
    dashboard = subprocess.Popen(
        [*command, "--cache", str(tmp_path / "cache")],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    coordinator = None
    context = browser.new_context(viewport={"width": 1280, "height": 900})
    try:
        assert dashboard.stdout is not None
        line = dashboard.stdout.readline()
        assert " at http://127.0.0.1:" in line, line
        base = line.split(" at ", 1)[1].split()[0].rstrip("/")
        listing = context.new_page()
        ready(listing, base + "/")
        listing.evaluate("() => { window.sameDocument = true; }")
        assert count(listing, "#campaigns tbody tr") == 1

        log = (tmp_path / "coordinator.log").open("w")
        coordinator = subprocess.Popen(
            [sys.executable, "-m", "campaign.cli", "start", str(tmp_path / "live.toml"), "--store", url],
            stdout=log,
            stderr=subprocess.STDOUT,
        )
        listing.wait_for_selector("#campaigns tr[data-name='live']", timeout=WAIT_MS)  # appears, no reload

        campaign = context.new_page()
        ready(campaign, base + "/campaign/live")
        campaign.evaluate("() => { window.sameDocument = true; }")
        deadline = time.monotonic() + WAIT_MS / 1000
        for generation in range(3):
            _report(url, _claim_all(url, generation, deadline))
            campaign.wait_for_selector(
                f"#generations tbody tr[data-generation='{generation}'][data-status='closed']",
                state="attached",
                timeout=WAIT_MS,
            )
            shown = campaign.evaluate(
                "() => document.getElementById('progress-plot')._fullData"
                ".find(t => t.name === 'best so far').x.length"
            )
            assert shown == generation + 1
        campaign.wait_for_selector("#status.status-finished", timeout=WAIT_MS)
        listing.wait_for_selector(
            "#campaigns tr[data-name='live'][data-status='finished'][data-generations='3']", timeout=WAIT_MS
        )
        assert coordinator.wait(timeout=120) == 0
        # neither page was reloaded: what was set in them at the start is still there
        assert campaign.evaluate("() => window.sameDocument") is True
        assert listing.evaluate("() => window.sameDocument") is True
        store = open_store(url, create=False)
        try:
            info = repo.require_campaign(store, "live")
            assert info.status == "finished" and len(repo.generations(store, info.id)) == 3
        finally:
            store.dispose()
    finally:
        context.close()
        for proc in (coordinator, dashboard):
            if proc is not None and proc.poll() is None:
                proc.kill()
                proc.wait()
