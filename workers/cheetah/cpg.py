"""The Hopf CPG of seed report 001 (Eqs. 1-5, after Righetti & Ijspeert) and its servo mapping (section 6.3).

Four modified Hopf oscillators, one per leg in the order LF, RF, LH, RH, are coupled through one matrix per
gait (section 6.2, Fig. 5). Oscillator i follows

    dx_i/dt = alpha (mu - r_i^2) x_i - omega_i y_i                          (Eq. 4)
    dy_i/dt = beta  (mu - r_i^2) y_i + omega_i x_i + sum_j k_ij y_j         (Eq. 5)
    omega_i = omega_stance / (exp(-b y_i) + 1) + omega_swing / (exp(b y_i) + 1)   (Eq. 3)

so the limit cycle has radius sqrt(mu); the half-cycle with y > 0 runs at omega_stance and the half with
y < 0 at omega_swing. (The report prints the coupling sum of Eq. 5 as ``k_ij y_i``; the network of its
reference [3] couples through the other oscillators, ``y_j``, which is what is implemented.)

The network has no sensory feedback in the report's open-loop experiments, so its whole trajectory is
integrated up front (forward Euler at the physics time step, or a fraction of it) with scalar
arithmetic: a numpy call per oscillator per step would cost more than the physics (platform notes).

Phase convention of the mapping (section 6.3): the hip follows ``-x`` and the knee rule calls ``dx > 0`` the
stance (the leg moving backwards on the ground). Since dx/dt ~ -omega y on the limit cycle, the stance of the
mapped leg is the y < 0 half-cycle, whose frequency Eq. 3 names omega_swing. We keep the report's names and
formulas exactly, so that its tables' parameter values mean what they meant in its experiments; the leg's
ground-contact half-cycle therefore lasts about pi / omega_swing and its forward swing pi / omega_stance.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

#: Coupling matrices K = [k_ij], leg order LF, RF, LH, RH (Righetti & Ijspeert's networks, seed 001 Fig. 5;
#: values as in the data sheet, section D.2). +1 pulls a pair into phase, -1 into anti-phase.
COUPLING: dict[str, tuple[tuple[float, ...], ...]] = {
    "trot": ((0, -1, -1, 1), (-1, 0, 1, -1), (-1, 1, 0, -1), (1, -1, -1, 0)),
    "pace": ((0, -1, 1, -1), (-1, 0, -1, 1), (1, -1, 0, -1), (-1, 1, -1, 0)),
    "bound": ((0, 1, -1, -1), (1, 0, -1, -1), (-1, -1, 0, 1), (-1, -1, 1, 0)),
    "walk": ((0, -1, 1, -1), (-1, 0, -1, 1), (-1, 1, 0, -1), (1, -1, -1, 0)),
}
GAITS: tuple[str, ...] = tuple(COUPLING)

#: The coupling's strength c (k_ij = c x the matrices above). The report does not print it. At c = 1 the trot
#: network keeps oscillating down to omega 1.5 rad/s and the walk's lags drift up to 0.09 cycle off
#: 0.75 / 0.25 at Table-2 walk points; the report's trot "does not converge to limit cycles" below omega 4-5
#: (section 7.4). The trot stops oscillating (omega_swing = omega_stance) at omega <= 3 for c = 2, <= 3.5 for
#: 2.5, <= 4.5 for 3, <= 5 for 3.5: c = 3 is the strength that puts the onset between 4.5 and 5, and it holds
#: every gait's steady lags within 0.001 cycle of ``PHASE_LAGS`` at every Table-1 end point and Table-2 grid
#: point (tests).
COUPLING_STRENGTH = 3.0

#: Expected steady-state phase of each leg relative to LF, as a fraction of the cycle (data sheet D.2). The
#: walk is a lateral-sequence walk: LH, LF, RH, RF, a quarter cycle apart.
PHASE_LAGS: dict[str, tuple[float, ...]] = {
    "trot": (0.0, 0.5, 0.5, 0.0),
    "pace": (0.0, 0.5, 0.0, 0.5),
    "bound": (0.0, 0.0, 0.5, 0.5),
    "walk": (0.0, 0.5, 0.75, 0.25),
}

#: A fixed, asymmetric start (x_i, y_i): no gait's symmetric subspace contains it, and trials stay a pure
#: function of their parameters. The report excludes this transient by 5 s of settling (section 7.1).
INITIAL_STATE: tuple[tuple[float, float], ...] = ((0.31, 0.12), (-0.22, 0.27), (0.18, -0.35), (-0.09, -0.14))

#: Section 6.3 / 7.1: knee compressions (m) and the forelimb hip amplitude factor.
MIN_RETRACT = -0.004
MAX_RETRACT = -0.012
FORELIMB_FACTOR = 1.2
#: Which Eq. 3 frequency governs the mapped leg's ground contact; see ``servo_commands``.
STANCE_FREQUENCIES: tuple[str, ...] = ("omega_swing", "omega_stance")


@dataclass(frozen=True)
class HopfNetwork:
    """Parameters of Eqs. 3-5. alpha, beta, mu and b are not given in the report; the values are those of
    the public reimplementations listed in the data sheet (section D.1): alpha = beta = 100, mu = 1,
    b = 100."""

    gait: str
    omega_swing: float
    omega_stance: float
    alpha: float = 100.0
    beta: float = 100.0
    mu: float = 1.0
    b: float = 100.0
    #: The strength c of the coupling: k_ij = c times the entries of ``COUPLING`` (see ``COUPLING_STRENGTH``).
    strength: float = COUPLING_STRENGTH

    def __post_init__(self) -> None:
        if self.gait not in COUPLING:
            raise ValueError(f"unknown gait {self.gait!r}; expected one of {', '.join(GAITS)}")
        if self.mu <= 0 or self.alpha <= 0 or self.beta <= 0:
            raise ValueError("alpha, beta and mu must be positive")
        if not self.strength > 0:
            raise ValueError("the coupling strength must be positive")

    @property
    def coupling(self) -> np.ndarray:
        return self.strength * np.array(COUPLING[self.gait], dtype=float)

    def derivatives(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Eqs. 3-5 for arrays of shape (..., 4); vectorised over samples (not used in the integrator)."""
        r2 = x * x + y * y
        by = np.clip(self.b * y, -700.0, 700.0)
        omega = self.omega_stance / (np.exp(-by) + 1.0) + self.omega_swing / (np.exp(by) + 1.0)
        dx = self.alpha * (self.mu - r2) * x - omega * y
        dy = self.beta * (self.mu - r2) * y + omega * x + y @ self.coupling.T
        return dx, dy


