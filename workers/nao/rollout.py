"""One rollout of ``nao.beacon_walk`` (``BeaconTrial``): the physics, the walk engine, the behaviour, the
supervisor, and the trial's score by Eq. 20 (``fitness.py``). The task (``task.py``) builds it per trial.

The rules it implements (the time limit, the supervisor and the real-world get-up rule, the success rule)
are described in ``task.py``'s module docstring.
"""

from __future__ import annotations

import math
import operator
import random
import struct
import time
from collections import deque
from typing import Any

import mujoco
import numpy as np

from workers.nao import gap
from workers.nao.behaviour import BeaconBehaviour, BeaconPerception, BehaviourSettings, CommandRamp, State
from workers.nao.constants import (
    BEACONS,
    FALLEN_HEIGHT,
    FALLEN_UPRIGHTNESS,
    HEALTH_CHUNK_S,
    MOTION_DT,
    SETTLE_S,
    STOP_SIGMAS,
)
from workers.nao.fitness import eq20, path_progress, task_speed
from workers.nao.walk import ACTUATOR_NAMES, WalkEngine, WalkParameters, halt_pose
from workers.physics import DIVERGENCE_WARNINGS, check_health, warning_counts
from workers.servo import ServoBank
from workers.tasks.base import Evaluation, Observer, TrialTimeoutError

WALK = State.WALK_TO_TARGET
STOP = State.STOP_AT_TARGET


