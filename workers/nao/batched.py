"""``nao.beacon_walk`` batched on MuJoCo Warp: ``BeaconTrial.run``'s closed loop with every trial's physics
as one world of one simulation.

The Cheetah's controls are open loop and known before its rollout (``workers/cheetah/batched.py``); the
Nao's are not: its servos take setpoints from the measured joints every motion step, its behaviour reads the
pose every cognition tick, and a fall is stood up by the supervisor. So the rollout is driven from the host
one motion step at a time (``warp_backend.ClosedLoop``): every world's ``ctrl`` goes to the device, the
model's ``substeps`` physics steps run for all worlds, and ``qpos`` and the torso's uprightness come back.

What runs where, and why it gives each world the CPU path's controller:

* **Motion rate, over all worlds at once** (numpy, float64): the walk engine (``BatchedWalkEngine``:
  ``WalkEngine.steps``'s arithmetic element by element, its constants read from each world's own
  ``WalkEngine``, its transcendental functions through ``math``: bit for bit the scalar engine's targets, a
  test holds them equal), the latency queue of a reality-gap world, the servo setpoints from the measured
  joints (``rollout._setpoints``'s rule, comparisons and one addition), the trial clock, the arrival check
  (``math.hypot``, as the CPU path) and the fall check.
* **Cognition rate, per world**: each trial's own ``BeaconTrial`` (built by the task as ``run_trial`` builds
  it: the same start heading, perception and its noise streams, behaviour, command ramp, halt pose, servo
  bands and reality-gap draws) runs its perception, behaviour and ramp in Python; nothing of their logic is
  repeated here. A world's cognition tick starts when its previous tick ends, so worlds whose ticks a fall
  has shifted run in the same motion steps all the same.
* **The supervisor**: a fallen world's state is copied into a C MuJoCo ``MjData`` of the same model (one
  per group, shared by its trials), the trial's own ``supervisor_pose`` and ``place`` stand it up there (the
  get-up heading error drawn from the trial's own generator), and the placed state goes back into that
  world: ``qpos``, ``qvel`` (zero), ``ctrl`` (the halt pose) and the solver warm start ``place``'s
  ``mj_forward`` leaves. The start pose is placed the same way.

A world whose trial has ended (the time limit, an arrival with ``end_on_arrival``, divergence) has its
outcome fixed then and is parked in its start pose holding the halt pose, so that a robot lying about cannot
fill the batch's shared contact buffer; it steps on with the others until the last world ends.

Groups. Trials run in one simulation when they use the same compiled model (the task's ``model(world,
seed)``, whatever their options: the cognition rate, time limit and behaviour settings are the controller's,
per world). A world without per-trial spreads (``SPREAD_SETTINGS``) has one model for every seed, so a
campaign's batch is one simulation. A world with spreads (masses, motors, floor drawn per seed) has a model
per trial, hence one simulation per trial: the same total work on Warp's CPU device, much less use of a GPU
(MuJoCo Warp can batch per-world model fields; that is left to do).

Numerics. The physics is MuJoCo Warp's (single precision, its own solver), the controller's arithmetic the
CPU path's in double on the single-precision state, so an outcome is close to, not equal to, the CPU's
(``bench/nao_warp_agreement.py`` and the tests measure by how much); a gait near the edge of falling may fall
on one side only. Per world, everything depends on the world's own inputs (elementwise numpy, per-world
Python objects, the device's per-world independence, ``warp_backend``), so a spec's outcome is the same bit
for bit alone or in any batch, as a resume needs. ``sim_seconds`` is the physics time accumulated as C
MuJoCo does (``time += timestep`` in double per physics step), the trial clock the CPU path's code.

Health. A world with a non-finite state or a dropped contact or constraint row (``warp_backend``) is
``diverged`` when it is seen (after every motion step), not at the CPU path's health-check cadence: a state
that is not finite never becomes finite again, so the status is the same.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Sequence

import mujoco
import numpy as np

from workers import warp_backend as wb
from workers.contract import TrialOutcome, TrialSpec
from workers.nao.behaviour import State
from workers.nao.constants import (
    BEACONS,
    FALLEN_HEIGHT,
    FALLEN_UPRIGHTNESS,
    MOTION_DT,
    SETTLE_S,
    SPREAD_SETTINGS,
)
from workers.nao.rollout import BeaconTrial, evaluation
from workers.nao.task import BEACON_WALK
from workers.nao.walk import HALF_PI, PI, TWO_PI, WalkEngine
from workers.tasks.base import Evaluation, TrialTimeoutError

_WALK = State.WALK_TO_TARGET
_STOP = State.STOP_AT_TARGET

#: Contacts and constraint rows per world the simulation is sized for (per world; the contacts are one pool
#: of ``NCONMAX`` x worlds). Measured with C MuJoCo (``python -m bench.nao_contact_sizes``): walking and
#: falling trials (the fall check stands the robot up before anything but the soles touches the floor) at
#: most 8 contacts and 33 rows; a robot lying on the floor in the halt pose, on its back, front or side, at
#: most 17 contacts and 69 rows, more than MuJoCo Warp's default 64 rows for this model. The sizes leave
#: about 2.5 and 1.7 times that; a larger buffer changes what fits, not the physics of what does.
NCONMAX = 48
NJMAX = 128


def evaluate_batch(
    specs: Sequence[TrialSpec],
    device: str,
    *,
    deadline: float | None = None,
    should_stop: Callable[[], bool] | None = None,
    graphs: bool = True,
    chunk_steps: int | None = None,
) -> list[TrialOutcome]:
    """The outcome of every spec (all ``nao.beacon_walk``), in order; raises ``warp_backend.Cancelled`` if
    ``should_stop`` says so between chunks (nothing is reported then). A spec whose trial cannot be built
    (an unknown option, a missing parameter) is ``failed`` with the CPU path's words for it."""
    outcomes: dict[int, TrialOutcome] = {}
    groups: dict[int, list[tuple[int, BeaconTrial]]] = {}
    scratch: dict[int, mujoco.MjData] = {}
    for i, spec in enumerate(specs):
        try:
            trial = BEACON_WALK.trial(spec.params, spec.seed, spec.options, spec.world)
        except Exception as exc:  # noqa: BLE001 - a trial must report, never crash the batch
            outcomes[i] = wb.failed(spec, "failed", wb.error_text(exc), None)
            continue
        key = id(trial.model)
        # one MjData per model for every trial's placements (``place``, ``supervisor_pose``), not one each
        if key not in scratch:
            scratch[key] = mujoco.MjData(trial.model)
        trial.data = scratch[key]
        groups.setdefault(key, []).append((i, trial))
    for key, members in groups.items():
        run = _Group(
            [specs[i] for i, _ in members],
            [trial for _, trial in members],
            scratch[key],
            device,
            deadline=deadline,
            should_stop=should_stop,
            graphs=graphs,
            chunk_steps=chunk_steps,
        )
        for (i, _), result in zip(members, run.outcomes(), strict=True):
            outcomes[i] = result
    return [outcomes[i] for i in range(len(specs))]


