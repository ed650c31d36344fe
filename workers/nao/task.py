"""``nao.beacon_walk``: the beacon-to-beacon walk of seed 000, scored by its Eq. 20.

This module is the task: its registration, options, world and model digest. The Nao's files: ``constants.py``
(the field, rates, bounds, Table 1), ``model.py`` (the model loader), ``rollout.py`` (one trial:
``BeaconTrial``), ``fitness.py`` (Eq. 20, once), ``report.py`` (a real robot's report), ``walk.py`` (Eqs.
1-19), ``behaviour.py`` (the 7-state behaviour), ``gap.py`` (the reality-gap world), ``envelope.py`` (the
physical envelope probe).

Two beacons stand 4.5 m apart (models/nao/nao.xml). A trial starts 1 m from beacon A facing beacon B and
ends when it succeeds (below: the 1 m circle around B, a 2.5 m path, or the behaviour's own stop at B) or the
time limit runs out. The leg motors follow the shared servo law (workers/servo.py): each motion tick's targets
become setpoints from the measured joint positions.
The walk (Eqs. 1-19, ``walk.py``) runs at the motion rate, the behaviour (``behaviour.py``) at the cognition
rate. In the simulation world a supervisor puts a fallen robot back upright where it fell (between its feet,
so that falling forward gains no ground) and the clock runs on, as in the paper; ``getup_time_s`` adds the
real robot's get-up time to every fall instead.

The real-world rule (``getup_time_s > 0``, seed 000's real-robot experiment: no supervisor, the robot's own
get-up motion, its duration a punishment): the get-up motion itself is not simulated. The robot is stood up
in its halt pose where its feet were (where a Nao's get-up ends: it rolls onto its front, pushes itself up
over its feet and stands), optionally with a heading error (``getup_yaw_noise``), the walk and the command
ramp restart, and ``getup_time_s`` is added to the trial clock, not to the physics time (``sim_seconds``).
The time limit and Eq. 20 use the trial clock, so every fall costs progress per second as on the robot, and a
fall that runs the clock past the time limit ends the trial. The reality-gap world (``workers/nao/gap.py``:
floor, masses, motors, latency, perception, all drawn per trial from its seed) uses this rule. With
``end_on_arrival = false`` the rollout goes on to the time limit (the behaviour stops, turns and walks back),
scored on the first arrival all the same: the benchmark uses it for a full 60 s trial.

Success. The behaviour stops when it *perceives* the target within 1 m (``BehaviourSettings.stop_distance``),
so the true distance at its stop scatters by the range noise around 1 m. A trial succeeds when the robot's
true position enters the 1 m circle, or when the behaviour stops at the target (its first WALK -> STOP
transition, for beacon B) with the true distance within ``1 m / (1 - 3 sigma)``: the true distance at which a
perceived 1 m is three standard deviations of the relative range noise short (``sigma`` = the option
``distance_noise`` and the gap world's ``perception_distance_noise`` in quadrature; 1.176 m at the default
0.05). The arrival time is then the stop's. With ``distance_noise = 0`` the rule is the circle alone.

Fitness (Eq. 20, v_max = 0.20 m/s): ``progress x v / v_max (+1 if the circle was reached in time)``, with
progress = (3.5 m - final distance to B) / 2.5 m clipped to [0, 1] and v = progress x 2.5 m / elapsed time.
"""

from __future__ import annotations

import hashlib
import json
from typing import Any, ClassVar

import mujoco

from workers.nao import gap
from workers.nao.constants import OPTION_BOUNDS, PARAMETERS, SPREAD_SETTINGS
from workers.nao.model import ModelFactory
from workers.nao.report import REPORT_FIELDS, score_report
from workers.nao.rollout import BeaconTrial
from workers.nao.walk import WalkParameters
from workers.physics import model_digest
from workers.tasks.base import Evaluation, FrameClock, Observer, Parameter, Task, TaskOptionError


