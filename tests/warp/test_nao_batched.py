"""``nao.beacon_walk`` batched on MuJoCo Warp (Warp's CPU device): the vectorised walk engine against the
scalar one, and the closed-loop rollout against the CPU path and against itself in other batches.

Every Warp test here runs the default world's model (worlds that change only the controller's side, such as
the get-up time, latency and perception, share it), so the file compiles one set of kernels; trials are a
second or two of simulated time (a motion step of a few worlds costs milliseconds on the CPU device).
"""

from __future__ import annotations

import dataclasses
import math
import random
import time
from typing import Any

import numpy as np
import pytest

from workers import warp_backend as wb
from workers.contract import TrialOutcome, TrialSpec
from workers.nao.batched import BatchedWalkEngine
from workers.nao.constants import PARAMETERS
from workers.nao.task import BEACON_WALK
from workers.nao.walk import JOINT_RANGES, WalkEngine, WalkParameters
from workers.tasks import run_trial

BASE = {p.name: p.base for p in PARAMETERS}
#: The falling gait of tests/nao/test_nao_task.py (short steps lifted high with little shift).
FALLING = dict(BASE, frequency=1.0, short_constant=0.25, shift_constant=0.06)
#: A reality-gap world that leaves the model as it is: get-up time and heading error, latency, perception.
GAP = {
    "getup_time_s": 0.5,
    "getup_yaw_noise": 0.1,
    "latency_steps": 2,
    "perception_bearing_bias": 0.05,
    "perception_dropout": 0.2,
}
TIME_LIMIT = 1.5
#: Bounds of the batched outcome's difference from the CPU path's on the sample: measured at most 1.6e-7 in
#: fitness and 1.0e-6 m in final distance after 1.5 s (single precision, MuJoCo Warp's solver; the falls
#: happen in the same motion step on both sides); the bounds leave room for another machine's compiled
#: kernels, not more.
FITNESS_TOLERANCE = 5e-6
DISTANCE_TOLERANCE = 5e-5


def without_wall(outcome: TrialOutcome) -> TrialOutcome:
    return dataclasses.replace(outcome, wall_seconds=0.0)


# --- the walk engine -------------------------------------------------------------------------------------


def _engine_scripts(sets: int, steps: int, seed: int) -> tuple[list[WalkParameters], list[list[Any]]]:
    """Random Table-1 sets (the base set first) and, per set, a command or "reset" for every step: held
    commands, changes, turns either way or none, zero and negative speeds."""
    rng = random.Random(seed)
    params, scripts = [], []
    for k in range(sets):
        values = BASE if k == 0 else {p.name: rng.uniform(p.low, p.high) for p in PARAMETERS}
        if k % 5 == 4:
            values = dict(values, swing_phase=0.0)
        params.append(WalkParameters.from_mapping(values))
        command = (0.0, 0.0, 0.0)
        script: list[Any] = []
        for _ in range(steps):
            r = rng.random()
            if r < 0.2:
                command = (
                    rng.choice([0.0, rng.uniform(-0.2, 0.2)]),
                    rng.choice([0.0, 0.0, rng.uniform(-0.1, 0.1)]),
                    rng.choice([0.0, -0.0, rng.uniform(-0.2, 0.2)]),
                )
            script.append("reset" if r > 0.99 else command)
        scripts.append(script)
    return params, scripts


def _scalar_targets(params: WalkParameters, script: list[Any]) -> np.ndarray:
    engine = WalkEngine(params)
    out = []
    for entry in script:
        if entry == "reset":
            engine.reset()
            entry = (0.0, 0.0, 0.0)
        out.append(engine.step(*entry))
    return np.array(out)


def _batched_targets(params: list[WalkParameters], scripts: list[list[Any]], rows: list[int]) -> np.ndarray:
    """The batched engine over worlds ``rows`` (in that order), the others idle: targets[world, step]."""
    engine = BatchedWalkEngine([WalkEngine(p) for p in params])
    picked = np.array(rows)
    out = np.zeros((len(params), len(scripts[0]), 11))
    for step in range(len(scripts[0])):
        entries = [scripts[w][step] for w in rows]
        engine.reset([w for w, e in zip(rows, entries, strict=True) if e == "reset"])
        commands = np.array([(0.0, 0.0, 0.0) if e == "reset" else e for e in entries])
        out[picked, step] = engine.step(picked, commands)
    return out


