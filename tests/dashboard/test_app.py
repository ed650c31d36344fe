"""The dashboard's application over real HTTP, on SQLite and PostgreSQL: what each page and API answers, that
the SQL aggregates equal ``campaign.analysis`` on the whole frames, that the trial table pages in SQL as a
full sort would, and that every bad input is a bounded 400/404 answer, never a traceback."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from campaign import analysis, results
from campaign.store.engine import open_store
from campaign.table import table_rows

from .conftest import Served, fill, serving

#: What the sphere's fitness is called, as its task declares it.
SPHERE = analysis.task_fitness("bench.sphere")


@pytest.fixture(scope="module", params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def store(request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """One store per backend for the module, holding the analytic campaigns (``conftest.fill``)."""
    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path_factory.mktemp('app') / 'campaigns.db'}"
        fill(url)
        yield url
        return
    with request.getfixturevalue("pg_database")("dashboard_test") as url:
        fill(url)
        yield url


@pytest.fixture(scope="module")
def served(store: str, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Served]:
    with serving(store, tmp_path_factory.mktemp("replays")) as s:
        yield s


def frames(url: str, name: str) -> tuple[pd.DataFrame, pd.DataFrame]:
    reader = results.open(url)
    individuals = reader.individuals(name)
    trials = reader.trials(name, columns=["campaign", "generation", "member", "status", "fitness"])
    return individuals, trials


# --- pages --------------------------------------------------------------------------------------------


def test_the_campaign_list(served: Served) -> None:
    code, headers, page = served.get("/")
    assert code == 200 and b'data-page="index"' in page
    assert "script-src 'self'" in headers["content-security-policy"]
    rows = {c["name"]: c for c in served.json("/api/campaigns")["campaigns"]}
    assert list(rows) == ["es_noisy", "es_child", "sweep"]
    es = rows["es_noisy"]
    assert (es["status"], es["task"], es["strategy"], es["parent"]) == (
        "finished",
        "bench.sphere",
        "es",
        None,
    )
    assert (
        es["generations_closed"] == 4 and es["progress"] == 1.0 and es["progress_text"] == "4/4 generations"
    )
    assert es["tags"] == ["baseline"] and es["fitness_label"] == SPHERE.label
    assert rows["es_child"]["parent"] == "es_noisy"
    assert rows["sweep"]["progress_text"] == "24/24 trials"


def test_a_campaign_page_shows_lineage_notes_and_tags_escaped(served: Served) -> None:
    code, _, page = served.get("/campaign/es_child")
    text = page.decode()
    assert code == 200
    lineage = text[text.index('id="lineage"') : text.index("</ol>", text.index('id="lineage"'))]
    assert lineage.index("es_noisy") < lineage.index("es_child")  # root first
    assert "seeded from individual" in lineage
    code, _, page = served.get("/campaign/es_noisy")
    text = page.decode()
    assert "first &lt;b&gt;look&lt;/b&gt;: sigma too small?" in text and "<b>look</b>" not in text
    assert '<span class="tag">baseline</span>' in text
    assert "Continued by:" in text and "/campaign/es_child" in text
    assert "campaign note es_noisy TEXT" in text  # where notes come from: the dashboard writes nothing


@pytest.mark.parametrize(
    "path",
    [
        "/campaign/nope",
        "/campaign/" + "x" * 300,
        "/no/such/page",
        "/compare?c=es_noisy&c=nope",
        "/replays/zz.gif",
    ],
)
def test_unknown_pages_are_404_pages_not_tracebacks(served: Served, path: str) -> None:
    code, headers, page = served.get(path)
    assert code == 404, (path, page[:300])
    if not path.startswith("/replays"):
        assert headers["content-type"].startswith("text/html")
        assert b"Not found" in page and b"All campaigns" in page
    assert b"Traceback" not in page and b'File "' not in page


@pytest.mark.parametrize(
    ("path", "status", "fragment"),
    [
        ("/api/campaigns/nope/figures", 404, "no campaign named 'nope'"),
        ("/api/campaigns/nope/live", 404, "no campaign named"),
        ("/api/campaigns/es_noisy/trials?size=7", 400, "size: one of 25, 50, 100, 200"),
        (
            "/api/campaigns/es_noisy/trials?sort=fitness;drop%20table%20trials",
            400,
            "sort: one of id, fitness",
        ),
        ("/api/campaigns/es_noisy/trials?sort=metric.nope", 400, "sort: one of"),
        ("/api/campaigns/es_noisy/trials?page=-1", 400, "page: 0 to"),
        ("/api/campaigns/es_noisy/trials?page=99999999999999999999", 400, "page: 0 to"),
        ("/api/campaigns/es_noisy/trials?page=" + "9" * 30, 400, "page: an integer"),
        ("/api/campaigns/es_noisy/trials?generation=abc", 400, "generation: an integer"),
        ("/api/campaigns/es_noisy/trials?generation=-3", 400, "generation: 0 to"),
        ("/api/campaigns/es_noisy/trials?fitness_min=nan", 400, "fitness_min: a finite number"),
        ("/api/campaigns/es_noisy/trials?status=ok,bogus", 400, "status: one of pending"),
        ("/api/campaigns/es_noisy/trials?desc=maybe", 400, "desc: 0 or 1"),
        ("/api/campaigns/sweep/heatmap?x=x0&y=x9", 400, "y: one of the campaign's parameters"),
        ("/api/campaigns/sweep/heatmap?x=x0&y=x0", 400, "two different parameters"),
        ("/api/campaigns/sweep/figures?thresholds=1,x", 400, "thresholds:"),
        ("/api/campaigns/es_noisy/replay/1", 400, "analytic"),
        ("/api/campaigns/es_noisy/replay/99999999", 404, "has no trial 99999999"),
        ("/api/campaigns/es_noisy/replay/99999999999999999999999", 404, "no trial"),
        ("/api/compare", 400, "name at least one campaign"),
        ("/api/compare?" + "&".join(f"c=es_noisy{k}" for k in range(13)), 400, "at most 12"),
    ],
)
def test_bad_requests_are_one_bounded_message(served: Served, path: str, status: int, fragment: str) -> None:
    code, headers, payload = served.get(path, headers={"X-Dashboard": "1"})
    assert code == status, (path, payload[:300])
    assert headers["content-type"] == "application/json"
    message = json.loads(payload)["error"]
    assert fragment in message and len(message) <= 500 and "\n" not in message


def test_a_replay_is_rendered_only_for_the_dashboards_own_pages(served: Served) -> None:
    """A page elsewhere can make a browser fetch a URL (an image) but not add a header to it: a replay
    request without the page's header is refused before anything is looked up or run."""
    code, _, payload = served.get("/api/campaigns/es_noisy/replay/1")
    assert code == 403 and "dashboard's own pages" in json.loads(payload)["error"]


