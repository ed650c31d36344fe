"""The task ``cheetah.run``: the open-loop Hopf-CPG gaits of seed report 001 on the Cheetah model.

One trial (sections 7.1 and 8.1): the robot starts on flat ground facing +x; the CPG runs ``settle_s`` (5 s)
with no servo commands (the servos hold their zero positions, the cables are slack), then its outputs drive
the servos through the section 6.3 mapping for ``actuate_s`` (20 s). The fitness is the forward speed over the
actuated period, in m/s, as in the report's experiments; the metrics add the lateral drift (the report's
"deviation in z direction", y here), whether the body tipped over, and body lengths per second.

The parameters are the five the report sweeps in its Tables 1 and 2. Their base values are the end points of
the naive sequential experiments of Table 1 (section 7) for the chosen gait.

Option ``knee_delay_s`` (default 0, the report's mapping) applies the knee rule to the CPG state that much
earlier than the hip rule. It is not in the report: the hip servo follows its command about 0.1 s late at the
Table 2 frequencies (its Fig. 15; 85 degrees at the pace's 0.5 s period in this model), so the knee rule, which
assumes the leg is where the CPG says, extends the leg while the real hip is still swinging forward. The option
re-times the knee against the lagging hip; models/cheetah/README.md gives what it changes.

The control sequence is open loop, so it is computed whole before the rollout and the physics runs in C
(``mujoco.rollout``) in chunks, with a health check and a deadline check after each one.
"""

from __future__ import annotations

import math
import time
from typing import Any, ClassVar

import mujoco
import numpy as np
from mujoco import rollout

from workers.cheetah.cpg import (
    GAITS,
    MAX_RETRACT,
    MIN_RETRACT,
    STANCE_FREQUENCIES,
    HopfNetwork,
    servo_commands,
    trajectory,
)
from workers.cheetah.model import BODY_LENGTH, CheetahWorld, indices, load_model
from workers.physics import check_health, warning_counts
from workers.tasks.base import (
    DivergedError,
    Evaluation,
    FrameClock,
    Observer,
    Parameter,
    Task,
    TaskOptionError,
    TrialTimeoutError,
)

#: Base values per gait: the end points of the report's naive experiments (Table 1, sections 7.2-7.5).
#: walk: w3 optimum (omega_stance 3, amplitude 0.9) and the stable offset peak (0.2, -0.2) of Fig. 8;
#: pace: p3 (10, 17, 3.1) with the offsets of p1/p2 (its offset optimum is only shown in Fig. 9c);
#: trot: t3 (10, 23, 1.7), offset optimum (0, 0); bound: b3 (25, 15, 2.1), offset optimum (0, 0).
BASE_PARAMETERS: dict[str, dict[str, float]] = {
    "walk": {
        "omega_swing": 8.0,
        "omega_stance": 3.0,
        "amplitude": 0.9,
        "offset_fore": 0.2,
        "offset_hind": -0.2,
    },
    "pace": {
        "omega_swing": 10.0,
        "omega_stance": 17.0,
        "amplitude": 3.1,
        "offset_fore": 0.37,
        "offset_hind": 0.12,
    },
    "trot": {
        "omega_swing": 10.0,
        "omega_stance": 23.0,
        "amplitude": 1.7,
        "offset_fore": 0.0,
        "offset_hind": 0.0,
    },
    "bound": {
        "omega_swing": 25.0,
        "omega_stance": 15.0,
        "amplitude": 2.1,
        "offset_fore": 0.0,
        "offset_hind": 0.0,
    },
}

#: (low, high, description). The bounds cover every value of Tables 1 and 2 and the ranges of section 7.
BOUNDS: dict[str, tuple[float, float, str]] = {
    "omega_swing": (0.5, 30.0, "omega_swing of Eq. 3, rad/s (the y < 0 half-cycle)"),
    "omega_stance": (0.5, 30.0, "omega_stance of Eq. 3, rad/s (the y > 0 half-cycle)"),
    "amplitude": (0.0, 3.2, "hip amplitude of section 6.3, rad (forelimbs x1.2)"),
    "offset_fore": (-0.8, 0.8, "forelimb hip offset, rad, positive = forward"),
    "offset_hind": (-0.8, 0.8, "hind-limb hip offset, rad, positive = forward"),
}

#: A trial counts as tipped over once the body's up axis leans more than this from the vertical.
TIP_ANGLE_DEG = 60.0
#: Simulated seconds per rollout chunk: the health and deadline checks run between chunks.
CHUNK_S = 0.5

_STATE = mujoco.mjtState.mjSTATE_FULLPHYSICS