def integrate(
    network: HopfNetwork,
    n_steps: int,
    dt: float,
    initial: tuple[tuple[float, float], ...] = INITIAL_STATE,
    substeps: int = 1,
) -> tuple[np.ndarray, np.ndarray]:
    """Integrate Eqs. 3-5 for ``n_steps`` of ``dt`` by forward Euler with ``substeps`` sub-steps per step.

    Returns x and y of shape (n_steps + 1, 4): row k is the state at time k * dt, row 0 the initial state.
    Scalar, unrolled code on purpose: it runs once per trial and must cost little beside the physics (about
    4 us per step, an eighth of a physics step). At dt = 1 ms its period differs from a fine Runge-Kutta
    solution by well under 1 % (mostly from the sharp omega switch of Eq. 3); ``substeps`` buys accuracy.
    The sigmoid of Eq. 3 is written as 1 / (exp(-b y) + 1) = (1 + tanh(b y / 2)) / 2, which cannot overflow.
    """
    if n_steps < 0 or dt <= 0 or substeps < 1:
        raise ValueError("need n_steps >= 0, dt > 0, substeps >= 1")
    h = dt / substeps
    mu = network.mu
    ha, hbt, hb = h * network.alpha, h * network.beta, 0.5 * network.b
    # omega = (w_st + w_sw) / 2 + (w_st - w_sw) / 2 * tanh(b y / 2), pre-multiplied by h
    wm = 0.5 * h * (network.omega_stance + network.omega_swing)
    wd = 0.5 * h * (network.omega_stance - network.omega_swing)
    k = [[h * network.strength * float(v) for v in row] for row in COUPLING[network.gait]]
    k01, k02, k03 = k[0][1], k[0][2], k[0][3]
    k10, k12, k13 = k[1][0], k[1][2], k[1][3]
    k20, k21, k23 = k[2][0], k[2][1], k[2][3]
    k30, k31, k32 = k[3][0], k[3][1], k[3][2]
    tanh = math.tanh
    x0, y0, x1, y1, x2, y2, x3, y3 = (float(v) for pair in initial for v in pair)
    rows: list[tuple[float, ...]] = [(x0, y0, x1, y1, x2, y2, x3, y3)]
    append = rows.append
    for _ in range(n_steps):
        for _ in range(substeps):
            g0 = mu - x0 * x0 - y0 * y0
            g1 = mu - x1 * x1 - y1 * y1
            g2 = mu - x2 * x2 - y2 * y2
            g3 = mu - x3 * x3 - y3 * y3
            w0 = wm + wd * tanh(hb * y0)
            w1 = wm + wd * tanh(hb * y1)
            w2 = wm + wd * tanh(hb * y2)
            w3 = wm + wd * tanh(hb * y3)
            x0, y0, x1, y1, x2, y2, x3, y3 = (
                x0 + ha * g0 * x0 - w0 * y0,
                y0 + hbt * g0 * y0 + w0 * x0 + k01 * y1 + k02 * y2 + k03 * y3,
                x1 + ha * g1 * x1 - w1 * y1,
                y1 + hbt * g1 * y1 + w1 * x1 + k10 * y0 + k12 * y2 + k13 * y3,
                x2 + ha * g2 * x2 - w2 * y2,
                y2 + hbt * g2 * y2 + w2 * x2 + k20 * y0 + k21 * y1 + k23 * y3,
                x3 + ha * g3 * x3 - w3 * y3,
                y3 + hbt * g3 * y3 + w3 * x3 + k30 * y0 + k31 * y1 + k32 * y2,
            )
        append((x0, y0, x1, y1, x2, y2, x3, y3))
    out = np.array(rows)
    if not np.isfinite(out).all():
        raise FloatingPointError("the Hopf network diverged; reduce dt or raise substeps")
    return out[:, 0::2].copy(), out[:, 1::2].copy()