def test_the_batched_engine_gives_every_world_the_scalar_engines_targets_bit_for_bit() -> None:
    params, scripts = _engine_scripts(sets=24, steps=400, seed=19)
    scalar = np.stack([_scalar_targets(p, s) for p, s in zip(params, scripts, strict=True)])
    everyone = _batched_targets(params, scripts, list(range(24)))
    # bit for bit, signed zeros included
    assert np.array_equal(everyone.view(np.uint64), scalar.view(np.uint64))
    # any batch composition: a few worlds in another order, and a world alone
    some = [17, 3, 11, 0, 22, 5, 8]
    part = _batched_targets(params, scripts, some)
    assert np.array_equal(part[some].view(np.uint64), scalar[some].view(np.uint64))
    alone = _batched_targets(params, scripts, [9])
    assert np.array_equal(alone[9].view(np.uint64), scalar[9].view(np.uint64))
    # the scripts reach every branch: turns, no turn, clipping, resets
    assert any(e == "reset" for s in scripts for e in s)
    assert (scalar[:, :, 0] != 0.0).any() and (scalar[:, :, 0] == 0.0).any()
    assert any(np.isin(scalar[:, :, j], [lo, hi]).any() for j, (lo, hi) in enumerate(JOINT_RANGES))


# --- the closed loop on Warp's CPU device ----------------------------------------------------------------


def nao_spec(trial_id: int, params: dict[str, float], seed: int, **extra: Any) -> TrialSpec:
    options = {"time_limit_s": TIME_LIMIT, **extra.pop("options", {})}
    return TrialSpec(
        trial_id=trial_id, task="nao.beacon_walk", params=params, seed=seed, options=options, **extra
    )


#: The fixed sample: the base set, the falling gait, both in the gap world, a set of another cognition rate.
SAMPLE = [
    nao_spec(1, BASE, 1),
    nao_spec(2, FALLING, 0),
    nao_spec(3, BASE, 2, world=GAP),
    nao_spec(4, FALLING, 3, world=GAP),
    nao_spec(
        5, dict(BASE, frequency=1.0, n_max=0.9), 4, options={"cognition_hz": 10, "end_on_arrival": False}
    ),
]


#: The sample's outcomes: (CPU path, batched).
Sampled = tuple[list[TrialOutcome], list[TrialOutcome]]


@pytest.fixture(scope="module")
def sample(warp_cpu: str) -> Sampled:
    """The sample on the CPU path and batched on Warp's CPU device, in one batch."""
    return [run_trial(s) for s in SAMPLE], wb.evaluate(SAMPLE, warp_cpu)


def test_a_batched_trial_is_finite_with_the_cpu_paths_metrics(sample: Sampled) -> None:
    cpu, batched = sample
    assert [o.trial_id for o in batched] == [s.trial_id for s in SAMPLE]
    assert all(o.status == "ok" for o in cpu + batched), [o.error for o in cpu + batched]
    assert {(o.backend, o.device) for o in batched} == {(wb.BACKEND, "cpu")}
    for c, w in zip(cpu, batched, strict=True):
        assert set(w.metrics) == set(c.metrics) == set(BEACON_WALK.metric_names)
        assert math.isfinite(w.fitness or math.nan) and all(math.isfinite(v) for v in w.metrics.values())
        if not c.metrics["falls"] and not w.metrics["falls"]:
            # the same ticks to the same time limit: the physics time accumulated as C MuJoCo does
            assert w.sim_seconds == c.sim_seconds
        # single precision and another solver: never the CPU's bit for bit (else this tests nothing)
        assert w.metrics["final_distance"] != c.metrics["final_distance"]


def test_a_fall_is_stood_up_and_costs_the_get_up_time(sample: Sampled) -> None:
    _, batched = sample
    plain, gap = batched[1], batched[3]
    for outcome in (plain, gap):
        assert outcome.metrics["falls"] >= 1
        assert outcome.metrics["elapsed_s"] == pytest.approx(TIME_LIMIT, abs=0.06)
        assert not outcome.success
    # the gap world's get-ups add 0.5 s each to the trial clock and none to the physics
    walked = gap.sim_seconds - 0.2
    falls = gap.metrics["falls"]
    assert walked < TIME_LIMIT - 0.5 * (falls - 1) and walked + 0.5 * falls >= TIME_LIMIT - 0.06
    assert plain.sim_seconds - 0.2 == pytest.approx(TIME_LIMIT, abs=0.06)
    assert batched[0].metrics["falls"] == 0 and batched[2].metrics["falls"] == 0


