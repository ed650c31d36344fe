"""``campaign report``: the page opens in headless Chromium, its images load and its tables hold the store's
numbers."""

from __future__ import annotations

import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import pytest
from typer.testing import CliRunner

from campaign.cli import app
from campaign.store import repository as repo
from campaign.store.engine import open_store

from .campaigns import ES_SPHERE, TASK_CAMPAIGNS, build

runner = CliRunner()
#: The figures a report shows of an evolutionary campaign, in page order.
PLOTS_OF_AN_ES_CAMPAIGN = ("progress", "scatter", "parallel", "importance")
CHROMIUM = shutil.which("chromium") or "/usr/bin/chromium"

CHILD = """
[campaign]
name = "es_child"
seed = 12
[task]
name = "bench.sphere"
dimensions = 3
noise = 0.01
[strategy]
kind = "es"
population = 4
[stop]
generations = 2
[start]
from = "es_sphere"
spread = 0.05
include_center = true
"""

#: Appended to a copy of the page: records what the browser made of every image once the page has loaded.
PROBE = """<script>window.addEventListener('load', () => {
  const p = document.createElement('pre'); p.id = 'image-probe';
  p.textContent = Array.from(document.images).map(i => `${i.id || i.className} ${i.complete} ${i.naturalWidth}`)
    .join('\\n');
  document.body.appendChild(p);
});</script>"""  # noqa: E501 - verbatim JavaScript


class Tables(HTMLParser):
    """Every table of the page by id: rows of (text, data-value) cells; and the image probe's text."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: dict[str, list[list[tuple[str, str | None]]]] = {}
        self.probe = ""
        self._table: str | None = None
        self._cell: list[str] | None = None
        self._value: str | None = None
        self._in_probe = False

    def handle_starttag(self, tag: str, attrs: list[tuple[str, str | None]]) -> None:
        a = dict(attrs)
        if tag == "table":
            self._table = a.get("id") or ""
            self.tables[self._table] = []
        elif tag == "tr" and self._table is not None:
            self.tables[self._table].append([])
        elif tag == "td" and self._table is not None:
            self._cell, self._value = [], a.get("data-value")
        elif tag == "pre" and a.get("id") == "image-probe":
            self._in_probe = True

    def handle_endtag(self, tag: str) -> None:
        if tag == "td" and self._cell is not None and self._table is not None:
            self.tables[self._table][-1].append(("".join(self._cell), self._value))
            self._cell = None
        elif tag == "table":
            self._table = None
        elif tag == "pre":
            self._in_probe = False

    def handle_data(self, data: str) -> None:
        if self._cell is not None:
            self._cell.append(data)
        if self._in_probe:
            self.probe += data


def open_in_chromium(page: Path, tmp_path: Path) -> Tables:
    """Load the page (with the probe) in headless Chromium and parse the DOM it ends with."""
    probed = page.with_name("probed.html")
    probed.write_text(
        page.read_text(encoding="utf-8").replace("</body>", PROBE + "</body>"), encoding="utf-8"
    )
    command = [
        CHROMIUM,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        f"--user-data-dir={tmp_path / 'chromium'}",
        "--virtual-time-budget=10000",
        "--dump-dom",
        probed.as_uri(),
    ]
    done = subprocess.run(command, capture_output=True, text=True, timeout=90, check=True)
    tables = Tables()
    tables.feed(done.stdout)
    return tables


@pytest.fixture(scope="module", autouse=True)
def chromium() -> None:
    if not Path(CHROMIUM).exists():
        pytest.skip(
            "report tests skipped: no headless browser at /usr/bin/chromium (apt-get install chromium)"
        )


def report(url: str, name: str, out: Path) -> Path:
    result = runner.invoke(app, ["report", name, "--out", str(out), "--store", url])
    assert result.exit_code == 0, result.output
    return out / "index.html"


def test_the_report_of_a_child_campaign(results_url: str, tmp_path: Path) -> None:
    parent = build(results_url, ES_SPHERE)
    child = build(results_url, CHILD)
    page = report(results_url, child.name, tmp_path / "child")
    dom = open_in_chromium(page, tmp_path)

    images = [line.split() for line in dom.probe.strip().splitlines()]
    assert [i[0] for i in images] == [f"plot-{kind}" for kind in PLOTS_OF_AN_ES_CAMPAIGN]
    assert all(complete == "true" and int(width) > 0 for _, complete, width in images)
    text = page.read_text(encoding="utf-8")
    assert "plot unavailable" not in text, "every view was drawn, none fell back to a placeholder"
    assert "Fitness: -f(x) (dimensionless)" in text

    store = open_store(results_url, create=False)
    generations = repo.generations(store, child.id)
    best = repo.best_individual(store, child.id)
    store.dispose()
    rows = dom.tables["generations"]
    assert len(rows) == len(generations) + 1  # the header row has no td cells
    so_far = -float("inf")
    for row, g in zip(rows[1:], generations, strict=True):
        assert g.best_fitness is not None
        so_far = max(so_far, g.best_fitness)
        assert row[0][1] == str(g.number)
        assert row[3][1] == repr(g.best_fitness) and row[4][1] == repr(so_far)
        assert row[5][1] == repr(g.mean_fitness) and row[6][1] == str(g.trials_done)
    assert best is not None
    params = {row[0][0]: row[1][1] for row in dom.tables["best-params"][1:]}
    assert params == {k: repr(v) for k, v in best.params.items()}
    lineage = [row[1][0] for row in dom.tables["lineage"][1:]]
    assert lineage == [child.name, parent.name]
    assert "analytic task" in page.read_text(encoding="utf-8")


def test_the_report_of_a_nao_campaign_embeds_a_replay_gif(results_url: str, tmp_path: Path) -> None:
    info = build(results_url, TASK_CAMPAIGNS["nao.beacon_walk"])
    page = report(results_url, info.name, tmp_path / "nao")
    dom = open_in_chromium(page, tmp_path)
    widths = {line.split()[0]: int(line.split()[2]) for line in dom.probe.strip().splitlines()}
    assert list(widths) == [f"plot-{kind}" for kind in PLOTS_OF_AN_ES_CAMPAIGN] + ["replay"]
    assert widths["replay"] == 320 and all(w > 0 for w in widths.values())
    text = page.read_text(encoding="utf-8")
    assert "data:image/gif;base64," in text
    assert "reproduces the stored outcome bit for bit" in text


def test_the_report_of_a_sweep_shows_its_heatmap_and_the_views_of_every_campaign(
    results_url: str, grid_campaign: repo.CampaignInfo, tmp_path: Path
) -> None:
    import base64
    import re

    text = report(results_url, grid_campaign.name, tmp_path / "grid").read_text(encoding="utf-8")
    found = re.findall(
        r"<img class='plot' id='([a-z-]+)' alt='([^']*)' src='data:image/png;base64,([^']+)'", text
    )
    ids = [image_id for image_id, _, _ in found]
    assert ids == ["plot-heatmap", "plot-sorted", "plot-scatter", "plot-parallel", "plot-importance"]
    for _, _, data in found:
        assert base64.b64decode(data)[:8] == b"\x89PNG\r\n\x1a\n"
    captions = dict((image_id, alt) for image_id, alt, _ in found)
    assert captions["plot-sorted"] == "fitness sorted from worst to best"  # -f(x) is not a speed
    words = re.sub(r"base64,[^']+", "", text)  # base64 holds any three letters somewhere
    assert "slowest" not in words and "m/s" not in words