# --- the walk engine over worlds --------------------------------------------------------------------------


def _each(
    f: Callable[[float], float], x: np.ndarray, where: np.ndarray | None = None, fill: float = 0.0
) -> np.ndarray:
    """``f`` (a ``math`` function) of every element of ``x``, or of those ``where`` is true (``fill``
    elsewhere).

    Not numpy's ufuncs: their transcendental functions are free to use SIMD approximations (SVML on AVX-512,
    Highway elsewhere) that differ from the C library's ``sin``, ``cos`` and ``acos`` in the last bit, and
    may differ between an array's vectorised body and its tail; ``math`` calls the C library, as the scalar
    engine does, one element at a time. Only the elements a branch uses are evaluated, as in the scalar code.
    """
    if where is None:
        return np.fromiter(map(f, x.tolist()), dtype=np.float64, count=x.size)
    out = np.full(x.shape, fill)
    picked = np.flatnonzero(where)
    if picked.size:
        out[picked] = np.fromiter(map(f, x[picked].tolist()), dtype=np.float64, count=picked.size)
    return out


def _clip(value: np.ndarray, low: np.ndarray, high: np.ndarray) -> np.ndarray:
    """``low if value < low else (high if value > high else value)``, element by element (``np.clip`` need
    not treat a NaN the same way)."""
    return np.where(value < low, low, np.where(value > high, high, value))


