"""``cheetah.run`` batched on MuJoCo Warp (Warp's CPU device): agreement with C MuJoCo, and a world's outcome
independent of the batch it runs in."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest

from workers import warp_backend as wb
from workers.cheetah.batched import agreement
from workers.cheetah.constants import TABLE3_THRESHOLDS
from workers.contract import TrialOutcome, TrialSpec
from workers.tasks import run_trial

pytestmark = pytest.mark.usefixtures("warp_cpu")


def without_wall(outcome: TrialOutcome) -> TrialOutcome:
    return dataclasses.replace(outcome, wall_seconds=0.0)


@pytest.fixture(scope="module")
def sample(warp_cpu, cheetah_specs) -> tuple[list[TrialSpec], list[TrialOutcome], list[TrialOutcome]]:  # type: ignore[no-untyped-def]
    """The fixed sample, 0.2 s settling and 0.5 s actuation, on the CPU and batched on Warp's CPU device."""
    specs = cheetah_specs(0.2, 0.5)
    return specs, [run_trial(s) for s in specs], wb.evaluate(specs, warp_cpu)


def test_the_batched_fitness_agrees_with_the_cpu(sample) -> None:  # type: ignore[no-untyped-def]
    specs, cpu, batched = sample
    assert [o.trial_id for o in batched] == [s.trial_id for s in specs]
    assert all(o.status == "ok" for o in cpu + batched), [o.error for o in cpu + batched]
    assert {(o.backend, o.device) for o in batched} == {(wb.BACKEND, "cpu")}
    assert {(o.backend, o.device) for o in cpu} == {("mujoco", "cpu")}
    result = agreement(cpu, batched, TABLE3_THRESHOLDS)
    # measured: about 1e-6 m/s after 1 s (single precision, another solver); the bound leaves room, not more
    assert result.max_abs_diff < 1e-4, result
    assert result.rank_correlation > 0.99, result
    assert all(cpu_share == warp_share for _, cpu_share, warp_share in result.shares), result.shares
    assert result.status_mismatches == 0
    for c, w in zip(cpu, batched, strict=True):
        # the same fitness code: the same metrics, the same success, the time accumulated as C MuJoCo does
        assert set(c.metrics) == set(w.metrics) and c.success == w.success
        assert c.sim_seconds == w.sim_seconds
        assert (
            c.fitness != w.fitness
        )  # single precision: never the CPU's bit for bit (else this tests nothing)


def test_a_world_does_not_depend_on_its_batch_or_chunks(sample) -> None:  # type: ignore[no-untyped-def]
    """The property kill -9 and resume rely on: a resumed run batches the pending trials differently."""
    specs, _, batched = sample
    picked = [specs[4], specs[1]]
    again = wb.evaluate(picked, "cpu", chunk_steps=97)
    assert [without_wall(o) for o in again] == [without_wall(batched[4]), without_wall(batched[1])]


def test_bad_specs_fail_alone(cheetah_specs) -> None:  # type: ignore[no-untyped-def]
    good = cheetah_specs(0.02, 0.04)[:2]
    missing = dataclasses.replace(good[0], trial_id=50, params={"omega_swing": 7.0})
    sphere = TrialSpec(trial_id=51, task="bench.sphere", params={"x0": 0.1}, seed=1)
    bad_world = dataclasses.replace(good[0], trial_id=52, world={"spring_fore": -1.0})
    outcomes = wb.evaluate([good[0], missing, sphere, good[1], bad_world], "cpu")
    assert [o.trial_id for o in outcomes] == [1, 50, 51, 2, 52]
    assert [o.status for o in outcomes] == ["ok", "failed", "failed", "ok", "failed"]
    assert "missing parameters" in (outcomes[1].error or "")
    assert "no batched rollout" in (outcomes[2].error or "") and outcomes[2].backend is None
    assert outcomes[4].error == run_trial(bad_world).error  # as the CPU path words it


def test_a_batch_past_its_deadline_times_out_and_a_cancel_reports_nothing(cheetah_specs) -> None:  # type: ignore[no-untyped-def]
    specs = cheetah_specs(0.02, 0.04)[:2]
    late = wb.evaluate(specs, "cpu", deadline=time.monotonic() - 1.0)
    assert [o.status for o in late] == ["timeout", "timeout"]
    assert all("deadline" in (o.error or "") for o in late)
    with pytest.raises(wb.Cancelled):
        wb.evaluate(specs, "cpu", should_stop=lambda: True)


def test_a_dropped_contact_or_a_non_finite_state_is_diverged() -> None:
    recording = wb.Recording(
        first=0,
        qpos=np.array([[[0.0], [0.0], [np.nan]], [[0.0], [1.0], [np.nan]]], dtype=np.float32),
        time=np.array([0.002, 0.004]),
        overflow=np.array([0, 1 << 3, 1 << 9]),  # none; narrowphase contacts; the solver's iteration limit
        wall_s=0.0,
    )
    assert recording.problem(0) is None
    assert "narrowphase contacts" in (recording.problem(1) or "")
    assert "non-finite state before t=0.002" in (recording.problem(2) or "")


def test_the_device_is_resolved_and_an_absent_one_refused() -> None:
    assert wb.resolve_device("cpu") == "cpu"
    with pytest.raises(wb.WarpUnavailableError, match="no Warp device 'cuda:99'"):
        wb.resolve_device("cuda:99")


def test_control_sequences_from_worker_processes_are_the_same(cheetah_specs, monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """A large batch computes its control sequences in worker processes (a GPU machine's cores); they are
    the sequences this process computes, bit for bit, errors included."""
    from workers.cheetah import batched
    from workers.cheetah.task import RUN

    specs = cheetah_specs(0.02, 0.04)
    params = [s.params for s in specs] + [{"omega_swing": 6.0}]
    opts = RUN.resolve_options(specs[0].options)
    here = batched.control_sequences(specs[0].world, opts, params)
    monkeypatch.setattr(batched, "control_workers", lambda n: 2)
    pooled = batched.control_sequences(specs[0].world, opts, params)
    assert isinstance(here[-1], str) and pooled[-1] == here[-1]
    assert all(np.array_equal(a, b) for a, b in zip(here[:-1], pooled[:-1], strict=True))