def test_another_host_name_is_refused(served: Served) -> None:
    """Bound to loopback, the dashboard answers only for loopback names (no DNS rebinding)."""
    assert served.get("/api/campaigns", host="evil.example")[0] == 400
    assert served.get("/api/campaigns", host="localhost")[0] == 200


def test_plotly_is_served_from_the_installed_package(served: Served) -> None:
    import plotly

    code, headers, script = served.get("/static/plotly.min.js")
    assert code == 200 and headers["content-type"].startswith("text/javascript")
    shipped = Path(plotly.__file__).parent / "package_data" / "plotly.min.js"
    assert script == shipped.read_bytes()


# --- figures against campaign.analysis -------------------------------------------------------------------


def test_generation_figures_equal_the_analysis_of_the_whole_frames(served: Served, store: str) -> None:
    doc = served.json("/api/campaigns/es_noisy/figures")
    individuals, trials = frames(store, "es_noisy")
    expected = analysis.generation_stats(individuals, trials).set_index("generation")
    table = pd.DataFrame(doc["generations"]).set_index("generation")
    assert list(table.index) == list(expected.index) == [0, 1, 2, 3]
    for ours, theirs in (("mean", "mean"), ("std", "std"), ("repeat_std", "repeat_std"), ("best", "best")):
        np.testing.assert_allclose(table[ours].astype(float), expected[theirs], rtol=1e-9, atol=1e-12)
    assert list(table["best_so_far"]) == list(expected["best_so_far"])
    traces = {t.get("name"): t for t in doc["progress"]["data"]}
    assert traces["best so far"]["y"] == list(expected["best_so_far"])
    assert traces["best so far"]["line"]["shape"] == "hv"  # a step: it never falls
    assert "mean ± spread over repeats" in traces and doc["spread_label"] == "spread over repeats"
    assert doc["progress"]["layout"]["yaxis"]["title"]["text"] == SPHERE.label


