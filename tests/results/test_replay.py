"""``campaign replay``: every registered task's stored trials run again to the same outcome, bit for bit."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest
from sqlalchemy import create_engine, select, update
from typer.testing import CliRunner

from campaign import replay as rp
from campaign.cli import EXIT_REPLAY_DIFFERS, app
from campaign.store import repository as repo
from campaign.store.engine import open_store
from campaign.store.models import Trial
from workers.tasks import get_task, task_names

from .campaigns import TASK_CAMPAIGNS, build

runner = CliRunner()


@pytest.fixture(scope="module")
def campaigns(results_url: str) -> dict[str, repo.CampaignInfo]:
    return {task: build(results_url, text) for task, text in TASK_CAMPAIGNS.items()}


def trial_ids(url: str, campaign_id: int) -> list[int]:
    engine = create_engine(url)
    with engine.connect() as conn:
        ids = list(
            conn.execute(
                select(Trial.id).where(Trial.campaign_id == campaign_id).order_by(Trial.id)
            ).scalars()
        )
    engine.dispose()
    return ids


def test_every_registered_task_has_a_replay_campaign() -> None:
    assert sorted(TASK_CAMPAIGNS) == task_names()


@pytest.mark.parametrize("task", sorted(TASK_CAMPAIGNS))
def test_every_stored_trial_replays_bit_for_bit(
    task: str, campaigns: dict[str, repo.CampaignInfo], results_url: str
) -> None:
    info = campaigns[task]
    store = open_store(results_url, create=False)
    spec = rp.campaign_spec(info)
    statuses = set()
    for trial_id in trial_ids(results_url, info.id):
        (stored,) = rp.trials_of(store, info, trial_id=trial_id)
        result = rp.replay(spec, stored)
        assert result.exact, [d.describe() for d in result.differences]
        statuses.add(stored.status)
    store.dispose()
    if task == "bench.rastrigin":  # its diverge_probability: a stored NaN metric must compare equal too
        assert statuses == {"ok", "diverged"}


@pytest.mark.parametrize("task", ["nao.beacon_walk", "cheetah.run", "bench.sphere"])
def test_cli_replays_the_best_individual(
    task: str, campaigns: dict[str, repo.CampaignInfo], results_url: str
) -> None:
    result = runner.invoke(
        app, ["replay", campaigns[task].name, "--individual", "best", "--store", results_url]
    )
    assert result.exit_code == 0, result.output
    assert result.output.count("reproduces the stored outcome bit for bit") >= 1


def test_a_one_ulp_change_in_the_store_is_reported(
    campaigns: dict[str, repo.CampaignInfo], results_url: str
) -> None:
    info = campaigns["nao.beacon_walk"]
    trial_id = trial_ids(results_url, info.id)[0]
    engine = create_engine(results_url)
    with engine.begin() as conn:
        stored = conn.execute(select(Trial.fitness).where(Trial.id == trial_id)).scalar_one()
        conn.execute(
            update(Trial).where(Trial.id == trial_id).values(fitness=math.nextafter(stored, math.inf))
        )
    try:
        result = runner.invoke(app, ["replay", info.name, "--trial", str(trial_id), "--store", results_url])
        assert result.exit_code == EXIT_REPLAY_DIFFERS, result.output
        assert "DIFFERS from the stored outcome" in result.output
        assert f"fitness: stored {math.nextafter(stored, math.inf)!r}, replayed {stored!r}" in result.output
    finally:
        with engine.begin() as conn:
            conn.execute(update(Trial).where(Trial.id == trial_id).values(fitness=stored))
        engine.dispose()


@pytest.mark.parametrize(
    ("task", "options"),
    [
        ("nao.beacon_walk", {"time_limit_s": 1.5}),
        ("cheetah.run", {"settle_s": 0.3, "actuate_s": 0.7}),
    ],
)
def test_an_observer_never_changes_the_outcome(task: str, options: dict[str, float]) -> None:
    physics = get_task(task)
    params = {p.name: p.base for p in physics.parameters(physics.resolve_options(options))}
    seen: list[float] = []
    plain = physics.evaluate(params, seed=17, options=options, world={}, deadline=None)
    observed = physics.observe(
        params,
        seed=17,
        options=options,
        world={},
        deadline=None,
        observer=lambda model, data: seen.append(float(data.time)),
        fps=20.0,
    )
    assert observed == plain
    assert len(seen) >= 20 * plain.sim_seconds - 2
    assert all(b - a > 0.04 for a, b in itertools.pairwise(seen))


def test_an_analytic_task_has_no_video(
    campaigns: dict[str, repo.CampaignInfo], results_url: str, tmp_path: Path
) -> None:
    assert not get_task("bench.sphere").observable
    out = tmp_path / "sphere.gif"
    args = ["replay", campaigns["bench.sphere"].name, "--individual", "best", "--video", str(out)]
    result = runner.invoke(app, [*args, "--store", results_url])
    assert result.exit_code == 2
    assert "analytic" in result.output and "no video" in result.output
    assert not out.exists()


def test_the_viewer_needs_a_display(
    campaigns: dict[str, repo.CampaignInfo], results_url: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    args = ["replay", campaigns["nao.beacon_walk"].name, "--individual", "best", "--viewer"]
    result = runner.invoke(app, [*args, "--store", results_url])
    assert result.exit_code == 2
    assert "needs a display" in result.output


def test_trial_or_individual_is_required(campaigns: dict[str, repo.CampaignInfo], results_url: str) -> None:
    result = runner.invoke(app, ["replay", campaigns["bench.sphere"].name, "--store", results_url])
    assert result.exit_code == 2 and "--trial ID or --individual" in result.output
    result = runner.invoke(
        app, ["replay", campaigns["bench.sphere"].name, "--trial", "999999", "--store", results_url]
    )
    assert result.exit_code == 2 and "has no trial 999999" in result.output