class CheetahRun(Task):
    """Settle, then run an open-loop CPG gait; fitness = forward speed in m/s (seed 001, sections 7-8)."""

    name = "cheetah.run"
    failure_score = 0.0
    option_defaults: ClassVar[dict[str, Any]] = {
        "gait": "trot",
        "settle_s": 5.0,
        "actuate_s": 20.0,
        "min_retract": MIN_RETRACT,
        "max_retract": MAX_RETRACT,
        "cpg_substeps": 1,
        "stance_frequency": "omega_swing",
        "knee_delay_s": 0.0,
    }
    world_defaults: ClassVar[dict[str, Any]] = {
        "spring_fore": 3000.0,
        "spring_hind": 5000.0,
        "foot_friction": 1.0,
    }

    def resolve_options(self, options: dict[str, Any]) -> dict[str, Any]:
        resolved = super().resolve_options(options)
        if resolved["gait"] not in GAITS:
            raise TaskOptionError(
                "gait", f"unknown gait {resolved['gait']!r}; expected one of {', '.join(GAITS)}"
            )
        if resolved["settle_s"] < 0:
            raise TaskOptionError("settle_s", "must not be negative")
        if resolved["actuate_s"] <= 0:
            raise TaskOptionError("actuate_s", "must be positive")
        if not resolved["max_retract"] <= resolved["min_retract"] <= 0:
            raise TaskOptionError("min_retract", "need max_retract <= min_retract <= 0 (compressions, m)")
        if resolved["stance_frequency"] not in STANCE_FREQUENCIES:
            raise TaskOptionError(
                "stance_frequency",
                f"expected one of {', '.join(STANCE_FREQUENCIES)}, got {resolved['stance_frequency']!r}",
            )
        if not 0.0 <= resolved["knee_delay_s"] <= min(1.0, resolved["settle_s"]):
            raise TaskOptionError("knee_delay_s", "must be between 0 and min(1 s, settle_s)")
        if not 1 <= resolved["cpg_substeps"] <= 64:
            raise TaskOptionError("cpg_substeps", "must be between 1 and 64")
        return resolved

    def resolve_world(self, world: dict[str, Any]) -> dict[str, Any]:
        resolved = super().resolve_world(world)
        for key in ("spring_fore", "spring_hind"):
            if resolved[key] <= 0:
                raise TaskOptionError(f"world.{key}", "must be positive (N/m)")
        if resolved["foot_friction"] == 0:
            raise TaskOptionError(
                "world.foot_friction", "must be positive, or negative for infinite friction"
            )
        return resolved

    def parameters(self, options: dict[str, Any]) -> tuple[Parameter, ...]:
        base = BASE_PARAMETERS[options.get("gait", self.option_defaults["gait"])]
        return tuple(
            Parameter(name, low, high, base[name], text) for name, (low, high, text) in BOUNDS.items()
        )

    def evaluate(
        self,
        params: dict[str, float],
        *,
        seed: int,
        options: dict[str, Any],
        world: dict[str, Any],
        deadline: float | None,
    ) -> Evaluation:
        """One rollout. The trial is deterministic: the CPG starts from a fixed state and ``seed`` is unused."""
        del seed
        return self._run(params, options, world, deadline)[0]

    def observe(
        self,
        params: dict[str, float],
        *,
        seed: int,
        options: dict[str, Any],
        world: dict[str, Any],
        deadline: float | None,
        observer: Observer,
        fps: float = 25.0,
    ) -> Evaluation:
        """``evaluate``, then the stored states played back to ``observer`` at ``fps`` frames per second.

        The rollout is open loop and runs in C, so the observer sees it afterwards, from the very states the
        evaluation was computed from.
        """
        del seed
        evaluation, model, states = self._run(params, options, world, deadline)
        _play(model, states, FrameClock(observer, fps))
        return evaluation

    def _run(
        self, params: dict[str, float], options: dict[str, Any], world: dict[str, Any], deadline: float | None
    ) -> tuple[Evaluation, mujoco.MjModel, np.ndarray]:
        """The rollout of one trial: its evaluation, the model it ran on and the state after every step."""
        opts = self.resolve_options(options)
        wld = self.resolve_world(world)
        model = load_model(CheetahWorld(wld["spring_fore"], wld["spring_hind"], wld["foot_friction"]))
        controls, n_settle = self._controls(model, params, opts)
        states = _rollout(model, controls, deadline)
        return _evaluation(model, states, n_settle, opts), model, states

    def _controls(
        self, model: mujoco.MjModel, params: dict[str, float], opts: dict[str, Any]
    ) -> tuple[np.ndarray, int]:
        """The whole control sequence (n_steps x nu) and the number of settling steps."""
        missing = sorted(set(BOUNDS) - set(params))
        if missing:
            raise ValueError(f"missing parameters: {', '.join(missing)}")
        dt = float(model.opt.timestep)
        n_settle = round(opts["settle_s"] / dt)
        n_total = n_settle + round(opts["actuate_s"] / dt)
        network = HopfNetwork(opts["gait"], float(params["omega_swing"]), float(params["omega_stance"]))
        x, y = trajectory(network, n_total, dt, opts["cpg_substeps"])
        # the command applied during step k is computed from the CPG state at time k * dt
        mapping = {
            "amplitude": float(params["amplitude"]),
            "offset_fore": float(params["offset_fore"]),
            "offset_hind": float(params["offset_hind"]),
            "min_retract": opts["min_retract"],
            "max_retract": opts["max_retract"],
            "stance_frequency": opts["stance_frequency"],
        }
        hip, knee = servo_commands(network, x[n_settle:n_total], y[n_settle:n_total], **mapping)
        lag = round(opts["knee_delay_s"] / dt)
        if lag:
            # the knee rule applied to the CPG state ``knee_delay_s`` earlier (never before t = 0)
            past = slice(n_settle - lag, n_total - lag)
            _, knee = servo_commands(network, x[past], y[past], **mapping)
        idx = indices(model)
        controls = np.zeros((n_total, model.nu))
        controls[n_settle:, list(idx.hip_ctrl)] = hip
        controls[n_settle:, list(idx.knee_ctrl)] = knee
        return controls, n_settle