class BatchedWalkEngine:
    """``WalkEngine.steps`` for many engines at once, one row per engine, with the same targets bit for bit.

    Each row takes its constants from its own scalar ``WalkEngine`` (``constants``, ``gains``,
    ``ranges``: computed once, by that code), so the parameter-only factors are the scalar engine's floats;
    every operation after that is the scalar ``steps``'s, in its order, elementwise: IEEE additions,
    multiplications, ``%`` (numpy's ``remainder`` is Python's floor modulo: ``fmod`` and one correction) and
    ``sqrt`` round exactly, and the transcendental functions go through ``math`` (``_each``). The scalar
    engine caches the speed-only amplitudes while the command holds; they are functions of the command alone,
    so computing them every step gives the same floats.
    """

    def __init__(self, engines: Sequence[WalkEngine]) -> None:
        n = len(engines)
        constants = np.array([e.constants for e in engines], dtype=np.float64).reshape(n, 10)
        gains = np.array([e.gains for e in engines], dtype=np.float64).reshape(n, 6)
        ranges = np.array([e.ranges for e in engines], dtype=np.float64).reshape(n, 22)
        (
            self._dphi,
            self._k_short,
            self._k_load,
            self._c_swing,
            self._swing_offset,
            self._b,
            self._n_max,
            self._n_scale,
            self._k_yaw,
            self._yaw_offset,
        ) = (np.ascontiguousarray(column) for column in constants.T)
        self._gains = tuple(np.ascontiguousarray(column) for column in gains.T)
        self._low = np.ascontiguousarray(ranges[:, 0::2])
        self._high = np.ascontiguousarray(ranges[:, 1::2])
        #: Every engine's central-clock phase.
        self.phase = np.array([e.phase for e in engines], dtype=np.float64).reshape(n)

    def reset(self, rows: np.ndarray | Sequence[int]) -> None:
        """``WalkEngine.reset`` of engines ``rows``."""
        self.phase[np.asarray(rows, dtype=np.intp)] = WalkEngine.START_PHASE

    def step(self, rows: np.ndarray, commands: np.ndarray) -> np.ndarray:
        """Advance engines ``rows`` (indices) by one motion period under ``commands`` (one row (v_fwd,
        v_strafe, v_turn) each) and return their clipped targets, 11 per row (ACTUATOR_NAMES order)."""
        rows = np.asarray(rows, dtype=np.intp)
        v_fwd = np.ascontiguousarray(commands[:, 0], dtype=np.float64)
        v_strafe = np.ascontiguousarray(commands[:, 1], dtype=np.float64)
        v_turn = np.ascontiguousarray(commands[:, 2], dtype=np.float64)
        phase = (self.phase[rows] + self._dphi[rows] + PI) % TWO_PI - PI
        self.phase[rows] = phase
        c_shift, c_fwd, c_strafe, c_turn, c_short, c_load = (g[rows] for g in self._gains)
        a_shift = (
            c_shift + c_fwd * np.abs(v_fwd) + c_strafe * np.abs(v_strafe) + c_turn * np.abs(v_turn)
        )  # Eq. 2
        short_amp = c_short + np.sqrt(v_fwd * v_fwd + v_strafe * v_strafe)  # Eq. 4
        load_amp = c_load + 0.5 * (1.0 - _each(math.cos, np.abs(v_fwd)))  # Eq. 13
        phi_l = (phase - HALF_PI + PI) % TWO_PI - PI  # the leg clocks
        phi_r = (phase + HALF_PI + PI) % TWO_PI - PI
        # Eqs. 5, 7 for the turn-side leg (the left one for v_turn > 0), zero without a turn
        turning = v_turn != 0.0
        arg = (self._yaw_offset[rows] + np.where(v_turn > 0.0, phi_l, phi_r) + PI) % TWO_PI - PI
        q = np.where(turning, np.abs(v_turn) * _each(math.cos, self._k_yaw[rows] * arg, turning), 0.0)
        # the yaw each leg gets from the coupled joint: -q left, +q right (cos 1, sin 0 at q == 0, as scalar)
        yawed = q != 0.0
        c_l, s_l = _each(math.cos, -q, yawed, 1.0), _each(math.sin, -q, yawed, 0.0)
        c_r, s_r = _each(math.cos, q, yawed, 1.0), _each(math.sin, q, yawed, 0.0)
        left = self._leg(rows, phi_l, -a_shift, c_l, s_l, v_fwd, v_strafe, short_amp, load_amp)
        right = self._leg(rows, phi_r, a_shift, c_r, s_r, v_fwd, v_strafe, short_amp, load_amp)
        targets = np.stack([q, *left, *right], axis=1)
        return _clip(targets, self._low[rows], self._high[rows])

    def _leg(
        self,
        rows: np.ndarray,
        phi: np.ndarray,
        shift_amplitude: np.ndarray,
        c: np.ndarray,
        s: np.ndarray,
        v_fwd: np.ndarray,
        v_strafe: np.ndarray,
        short_amp: np.ndarray,
        load_amp: np.ndarray,
    ) -> tuple[np.ndarray, ...]:
        """One leg's five unclipped targets: Eqs. 1, 3-4, 6, 8, 10-19 (``shift_amplitude``: -a_shift for the
        left leg, a_shift for the right, as the scalar code writes them)."""
        shift = shift_amplitude * _each(math.sin, phi)  # Eq. 1
        phi_short = self._k_short[rows] * ((phi + HALF_PI + PI) % TWO_PI - PI)  # Eq. 3
        window = (phi_short >= -PI) & (phi_short < PI)
        gamma = np.where(window, 0.0 - short_amp * (_each(math.cos, phi_short, window) + 1.0), 0.0)  # Eq. 4
        phi_load = self._k_load[rows] * phi + PI  # Eq. 12
        window = (phi_load >= -PI) & (phi_load < PI)
        gamma = np.where(
            window, gamma - load_amp * (_each(math.cos, phi_load, window) + 1.0), gamma
        )  # Eq. 13
        phi_swing = self._c_swing[rows] * ((phi + self._swing_offset[rows] + PI) % TWO_PI - PI)  # Eq. 6
        window = (phi_swing >= -HALF_PI) & (phi_swing < HALF_PI)
        b = self._b[rows]
        swing = np.where(  # Eq. 8
            window,
            _each(math.sin, phi_swing, window),
            np.where(phi_swing >= HALF_PI, b * (phi_swing - HALF_PI) + 1.0, b * (phi_swing + HALF_PI) - 1.0),
        )
        roll = -v_strafe * swing + shift  # Eqs. 10, 14
        pitch = v_fwd * swing  # Eqs. 11, 15
        n = self._n_max[rows] + self._n_scale[rows] * gamma  # knee rule, Eq. 17
        n = np.where(n < -1.0, -1.0, np.where(n > 1.0, 1.0, n))
        half = _each(math.acos, n)  # -theta_knee / 2
        # Eqs. 18-19, then the paper's pitch signs to the Aldebaran/MuJoCo ones.
        return (
            roll - s * half,
            -(pitch + c * half),
            2.0 * half,
            -(half + s * roll - c * pitch),
            -c * roll - s * pitch,
        )


