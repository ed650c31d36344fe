"""The Cheetah trial's fast paths (issue 17) hold what they replace, bit for bit: the vectorised servo
setpoints against the plain rule, the cached targets against ``servo_commands``, the longer and shorter
rollout chunks and the per-thread scratch data against one uninterrupted rollout on a fresh ``MjData``.

The trajectories themselves are pinned in ``test_cheetah_trajectory_pin.py``; these tests reach the cases a
few trials do not (many saturated stretches, servos without a decaying linear law, odd chunkings, threads).
"""

from __future__ import annotations

import math
import threading

import mujoco
import numpy as np
import pytest
from mujoco import rollout

from workers import servo
from workers.cheetah import cpg
from workers.cheetah import rollout as cheetah_rollout
from workers.cheetah.model import CheetahWorld, indices, load_model, servo_bank
from workers.cheetah.task import RUN

TABLE2 = CheetahWorld(2100.0, 3500.0, -1.0)
PACE = {"omega_swing": 10.0, "omega_stance": 16.0, "amplitude": 1.2, "offset_fore": 0.13, "offset_hind": -0.2}
SHORT = {"gait": "pace", "settle_s": 0.5, "actuate_s": 3.0}


def _bank(gains: list[float], speeds: list[float]) -> servo.ServoBank:
    n = len(gains)
    return servo.ServoBank(tuple(range(n)), tuple(gains), tuple(speeds), (1.0,) * n, (1.0,) * n)


def _sequences(rng: np.random.Generator, n: int, m: int, dt: float) -> np.ndarray:
    """Sines of random amplitude and frequency with steps and noise: linear, rarely and often saturated."""
    t = np.arange(n)[:, None] * dt
    amplitude = rng.uniform(0.0, 2.5, m)
    frequency = rng.uniform(0.2, 4.0, m)
    out = amplitude * np.sin(2 * math.pi * frequency * t + rng.uniform(0, 6, m))
    out += np.where(rng.random((n, m)) < 0.002, rng.normal(0.0, 1.5, (n, m)), 0.0).cumsum(axis=0) * 0.3
    out += rng.normal(0.0, 0.01, (n, m))
    return out


@pytest.mark.parametrize("seed", range(6))
def test_the_vectorised_setpoints_are_the_plain_rule_bit_for_bit(seed: int) -> None:
    rng = np.random.default_rng(seed)
    dt = (0.001, 0.002)[seed % 2]
    gains = rng.uniform(5.0, 40.0, 6).tolist()
    speeds = rng.uniform(2.0, 30.0, 6).tolist()
    bank = _bank(gains, speeds)
    targets = _sequences(rng, 4000, 6, dt)
    start = rng.uniform(-1.0, 1.0, 6)
    expected = bank.reference_open_loop_setpoints(targets, dt, start)
    assert np.array_equal(bank.open_loop_setpoints(targets, dt, start), expected)
    assert not np.array_equal(expected, targets), "the draw saturates somewhere"
    in_place = targets.copy()
    assert bank.open_loop_setpoints(in_place, dt, start, out=in_place) is in_place
    assert np.array_equal(in_place, expected)


def test_many_stretches_and_servos_without_a_decaying_law_are_the_plain_rule() -> None:
    """A square wave far beyond the band saturates twice a cycle (past ``SCALAR_AFTER``); P dt >= 1 has no
    linear trajectory to correct along; a constant target is the setpoints."""
    dt = 0.002
    t = np.arange(6000) * dt
    targets = np.stack(
        [
            np.where(np.sin(2 * math.pi * 4.0 * t) > 0, 2.0, -2.0),
            1.5 * np.sin(2 * math.pi * 3.0 * t),
            np.full(t.size, 0.3),
        ],
        axis=1,
    )
    bank = _bank([10.0, 600.0, 10.0], [10.0, 10.0, 10.0])
    start = np.array([0.0, 0.0, 0.3])
    fast = bank.open_loop_setpoints(targets, dt, start)
    assert np.array_equal(fast, bank.reference_open_loop_setpoints(targets, dt, start))
    assert np.array_equal(fast[:, 2], targets[:, 2])
    assert bank.open_loop_setpoints(targets[:0], dt, start).shape == (0, 3)


def test_the_linear_trajectory_is_the_recursion_to_rounding() -> None:
    rng = np.random.default_rng(3)
    targets = rng.normal(0.0, 1.0, (5000, 3))
    a = np.array([0.02, 0.01, 0.3])
    start = np.array([0.5, -0.2, 1.0])
    r = start.copy()
    exact = np.empty_like(targets)
    for k in range(targets.shape[0]):
        exact[k] = r
        r = r + a * (targets[k] - r)
    assert np.allclose(servo.linear_trajectory(targets, a, start), exact, rtol=0, atol=1e-12)


