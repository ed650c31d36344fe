"""The signal-based omni-directional walk of seed 000 (Gokce & Akin), Eqs. 1-19, at the motion rate.

A central clock drives two leg clocks; four signals (shifting, shortening, swinging, loading) are summed into
two leg features (leg angle: roll, pitch, yaw; leg extension gamma in [-1, 0]), which Eqs. 18-19 and the knee
rule turn into the 12 leg joints of the Nao (11 motors: the two HipYawPitch joints share one).

Conventions. ``lid`` = -1 for the left leg, +1 for the right. Angles of the paper's leg features use the
paper's signs: roll about the trunk's +x (positive moves the foot to the robot's left), pitch positive =
leg forward (flexion), knee negative = flexed (the paper's theta_knee = -2 acos(n) <= 0), yaw about +z. The
MuJoCo model (Aldebaran joint axes) has the pitch joints the other way round (HipPitch < 0 swings the leg
forward, KneePitch > 0 flexes, AnklePitch > 0 drops the toes), so every pitch joint is the paper's value
negated; roll joints are taken as they are.

Speed commands ``(v_fwd, v_strafe, v_turn)`` are the paper's dimensionless values as they enter the equations:
``v_fwd`` and ``v_strafe`` are leg-swing amplitudes in radians (Eqs. 10-11), ``v_turn`` a hip-yaw amplitude
in radians (Eq. 7). Positive ``v_fwd`` walks forward. The behaviour layer chooses their magnitudes.

Interpretations where the printed equations are ambiguous (each also stated next to its equation below):

1. Eq. 2: ``a_shift = c_shift + c_shift^f |v_fwd| + c_shift^s |v_strafe| + c_shift^t |v_turn|``. The print
   divides by |v_fwd| and |v_strafe| (infinite at zero speed), omits c_shift (p1) and uses c_shift^t twice;
   Table 1 names a constant and one coefficient per speed component, so every term is a product.
2. Eqs. 3, 5, 6: the clock arguments (phi_leg + pi/2, phi_leg + 2 p_swing, phi_leg + pi/2 + p_swing) are
   wrapped to [-pi, pi) before scaling, so every signal is periodic and continuous for any parameter value.
   This equals the printed form wherever the argument already lies in [-pi, pi) (e.g. Eq. 5 at p_swing = 0).
3. Eq. 8, third branch: ``b (phi_swing + pi/2) - 1`` (the print has ``b (phi_swing + pi/2 - 1)``), the mirror
   of the second branch, so theta_swing is continuous at phi_swing = -pi/2.
4. Eq. 9: ``b = -2 / (2 pi c_swing - pi)``. The print has p_swing; with c_swing the linear return falls by 2
   over the 2 pi c_swing - pi of phi_swing outside the sine window, i.e. theta_swing is continuous at the
   clock's wrap (requires c_swing > 1/2).
5. Eqs. 10-11: the speed components are exchanged (the print drives the roll swing with v_fwd and the pitch
   swing with v_strafe, which walks sideways when asked to go forward; Eq. 14 confirms that roll is the
   lateral component, since it carries the shift): ``theta_swing^r = -v_strafe theta_swing``,
   ``theta_swing^p = v_fwd theta_swing``, signs as printed. So positive v_strafe steps to the robot's right.
6. Eq. 13: ``gamma_load = -(c_load + 0.5 (1 - cos|v_fwd|)) (cos phi_load + 1)``: the printed
   ``A cos(phi_load) + 1`` is positive and > 1 and would push n above n_max (the text says gamma is in
   [-1, 0]); the bracket and the sign of Eq. 4 are used.
7. Eq. 1, which leg the shift favours: as printed, with roll positive = foot to the left. While the left leg
   shortens (phi_left = -pi/2) both legs roll by +a_shift, i.e. the trunk moves over the right (stance) foot.
8. Eq. 7 and the coupled hip: theta_swing^y is each leg's yaw about +z. The Nao has one HipYawPitch motor
   (left yaw = -q, right yaw = +q for the joint angle q), so it cannot realise two independent yaws. The
   motor follows the leg whose Eq. 7 offset is zero (sign(v_turn) + lid = 0: the left leg for v_turn > 0),
   the leg whose yaw is a smooth one-sided bump per cycle: ``q = lid * theta_swing^y`` of that leg.
   Eqs. 18-19 then rotate with the yaw each leg really gets (-q left, +q right), "theta_hip^y = theta_leg^y".
9. Knee rule: ``n = n_max + (1 - n_min) gamma`` is clamped to [-1, 1] for acos; every target is finally
   clipped to its joint range (the real joint stops; the base set stays inside without clipping).
10. Eqs. 18-19: R is the standard 2-D rotation acting on the (roll, pitch) pair, R^-1 its transpose.
11. Central clock: p0 is the frequency of the full gait cycle (one step of each leg), in Hz; the walk starts
   (and restarts after a supervisor reset) at phi_trunk = -pi/2, where both shifts are zero.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import astuple, dataclass, fields

PI = math.pi
TWO_PI = 2.0 * math.pi
HALF_PI = 0.5 * math.pi
QUARTER_PI = 0.25 * math.pi
_sin, _cos, _acos = math.sin, math.cos, math.acos

LEFT = -1
RIGHT = 1

#: Actuator order of models/nao/nao.xml: the shared HipYawPitch motor, then each leg from hip to ankle.
ACTUATOR_NAMES = (
    "HipYawPitch",
    "LHipRoll",
    "LHipPitch",
    "LKneePitch",
    "LAnklePitch",
    "LAnkleRoll",
    "RHipRoll",
    "RHipPitch",
    "RKneePitch",
    "RAnklePitch",
    "RAnkleRoll",
)

#: Joint ranges of the V4/V5 Nao (robots.md A.4), in ACTUATOR_NAMES order.
JOINT_RANGES: tuple[tuple[float, float], ...] = (
    (-1.14529, 0.740718),
    (-0.379435, 0.79046),
    (-1.53589, 0.48398),
    (-0.0923279, 2.11255),
    (-1.18944, 0.922581),
    (-0.397761, 0.768992),
    (-0.79046, 0.379435),
    (-1.53589, 0.48398),
    (-0.0923279, 2.11255),
    (-1.1863, 0.932006),
    (-0.768992, 0.397761),
)


@dataclass(frozen=True)
class WalkParameters:
    """The 13 parameters of Table 1 of seed 000, in table order (field i is p_i)."""

    frequency: float  # p0: gait-cycle frequency of the central clock, Hz
    shift_constant: float  # p1: c_shift
    shift_forward_gain: float  # p2: c_shift^f
    shift_strafe_gain: float  # p3: c_shift^s
    load_phase: float  # p4: p_load, width of the loading window in leg phase (rad)
    short_phase: float  # p5: p_short, shortening window = pi - 2 p_short (rad)
    short_constant: float  # p6: c_short
    shift_turn_gain: float  # p7: c_shift^t
    load_constant: float  # p8: c_load
    swing_speed: float  # p9: c_swing
    swing_phase: float  # p10: p_swing, lead of the swing over the shortening (rad)
    n_max: float  # p11: normalised leg length at full extension (maximum hip height)
    n_min: float  # p12: inverse proportion for the step height

    @classmethod
    def from_mapping(cls, values: dict[str, float]) -> WalkParameters:
        """Build from a name -> value mapping; accepts the table names ``p0``..``p12`` too."""
        names = [f.name for f in fields(cls)]
        resolved: dict[str, float] = {}
        for index, name in enumerate(names):
            if name in values:
                resolved[name] = float(values[name])
            elif f"p{index}" in values:
                resolved[name] = float(values[f"p{index}"])
            else:
                raise KeyError(f"missing walk parameter {name!r} (p{index})")
        return cls(**resolved)

    def as_tuple(self) -> tuple[float, ...]:
        return astuple(self)


#: Table 1 symbol of every parameter name, p0..p12.
TABLE_1 = {f.name: f"p{i}" for i, f in enumerate(fields(WalkParameters))}


def wrap(angle: float) -> float:
    """Wrap an angle to [-pi, pi)."""
    return (angle + math.pi) % TWO_PI - math.pi


def leg_phase(phi_trunk: float, lid: int) -> float:
    """Leg clock: the central clock shifted by lid x pi/2, so the two legs are pi apart."""
    return wrap(phi_trunk + lid * HALF_PI)


def shift_amplitude(p: WalkParameters, v_fwd: float, v_strafe: float, v_turn: float) -> float:
    """Eq. 2 (read as products, interpretation 1): a_shift = c + c^f|v_fwd| + c^s|v_strafe| + c^t|v_turn|."""
    return (
        p.shift_constant
        + p.shift_forward_gain * abs(v_fwd)
        + p.shift_strafe_gain * abs(v_strafe)
        + p.shift_turn_gain * abs(v_turn)
    )


def shift(phi_leg: float, lid: int, a_shift: float) -> float:
    """Eq. 1: theta_shift = lid x a_shift x sin(phi_leg), a roll of the leg (interpretation 7)."""
    return lid * a_shift * math.sin(phi_leg)


def short_clock(p: WalkParameters, phi_leg: float) -> float:
    """Eq. 3: phi_short = 2 pi / (pi - 2 p_short) x (phi_leg + pi/2), the argument wrapped (interp. 2)."""
    return TWO_PI / (math.pi - 2.0 * p.short_phase) * wrap(phi_leg + HALF_PI)


def shortening(p: WalkParameters, phi_short: float, v_fwd: float, v_strafe: float) -> float:
    """Eq. 4: gamma_short = -(c_short + |(v_fwd, v_strafe)|)(cos phi_short + 1) on [-pi, pi), else 0."""
    if -math.pi <= phi_short < math.pi:
        return -(p.short_constant + math.sqrt(v_fwd * v_fwd + v_strafe * v_strafe)) * (
            math.cos(phi_short) + 1.0
        )
    return 0.0


def swing_yaw_clock(p: WalkParameters, phi_leg: float) -> float:
    """Eq. 5: phi_swing^y = (pi/2) / (2 p_swing - pi) x (2 p_swing + phi_leg), the argument wrapped."""
    return HALF_PI / (2.0 * p.swing_phase - math.pi) * wrap(2.0 * p.swing_phase + phi_leg)


def swing_clock(p: WalkParameters, phi_leg: float) -> float:
    """Eq. 6: phi_swing = c_swing x (phi_leg + pi/2 + p_swing), the argument wrapped (interpretation 2)."""
    return p.swing_speed * wrap(phi_leg + HALF_PI + p.swing_phase)


def swing_yaw(phi_swing_y: float, lid: int, v_turn: float) -> float:
    """Eq. 7: theta_swing^y = |v_turn| x lid x cos(phi_swing^y - (sign(v_turn) + lid) pi/4)."""
    if v_turn == 0.0:
        return 0.0
    sign = 1.0 if v_turn > 0.0 else -1.0
    return abs(v_turn) * lid * math.cos(phi_swing_y - (sign + lid) * QUARTER_PI)


def swing_slope(p: WalkParameters) -> float:
    """Eq. 9 with c_swing (interpretation 4): b = -2 / (2 pi c_swing - pi)."""
    return -2.0 / (TWO_PI * p.swing_speed - math.pi)


def swing(phi_swing: float, b: float) -> float:
    """Eq. 8: sine across [-pi/2, pi/2), a linear return of slope b outside (third branch: interp. 3)."""
    if -HALF_PI <= phi_swing < HALF_PI:
        return math.sin(phi_swing)
    if phi_swing >= HALF_PI:
        return b * (phi_swing - HALF_PI) + 1.0
    return b * (phi_swing + HALF_PI) - 1.0


def load_clock(p: WalkParameters, phi_leg: float) -> float:
    """Eq. 12: phi_load = 2 pi / p_load x phi_leg + pi (active for phi_leg in [-p_load, 0))."""
    return TWO_PI / p.load_phase * phi_leg + math.pi


def loading(p: WalkParameters, phi_load: float, v_fwd: float) -> float:
    """Eq. 13 (interpretation 6): gamma_load = -(c_load + 0.5 (1 - cos|v_fwd|))(cos phi_load + 1), else 0."""
    if -math.pi <= phi_load < math.pi:
        return -(p.load_constant + 0.5 * (1.0 - math.cos(abs(v_fwd)))) * (math.cos(phi_load) + 1.0)
    return 0.0


@dataclass(frozen=True)
class LegFeatures:
    """Eqs. 14-17 for one leg: leg angle (roll, pitch, yaw) and leg extension gamma."""

    roll: float
    pitch: float
    yaw: float
    extension: float


def leg_features(
    p: WalkParameters, phi_leg: float, lid: int, v_fwd: float, v_strafe: float, v_turn: float
) -> LegFeatures:
    """Eqs. 1-17 for one leg at leg phase ``phi_leg``."""
    theta_shift = shift(phi_leg, lid, shift_amplitude(p, v_fwd, v_strafe, v_turn))
    gamma_short = shortening(p, short_clock(p, phi_leg), v_fwd, v_strafe)
    theta_swing = swing(swing_clock(p, phi_leg), swing_slope(p))
    theta_yaw = swing_yaw(swing_yaw_clock(p, phi_leg), lid, v_turn)
    gamma_load = loading(p, load_clock(p, phi_leg), v_fwd)
    # Eqs. 10-11 with the speed components exchanged (interpretation 5), then Eqs. 14-17.
    return LegFeatures(
        roll=-v_strafe * theta_swing + theta_shift,
        pitch=v_fwd * theta_swing,
        yaw=theta_yaw,
        extension=gamma_short + gamma_load,
    )


def coupled_hip_yaw_pitch(p: WalkParameters, phi_trunk: float, v_turn: float) -> float:
    """The one HipYawPitch motor angle q (interpretation 8): lid x theta_swing^y of the turn-side leg."""
    if v_turn == 0.0:
        return 0.0
    lid = LEFT if v_turn > 0.0 else RIGHT
    return lid * swing_yaw(swing_yaw_clock(p, leg_phase(phi_trunk, lid)), lid, v_turn)


def leg_joints(
    p: WalkParameters, roll: float, pitch: float, extension: float, yaw: float
) -> tuple[float, float, float, float, float]:
    """Knee rule and Eqs. 18-19: (HipRoll, HipPitch, KneePitch, AnklePitch, AnkleRoll) in MuJoCo signs.

    ``yaw`` is the yaw this leg really gets from the coupled joint. Unclipped; see ``clip_targets``.
    """
    n = p.n_max + (1.0 - p.n_min) * extension
    n = max(-1.0, min(1.0, n))
    theta_knee = -2.0 * math.acos(n)
    half = -0.5 * theta_knee
    c = math.cos(yaw)
    s = math.sin(yaw)
    # Eq. 18: (hip_r, hip_p) = (roll, pitch) + R(yaw) (0, -theta_knee / 2).
    hip_roll = roll - s * half
    hip_pitch = pitch + c * half
    # Eq. 19: (ankle_r, ankle_p) = (0, -theta_knee / 2) + R(yaw)^-1 (-roll, -pitch).
    ankle_roll = -c * roll - s * pitch
    ankle_pitch = half + s * roll - c * pitch
    # Paper pitch signs -> Aldebaran/MuJoCo pitch signs (module docstring).
    return hip_roll, -hip_pitch, -theta_knee, -ankle_pitch, ankle_roll


def joint_targets(
    p: WalkParameters, phi_trunk: float, v_fwd: float, v_strafe: float, v_turn: float
) -> list[float]:
    """All 11 motor targets (ACTUATOR_NAMES order, unclipped) at central-clock phase ``phi_trunk``."""
    q = coupled_hip_yaw_pitch(p, phi_trunk, v_turn)
    targets = [q]
    for lid in (LEFT, RIGHT):
        f = leg_features(p, leg_phase(phi_trunk, lid), lid, v_fwd, v_strafe, v_turn)
        # Left leg yaw about +z is -q, right +q (LHipYawPitch axis z = -0.707, RHipYawPitch +0.707).
        targets.extend(leg_joints(p, f.roll, f.pitch, f.extension, lid * q))
    return targets


def clip_targets(targets: list[float]) -> list[float]:
    """Clip every target to its joint range (robots.md A.4)."""
    out = []
    for value, (low, high) in zip(targets, JOINT_RANGES, strict=True):
        out.append(max(low, min(high, value)))
    return out


def halt_pose(p: WalkParameters) -> list[float]:
    """The walk's halt pose: every signal zero, legs at the extension n_max, feet flat under the hips."""
    return clip_targets(joint_targets_static(p))


