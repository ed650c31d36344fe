"""``campaign plot``: progress curves for evolutionary campaigns, heatmaps and sorted fitness for sweeps,
scatter, parallel coordinates and importance for any campaign; and the analysis they draw
(``campaign.analysis``)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from typer.testing import CliRunner

from campaign import analysis
from campaign.cli import app
from campaign.errors import UsageError
from campaign.plots import campaign_figure, default_kind
from campaign.results import Results
from campaign.store import repository as repo
from campaign.store.engine import open_store

from .campaigns import ES_SPHERE, TASK_CAMPAIGNS, assert_rich_png, build

runner = CliRunner()


def plot(url: str, *args: str) -> None:
    result = runner.invoke(app, ["plot", *args, "--store", url])
    assert result.exit_code == 0, result.output


def test_progress_plot_of_several_es_campaigns(
    results_url: str, es_campaign: repo.CampaignInfo, tmp_path: Path
) -> None:
    other = build(
        results_url, ES_SPHERE.replace('"es_sphere"', '"es_sphere_b"').replace("seed = 5", "seed = 6")
    )
    out = tmp_path / "progress.png"
    plot(results_url, es_campaign.name, other.name, "--out", str(out))
    assert_rich_png(out)


def test_heatmap_and_sorted_plots_of_a_grid(
    results_url: str, grid_campaign: repo.CampaignInfo, tmp_path: Path
) -> None:
    heat, ranked = tmp_path / "heat.png", tmp_path / "sorted.png"
    plot(results_url, grid_campaign.name, "--kind", "heatmap", "--x", "x0", "--y", "x1", "--out", str(heat))
    plot(results_url, grid_campaign.name, "--kind", "sorted", "--out", str(ranked))
    assert_rich_png(heat, min_colors=60)
    assert_rich_png(ranked)


def test_default_kind_follows_the_strategy() -> None:
    assert default_kind(["es"]) == "progress"
    assert default_kind(["cmaes", "grid"]) == "progress"
    assert default_kind(["grid", "staged"]) == "sorted"
    assert default_kind(["grid"], x="x0") == "heatmap"
    assert default_kind(["es"], x="x0") == "scatter"


def test_bad_plot_requests_are_usage_errors(
    results_url: str, grid_campaign: repo.CampaignInfo, tmp_path: Path
) -> None:
    out = str(tmp_path / "x.png")
    cases = [
        (["--kind", "heatmap", "--x", "x0"], "--y PARAM"),
        (["--kind", "heatmap", "--x", "x0", "--y", "nope"], "no parameter 'nope'"),
        (["--kind", "pie"], "--kind"),
    ]
    for extra, message in cases:
        result = runner.invoke(
            app, ["plot", grid_campaign.name, *extra, "--out", out, "--store", results_url]
        )
        assert result.exit_code == 2 and message in result.output, result.output
    result = runner.invoke(app, ["plot", "missing", "--out", out, "--store", results_url])
    assert result.exit_code == 2 and "no campaign named 'missing'" in result.output


def figure_of(url: str, names: list[str], kind: str, x: str | None = None, y: str | None = None) -> Figure:
    store = open_store(url, create=False)
    try:
        return campaign_figure(store, names, kind, x, y)
    finally:
        store.dispose()


def panels(figure: Figure) -> list:
    """The figure's visible data panels (colour bars left out)."""
    return [a for a in figure.axes if a.get_visible() and a.get_label() != "<colorbar>"]