class BeaconTrial:
    """One rollout: the physics, the walk engine, the behaviour and the supervisor."""

    def __init__(
        self,
        model: mujoco.MjModel,
        params: WalkParameters,
        seed: int,
        options: dict[str, Any],
        world: dict[str, Any],
        perturbation: gap.Perturbation = gap.IDENTITY,
    ) -> None:
        """``perturbation``: the trial's reality gap; its model part must already be in ``model``."""
        self.model = model
        self.data = mujoco.MjData(model)
        self.params = params
        self.options = options
        self.world = world
        self.settings = BehaviourSettings(
            forward_command=float(options["forward_command"]),
            turn_gain=float(options["turn_gain"]),
            max_turn_command=float(options["max_turn_command"]),
            bearing_noise=float(options["bearing_noise"]),
            distance_noise=float(options["distance_noise"]),
        )
        rng = random.Random(seed)
        self.perception: BeaconPerception | gap.GapPerception = BeaconPerception(
            self.settings, rng.getrandbits(32)
        )
        self.start_yaw = rng.gauss(0.0, float(options["start_yaw_noise"]))
        self.perturbation = perturbation
        self.gap_rng = random.Random(perturbation.runtime_seed)
        if perturbation.perception_changed:
            self.perception = gap.GapPerception(self.perception, perturbation, self.gap_rng)
        self.engine = WalkEngine(params, MOTION_DT)
        self.behaviour = BeaconBehaviour(self.settings, target=1)
        self.ramp = CommandRamp(self.settings, MOTION_DT)
        self.halt = halt_pose(params)
        self.substeps = max(1, round(MOTION_DT / model.opt.timestep))
        names = [model.actuator(i).name for i in range(model.nu)]
        if tuple(names) != ACTUATOR_NAMES:
            raise RuntimeError(f"actuator order {names} differs from the walk's {ACTUATOR_NAMES}")
        #: The qpos address of each actuated joint, in actuator order.
        self.joint_qpos = [model.jnt_qposadr[model.actuator_trnid[i, 0]] for i in range(model.nu)]
        #: The trial's read of qpos (base position, then the actuated joints in actuator order) and write of
        #: ctrl.
        self._read_state = struct.Struct(
            _gather_format([0, 1, 2, *(int(a) for a in self.joint_qpos)])
        ).unpack_from
        self._write_ctrl = struct.Struct(f"={model.nu}d").pack_into
        #: The leg servos (workers/servo.py): each motion tick's targets become setpoints from the measured q.
        self.bank = ServoBank.from_model(model)
        if self.bank.overshooting(model):
            raise RuntimeError(f"servo loops stiffer than M / dt: {self.bank.overshooting(model)}")
        #: Each servo's band maxVelocity / P, beyond which the law moves the setpoint (workers/servo.py).
        self.bands = np.asarray(self.bank.bands)
        distance_sigma = math.hypot(float(options["distance_noise"]), perturbation.distance_noise)
        #: The success rule's distance for the behaviour's own stop (module docstring).
        self.stop_success_distance = self.settings.stop_distance / (1.0 - STOP_SIGMAS * distance_sigma)
        self._r_hyp = model.jnt_qposadr[model.joint("RHipYawPitch").id]
        self._sole = model.site("l_sole").id
        self._r_sole = model.site("r_sole").id
        #: The torso's body id (the fall check reads its z axis).
        self.torso = model.body("torso").id
        self.falls = 0

    def place(self, x: float, y: float, yaw: float) -> None:
        """Stand the robot upright in the halt pose at (x, y, yaw), soles on the floor, at rest."""
        d = self.data
        d.qvel[:] = 0.0
        d.qacc_warmstart[:] = 0.0
        d.qpos[0:3] = (x, y, 0.5)
        d.qpos[3:7] = (math.cos(0.5 * yaw), 0.0, 0.0, math.sin(0.5 * yaw))
        for adr, value in zip(self.joint_qpos, self.halt, strict=True):
            d.qpos[adr] = value
        d.qpos[self._r_hyp] = self.halt[0]
        d.ctrl[:] = self.halt
        mujoco.mj_kinematics(self.model, d)
        d.qpos[2] = 0.5 - d.site_xpos[self._sole, 2] + 0.001
        mujoco.mj_forward(self.model, d)

    def supervisor_pose(self) -> tuple[float, float, float]:
        """Where the supervisor stands a fallen robot back up: between its feet, with the torso's heading.

        The feet, not the torso: a robot lying on the floor has its torso about one body length (~0.25 m)
        from where it stood, so putting it up at the torso would let a gait that falls forward "walk" by
        falling (a uniformly drawn gait that walks backwards reached the 1 m circle that way, 28 falls in
        50 s). Standing it up where its feet are, a fall neither gains nor loses ground.
        """
        mujoco.mj_kinematics(self.model, self.data)
        left = self.data.site_xpos[self._sole]
        right = self.data.site_xpos[self._r_sole]
        _, _, yaw = self.pose()
        return 0.5 * float(left[0] + right[0]), 0.5 * float(left[1] + right[1]), yaw

    def pose(self) -> tuple[float, float, float]:
        x, y, _, qw, qx, qy, qz = _read_pose(self.data.qpos)
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        return x, y, yaw

    def run(
        self,
        deadline: float | None,
        observer: Observer | None = None,
        probe: Any = None,
        record: list[np.ndarray] | None = None,
    ) -> Evaluation:
        """The rollout; ``observer`` (replays) is shown the physics after every motion step and never acts.

        ``probe`` (``workers.nao.envelope.EnvelopeProbe``): called after every physics step, which the trial
        then takes one at a time (the same physics bit for bit); its ``walking`` flag is kept up to date.
        ``record``: every motion tick's ``ctrl`` (the servo setpoints) is appended to it (bench/nao_speed.py
        replays them).
        """
        m, d = self.model, self.data
        self.place(BEACONS[0][0] + 1.0, BEACONS[0][1], self.start_yaw)
        before = warning_counts(d)
        for _ in range(round(SETTLE_S / MOTION_DT)):
            if record is not None:
                record.append(d.ctrl.copy())
            if probe is None:
                mujoco.mj_step(m, d, self.substeps)
            else:
                for _ in range(self.substeps):
                    mujoco.mj_step(m, d)
                    probe(m, d)
            if observer is not None:
                observer(m, d)
        check_health(d, before)

        time_limit = float(self.options["time_limit_s"])
        getup = float(self.world["getup_time_s"])
        motion_per_tick = 100 // int(self.options["cognition_hz"])
        tick_dt = motion_per_tick * MOTION_DT
        goal_x, goal_y = BEACONS[1]
        end_on_arrival = bool(self.options["end_on_arrival"])
        elapsed = 0.0
        success = False
        arrival_time = 0.0
        straight_time = 0.0
        straight_progress = 0.0
        distance = math.hypot(d.qpos[0] - goal_x, d.qpos[1] - goal_y)
        # The state read and the setpoints written as plain floats straight from and to MjData's buffers
        # (struct on memoryviews: a third of numpy's cost for a dozen numbers, and the same doubles).
        qbuf = memoryview(d.qpos)
        cbuf = memoryview(d.ctrl)
        upright = memoryview(d.xmat).cast("B").cast("d")
        read_state = self._read_state
        read_pose = _read_pose
        write_ctrl = self._write_ctrl
        setpoints = _setpoints
        uprightness = 9 * self.torso + 8  # the torso's z axis, its vertical component (xmat[torso, 8])
        engine_steps = self.engine.steps
        ramp_steps = self.ramp.steps
        mj_step = mujoco.mj_step
        substeps = self.substeps
        ticks_per_chunk = max(1, round(HEALTH_CHUNK_S / tick_dt))
        tick = 0
        # Control latency: the targets reach the motors ``delay`` motion steps after the walk computed them;
        # until then (start, after a get-up) the motors hold the halt pose.
        delay = self.perturbation.latency_steps
        pending: deque[list[float]] = deque([list(self.halt)] * delay)
        yaw_noise = self.perturbation.getup_yaw_noise
        band = tuple(self.bands.tolist())
        behaviour = self.behaviour
        see = self.perception.see
        stop_success = self.stop_success_distance
        healthy = _HealthCheck(d, before)
        while elapsed < time_limit and not (success and end_on_arrival):
            x, y, _, qw, qx, qy, qz = read_pose(qbuf)  # self.pose(), inline
            yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
            was_walking = behaviour.state is WALK
            sighting = see(x, y, yaw, BEACONS[behaviour.target])
            goal = behaviour.update(sighting, tick_dt)
            if (
                was_walking
                and not success
                and behaviour.state is STOP
                and behaviour.target == 1
                and behaviour.arrivals == 0
                and distance <= stop_success
            ):
                # The behaviour's own stop at the target, the true distance within the range noise's margin.
                success = True
                arrival_time = elapsed
                if end_on_arrival:
                    break
            straight = behaviour.state is WALK
            if probe is not None:
                probe.walking = straight and not success
            tick_start_distance = distance
            tick_time = 0.0
            fell = False
            # The walk's targets for the whole cognition tick at once: the behaviour's goal holds for the
            # tick, and nothing of the walk depends on the physics (a fall ends the tick and resets both).
            block = engine_steps(ramp_steps(goal, motion_per_tick))
            if delay:
                for k, targets in enumerate(block):
                    pending.append(targets)
                    block[k] = pending.popleft()
            state = read_state(qbuf)  # (x, y, z, the actuated joints), refreshed after every physics step
            for targets in block:
                # The servo law's closed-loop setpoints from the measured joint positions (workers/servo.py).
                write_ctrl(cbuf, 0, *setpoints(targets, state, band))
                if record is not None:
                    record.append(d.ctrl.copy())
                if probe is None:
                    mj_step(m, d, substeps)
                else:
                    for _ in range(substeps):
                        mj_step(m, d)
                        probe(m, d)
                if observer is not None:
                    observer(m, d)
                tick_time += MOTION_DT
                state = read_state(qbuf)
                if not success:
                    distance = math.hypot(state[0] - goal_x, state[1] - goal_y)
                    if distance <= 1.0:
                        success = True
                        arrival_time = elapsed + tick_time
                        if end_on_arrival:
                            break
                if state[2] < FALLEN_HEIGHT or upright[uprightness] < FALLEN_UPRIGHTNESS:
                    fell = True
                    break
            elapsed += tick_time
            if straight and not success:
                straight_time += tick_time
                straight_progress += tick_start_distance - distance
            tick += 1
            if fell or tick % ticks_per_chunk == 0:
                healthy()
            if fell:
                self.falls += 1
                x, y, yaw = self.supervisor_pose()
                if yaw_noise:
                    yaw += self.gap_rng.gauss(0.0, yaw_noise)
                self.place(x, y, yaw)
                if delay:
                    pending = deque([list(self.halt)] * delay)
                self.engine.reset()
                self.ramp.reset()
                self.behaviour.fallen()
                elapsed += getup
                if not success:
                    distance = math.hypot(d.qpos[0] - goal_x, d.qpos[1] - goal_y)
            if deadline is not None and time.monotonic() > deadline:
                raise TrialTimeoutError(f"nao.beacon_walk ran past its deadline at t={d.time:.1f} s")
        check_health(d, before)
        return evaluation(
            success=success,
            arrival_time=arrival_time,
            elapsed=elapsed,
            time_limit=time_limit,
            distance=distance,
            straight_progress=straight_progress,
            straight_time=straight_time,
            falls=self.falls,
            sim_seconds=float(d.time),
        )


