"""The Nao trial's fast paths held bit for bit against the plain forms they replace (issue 17, part 2).

The walk engine against a digest of the engine before its restructuring (and against itself fed in blocks of
any length), the command ramp against the per-step rule, the written-out servo tick against
``workers.servo.tick_setpoints``, the trial's struct read of qpos against numpy, and the trial's cheap
health check against ``workers.physics.check_health``.
"""

from __future__ import annotations

import hashlib
import math
import platform
import random
import struct

import mujoco
import numpy as np
import pytest

from workers.nao import rollout, walk
from workers.nao.behaviour import BehaviourSettings, CommandRamp
from workers.nao.constants import PARAMETERS
from workers.nao.task import BEACON_WALK
from workers.physics import warning_counts
from workers.servo import tick_setpoints
from workers.tasks.base import DivergedError

#: ``engine_digest()`` of WalkEngine.step before the restructuring (recorded from that code).
ENGINE_DIGEST = "aaae51543d212d038b65877c2798abd2589401c4894149df7d34e72eb5b2c1ce"


def _engine_runs(sets: int = 40, steps: int = 600):
    """(parameters, [(command or "reset"), ...]) for random Table-1 sets and commands, turning or not."""
    rng = random.Random(17)
    for k in range(sets):
        if k == 0:
            values = {p.name: p.base for p in PARAMETERS}
        else:
            values = {p.name: rng.uniform(p.low, p.high) for p in PARAMETERS}
            if k % 5 == 0:
                values["swing_phase"] = 0.0
        command = (0.0, 0.0, 0.0)
        script: list = []
        for _ in range(steps):
            r = rng.random()
            if r < 0.3:
                command = (
                    rng.uniform(-0.2, 0.2),
                    rng.choice([0.0, rng.uniform(-0.1, 0.1)]),
                    rng.choice([0.0, 0.0, rng.uniform(-0.2, 0.2)]),
                )
            elif r < 0.32:
                script.append("reset")
            script.append(command)
        yield walk.WalkParameters.from_mapping(values), script


def engine_digest() -> str:
    """SHA-256 over every step's 11 targets and the clock's phase after it."""
    h = hashlib.sha256()
    for params, script in _engine_runs():
        engine = walk.WalkEngine(params)
        for item in script:
            if item == "reset":
                engine.reset()
                continue
            h.update(struct.pack("<11d", *engine.step(*item)))
            h.update(struct.pack("<d", engine.phase))
    return h.hexdigest()


@pytest.mark.skipif(
    not (platform.system() == "Linux" and platform.machine() == "x86_64"),
    reason="engine digest recorded with glibc's libm on Linux x86-64",
)
def test_engine_is_bit_for_bit_the_recorded_one() -> None:
    assert engine_digest() == ENGINE_DIGEST


def test_engine_steps_in_blocks_equal_single_steps() -> None:
    """A block's phase is checked only at its end; its targets at every step."""
    for params, script in list(_engine_runs(sets=10, steps=300)):
        one, many = walk.WalkEngine(params), walk.WalkEngine(params)
        commands = [c for c in script if c != "reset"]
        singles = [one.step(*c) for c in commands]
        blocks: list[list[float]] = []
        k = 0
        rng = random.Random(3)
        while k < len(commands):
            n = rng.randint(1, 12)
            blocks.extend(many.steps(commands[k : k + n]))
            k += n
        assert blocks == singles
        assert one.phase == many.phase


def _towards(value: float, goal: float, step: float) -> float:
    """The ramp's per-component rule as it was written before ``CommandRamp.steps``."""
    if goal > value + step:
        return value + step
    if goal < value - step:
        return value - step
    return goal


def test_command_ramp_steps_equal_the_per_step_rule() -> None:
    rng = random.Random(4)
    settings = BehaviourSettings(forward_rate=0.2, turn_rate=0.35)
    rates = (settings.forward_rate * 0.01, settings.forward_rate * 0.01, settings.turn_rate * 0.01)
    ramp = CommandRamp(settings, 0.01)
    v: tuple[float, ...] = (0.0, 0.0, 0.0)
    for _ in range(500):
        goal = (rng.choice([0.0, 0.1, rng.uniform(-0.2, 0.2)]), 0.0, rng.uniform(-0.1, 0.1))
        count = rng.randint(1, 6)
        expected = []
        for _ in range(count):
            v = tuple(_towards(x, g, r) for x, g, r in zip(v, goal, rates, strict=True))
            expected.append(v)
        assert ramp.steps(goal, count) == expected
        if rng.random() < 0.05:
            ramp.reset()
            v = (0.0, 0.0, 0.0)
    assert ramp.step((0.3, 0.0, 0.0)) == (_towards(v[0], 0.3, rates[0]), v[1], _towards(v[2], 0.0, rates[2]))


def test_servo_tick_written_out_equals_tick_setpoints() -> None:
    rng = random.Random(8)
    for _ in range(2000):
        targets = [rng.uniform(-1.5, 1.5) for _ in range(11)]
        joints = [t + rng.choice([0.0, rng.uniform(-1.0, 1.0), rng.uniform(-0.01, 0.01)]) for t in targets]
        bands = tuple(rng.uniform(0.05, 0.8) for _ in range(11))
        state = (rng.random(), rng.random(), rng.random(), *joints)
        assert list(rollout._setpoints(targets, state, bands)) == tick_setpoints(targets, joints, list(bands))


@pytest.fixture(scope="module")
def trial() -> rollout.BeaconTrial:
    options = BEACON_WALK.resolve_options({})
    world = BEACON_WALK.full_world({})
    params = walk.WalkParameters.from_mapping({p.name: p.base for p in PARAMETERS})
    return rollout.BeaconTrial(BEACON_WALK.model(world), params, 0, options, world)


def test_the_trials_state_read_is_numpys(trial: rollout.BeaconTrial) -> None:
    d = trial.data
    d.qpos[:] = np.random.default_rng(1).normal(size=d.qpos.size)
    adr = [0, 1, 2, *(int(a) for a in trial.joint_qpos)]
    assert trial._read_state(d.qpos) == tuple(d.qpos[adr].tolist())
    assert rollout._read_pose(d.qpos) == tuple(d.qpos[:7].tolist())
    with pytest.raises(RuntimeError, match="not increasing"):
        rollout._gather_format([0, 3, 3])


def test_the_cheap_health_check_raises_as_check_health_does(trial: rollout.BeaconTrial) -> None:
    d = trial.data
    trial.place(0.0, 0.0, 0.0)
    healthy = rollout._HealthCheck(d, warning_counts(d))
    healthy()  # a sound state passes
    d.qvel[3] = math.inf
    with pytest.raises(DivergedError, match="non-finite"):
        healthy()
    d.qvel[3] = 0.0
    d.qpos[8] = math.nan
    with pytest.raises(DivergedError, match="non-finite"):
        healthy()
    trial.place(0.0, 0.0, 0.0)
    healthy()
    d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number += 1
    with pytest.raises(DivergedError, match="mjWARN_BADQACC"):
        healthy()
    d.warning[mujoco.mjtWarning.mjWARN_BADQACC].number -= 1
    d.qpos[7] = 1e308
    d.qpos[8] = 1e308  # the sum overflows, the state is finite: check_health finds nothing
    healthy()