@functools.lru_cache(maxsize=64)
def trajectory(
    network: HopfNetwork, n_steps: int, dt: float, substeps: int = 1
) -> tuple[np.ndarray, np.ndarray]:
    """``integrate`` from the fixed initial state, cached per process: in a sweep, many configurations share
    (gait, omega_swing, omega_stance) and differ only in amplitude and offsets. The arrays are read-only."""
    x, y = integrate(network, n_steps, dt, substeps=substeps)
    x.setflags(write=False)
    y.setflags(write=False)
    return x, y


def hip_commands(x: np.ndarray, amplitude: float, offset_fore: float, offset_hind: float) -> np.ndarray:
    """Section 6.3 hip rule: ``-x * [1.2 if forelimb] * amplitude + offset`` (rad), x normalised to
    amplitude 1.

    ``x`` has shape (n, 4) in leg order LF, RF, LH, RH.
    """
    factor = np.array([FORELIMB_FACTOR, FORELIMB_FACTOR, 1.0, 1.0])
    offset = np.array([offset_fore, offset_fore, offset_hind, offset_hind])
    return -x * factor * amplitude + offset


def knee_commands(
    x: np.ndarray, dx: np.ndarray, min_retract: float = MIN_RETRACT, max_retract: float = MAX_RETRACT
) -> np.ndarray:
    """Section 6.3 knee rule: the commanded spring compression (m) from x (amplitude 1) and dx/dt.

    (1) dx > 0 and x > 0.8: max_retract - end of stance, lift the leg before take-off
    (2) dx > 0:             min_retract - stance, the leg stretched while moving backwards
    (3) dx < 0, x < -0.9:   min_retract - 0.1 (1 - |x|) - touch-down, extending the leg
    (4) otherwise:          max_retract - swing, the leg fully retracted
    """
    return np.where(
        dx > 0,
        np.where(x > 0.8, max_retract, min_retract),
        np.where((dx < 0) & (x < -0.9), min_retract - 0.1 * (1.0 - np.abs(x)), max_retract),
    )