def evaluation(
    *,
    success: bool,
    arrival_time: float,
    elapsed: float,
    time_limit: float,
    distance: float,
    straight_progress: float,
    straight_time: float,
    falls: int,
    sim_seconds: float,
) -> Evaluation:
    """A finished trial's score by Eq. 20 and its metrics, from what its rollout counted: the trial clock is
    the arrival time of a success, else the time walked (get-ups included) up to the limit. Shared by the CPU
    rollout and the batched one (``workers/nao/batched.py``), so both score a trial by the same code."""
    elapsed = arrival_time if success else min(elapsed, time_limit)
    progress = 1.0 if success else path_progress(distance)
    speed = task_speed(progress, elapsed)
    forward_speed = straight_progress / straight_time if straight_time > 0 else 0.0
    return Evaluation(
        fitness=eq20(progress, speed, success),
        success=success,
        metrics={
            "progress": progress,
            "elapsed_s": elapsed,
            "task_speed": speed,
            "forward_speed": forward_speed,
            "falls": float(falls),
            "success": 1.0 if success else 0.0,
            "final_distance": distance,
        },
        sim_seconds=sim_seconds,
    )


#: The free joint's position and quaternion (qpos[0:7]) as plain floats.
_read_pose = struct.Struct("=7d").unpack_from