def test_importance_and_sample_come_from_the_analysis(served: Served, store: str) -> None:
    doc = served.json("/api/campaigns/es_noisy/figures")
    individuals, _ = frames(store, "es_noisy")
    ranked = analysis.parameter_importance(individuals)
    bars = doc["importance"]["data"][0]
    assert bars["y"][::-1] == list(ranked["parameter"])  # the most important on top
    np.testing.assert_allclose(bars["x"][::-1], ranked["importance"], rtol=1e-12)
    n = len(individuals)
    assert doc["sample"] == {"shown": n, "ranked": n, "total": n, "sampled": False}
    dims = [d["label"] for d in doc["parcoords"]["data"][0]["dimensions"]]
    assert dims == ["generation", "x0", "x1", "x2", "fitness"]
    assert len(doc["scatter"]["data"]) == 3 and doc["scatter"]["layout"]["xaxis3"]["title"]["text"] == "x2"


def test_a_sweep_has_heatmap_and_threshold_counts(served: Served, store: str) -> None:
    doc = served.json("/api/campaigns/sweep/figures?thresholds=-10,-3,-1")
    rows = table_rows(open_store(store, create=False), ["sweep"], thresholds=[-10, -3, -1])
    t = doc["thresholds"]
    assert (t["tested"], t["pending"]) == (rows[0].tested, rows[0].pending)
    assert [(a["threshold"], a["count"]) for a in t["above"]] == list(rows[0].above)
    assert math.isclose(t["max"], rows[0].max_fitness) and math.isclose(t["mean"], rows[0].mean_fitness)
    heat = served.json("/api/campaigns/sweep/heatmap?x=x0&y=x1")
    assert heat["layout"] == "grid"
    figure = heat["figure"]["data"][0]
    assert figure["x"] == ["-1", "0", "1"] and len(figure["y"]) == 4
    individuals, _ = frames(store, "sweep")
    best = individuals.groupby(["param.x1", "param.x0"])["fitness"].max()
    for j, y in enumerate(sorted(individuals["param.x1"].unique())):
        for i, x in enumerate(sorted(individuals["param.x0"].unique())):
            assert math.isclose(figure["z"][j][i], best[(y, x)])
    assert "thresholds" not in served.json("/api/campaigns/es_noisy/figures")  # not a sweep


# --- the trial table -------------------------------------------------------------------------------------


def _all_trials(served: Served, name: str, **query: str) -> tuple[list[dict], int]:
    rows, page = [], 0
    while True:
        params = "&".join(f"{k}={v}" for k, v in {**query, "page": str(page), "size": "25"}.items())
        doc = served.json(f"/api/campaigns/{name}/trials?{params}")
        rows += doc["rows"]
        page += 1
        if page >= doc["pages"]:
            return rows, doc["total"]


@pytest.mark.parametrize("descending", ["0", "1"])
def test_pages_by_fitness_are_the_full_sort_with_no_fitness_last(
    served: Served, store: str, descending: str
) -> None:
    rows, total = _all_trials(served, "sweep", sort="fitness", desc=descending)
    trials = results.open(store).trials("sweep", columns=["trial_id", "fitness", "status"])
    assert total == len(trials) == len(rows) == 24 and trials["fitness"].isna().any()  # some diverged
    valued = trials[trials["fitness"].notna()]
    up = descending == "0"
    ordered = valued.sort_values(["fitness", "trial_id"], ascending=up)["trial_id"].tolist()
    ordered += sorted(trials[trials["fitness"].isna()]["trial_id"], reverse=not up)
    assert [r["id"] for r in rows] == ordered