def servo_commands(
    network: HopfNetwork,
    x: np.ndarray,
    y: np.ndarray,
    *,
    amplitude: float,
    offset_fore: float,
    offset_hind: float,
    min_retract: float = MIN_RETRACT,
    max_retract: float = MAX_RETRACT,
    stance_frequency: str = "omega_swing",
) -> tuple[np.ndarray, np.ndarray]:
    """Hip angles (rad) and knee compressions (m), each (n, 4), from a CPG trajectory (section 6.3).

    The rules assume an oscillation of amplitude 1, so x and dx/dt are divided by sqrt(mu).
    ``stance_frequency="omega_swing"`` applies section 6.3 as printed, whose stance (dx > 0) falls in the
    y < 0 half-cycle that Eq. 3 runs at omega_swing. ``"omega_stance"`` mirrors the mapping (x -> -x) so that
    the leg is on the ground during the y > 0 half-cycle, the one Eq. 3 names stance.
    """
    xn, knee = _normalised_and_knee(network, x, y, min_retract, max_retract, stance_frequency)
    return hip_commands(xn, amplitude, offset_fore, offset_hind), knee


def _normalised_and_knee(
    network: HopfNetwork,
    x: np.ndarray,
    y: np.ndarray,
    min_retract: float,
    max_retract: float,
    stance_frequency: str,
) -> tuple[np.ndarray, np.ndarray]:
    """The part of ``servo_commands`` that the hip amplitude and offsets leave alone: x normalised (and
    mirrored) for the hip rule, and the knee commands."""
    if stance_frequency not in STANCE_FREQUENCIES:
        raise ValueError(f"stance_frequency must be one of {', '.join(STANCE_FREQUENCIES)}")
    dx, _ = network.derivatives(np.asarray(x), np.asarray(y))
    scale = (1.0 if stance_frequency == "omega_swing" else -1.0) / math.sqrt(network.mu)
    xn = np.asarray(x) * scale
    return xn, knee_commands(xn, dx * scale, min_retract, max_retract)


@functools.lru_cache(maxsize=32)
def actuated_commands(
    network: HopfNetwork,
    n_settle: int,
    n_total: int,
    dt: float,
    substeps: int,
    min_retract: float,
    max_retract: float,
    stance_frequency: str,
) -> tuple[np.ndarray, np.ndarray]:
    """``servo_commands``' amplitude-free part for the actuated rows ``n_settle:n_total`` of ``trajectory``:
    (x normalised for ``hip_commands``, the knee commands), cached per process beside the trajectory. A
    sweep's configurations that share (gait, omega_swing, omega_stance) and the options differ only in the
    hip rule's amplitude and offsets, which is all that is left to compute per trial; the values are those
    ``servo_commands`` computes from the same rows, bit for bit. The arrays are read-only."""
    x, y = trajectory(network, n_total, dt, substeps)
    xn, knee = _normalised_and_knee(
        network, x[n_settle:n_total], y[n_settle:n_total], min_retract, max_retract, stance_frequency
    )
    xn.setflags(write=False)
    knee.setflags(write=False)
    return xn, knee


def cache_clear() -> None:
    """Forget the cached CPG trajectories and their commands (a cold trial integrates the CPG again)."""
    trajectory.cache_clear()
    actuated_commands.cache_clear()