def _gather_format(indices: list[int]) -> str:
    """The struct format that reads the doubles at ``indices`` (increasing) of an array, in that order."""
    if any(b <= a for a, b in zip(indices, indices[1:], strict=False)) or indices[0] < 0:
        raise RuntimeError(f"the actuated joints' qpos addresses {indices} are not increasing")
    parts, position = ["="], 0
    for index in indices:
        parts.append(f"{8 * (index - position)}xd" if index > position else "d")
        position = index + 1
    return "".join(parts)


def _setpoints(targets: list[float], state: tuple[float, ...], bands: tuple[float, ...]) -> tuple[float, ...]:
    """``workers.servo.tick_setpoints`` for the Nao's 11 servos, written out (a third of the generic form's
    cost); ``state`` is (x, y, z, then the joint positions in actuator order), as the trial reads it."""
    t0, t1, t2, t3, t4, t5, t6, t7, t8, t9, t10 = targets
    _, _, _, q0, q1, q2, q3, q4, q5, q6, q7, q8, q9, q10 = state
    b0, b1, b2, b3, b4, b5, b6, b7, b8, b9, b10 = bands
    return (
        q0 + b0 if t0 - q0 > b0 else (q0 - b0 if q0 - t0 > b0 else t0),
        q1 + b1 if t1 - q1 > b1 else (q1 - b1 if q1 - t1 > b1 else t1),
        q2 + b2 if t2 - q2 > b2 else (q2 - b2 if q2 - t2 > b2 else t2),
        q3 + b3 if t3 - q3 > b3 else (q3 - b3 if q3 - t3 > b3 else t3),
        q4 + b4 if t4 - q4 > b4 else (q4 - b4 if q4 - t4 > b4 else t4),
        q5 + b5 if t5 - q5 > b5 else (q5 - b5 if q5 - t5 > b5 else t5),
        q6 + b6 if t6 - q6 > b6 else (q6 - b6 if q6 - t6 > b6 else t6),
        q7 + b7 if t7 - q7 > b7 else (q7 - b7 if q7 - t7 > b7 else t7),
        q8 + b8 if t8 - q8 > b8 else (q8 - b8 if q8 - t8 > b8 else t8),
        q9 + b9 if t9 - q9 > b9 else (q9 - b9 if q9 - t9 > b9 else t9),
        q10 + b10 if t10 - q10 > b10 else (q10 - b10 if q10 - t10 > b10 else t10),
    )


class _HealthCheck:
    """``check_health(data, before)`` at a fraction of its cost, for the trial's checks every chunk: the
    divergence counters read from the data's live array of warning counts, the state's finiteness from one
    sum (a NaN or infinity anywhere makes it non-finite). Only when either looks wrong does ``check_health``
    itself run, which raises its error or, for a sum that merely overflowed, finds nothing."""

    def __init__(self, data: mujoco.MjData, before: tuple[int, ...]) -> None:
        self.data = data
        self.before = before
        self._numbers = data.warning.number
        self._counts = operator.itemgetter(*(int(w) for w in DIVERGENCE_WARNINGS))
        self._qpos = data.qpos
        self._qvel = data.qvel

    def __call__(self) -> None:
        d = self.data
        if self._counts(self._numbers.tolist()) != self.before or not math.isfinite(
            sum(self._qpos.tolist()) + sum(self._qvel.tolist()) + d.time
        ):
            check_health(d, self.before)
