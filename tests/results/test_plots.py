"""``campaign plot``: progress curves for evolutionary campaigns, heatmaps and sorted fitness for sweeps."""

from __future__ import annotations

from pathlib import Path

from typer.testing import CliRunner

from campaign.cli import app
from campaign.plots import default_kind
from campaign.store import repository as repo

from .campaigns import ES_SPHERE, assert_rich_png, build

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