# --- one simulation ---------------------------------------------------------------------------------------


class _Group:
    """The trials of one compiled model as one simulation: ``BeaconTrial.run`` per world, stepped together.

    Per-world state lives in arrays indexed by the world (the motion-rate parts) and in each world's
    ``BeaconTrial`` (the cognition-rate parts); ``_begin_tick``, the motion step in ``_run`` and
    ``_end_tick`` are the scalar loop's three parts, in its order.
    """

    def __init__(
        self,
        specs: list[TrialSpec],
        trials: list[BeaconTrial],
        scratch: mujoco.MjData,
        device: str,
        *,
        deadline: float | None,
        should_stop: Callable[[], bool] | None,
        graphs: bool,
        chunk_steps: int | None,
    ) -> None:
        self.specs = specs
        self.trials = trials
        self.device = device
        self.deadline = deadline
        self.should_stop = should_stop
        self.graphs = graphs
        self.chunk_steps = chunk_steps
        first = trials[0]
        self.model: mujoco.MjModel = first.model
        self.substeps = first.substeps
        self.dt = float(self.model.opt.timestep)
        #: The C MuJoCo MjData of every trial's placements (each trial's ``data``).
        self.scratch = scratch
        n = len(trials)
        self.n = n
        self.joints = np.asarray(first.joint_qpos, dtype=np.intp)  # the actuated joints' qpos
        self.bands = np.array([t.bands for t in trials], dtype=np.float64).reshape(n, -1)
        self.halt = np.array([t.halt for t in trials], dtype=np.float64).reshape(n, -1)
        self.engine = BatchedWalkEngine([t.engine for t in trials])
        self.time_limit = np.array([float(t.options["time_limit_s"]) for t in trials])
        self.getup = np.array([float(t.world["getup_time_s"]) for t in trials])
        self.per_tick = np.array([100 // int(t.options["cognition_hz"]) for t in trials], dtype=np.intp)
        self.tick_dt = [int(m) * MOTION_DT for m in self.per_tick]
        self.end_on_arrival = np.array([bool(t.options["end_on_arrival"]) for t in trials])
        self.delay = [t.perturbation.latency_steps for t in trials]
        self.pending: list[deque[np.ndarray]] = [deque([self.halt[w]] * self.delay[w]) for w in range(n)]
        self.delayed = np.array([w for w in range(n) if self.delay[w]], dtype=np.intp)
        #: The scalar loop's locals, per world.
        self.elapsed = np.zeros(n)
        self.tick_time = np.zeros(n)
        self.distance = np.zeros(n)
        self.tick_start_distance = np.zeros(n)
        self.arrival_time = np.zeros(n)
        self.straight_time = np.zeros(n)
        self.straight_progress = np.zeros(n)
        self.success = np.zeros(n, dtype=bool)
        self.straight = np.zeros(n, dtype=bool)
        #: Motion steps taken of the world's current cognition tick (0: the next step starts one).
        self.k = np.zeros(n, dtype=np.intp)
        self.commands = np.zeros((n, int(self.per_tick.max()), 3))
        self.running = np.ones(n, dtype=bool)
        #: The physics time of every world, accumulated as C MuJoCo does.
        self.sim_time = np.zeros(n)
        self.ctrl = np.zeros((n, self.model.nu))
        #: Each world's start placement (qpos, qacc_warmstart), where an ended world is parked.
        self.start_state: list[tuple[np.ndarray, np.ndarray]] = []
        self.results: dict[int, TrialOutcome | Evaluation] = {}
        #: Every world's qvel since the last motion step, read when a trial ends (once per step at most).
        self._qvel: np.ndarray | None = None
        self.started = time.perf_counter()
        self.steps_taken = 0

    # -- the outcomes ------------------------------------------------------------------------------------

    def outcomes(self) -> list[TrialOutcome]:
        """Run the simulation and return every trial's outcome in order (the trials that had ended when a
        deadline struck keep their outcome, the others are ``timeout``)."""
        try:
            self._run()
        except TrialTimeoutError as exc:
            for w in np.flatnonzero(self.running).tolist():
                self.results[w] = wb.failed(self.specs[w], "timeout", str(exc), self.device, self._wall())
        wall = self._wall()
        out = []
        for w, spec in enumerate(self.specs):
            result = self.results[w]
            out.append(
                result if isinstance(result, TrialOutcome) else wb.outcome(spec, result, wall, self.device)
            )
        return out

    def _wall(self) -> float:
        return (time.perf_counter() - self.started) / self.n

    # -- the rollout -------------------------------------------------------------------------------------

    def _run(self) -> None:
        cached = not any(self.trials[0].world[key] for key in SPREAD_SETTINGS)
        self.sim = sim = wb.ClosedLoop(
            self.model,
            self.n,
            device=self.device,
            substeps=self.substeps,
            body=self.trials[0].torso,
            nconmax=NCONMAX,
            njmax=NJMAX,
            cached_model=cached,
            graphs=self.graphs,
        )
        default_chunk = wb.CHUNK_STEPS if sim.cuda else wb.CPU_CHUNK_STEPS
        self.chunk = max(1, (self.chunk_steps or default_chunk) // self.substeps)
        for w, trial in enumerate(self.trials):
            mujoco.mj_resetData(self.model, self.scratch)
            trial.place(BEACONS[0][0] + 1.0, BEACONS[0][1], trial.start_yaw)
            self.start_state.append((self.scratch.qpos.copy(), self.scratch.qacc_warmstart.copy()))
            self._write_placed(w)
        everyone = np.arange(self.n)
        for _ in range(round(SETTLE_S / MOTION_DT)):
            sim.step(self.ctrl)
            self._qvel = None
            self._advance_time(everyone)
            self._between_steps()
        goal_x, goal_y = BEACONS[1]
        self._check(everyone)
        for w in np.flatnonzero(self.running).tolist():
            self.distance[w] = math.hypot(sim.qpos[w, 0] - goal_x, sim.qpos[w, 1] - goal_y)
        while True:
            for w in np.flatnonzero(self.running & (self.k == 0)).tolist():
                self._begin_tick(w)
            rows = np.flatnonzero(self.running)
            if not rows.size:
                return
            targets = self.engine.step(rows, self.commands[rows, self.k[rows]])
            if self.delayed.size:
                position = {int(w): i for i, w in enumerate(rows)}
                for w in self.delayed.tolist():
                    i = position.get(w)
                    if i is not None:  # the targets reach the motors ``delay`` motion steps late
                        self.pending[w].append(targets[i].copy())
                        targets[i] = self.pending[w].popleft()
            # the servo law's closed-loop setpoints from the measured joints (rollout._setpoints)
            q = sim.qpos[rows][:, self.joints]
            band = self.bands[rows]
            self.ctrl[rows] = np.where(
                targets - q > band, q + band, np.where(q - targets > band, q - band, targets)
            )
            sim.step(self.ctrl)
            self._qvel = None
            self._advance_time(rows)
            self.tick_time[rows] += MOTION_DT
            self.k[rows] += 1
            state = sim.qpos[rows]
            walking = ~self.success[rows]
            arrived = np.zeros(rows.size, dtype=bool)
            if walking.any():
                open_rows = rows[walking]
                distance = np.fromiter(
                    map(
                        math.hypot,
                        (state[walking, 0] - goal_x).tolist(),
                        (state[walking, 1] - goal_y).tolist(),
                    ),
                    dtype=np.float64,
                    count=open_rows.size,
                )
                self.distance[open_rows] = distance
                arrived[walking] = distance <= 1.0
                reached = rows[arrived]
                self.success[reached] = True
                self.arrival_time[reached] = self.elapsed[reached] + self.tick_time[reached]
            ended = arrived & self.end_on_arrival[rows]
            fell = ~ended & ((state[:, 2] < FALLEN_HEIGHT) | (sim.upright[rows] < FALLEN_UPRIGHTNESS))
            done = ended | fell | (self.k[rows] >= self.per_tick[rows])
            healthy = self._check(rows)
            for i in np.flatnonzero(done & healthy).tolist():
                self._end_tick(int(rows[i]), bool(fell[i]))
            self._between_steps()

    def _advance_time(self, rows: np.ndarray) -> None:
        for _ in range(self.substeps):
            self.sim_time[rows] += self.dt

    def _between_steps(self) -> None:
        """The deadline and ``should_stop``, every chunk of simulated steps (``warp_backend.CPU_CHUNK_STEPS``
        or ``CHUNK_STEPS``, or the executor's ``chunk_steps``)."""
        self.steps_taken += 1
        if self.steps_taken % self.chunk:
            return
        if self.deadline is not None and time.monotonic() > self.deadline:
            raise TrialTimeoutError(
                f"the batch ran past its deadline at motion step {self.steps_taken} ({self.n} worlds)"
            )
        if self.should_stop is not None and self.should_stop():
            raise wb.Cancelled(f"stopped at motion step {self.steps_taken}")

    def _check(self, rows: np.ndarray) -> np.ndarray:
        """Which of ``rows`` are healthy; the others end ``diverged`` (``warp_backend.world_problem``)."""
        finite = np.isfinite(self.sim.qpos[rows]).all(axis=1)
        bits = self.sim.overflow()[rows] & wb.FATAL_OVERFLOW_MASK
        healthy = finite & (bits == 0)
        for i in np.flatnonzero(~healthy).tolist():
            w = int(rows[i])
            problem = wb.world_problem(int(bits[i]), bool(finite[i]), float(self.sim_time[w]))
            self._end(w, wb.failed(self.specs[w], "diverged", problem or "", self.device, self._wall()))
        return healthy

    def _begin_tick(self, w: int) -> None:
        """The scalar loop's head: its condition, the behaviour's tick, the success of its own stop, and the
        tick's commands from the ramp."""
        trial = self.trials[w]
        success = bool(self.success[w])
        if not (self.elapsed[w] < self.time_limit[w] and not (success and self.end_on_arrival[w])):
            self._finish(w)
            return
        x, y, _, qw, qx, qy, qz = self.sim.qpos[w, :7].tolist()
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        behaviour = trial.behaviour
        was_walking = behaviour.state is _WALK
        sighting = trial.perception.see(x, y, yaw, BEACONS[behaviour.target])
        goal = behaviour.update(sighting, self.tick_dt[w])
        if (
            was_walking
            and not success
            and behaviour.state is _STOP
            and behaviour.target == 1
            and behaviour.arrivals == 0
            and self.distance[w] <= trial.stop_success_distance
        ):
            # the behaviour's own stop at the target, the true distance within the range noise's margin
            self.success[w] = True
            self.arrival_time[w] = self.elapsed[w]
            if self.end_on_arrival[w]:
                self._finish(w)
                return
        self.straight[w] = behaviour.state is _WALK
        self.tick_start_distance[w] = self.distance[w]
        self.tick_time[w] = 0.0
        count = int(self.per_tick[w])
        self.commands[w, :count] = trial.ramp.steps(goal, count)

    def _end_tick(self, w: int, fell: bool) -> None:
        """The scalar loop's tail: the trial clock and the straight walk's record, then a fallen robot stood
        up by the trial's own supervisor rule (on the C MuJoCo copy of this world's state)."""
        trial = self.trials[w]
        tick_time = float(self.tick_time[w])
        self.elapsed[w] += tick_time
        if self.straight[w] and not self.success[w]:
            self.straight_time[w] += tick_time
            self.straight_progress[w] += self.tick_start_distance[w] - self.distance[w]
        self.k[w] = 0
        if not fell:
            return
        trial.falls += 1
        self.scratch.qpos[:] = self.sim.qpos[w]
        x, y, yaw = trial.supervisor_pose()
        noise = trial.perturbation.getup_yaw_noise
        if noise:
            yaw += trial.gap_rng.gauss(0.0, noise)
        trial.place(x, y, yaw)
        self._write_placed(w)
        if self.delay[w]:
            self.pending[w] = deque([self.halt[w]] * self.delay[w])
        self.engine.reset([w])
        trial.ramp.reset()
        trial.behaviour.fallen()
        self.elapsed[w] += self.getup[w]
        if not self.success[w]:
            goal_x, goal_y = BEACONS[1]
            self.distance[w] = math.hypot(self.sim.qpos[w, 0] - goal_x, self.sim.qpos[w, 1] - goal_y)

    def _write_placed(self, w: int) -> None:
        """The state ``BeaconTrial.place`` left in the C MuJoCo copy, into world ``w``: its position, zero
        velocity, the halt pose as controls and the solver warm start that ``place``'s ``mj_forward`` left."""
        d = self.scratch
        self.sim.set_state(w, qpos=d.qpos, qvel=d.qvel, ctrl=d.ctrl, qacc_warmstart=d.qacc_warmstart)
        self.ctrl[w] = d.ctrl

    def _finish(self, w: int) -> None:
        """The end of world ``w``'s trial: the final health check (a non-finite velocity is ``diverged``, as
        the CPU path's ``check_health``), then its score (``rollout.evaluation``)."""
        if self._qvel is None:
            self._qvel = self.sim.qvel()
        if not np.isfinite(self._qvel[w]).all():
            problem = wb.world_problem(0, False, float(self.sim_time[w]))
            self._end(w, wb.failed(self.specs[w], "diverged", problem or "", self.device, self._wall()))
            return
        self._end(
            w,
            evaluation(
                success=bool(self.success[w]),
                arrival_time=float(self.arrival_time[w]),
                elapsed=float(self.elapsed[w]),
                time_limit=float(self.time_limit[w]),
                distance=float(self.distance[w]),
                straight_progress=float(self.straight_progress[w]),
                straight_time=float(self.straight_time[w]),
                falls=self.trials[w].falls,
                sim_seconds=float(self.sim_time[w]),
            ),
        )

    def _end(self, w: int, result: TrialOutcome | Evaluation) -> None:
        """Fix world ``w``'s result and park it: its start pose, holding the halt pose."""
        self.results[w] = result
        self.running[w] = False
        qpos, warmstart = self.start_state[w]
        self.sim.set_state(
            w, qpos=qpos, qvel=np.zeros(self.model.nv), ctrl=self.halt[w], qacc_warmstart=warmstart
        )
        self.ctrl[w] = self.halt[w]