class BeaconWalkTask(Task):
    name = "nao.beacon_walk"
    failure_score = 0.0
    fitness_name: ClassVar[str] = "Eq. 20 score"
    fitness_unit: ClassVar[str] = ""
    table_thresholds: ClassVar[tuple[float, ...]] = ()
    option_defaults: ClassVar[dict[str, Any]] = {
        "time_limit_s": 90.0,
        "cognition_hz": 20,
        "forward_command": 0.10,
        "turn_gain": 0.10,
        "max_turn_command": 0.05,
        "bearing_noise": 0.05,
        "distance_noise": 0.05,
        "start_yaw_noise": 0.05,
        "end_on_arrival": True,
    }
    metric_names: ClassVar[tuple[str, ...]] = (
        "progress",
        "elapsed_s",
        "task_speed",
        "forward_speed",
        "falls",
        "success",
        "final_distance",
    )
    world_defaults: ClassVar[dict[str, Any]] = {
        "floor_friction": 1.0,
        # 0: the simulation's supervisor puts the robot back up at once; > 0: a get-up motion's duration
        # (the "real" world), added to the trial clock for every fall.
        "getup_time_s": 0.0,
        # The reality-gap world (workers/nao/gap.py); every default is the training world.
        **gap.GAP_DEFAULTS,
    }

    def __init__(self) -> None:
        self._factory = ModelFactory()

    def resolve_options(self, options: dict[str, Any]) -> dict[str, Any]:
        resolved = super().resolve_options(options)
        if resolved["time_limit_s"] <= 0:
            raise TaskOptionError("time_limit_s", "must be positive")
        for key, (low, high) in OPTION_BOUNDS.items():
            value = resolved[key]
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not low <= value <= high:
                raise TaskOptionError(key, f"must lie in [{low:g}, {high:g}], got {value!r}")
        if not 1 <= resolved["cognition_hz"] <= 100 or 100 % resolved["cognition_hz"]:
            raise TaskOptionError("cognition_hz", "must divide the 100 Hz motion rate")
        return resolved

    def full_world(self, world: dict[str, Any]) -> dict[str, Any]:
        """The world resolved plainly: every setting, defaults included, validated (TaskOptionError names
        ``world.KEY``). This is the world every trial, model and digest of the task is computed from."""
        resolved = super().resolve_world(world)
        if resolved["floor_friction"] <= 0:
            raise TaskOptionError("world.floor_friction", "must be positive")
        if resolved["getup_time_s"] < 0:
            raise TaskOptionError("world.getup_time_s", "must not be negative")
        gap.validate(resolved)
        return resolved

    #: The name tests and benchmarks know it by.
    _full_world = full_world

    def resolve_world(self, world: dict[str, Any]) -> dict[str, Any]:
        """``full_world`` as a campaign's document records it: the reality-gap settings at their defaults left
        out (``document_world``). Every use inside the task goes through ``full_world`` first."""
        return document_world(self.full_world(world))

    def parameters(self, options: dict[str, Any]) -> tuple[Parameter, ...]:
        return PARAMETERS

    def model_digest(self, *, options: dict[str, Any], world: dict[str, Any]) -> str:
        """SHA-256 over the compiled model of the resolved world and the canonical JSON of the full world.

        The model part is the seed-independent one: the world's nominal settings without its per-trial spreads
        (a spread draws a different model for every seed; its size is in the world JSON). The world JSON holds
        every setting, gap defaults included, with sorted keys. ``options`` do not change the model.
        """
        full = self.full_world(world)
        nominal = {key: (0.0 if key in SPREAD_SETTINGS else value) for key, value in full.items()}
        nominal["latency_spread_steps"] = 0
        model = self._factory.model(gap.draw(nominal, 0, self._factory.n_bodies, self._factory.n_motors))
        text = json.dumps(full, sort_keys=True, separators=(",", ":"), allow_nan=False)
        return hashlib.sha256(f"{model_digest(model)}\n{text}".encode()).hexdigest()

    report_fields: ClassVar[dict[str, str]] = REPORT_FIELDS

    def score_report(
        self, report: dict[str, Any], *, options: dict[str, Any], world: dict[str, Any]
    ) -> Evaluation:
        """A real robot's measured trial -> Eq. 20, with the metrics the simulated trial stores
        (``workers.nao.report.score_report``: the contract)."""
        return score_report(report, self.resolve_options(options), self.name)

    def base_parameters(self) -> dict[str, float]:
        return {p.name: p.base for p in PARAMETERS}

    def perturbation(self, world: dict[str, Any], seed: int) -> gap.Perturbation:
        """The reality-gap perturbation of the trial with this seed in this world."""
        full = self.full_world(world)
        return gap.draw(full, seed, self._factory.n_bodies, self._factory.n_motors)

    def model(self, world: dict[str, Any], seed: int = 0) -> mujoco.MjModel:
        """The compiled model of this world for the trial with this seed, cached per process.

        A world at its defaults gives models/nao/nao.xml unedited; a world without per-trial spreads gives
        the same model for every seed.
        """
        return self._factory.model(self.perturbation(world, seed))

    def trial(
        self, params: dict[str, float], seed: int, options: dict[str, Any], world: dict[str, Any]
    ) -> BeaconTrial:
        options = self.resolve_options(options)
        world = self.full_world(world)
        perturbation = self.perturbation(world, seed)
        model = self._factory.model(perturbation)
        walk = WalkParameters.from_mapping(params)
        return BeaconTrial(model, walk, seed, options, world, perturbation=perturbation)

    def evaluate(
        self,
        params: dict[str, float],
        *,
        seed: int,
        options: dict[str, Any],
        world: dict[str, Any],
        deadline: float | None,
    ) -> Evaluation:
        return self.trial(params, seed, options, world).run(deadline)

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
        """``evaluate``, showing ``observer`` the physics at ``fps`` frames per simulated second."""
        return self.trial(params, seed, options, world).run(deadline, FrameClock(observer, fps))


def document_world(full: dict[str, Any]) -> dict[str, Any]:
    """A full world without its reality-gap settings at their defaults (the form ``resolve_world`` returns).

    Compatibility with stored campaigns, not physics: campaigns created before the reality-gap world existed
    store a ``[task.world]`` of floor_friction and getup_time_s only (their spec document, its hash, and the
    fallback comparison of ``campaign.loop._stored_document`` for a stored file that no longer loads), and
    ``tests/nao/test_nao_gap.py`` pins that form. The trial puts the defaults back (``full_world``), so the
    outcome is the same either way. It belongs with the campaign document (campaign/spec.py); until that
    side records a task's world in its own way, it stays here, in this one function.
    """
    return {
        key: value
        for key, value in full.items()
        if key not in gap.GAP_DEFAULTS or value != gap.GAP_DEFAULTS[key]
    }


BEACON_WALK = BeaconWalkTask()
