"""The task ``cheetah.run``: the open-loop Hopf-CPG gaits of seed report 001 on the Cheetah model.

One trial (sections 7.1 and 8.1): the robot starts on flat ground facing +x; the CPG runs ``settle_s`` (5 s)
with no servo commands (the servos hold their zero positions, the cables are slack), then its outputs drive
the servos through the section 6.3 mapping for ``actuate_s`` (20 s). The fitness is the forward speed over the
actuated period, in m/s, as in the report's experiments; the metrics add the lateral drift (the report's
"deviation in z direction", y here), whether the body tipped over, and body lengths per second.

The parameters are the five the report sweeps in its Tables 1 and 2. Their base values are the end points of
the naive sequential experiments of Table 1 (section 7) for the chosen gait.

The hips and the knee cables are servos of the seeds' Webots law (``workers/servo.py``; the model's actuators
carry its constants): a velocity command P (target - q) clipped to maxVelocity, reached with at most
maxTorque. The section 6.3 rules give the targets; ``ServoBank.open_loop_setpoints`` turns the whole target
sequence into the actuators' setpoints, so that the law holds without a Python step in the loop.

The control sequence is open loop, so it is computed whole before the rollout and the physics runs in C
(``mujoco.rollout``) in chunks, with a health check and a deadline check after each one.

This module is the task: registration, options, world, the control sequence and the model digest. The
Cheetah's files: ``constants.py`` (bounds, base values, Table 3's speeds), ``model.py`` (the model loader),
``cpg.py`` (the Hopf CPG and the section 6.3 mapping), ``rollout.py`` (the open-loop rollout and its
playback), ``fitness.py`` (the score of a rollout).
"""

from __future__ import annotations

import functools
import hashlib
import json
from typing import Any, ClassVar

import mujoco
import numpy as np

from workers.cheetah.constants import BASE_PARAMETERS, BOUNDS, TABLE3_THRESHOLDS
from workers.cheetah.cpg import (
    GAITS,
    MAX_RETRACT,
    MIN_RETRACT,
    STANCE_FREQUENCIES,
    HopfNetwork,
    actuated_commands,
    hip_commands,
)
from workers.cheetah.fitness import evaluation
from workers.cheetah.model import CALIBRATION, CheetahWorld, indices, load_model, servo_bank
from workers.cheetah.rollout import initial_positions, open_loop, play
from workers.physics import model_digest
from workers.tasks.base import Evaluation, FrameClock, Observer, Parameter, Task, TaskOptionError