def joint_targets_static(p: WalkParameters) -> list[float]:
    """Targets with all four signals off (gamma = 0, leg angle 0)."""
    targets = [0.0]
    for _lid in (LEFT, RIGHT):
        targets.extend(leg_joints(p, 0.0, 0.0, 0.0, 0.0))
    return targets


class WalkEngine:
    """The motion thread: advances the central clock at the motion rate and emits motor targets.

    ``steps`` is the hot path (100 Hz, every trial, beside physics of about 60 us per motion step): the same
    Eqs. 1-19 as ``joint_targets`` (a test holds the two within 1e-12: the reference factors some terms
    differently), and bit for bit the engine that recorded every stored Nao trial (tests/nao pins its
    outputs, test_nao_fast_paths.py, and the trial's trajectory, test_nao_trajectory_pin.py). One loop of
    plain floats, because in CPython the cost is the interpreter's, not the arithmetic's. So: the
    parameter-only factors are computed once and unpacked into locals once per call; both legs and the 11
    clips are written out (no calls, no inner loops, no intermediate lists); the speed-only amplitudes of
    Eqs. 2, 4 and 13 are computed only when the command changes (the command ramp holds it most of the time);
    the turn-side leg's clock is the leg's own (Eq. 5 reads the same wrapped phase); and ``steps`` takes a
    cognition tick's whole command sequence at once, so that the interpreter runs this code once per tick of
    the behaviour with its caches warm, not once per motion step after the physics has evicted it.
    """

    START_PHASE = -HALF_PI

    def __init__(self, params: WalkParameters, motion_dt: float = 0.01) -> None:
        if params.swing_speed <= 0.5:
            raise ValueError("swing_speed (c_swing, p9) must exceed 1/2 (Eq. 9)")
        if not 0.0 <= params.short_phase < HALF_PI:
            raise ValueError("short_phase (p_short, p5) must lie in [0, pi/2) (Eq. 3)")
        if not 0.0 < params.load_phase <= math.pi:
            raise ValueError("load_phase (p_load, p4) must lie in (0, pi] (Eq. 12)")
        if abs(params.swing_phase) >= HALF_PI:
            raise ValueError("swing_phase (p_swing, p10) must lie in (-pi/2, pi/2) (Eq. 5)")
        self.params = params
        self.motion_dt = motion_dt
        self.phase = self.START_PHASE
        p = params
        #: The parameter-only factors of the equations, computed once (public: ``workers/nao/batched.py``'s
        #: engine reads every world's from its own scalar engine, so both compute the same numbers).
        self.constants = (
            TWO_PI * p.frequency * motion_dt,  # the clock's advance per motion period
            TWO_PI / (math.pi - 2.0 * p.short_phase),  # Eq. 3
            TWO_PI / p.load_phase,  # Eq. 12
            p.swing_speed,  # Eq. 6
            HALF_PI + p.swing_phase,  # Eq. 6
            swing_slope(p),  # Eq. 9
            p.n_max,  # Eq. 17
            1.0 - p.n_min,  # Eq. 17
            HALF_PI / (2.0 * p.swing_phase - math.pi),  # Eq. 5
            2.0 * p.swing_phase,  # Eq. 5
        )
        #: Eq. 2's, 4's and 13's parameters.
        self.gains = (
            p.shift_constant,
            p.shift_forward_gain,
            p.shift_strafe_gain,
            p.shift_turn_gain,
            p.short_constant,
            p.load_constant,
        )
        #: The joint ranges in one flat tuple (low, high of each actuator).
        self.ranges = tuple(bound for pair in JOINT_RANGES for bound in pair)
        #: The command the amplitudes below were computed for (none yet: no command equals the empty tuple).
        self._command: tuple[float, ...] = ()
        #: Eqs. 2, 4, 13: a_shift, the shortening's and the loading's amplitude at ``_command``.
        self._amplitudes = (0.0, 0.0, 0.0)

    def reset(self) -> None:
        self.phase = self.START_PHASE

    def step(self, v_fwd: float, v_strafe: float, v_turn: float) -> list[float]:
        """Advance the central clock by one motion period and return the clipped motor targets."""
        return self.steps(((v_fwd, v_strafe, v_turn),))[0]

    def steps(self, commands: Iterable[tuple[float, float, float]]) -> list[list[float]]:
        """``step`` for each command (v_fwd, v_strafe, v_turn) in turn: one list of clipped targets each."""
        dphi, k_short, k_load, c_swing, swing_offset, b, n_max, n_scale, k_yaw, yaw_offset = self.constants
        (lo0, hi0, lo1, hi1, lo2, hi2, lo3, hi3, lo4, hi4, lo5, hi5,
         lo6, hi6, lo7, hi7, lo8, hi8, lo9, hi9, lo10, hi10) = self.ranges  # fmt: skip
        # the module's functions and constants as locals: the loop's most frequent reads
        sin, cos, acos = _sin, _cos, _acos
        pi, two_pi, half_pi, neg_pi, neg_half_pi = PI, TWO_PI, HALF_PI, -PI, -HALF_PI
        phase = self.phase
        last = self._command
        a_shift, short_amp, load_amp = self._amplitudes
        out = []
        for command in commands:
            v_fwd, v_strafe, v_turn = command
            phase = (phase + dphi + pi) % two_pi - pi
            if command != last:  # 0.0 == -0.0 here, and the amplitudes read only |v|
                c_shift, c_fwd, c_strafe, c_turn, c_short, c_load = self.gains
                a_shift = (
                    c_shift + c_fwd * abs(v_fwd) + c_strafe * abs(v_strafe) + c_turn * abs(v_turn)
                )  # Eq. 2
                short_amp = c_short + math.sqrt(v_fwd * v_fwd + v_strafe * v_strafe)  # Eq. 4
                load_amp = c_load + 0.5 * (1.0 - cos(abs(v_fwd)))  # Eq. 13
                last = command
            phi_l = (phase - half_pi + pi) % two_pi - pi  # the leg clocks
            phi_r = (phase + half_pi + pi) % two_pi - pi
            if v_turn == 0.0:
                q = 0.0
            else:  # Eqs. 5, 7 for the turn-side leg (interpretation 8); its offset (sign + lid) pi/4 is zero.
                arg = (yaw_offset + (phi_l if v_turn > 0.0 else phi_r) + pi) % two_pi - pi
                q = abs(v_turn) * cos(k_yaw * arg)
            # the yaw each leg gets from the coupled joint: -q left, +q right
            if q == 0.0:
                c_l = c_r = 1.0
                s_l = s_r = 0.0
            else:
                c_l, s_l = cos(-q), sin(-q)
                c_r, s_r = cos(q), sin(q)

            # The left leg (lid = -1): Eqs. 1, 3-4, 6, 8, 10-19.
            shift = -a_shift * sin(phi_l)  # Eq. 1
            gamma = 0.0
            phi_short = k_short * ((phi_l + half_pi + pi) % two_pi - pi)  # Eq. 3
            if neg_pi <= phi_short < pi:
                gamma -= short_amp * (cos(phi_short) + 1.0)  # Eq. 4
            phi_load = k_load * phi_l + pi  # Eq. 12
            if neg_pi <= phi_load < pi:
                gamma -= load_amp * (cos(phi_load) + 1.0)  # Eq. 13
            phi_swing = c_swing * ((phi_l + swing_offset + pi) % two_pi - pi)  # Eq. 6
            if neg_half_pi <= phi_swing < half_pi:  # Eq. 8
                swing = sin(phi_swing)
            elif phi_swing >= half_pi:
                swing = b * (phi_swing - half_pi) + 1.0
            else:
                swing = b * (phi_swing + half_pi) - 1.0
            roll = -v_strafe * swing + shift  # Eqs. 10, 14
            pitch = v_fwd * swing  # Eqs. 11, 15
            n = n_max + n_scale * gamma  # knee rule, Eq. 17
            n = -1.0 if n < -1.0 else (1.0 if n > 1.0 else n)
            half = acos(n)  # -theta_knee / 2
            # Eqs. 18-19, then the paper's pitch signs to the Aldebaran/MuJoCo ones.
            t1 = roll - s_l * half
            t2 = -(pitch + c_l * half)
            t3 = 2.0 * half
            t4 = -(half + s_l * roll - c_l * pitch)
            t5 = -c_l * roll - s_l * pitch

            # The right leg (lid = +1), the same.
            shift = a_shift * sin(phi_r)
            gamma = 0.0
            phi_short = k_short * ((phi_r + half_pi + pi) % two_pi - pi)
            if neg_pi <= phi_short < pi:
                gamma -= short_amp * (cos(phi_short) + 1.0)
            phi_load = k_load * phi_r + pi
            if neg_pi <= phi_load < pi:
                gamma -= load_amp * (cos(phi_load) + 1.0)
            phi_swing = c_swing * ((phi_r + swing_offset + pi) % two_pi - pi)
            if neg_half_pi <= phi_swing < half_pi:
                swing = sin(phi_swing)
            elif phi_swing >= half_pi:
                swing = b * (phi_swing - half_pi) + 1.0
            else:
                swing = b * (phi_swing + half_pi) - 1.0
            roll = -v_strafe * swing + shift
            pitch = v_fwd * swing
            n = n_max + n_scale * gamma
            n = -1.0 if n < -1.0 else (1.0 if n > 1.0 else n)
            half = acos(n)
            t6 = roll - s_r * half
            t7 = -(pitch + c_r * half)
            t8 = 2.0 * half
            t9 = -(half + s_r * roll - c_r * pitch)
            t10 = -c_r * roll - s_r * pitch

            # Clipped to the joint ranges (the real joint stops; the base set stays inside without clipping).
            out.append(
                [
                    lo0 if q < lo0 else (hi0 if q > hi0 else q),
                    lo1 if t1 < lo1 else (hi1 if t1 > hi1 else t1),
                    lo2 if t2 < lo2 else (hi2 if t2 > hi2 else t2),
                    lo3 if t3 < lo3 else (hi3 if t3 > hi3 else t3),
                    lo4 if t4 < lo4 else (hi4 if t4 > hi4 else t4),
                    lo5 if t5 < lo5 else (hi5 if t5 > hi5 else t5),
                    lo6 if t6 < lo6 else (hi6 if t6 > hi6 else t6),
                    lo7 if t7 < lo7 else (hi7 if t7 > hi7 else t7),
                    lo8 if t8 < lo8 else (hi8 if t8 > hi8 else t8),
                    lo9 if t9 < lo9 else (hi9 if t9 > hi9 else t9),
                    lo10 if t10 < lo10 else (hi10 if t10 > hi10 else t10),
                ]
            )
        self.phase = phase
        self._command = last
        self._amplitudes = (a_shift, short_amp, load_amp)
        return out