def _rollout(model: mujoco.MjModel, controls: np.ndarray, deadline: float | None) -> np.ndarray:
    """Run the whole open-loop sequence from the model's initial state; return the state after every step.

    Chunks carry MuJoCo's solver warm start, so the result equals one uninterrupted rollout bit for bit.
    """
    data = mujoco.MjData(model)
    state = np.empty(mujoco.mj_stateSize(model, _STATE))
    mujoco.mj_getState(model, data, state, _STATE)
    warmstart = np.zeros((1, model.nv))
    n_total = controls.shape[0]
    states = np.empty((n_total, state.size))
    chunk = max(1, round(CHUNK_S / model.opt.timestep))
    before = warning_counts(data)
    for start in range(0, n_total, chunk):
        stop = min(n_total, start + chunk)
        rollout.rollout(
            model,
            data,
            state,
            controls[None, start:stop],
            initial_warmstart=warmstart,
            state=states[None, start:stop],
        )
        check_health(data, before)
        if not np.isfinite(states[start:stop]).all():
            raise DivergedError(f"non-finite state before t={data.time:.3f} s")
        state = states[stop - 1]
        warmstart[0] = data.qacc_warmstart
        if deadline is not None and time.monotonic() > deadline:
            raise TrialTimeoutError(
                f"ran past the deadline at t={data.time:.3f} s of {n_total * model.opt.timestep} s"
            )
    return states


def _evaluation(model: mujoco.MjModel, states: np.ndarray, n_settle: int, opts: dict[str, Any]) -> Evaluation:
    """Fitness and metrics from the state trajectory (column 0 is time, then qpos: x, y, z, quaternion)."""
    start = states[n_settle - 1] if n_settle > 0 else _initial_state(model)
    end = states[-1]
    actuate_s = opts["actuate_s"]
    speed = float(end[1] - start[1]) / actuate_s
    drift = abs(float(end[2] - start[2]))
    qx, qy = states[n_settle:, 5], states[n_settle:, 6]
    # world-z component of the body's up axis: 1 - 2 (qx^2 + qy^2) for a unit quaternion (w, x, y, z)
    lowest_up = float(np.min(1.0 - 2.0 * (qx * qx + qy * qy)))
    tipped = lowest_up < math.cos(math.radians(TIP_ANGLE_DEG))
    return Evaluation(
        fitness=speed,
        success=not tipped,
        metrics={
            "speed": speed,
            "lateral_drift": drift,
            "tipped_over": 1.0 if tipped else 0.0,
            "body_lengths_per_s": speed / BODY_LENGTH,
            "distance": float(end[1] - start[1]),
        },
        sim_seconds=float(end[0]),
    )


def _play(model: mujoco.MjModel, states: np.ndarray, clock: FrameClock) -> None:
    """Show the initial state, then the stored states at the clock's frame times, on a data of its own."""
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    clock(model, data)
    for state in states:
        if state[0] + 1e-9 < clock.next_time:  # only the states that become frames are loaded
            continue
        mujoco.mj_setState(model, data, state, _STATE)
        mujoco.mj_forward(model, data)
        clock(model, data)


def _initial_state(model: mujoco.MjModel) -> np.ndarray:
    data = mujoco.MjData(model)
    state = np.empty(mujoco.mj_stateSize(model, _STATE))
    mujoco.mj_getState(model, data, state, _STATE)
    return state


RUN = CheetahRun()