def test_the_batched_outcome_agrees_with_the_cpu_path(sample: Sampled) -> None:
    cpu, batched = sample
    for c, w in zip(cpu, batched, strict=True):
        assert w.success == c.success and w.metrics["falls"] == c.metrics["falls"], (c, w)
        assert abs((w.fitness or 0.0) - (c.fitness or 0.0)) < FITNESS_TOLERANCE, (c.fitness, w.fitness)
        assert abs(w.metrics["final_distance"] - c.metrics["final_distance"]) < DISTANCE_TOLERANCE


def test_a_world_does_not_depend_on_its_batch_or_chunks(sample: Sampled) -> None:
    """The property kill -9 and resume rely on: a resumed run batches the pending trials differently."""
    _, batched = sample
    again = wb.evaluate([SAMPLE[3], SAMPLE[0]], "cpu", chunk_steps=35)
    assert [without_wall(o) for o in again] == [without_wall(batched[3]), without_wall(batched[0])]
    alone = wb.evaluate([SAMPLE[1]], "cpu")
    assert without_wall(alone[0]) == without_wall(batched[1])


@pytest.mark.usefixtures("warp_cpu")
def test_bad_specs_fail_alone_as_the_cpu_path_words_them() -> None:
    good = nao_spec(1, BASE, 0, options={"time_limit_s": 0.05})
    missing = dataclasses.replace(good, trial_id=50, params={"frequency": 1.0})
    bad_option = dataclasses.replace(good, trial_id=51, options={"cognition_hz": 7})
    bad_world = dataclasses.replace(good, trial_id=52, world={"floor_friction": -1.0})
    outcomes = wb.evaluate([good, missing, bad_option, bad_world], "cpu")
    assert [o.status for o in outcomes] == ["ok", "failed", "failed", "failed"]
    for spec, outcome in zip([missing, bad_option, bad_world], outcomes[1:], strict=True):
        assert outcome.error == run_trial(spec).error


@pytest.mark.usefixtures("warp_cpu")
def test_a_batch_past_its_deadline_times_out_and_a_cancel_reports_nothing() -> None:
    specs = [nao_spec(1, BASE, 0), nao_spec(2, BASE, 1)]
    late = wb.evaluate(specs, "cpu", deadline=time.monotonic() - 1.0)
    assert [o.status for o in late] == ["timeout", "timeout"]
    assert all("deadline" in (o.error or "") for o in late)
    with pytest.raises(wb.Cancelled):
        wb.evaluate(specs, "cpu", should_stop=lambda: True)


@pytest.mark.usefixtures("warp_cpu")
def test_a_non_finite_world_is_diverged_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    """A world whose state stops being finite ends ``diverged`` when it is seen; the batch goes on."""
    step = wb.ClosedLoop.step

    def poisoned(self: wb.ClosedLoop, ctrl: np.ndarray) -> None:
        step(self, ctrl)
        if self.periods == 30:  # 0.1 s after settling: the second world's height is read as NaN
            self.qpos[1, 2] = math.nan

    monkeypatch.setattr(wb.ClosedLoop, "step", poisoned)
    specs = [
        nao_spec(1, BASE, 0, options={"time_limit_s": 0.3}),
        nao_spec(2, BASE, 1, options={"time_limit_s": 0.3}),
    ]
    first, second = wb.evaluate(specs, "cpu")
    assert first.status == "ok" and first.sim_seconds == pytest.approx(0.5)
    assert second.status == "diverged" and second.error == "non-finite state at t=0.300 s"
    assert wb.world_problem(1 << 3, True, 0.0) == (
        "MuJoCo Warp ran out of narrowphase contacts (naconmax): the simulation dropped constraints"
    )
    assert (
        wb.world_problem(1 << 9, True, 0.0) is None
    )  # the solver's iteration limit: C MuJoCo stops there too