class CheetahRun(Task):
    """Settle, then run an open-loop CPG gait; fitness = forward speed in m/s (seed 001, sections 7-8)."""

    name = "cheetah.run"
    failure_score = 0.0
    fitness_name: ClassVar[str] = "forward speed"
    fitness_unit: ClassVar[str] = "m/s"
    table_thresholds: ClassVar[tuple[float, ...]] = TABLE3_THRESHOLDS
    #: The metrics of ``fitness.evaluation``, what a calibration target may compare.
    metric_names: ClassVar[tuple[str, ...]] = (
        "speed",
        "lateral_drift",
        "tipped_over",
        "body_lengths_per_s",
        "distance",
    )
    option_defaults: ClassVar[dict[str, Any]] = {
        "gait": "trot",
        "settle_s": 5.0,
        "actuate_s": 20.0,
        "min_retract": MIN_RETRACT,
        "max_retract": MAX_RETRACT,
        "cpg_substeps": 1,
        "stance_frequency": "omega_swing",
    }
    world_defaults: ClassVar[dict[str, Any]] = {
        "spring_fore": 3000.0,
        "spring_hind": 5000.0,
        "foot_friction": 1.0,
        # the model's unpublished constants (issue 14), at their values in models/cheetah/cheetah.xml
        **{key: constant.default for key, constant in CALIBRATION.items()},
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
        for key, constant in CALIBRATION.items():
            if not constant.allows(resolved[key]):
                raise TaskOptionError(
                    f"world.{key}",
                    f"must lie in [{constant.low:g}, {constant.high:g}] ({constant.unit}): {constant.why}",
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
        """One rollout. The trial is deterministic: the CPG starts from a fixed state and ``seed`` is
        unused."""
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
        play(model, states, FrameClock(observer, fps))
        return evaluation

    def _run(
        self, params: dict[str, float], options: dict[str, Any], world: dict[str, Any], deadline: float | None
    ) -> tuple[Evaluation, mujoco.MjModel, np.ndarray]:
        """The rollout of one trial: its evaluation, the model it ran on and the state after every step."""
        opts = self.resolve_options(options)
        wld = self.resolve_world(world)
        model = load_model(CheetahWorld(**wld))
        controls, n_settle = self._controls(model, params, opts)
        states = open_loop(model, controls, deadline)
        return evaluation(model, states, n_settle, opts), model, states

    def _controls(
        self, model: mujoco.MjModel, params: dict[str, float], opts: dict[str, Any]
    ) -> tuple[np.ndarray, int]:
        """The whole control sequence (n_steps x nu: the servo law's setpoints) and the number of settling
        steps."""
        targets, n_settle = self._targets(model, params, opts)
        # While the CPG settles every target is 0, which is where the servos start (hips at 0, springs relaxed
        # at qpos0): the law's ideal trajectory stays there and the setpoints are the targets, so only the
        # actuated rows are shaped (the result is the whole sequence's shaping, bit for bit; tests)
        controls = targets  # a new array of ``_targets``: shaped in place
        self._setpoints(model, controls[n_settle:])
        return controls, n_settle

    def _targets(
        self, model: mujoco.MjModel, params: dict[str, float], opts: dict[str, Any]
    ) -> tuple[np.ndarray, int]:
        """The servo targets of section 6.3 (n_steps x nu; hip angles, cable compressions), settling steps."""
        missing = sorted(set(BOUNDS) - set(params))
        if missing:
            raise ValueError(f"missing parameters: {', '.join(missing)}")
        dt = float(model.opt.timestep)
        n_settle = round(opts["settle_s"] / dt)
        n_total = n_settle + round(opts["actuate_s"] / dt)
        network = HopfNetwork(opts["gait"], float(params["omega_swing"]), float(params["omega_stance"]))
        # the command applied during step k is computed from the CPG state at time k * dt; the CPG trajectory
        # and the commands that do not depend on amplitude and offsets are cached per process (``cpg``)
        xn, knee = actuated_commands(
            network,
            n_settle,
            n_total,
            dt,
            opts["cpg_substeps"],
            opts["min_retract"],
            opts["max_retract"],
            opts["stance_frequency"],
        )
        hip = hip_commands(
            xn, float(params["amplitude"]), float(params["offset_fore"]), float(params["offset_hind"])
        )
        hips, knees, low, high = _target_columns(model)
        targets = np.zeros((n_total, model.nu))
        # the hip commands are clipped to the joint's range (the servo's travel), the knee's are compressions
        np.clip(hip, low, high, out=hip)
        targets[n_settle:, hips] = hip
        targets[n_settle:, knees] = knee
        return targets, n_settle

    @staticmethod
    def _setpoints(model: mujoco.MjModel, targets: np.ndarray) -> np.ndarray:
        """The servo law's open-loop setpoints (``ServoBank.open_loop_setpoints``) for a whole target
        sequence, from the model's initial state: hip angles 0, spring compressions 0 (the springs' relaxed
        lengths are those at qpos0). Written into ``targets`` (returned)."""
        bank = servo_bank(model)
        return bank.open_loop_setpoints(
            targets, float(model.opt.timestep), initial_positions(model), out=targets
        )

    def model_digest(self, *, options: dict[str, Any], world: dict[str, Any]) -> str:
        """SHA-256 over the compiled model of the resolved world and the canonical JSON of the resolved world
        and options: every option of this task shapes the simulated trial (the command sequence and its
        length).

        The JSON's world holds spring_fore, spring_hind and foot_friction always, and a calibration constant
        (issue 14, ``CALIBRATION``) only where it differs from its default: a world that leaves them all at
        their defaults compiles to the model it compiled to before they existed and has the digest it had
        then, so the campaigns stored before them keep theirs."""
        opts = self.resolve_options(options)
        wld = self.resolve_world(world)
        model = load_model(CheetahWorld(**wld))
        digested = {
            key: value
            for key, value in wld.items()
            if key not in CALIBRATION or value != CALIBRATION[key].default
        }
        settings = json.dumps({"options": opts, "world": digested}, sort_keys=True, separators=(",", ":"))
        digest = hashlib.sha256()
        digest.update(model_digest(model).encode())
        digest.update(b"\0")
        digest.update(settings.encode())
        return digest.hexdigest()


def _columns(ids: tuple[int, ...]) -> slice | list[int]:
    """``ids`` as a slice where they are consecutive (the same elements, without fancy indexing)."""
    if list(ids) == list(range(ids[0], ids[0] + len(ids))):
        return slice(ids[0], ids[0] + len(ids))
    return list(ids)


@functools.lru_cache(maxsize=16)
def _target_columns_of(
    model_id: int, model: mujoco.MjModel
) -> tuple[slice | list[int], slice | list[int], np.ndarray, np.ndarray]:
    del model_id  # the key: models from ``load_model`` live on, and a model is read-only to its users
    idx = indices(model)
    low, high = model.jnt_range[[model.jnt_qposadr.tolist().index(q) for q in idx.hip_qpos]].T
    low.setflags(write=False)
    high.setflags(write=False)
    return _columns(idx.hip_ctrl), _columns(idx.knee_ctrl), low, high


def _target_columns(
    model: mujoco.MjModel,
) -> tuple[slice | list[int], slice | list[int], np.ndarray, np.ndarray]:
    """The hip and knee columns of the control sequence and the hips' joint ranges (low, high), per model."""
    return _target_columns_of(id(model), model)


RUN = CheetahRun()
