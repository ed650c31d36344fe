"""The cognition thread of seed 000: beacon perception and the 7-state training behaviour of its Fig. 1.

The robot walks between two beacons 4.5 m apart: it searches for the current target beacon, aligns with it,
walks to it, stops 1 m before it (beacons are hard to see from closer), switches target and turns to the
other one. A seventh state holds the robot while it is being put back up after a fall. The behaviour runs at
the cognition rate and hands speed commands to the walk (``workers.nao.walk``) through a rate limiter, since a
step change of a leg-swing amplitude would be a step change of the joint targets.

Turning sign: with Eq. 7 as printed (walk.py, interpretation 8) a positive v_turn turns the robot clockwise,
so the steering command is ``v_turn = -turn_gain x bearing`` (bearing positive = beacon to the left).
"""

from __future__ import annotations

import enum
import math
import random
from dataclasses import dataclass
from typing import NamedTuple


class State(enum.Enum):
    SEARCH_TARGET = 1
    ALIGN_TO_TARGET = 2
    WALK_TO_TARGET = 3
    STOP_AT_TARGET = 4
    SWITCH_TARGET = 5
    TURN_TO_OTHER = 6
    GET_UP = 7


class Sighting(NamedTuple):
    """One perceived beacon: bearing in the robot frame (rad, positive = left) and distance (m).

    A named tuple, not a frozen dataclass: one is made every cognition tick, at a quarter of the cost."""

    bearing: float
    distance: float


@dataclass(frozen=True)
class BehaviourSettings:
    """Speed commands (walk-equation units, see walk.py) and the perception model."""

    forward_command: float = 0.10
    turn_gain: float = 0.10
    max_turn_command: float = 0.05
    search_turn_command: float = 0.10
    align_tolerance: float = 0.15
    stop_distance: float = 1.0
    stop_hold_s: float = 1.0
    field_of_view: float = math.radians(60.97)
    min_visible_distance: float = 0.3
    bearing_noise: float = 0.05
    distance_noise: float = 0.05
    forward_rate: float = 0.2
    turn_rate: float = 0.2


class BeaconPerception:
    """Beacons seen from the true simulated pose, with seeded Gaussian noise on bearing and distance.

    A beacon is visible inside the camera's horizontal field of view and beyond ``min_visible_distance``.
    Distance noise is relative (a fraction of the true distance), as for a size-based range estimate.
    """

    def __init__(self, settings: BehaviourSettings, seed: int) -> None:
        self.settings = settings
        self._rng = random.Random(seed)
        self._gauss = self._rng.gauss
        self._half_fov = 0.5 * settings.field_of_view

    def see(self, x: float, y: float, yaw: float, beacon: tuple[float, float]) -> Sighting | None:
        dx = beacon[0] - x
        dy = beacon[1] - y
        distance = math.hypot(dx, dy)
        bearing = math.atan2(dy, dx) - yaw
        bearing = (bearing + math.pi) % (2.0 * math.pi) - math.pi
        s = self.settings
        if abs(bearing) > self._half_fov or distance < s.min_visible_distance:
            return None
        gauss = self._gauss  # the bearing's draw first, then the distance's
        bearing += gauss(0.0, s.bearing_noise)
        return Sighting(bearing, distance * (1.0 + gauss(0.0, s.distance_noise)))


class BeaconBehaviour:
    """The 7-state FSM (Fig. 1 of seed 000). ``update`` runs once per cognition tick."""

    def __init__(self, settings: BehaviourSettings, target: int = 1) -> None:
        self.settings = settings
        self.state = State.SEARCH_TARGET
        self.target = target
        self.arrivals = 0
        self._hold = 0.0
        self.command = (0.0, 0.0, 0.0)

    def fallen(self) -> None:
        """The supervisor (or the robot's own get-up) has taken over."""
        self.state = State.GET_UP

    def update(self, sighting: Sighting | None, dt: float) -> tuple[float, float, float]:
        """One cognition step: from the target's sighting (or None) to the desired (v_fwd, v_strafe,
        v_turn). The states are tested most frequent first (walking); each is one branch."""
        s = self.settings
        state = self.state
        v_fwd = 0.0
        v_turn = 0.0
        if state is _WALK:
            if sighting is None:
                self.state = _SEARCH
            elif sighting.distance <= s.stop_distance:
                self.state = _STOP
                self._hold = 0.0
            else:
                v_fwd = s.forward_command
                v_turn = max(-s.max_turn_command, min(s.max_turn_command, -s.turn_gain * sighting.bearing))
        elif state is _SEARCH or state is _TURN:
            if sighting is not None:
                self.state = _ALIGN
            else:
                v_turn = -s.search_turn_command
        elif state is _ALIGN:
            if sighting is None:
                self.state = _SEARCH
            elif abs(sighting.bearing) <= s.align_tolerance:
                self.state = _WALK
                v_fwd = s.forward_command
            else:
                v_turn = max(-s.max_turn_command, min(s.max_turn_command, -s.turn_gain * sighting.bearing))
        elif state is _STOP:
            self._hold += dt
            if self._hold >= s.stop_hold_s:
                self.state = _SWITCH
        elif state is _SWITCH:
            self.arrivals += 1
            self.target = 1 - self.target
            self.state = _TURN
        elif state is _GET_UP:
            self.state = _SEARCH
        self.command = (v_fwd, 0.0, v_turn)
        return self.command


#: The states as module constants (a global read instead of the enum class's attribute lookup).
_SEARCH, _ALIGN, _WALK, _STOP, _SWITCH, _TURN, _GET_UP = State


class CommandRamp:
    """Rate-limits the speed commands between cognition ticks (applied at the motion rate)."""

    def __init__(self, settings: BehaviourSettings, motion_dt: float) -> None:
        self._max_fwd = settings.forward_rate * motion_dt
        self._max_turn = settings.turn_rate * motion_dt
        self.v_fwd = 0.0
        self.v_strafe = 0.0
        self.v_turn = 0.0

    def reset(self) -> None:
        self.v_fwd = self.v_strafe = self.v_turn = 0.0

    def step(self, goal: tuple[float, float, float]) -> tuple[float, float, float]:
        return self.steps(goal, 1)[0]

    def steps(self, goal: tuple[float, float, float], count: int) -> list[tuple[float, float, float]]:
        """The commands of the next ``count`` motion steps towards ``goal`` (one cognition tick's, at once:
        the goal holds for the tick, and one call costs the interpreter less than ``count``)."""
        goal_fwd, goal_strafe, goal_turn = goal
        max_fwd, max_turn = self._max_fwd, self._max_turn
        v_fwd, v_strafe, v_turn = self.v_fwd, self.v_strafe, self.v_turn
        out = []
        for _ in range(count):
            # each component moved towards its goal by at most its rate
            if goal_fwd > v_fwd + max_fwd:
                v_fwd = v_fwd + max_fwd
            elif goal_fwd < v_fwd - max_fwd:
                v_fwd = v_fwd - max_fwd
            else:
                v_fwd = goal_fwd
            if goal_strafe > v_strafe + max_fwd:
                v_strafe = v_strafe + max_fwd
            elif goal_strafe < v_strafe - max_fwd:
                v_strafe = v_strafe - max_fwd
            else:
                v_strafe = goal_strafe
            if goal_turn > v_turn + max_turn:
                v_turn = v_turn + max_turn
            elif goal_turn < v_turn - max_turn:
                v_turn = v_turn - max_turn
            else:
                v_turn = goal_turn
            out.append((v_fwd, v_strafe, v_turn))
        self.v_fwd, self.v_strafe, self.v_turn = v_fwd, v_strafe, v_turn
        return out