def test_the_progress_line_is_the_running_max_of_the_stored_generation_bests(
    results_url: str, es_campaign: repo.CampaignInfo
) -> None:
    with Results(open_store(results_url, create=False)) as results:
        stored = results.generations(es_campaign.name)
    best = analysis.best_so_far(stored)
    expected = np.maximum.accumulate(stored.sort_values("generation")["best_fitness"].to_numpy())
    assert best["best_so_far"].tolist() == expected.tolist()
    assert (np.diff(best["best_so_far"].to_numpy()) >= 0).all()
    # The campaign's bests do fall somewhere (plus selection re-evaluates parents), else this proves little.
    assert (np.diff(stored["best_fitness"].to_numpy()) < 0).any()

    (axes,) = panels(figure_of(results_url, [es_campaign.name], "progress"))
    lines = {line.get_label(): line for line in axes.get_lines()}
    assert lines["best so far"].get_ydata().tolist() == expected.tolist()
    assert lines["generation best"].get_ydata().tolist() == stored["best_fitness"].tolist()
    assert np.allclose(lines["generation mean"].get_ydata(), stored["mean_fitness"], rtol=1e-12)
    assert axes.get_ylabel() == "-f(x)" and axes.get_xlabel() == "generation"
    # repeats = 2: the band is the spread over repeats, named in the legend
    assert any("std over repeats" in t.get_text() for t in axes.get_legend().get_texts())


def test_generation_stats_pool_the_spread_over_repeats_and_leave_failures_out() -> None:
    individuals = pd.DataFrame({"generation": [0, 0, 1], "member": [0, 1, 0], "fitness": [1.0, 3.0, 5.0]})
    trials = pd.DataFrame(
        {
            "generation": [0, 0, 0, 0, 0, 1],
            "member": [0, 0, 1, 1, 1, 0],
            "status": ["ok", "ok", "ok", "ok", "failed", "ok"],
            "fitness": [0.0, 2.0, 2.0, 4.0, np.nan, 5.0],
        }
    )
    stats = analysis.generation_stats(individuals, trials)
    assert stats["mean"].tolist() == [2.0, 5.0] and stats["best_so_far"].tolist() == [3.0, 5.0]
    assert stats["std"].tolist() == [1.0, 0.0]
    # both members of generation 0 have a sample variance of 2 over their ok repeats: pooled std sqrt(2)
    assert stats["repeat_std"][0] == pytest.approx(np.sqrt(2.0)) and np.isnan(stats["repeat_std"][1])
    assert stats["failed_repeats"].tolist() == [1, 0]


def test_importance_ranks_the_parameter_that_drives_fitness_first() -> None:
    rng = np.random.default_rng(7)
    n = 200
    frame = pd.DataFrame(
        {
            "param.drives": rng.uniform(-1, 1, n),
            "param.noise": rng.uniform(-1, 1, n),
            "param.fixed": np.full(n, 0.5),
        }
    )
    frame["fitness"] = -(frame["param.drives"] ** 2) + rng.normal(0, 0.05, n)  # not monotone: eta sees it
    frame.loc[:9, "fitness"] = -1e6  # failures at the failure score: ranks keep them from deciding
    table = analysis.parameter_importance(frame)
    assert table["parameter"].tolist() == ["drives", "noise", "fixed"]
    drives, noise, fixed = (table.set_index("parameter").loc[p] for p in ("drives", "noise", "fixed"))
    assert drives["importance"] > 0.5 and noise["importance"] < 0.05
    assert abs(drives["spearman"]) < 0.3  # a peak in the middle: no monotone trend
    assert fixed["importance"] == 0.0 and fixed["n_values"] == 1
    again = analysis.parameter_importance(frame.sample(frac=1.0, random_state=3))
    assert again.equals(table), "the order of the rows changes nothing"


def test_a_continuous_es_campaign_gets_a_scatter_and_a_grid_a_heatmap(
    results_url: str, es_campaign: repo.CampaignInfo, grid_campaign: repo.CampaignInfo, tmp_path: Path
) -> None:
    with Results(open_store(results_url, create=False)) as results:
        es, grid = results.individuals(es_campaign.name), results.individuals(grid_campaign.name)
    assert analysis.layout(es, "x0", "x1", "es") == "continuous"
    assert analysis.layout(grid, "x0", "x1", "grid") == "grid"
    # Without a strategy the values decide the same way.
    assert analysis.layout(es, "x0", "x1") == "continuous" and analysis.layout(grid, "x0", "x1") == "grid"

    result = runner.invoke(
        app,
        ["plot", es_campaign.name, "--kind", "heatmap", "--x", "x0", "--y", "x1"]
        + ["--out", str(tmp_path / "h.png"), "--store", results_url],
    )
    assert result.exit_code == 2 and "--kind scatter --x x0 --y x1" in result.output, result.output
    scatter = tmp_path / "scatter.png"
    plot(results_url, es_campaign.name, "--x", "x0", "--y", "x1", "--out", str(scatter))
    assert_rich_png(scatter)
    (axes,) = panels(figure_of(results_url, [es_campaign.name], "scatter", "x0", "x1"))
    assert (axes.get_xlabel(), axes.get_ylabel()) == ("x0", "x1") and not axes.images
    (heat,) = panels(figure_of(results_url, [grid_campaign.name], "heatmap", "x0", "x1"))
    assert len(heat.images) == 1
    assert [t.get_text() for t in heat.get_xticklabels()] == ["-2", "-1", "0", "1", "2"]