def test_the_cached_commands_are_servo_commands_bit_for_bit() -> None:
    model = load_model(TABLE2)
    opts = RUN.resolve_options({"gait": "bound", "stance_frequency": "omega_stance", "cpg_substeps": 2})
    dt = float(model.opt.timestep)
    n_settle, n_total = round(opts["settle_s"] / dt), round((opts["settle_s"] + opts["actuate_s"]) / dt)
    network = cpg.HopfNetwork("bound", 23.0, 18.0)
    x, y = cpg.trajectory(network, n_total, dt, 2)
    mapping = {"min_retract": opts["min_retract"], "max_retract": opts["max_retract"]}
    hip, knee = cpg.servo_commands(
        network,
        x[n_settle:n_total],
        y[n_settle:n_total],
        amplitude=0.9,
        offset_fore=0.1,
        offset_hind=-0.3,
        stance_frequency="omega_stance",
        **mapping,
    )
    xn, cached_knee = cpg.actuated_commands(
        network, n_settle, n_total, dt, 2, mapping["min_retract"], mapping["max_retract"], "omega_stance"
    )
    assert np.array_equal(cached_knee, knee) and not cached_knee.flags.writeable
    assert np.array_equal(cpg.hip_commands(xn, 0.9, 0.1, -0.3), hip)
    assert cpg.actuated_commands.cache_info().currsize >= 1
    cpg.cache_clear()
    assert cpg.actuated_commands.cache_info().currsize == 0 and cpg.trajectory.cache_info().currsize == 0


def _plain(model: mujoco.MjModel, controls: np.ndarray) -> np.ndarray:
    """One uninterrupted rollout from a fresh data: what the chunked, scratch-data rollout must equal."""
    data = mujoco.MjData(model)
    state = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    return rollout.rollout(model, data, state, controls[None])[0][0]


@pytest.mark.parametrize("chunk_s", [0.25, 0.7, 12.5, 100.0])
def test_every_chunking_is_one_rollout_bit_for_bit(chunk_s: float, monkeypatch: pytest.MonkeyPatch) -> None:
    model = load_model(TABLE2)
    controls, _ = RUN._controls(model, PACE, RUN.resolve_options(SHORT))  # noqa: SLF001 - the trial's own
    monkeypatch.setattr(cheetah_rollout, "CHUNK_S", chunk_s)
    assert np.array_equal(cheetah_rollout.open_loop(model, controls, None), _plain(model, controls))


def test_the_scratch_data_carries_nothing_from_one_trial_to_the_next() -> None:
    """Trials alternate on one model's scratch data, one of them diverging in between: each equals its rollout
    on a fresh data; another thread gets its own data."""
    model = load_model(TABLE2)
    opts = RUN.resolve_options(SHORT)
    first, _ = RUN._controls(model, PACE, opts)  # noqa: SLF001
    second, _ = RUN._controls(model, dict(PACE, amplitude=3.0, omega_swing=20.0), opts)  # noqa: SLF001
    expected = {id(first): _plain(model, first), id(second): _plain(model, second)}
    wild = np.full_like(first, 1e12)  # BADCTRL: the rollout stops, the check raises, the data is left dirty
    for controls in (first, second, wild, first, second):
        if controls is wild:
            with pytest.raises(Exception, match="BADCTRL"):
                cheetah_rollout.open_loop(model, controls, None)
            continue
        assert np.array_equal(cheetah_rollout.open_loop(model, controls, None), expected[id(controls)])
    mine = cheetah_rollout.scratch_data(model)
    assert cheetah_rollout.scratch_data(model) is mine
    theirs: list[mujoco.MjData] = []
    worker = threading.Thread(target=lambda: theirs.append(cheetah_rollout.scratch_data(model)))
    worker.start()
    worker.join()
    assert theirs and theirs[0] is not mine


def test_the_per_model_values_are_the_uncached_ones() -> None:
    model = load_model(TABLE2)
    data = mujoco.MjData(model)
    state = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    assert np.array_equal(cheetah_rollout.initial_state(model), state)
    positions = cheetah_rollout.initial_positions(model)
    positions[:] = 99.0  # a copy: the cached value is untouched
    assert not np.array_equal(cheetah_rollout.initial_positions(model), positions)
    assert indices(model) is indices(model) and indices(model).hip_ctrl == (0, 1, 2, 3)
    assert servo_bank(model) is servo_bank(model)