def test_filters_narrow_the_table(served: Served, store: str) -> None:
    trials = results.open(store).trials("es_noisy", columns=["trial_id", "generation", "member", "fitness"])
    rows, total = _all_trials(served, "es_noisy", generation="2", member="1")
    expected = trials[(trials["generation"] == 2) & (trials["member"] == 1)]["trial_id"].tolist()
    assert [r["id"] for r in rows] == expected and total == 3
    assert all(r["generation"] == 2 and r["member"] == 1 for r in rows)
    low = float(trials["fitness"].median())
    rows, total = _all_trials(served, "es_noisy", fitness_min=repr(low), sort="fitness", desc="1")
    assert total == int((trials["fitness"] >= low).sum()) and all(r["fitness"] >= low for r in rows)
    rows, total = _all_trials(served, "sweep", status="diverged")
    assert total > 0 and {r["status"] for r in rows} == {"diverged"}
    doc = served.json("/api/campaigns/es_noisy/trials?sort=metric.value&desc=1&size=25")
    values = [r["metrics"]["value"] for r in doc["rows"]]
    assert values == sorted(values, reverse=True) and doc["metrics"] == ["value"]
    assert served.json("/api/campaigns/es_noisy/trials?generation=99")["total"] == 0


def test_a_live_token_changes_only_with_the_campaign(served: Served) -> None:
    first = served.json("/api/campaigns/es_noisy/live")
    assert served.json("/api/campaigns/es_noisy/live")["token"] == first["token"]
    assert first["campaign"]["name"] == "es_noisy"


def test_compare_gives_one_axis_per_kind_of_fitness_and_marks_differences(served: Served) -> None:
    doc = served.json("/api/compare?c=es_noisy&c=es_child&c=sweep")
    rastrigin = analysis.task_fitness("bench.rastrigin")
    assert doc["axes"] == [f"bench.sphere: {SPHERE.label}", f"bench.rastrigin: {rastrigin.label}"]
    traces = doc["figure"]["data"]
    assert [t["yaxis"] for t in traces] == ["y", "y", "y", "y", "y2", "y2"]  # a panel per kind of fitness
    layout = doc["figure"]["layout"]
    assert (
        layout["yaxis"]["title"]["text"] == doc["axes"][0]
        and layout["yaxis2"]["title"]["text"] == doc["axes"][1]
    )
    assert layout["xaxis2"]["matches"] == "x"  # one generation axis
    assert layout["yaxis"]["domain"][0] > layout["yaxis2"]["domain"][1]  # stacked, not overlaid
    settings = {row["key"]: row for row in doc["settings"]}
    assert (
        settings["strategy.kind"]["values"] == ["es", "es", "grid"] and settings["strategy.kind"]["differs"]
    )
    assert not settings["task.dimensions"]["differs"]
    assert settings["start.from"]["values"][1] == "es_noisy"


# --- the store's reads are read-only -------------------------------------------------------------------


def test_the_dashboard_reads_refuse_writes_on_postgresql(store: str) -> None:
    if not store.startswith("postgresql"):
        pytest.skip("PostgreSQL only: SQLite's read transaction is a deferred BEGIN, which takes no lock")
    from sqlalchemy import text

    from campaign.errors import StoreError
    from campaign.store.dashboard import _reading

    st = open_store(store, create=False)
    try:
        with pytest.raises(StoreError, match="read-only transaction"), _reading(st) as session:
            session.execute(text("UPDATE campaigns SET description = 'x'"))
    finally:
        st.dispose()


def test_a_quick_document_leaves_the_spread_for_the_next_request(store: str) -> None:
    """The page's first figures request skips the one read of every trial (the spread over repeats of
    closed generations not computed before); the next computes it, and later ones keep it."""
    from campaign.dashboard.views import Views

    st = open_store(store, create=False)
    try:
        views = Views(st)
        info = views.campaign("es_noisy")
        quick = views.figures(info, complete=False)
        assert quick["spread_complete"] is False
        assert all(row["repeat_std"] is None for row in quick["generations"])
        assert not any(t.get("fill") for t in quick["progress"]["data"])  # no band yet
        whole = views.figures(info)
        assert whole["spread_complete"] is True
        assert all(row["repeat_std"] is not None for row in whole["generations"])
        again = views.figures(info, complete=False)
        assert again["spread_complete"] is True and again["generations"] == whole["generations"]
        assert again["progress"] == whole["progress"]
    finally:
        st.dispose()