def test_campaigns_of_two_tasks_get_a_panel_each_in_their_own_units(
    results_url: str, es_campaign: repo.CampaignInfo, grid_campaign: repo.CampaignInfo, tmp_path: Path
) -> None:
    cheetah = build(results_url, TASK_CAMPAIGNS["cheetah.run"])
    rosenbrock = build(results_url, TASK_CAMPAIGNS["bench.rosenbrock"])
    two = panels(figure_of(results_url, [es_campaign.name, rosenbrock.name], "progress"))
    assert [a.get_title().split(":")[0] for a in two] == ["bench.sphere", "bench.rosenbrock"]
    assert not two[0].get_shared_y_axes().joined(two[0], two[1])
    one = panels(figure_of(results_url, [grid_campaign.name, cheetah.name], "sorted"))
    assert [a.get_ylabel() for a in one] == ["-f(x)", "forward speed (m/s)"]
    assert [a.get_xlabel() for a in one] == [
        "individuals, sorted from worst to best",
        "individuals, sorted from slowest to fastest",
    ]
    # Two campaigns of one task share a panel: one axis, one line each.
    (shared,) = panels(figure_of(results_url, [grid_campaign.name, grid_campaign.name], "sorted"))
    assert len(shared.get_lines()) == 2
    out = tmp_path / "both.png"
    plot(results_url, grid_campaign.name, cheetah.name, "--kind", "sorted", "--out", str(out))
    assert_rich_png(out)


def test_parallel_coordinates_scatter_and_importance_kinds(
    results_url: str, es_campaign: repo.CampaignInfo, tmp_path: Path
) -> None:
    for kind in ("parallel", "importance", "scatter"):
        out = tmp_path / f"{kind}.png"
        plot(results_url, es_campaign.name, "--kind", kind, "--out", str(out))
        assert_rich_png(out)
    (axes,) = panels(figure_of(results_url, [es_campaign.name], "parallel"))
    (lines,) = [c for c in axes.collections if isinstance(c, LineCollection)]
    with Results(open_store(results_url, create=False)) as results:
        individuals = results.individuals(es_campaign.name)
    assert len(lines.get_segments()) == len(individuals)
    assert [t.get_text() for t in axes.get_xticklabels()] == ["x0", "x1", "x2", "fitness"]
    (bars,) = panels(figure_of(results_url, [es_campaign.name], "importance"))
    assert sorted(t.get_text() for t in bars.get_yticklabels()) == ["x0", "x1", "x2"]
    scatter = panels(figure_of(results_url, [es_campaign.name], "scatter"))
    assert [a.get_xlabel() for a in scatter] == ["x0", "x1", "x2"] and scatter[0].get_ylabel() == "-f(x)"
    with pytest.raises(UsageError, match="only heatmap and scatter"):
        figure_of(results_url, [es_campaign.name], "parallel", "x0")


def test_a_crowd_is_thinned_evenly_in_fitness_rank_keeping_the_best() -> None:
    from campaign.plots import thinned

    frame = pd.DataFrame({"fitness": np.r_[np.arange(10_001, dtype=float)[::-1], np.nan]})
    few = thinned(frame, most=101)
    assert len(few) == 101 and few["fitness"].tolist() == [100.0 * k for k in range(101)]
    assert thinned(frame, most=101).equals(few)  # the same rows every time
    assert len(thinned(frame, most=20_000)) == 10_001  # the unscored row is left out, nothing else
