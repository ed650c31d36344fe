"""One servo law for every robot: the position control of the seeds' simulator
(shared/reference/robots.md F.1).

Webots drives a position-controlled joint by a velocity command ``Vc = P (target - q)`` (``controlP``, default
10 /s), clipped to +-``maxVelocity``, which the physics engine's joint motor reaches with at most
``maxTorque``. There is no back-EMF: the speed limit is hard and the torque limit is a cap.

In a MuJoCo model such a joint (or tendon) has a ``position`` actuator with

* ``kv = K``, the stiffness of the velocity loop in N m s/rad. ODE's motor is a constraint that reaches ``Vc``
  within one step; here ``K`` is at most ``M / dt`` (``M`` the joint-space inertia the actuator drives,
  ``dof_M0`` with its armature; ``ServoBank.overshooting`` checks it): while the force is below the cap MuJoCo
  integrates ``K`` implicitly, but a capped force is applied explicitly, and only below that bound can a
  capped step not overshoot the command (a stiffer loop rings between the caps). The price of a finite loop is
  a static yield of ``load / (K P)``, which the constraint motor does not have;
* ``kp = K P``, so that ``P = kp / kv`` is read back from the compiled model;
* ``forcerange = +-maxTorque``;
* ``user = "maxVelocity"`` (rad/s, or m/s on a tendon): the one number MuJoCo has no field for.

Its force is ``clip(K (P (u - q) - qdot), +-maxTorque)``, evaluated in C at every physics step. With the
setpoint ``u`` equal to the target this is the Webots law exactly, as long as ``|P (target - q)| <=
maxVelocity`` (the linear regime). Beyond it the setpoint is moved so that ``P (u - q)`` is the clipped
command:

* closed loop (``ServoBank.setpoints``): from the measured ``q`` at each control tick,
  ``u = q + clip(target - q, +-maxVelocity / P)``; exact at the tick and in the linear regime everywhere;
  within a saturated tick the command decays by ``P`` times the distance moved (at most 6 % at 100 Hz);
* open loop (``ServoBank.open_loop_setpoints``): for a whole control sequence in advance, so that the physics
  can run in C through ``mujoco.rollout``: the same rule applied to the joint's ideal trajectory ``r``
  (``r' = clip(P (target - r), +-maxVelocity)``, the joint of the law with enough torque). Exact in the linear
  regime and while the joint keeps up with ``r``; where the torque cap holds the joint back during a
  saturated stretch the command exceeds ``maxVelocity`` by ``P (r - q)``.

``ServoBank.reference_setpoints`` is the closed-loop rule meant to be applied at every physics step: the law
itself, for the tests and benchmarks that hold the fast forms against it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np


@dataclass(frozen=True)
class ServoBank:
    """The servo limits of a compiled model's servo actuators, in actuator order."""

    actuators: tuple[int, ...]
    #: P, 1/s.
    gain: tuple[float, ...]
    #: maxVelocity, rad/s (m/s for a tendon).
    max_velocity: tuple[float, ...]
    #: maxTorque, N m (N for a tendon): the larger magnitude of the force range.
    max_torque: tuple[float, ...]
    #: K, N m s/rad: the velocity loop's stiffness.
    velocity_gain: tuple[float, ...]

    @classmethod
    def from_model(cls, model: mujoco.MjModel, actuators: tuple[int, ...] | None = None) -> ServoBank:
        """Read the servos from the model; every actuator given (default: all) must be one."""
        ids = tuple(range(model.nu)) if actuators is None else tuple(actuators)
        gains, speeds, torques, stiffness = [], [], [], []
        for i in ids:
            name = model.actuator(i).name or f"#{i}"
            kp = float(model.actuator_gainprm[i, 0])
            bias_q, bias_v = float(model.actuator_biasprm[i, 1]), float(model.actuator_biasprm[i, 2])
            if model.nuser_actuator < 1 or not model.actuator_user[i, 0] > 0:
                raise ValueError(f"actuator {name}: no maxVelocity (user attribute) for the servo law")
            if not (kp > 0 and bias_q == -kp and bias_v < 0):
                raise ValueError(f"actuator {name}: not a position servo with kp > 0 and kv > 0")
            if not model.actuator_forcelimited[i]:
                raise ValueError(f"actuator {name}: the servo law needs a forcerange (maxTorque)")
            gains.append(kp / -bias_v)
            stiffness.append(-bias_v)
            speeds.append(float(model.actuator_user[i, 0]))
            torques.append(float(np.max(np.abs(model.actuator_forcerange[i]))))
        return cls(ids, tuple(gains), tuple(speeds), tuple(torques), tuple(stiffness))

    def overshooting(self, model: mujoco.MjModel) -> tuple[str, ...]:
        """Names of the joint servos whose velocity loop is stiffer than the inertia over the time step
        allows."""
        names = []
        for i, k in zip(self.actuators, self.velocity_gain, strict=True):
            if model.actuator_trntype[i] != mujoco.mjtTrn.mjTRN_JOINT:
                continue
            dof = model.jnt_dofadr[model.actuator_trnid[i, 0]]
            if k * model.opt.timestep > model.dof_M0[dof] * (1 + 1e-9):
                names.append(model.actuator(i).name)
        return tuple(names)

    @property
    def bands(self) -> tuple[float, ...]:
        """maxVelocity / P: the setpoint error beyond which the velocity command saturates."""
        return tuple(v / p for v, p in zip(self.max_velocity, self.gain, strict=True))

    def setpoints(self, targets: np.ndarray, positions: np.ndarray) -> np.ndarray:
        """Closed loop: the setpoints that make ``P (u - q)`` the law's clipped command, for measured
        ``q``."""
        band = np.asarray(self.bands)
        return positions + np.clip(targets - positions, -band, band)

    #: The law applied at every physics step is the closed-loop rule with that step's state.
    reference_setpoints = setpoints

    def open_loop_setpoints(
        self, targets: np.ndarray, dt: float, start: np.ndarray, *, out: np.ndarray | None = None
    ) -> np.ndarray:
        """Open loop: setpoints for a (steps x actuators) target sequence applied every ``dt`` seconds.

        ``start`` holds the actuators' positions (lengths) when the sequence begins. Returns an array of the
        same shape (``out`` if given: it may be ``targets`` itself, shaped in place); a column whose target
        never leaves the linear regime of the ideal joint is its targets. Equal, bit for bit, to
        ``reference_open_loop_setpoints`` (the rule stepped in plain floats over every step), but the scalar
        rule runs only from the first step where a target may leave its servo's band to where it is back in
        it: one numpy linear trajectory of every column together (``linear_trajectory``) tells where the band
        may be left, and after each saturated stretch the same trajectory, corrected for the scalar rule's
        exact position by the decaying term of the linear law, tells whether it is left again (for a 25 s
        Cheetah trial a few dozen scalar steps of 10,000 per servo).
        """
        targets = np.asarray(targets, dtype=float)
        if out is None:
            out = targets.copy()
        elif out is not targets:
            out[...] = targets
        if targets.shape[0] == 0:
            return out
        rates = [p * dt for p in self.gain]
        linear = [col for col, rate in enumerate(rates) if 0.0 < rate < 1.0]
        for col in sorted(set(range(len(rates))) - set(linear)):  # no decaying linear law: the plain rule
            out[:, col] = _rate_limited(
                targets[:, col], dt, self.gain[col], self.max_velocity[col], float(start[col])
            )
        if not linear:
            return out
        # the band's edge less the margin within which the numpy trajectory's verdict "linear" is trusted; a
        # NaN deviation counts as leaving it (``not <=``)
        limit = np.array([self.bands[col] * (1.0 - MARGIN) for col in linear])
        columns = targets if len(linear) == targets.shape[1] else targets[:, linear]
        ideal = linear_trajectory(
            columns, np.array([rates[col] for col in linear]), np.asarray(start)[linear]
        )
        deviation = columns - ideal
        # flat indices (row * columns + column) of the steps that may leave the band: one pass, no reduction
        # along the steps (numpy's per-column reductions of a narrow array cost several times more)
        flagged = np.flatnonzero(~(np.abs(deviation) <= limit[None, :]))
        which = flagged % len(linear)
        for i in np.unique(which).tolist():
            col = linear[i]
            p, vmax = self.gain[col], self.max_velocity[col]
            leaves = flagged[which == i] // len(linear)
            _column(out[:, col], ideal[:, i], deviation[:, i], leaves, dt, p, vmax, float(start[col]))
        return out

    def reference_open_loop_setpoints(self, targets: np.ndarray, dt: float, start: np.ndarray) -> np.ndarray:
        """``open_loop_setpoints`` the plain way: the rule stepped over every step of every column."""
        targets = np.asarray(targets, dtype=float)
        out = targets.copy()
        for col, (p, vmax) in enumerate(zip(self.gain, self.max_velocity, strict=True)):
            out[:, col] = _rate_limited(targets[:, col], dt, p, vmax, float(start[col]))
        return out


def _rate_limited(
    targets: np.ndarray, dt: float, gain: float, vmax: float, r: float, *, check: bool = True
) -> np.ndarray:
    """The setpoints of one servo along its ideal trajectory r, r' = clip(P (target - r), +-vmax).

    Scalar floats on purpose: a Python loop over floats is several times faster than numpy on one element.
    ``check=False`` skips the test for a sequence that stays in the band.
    """
    band = vmax / gain
    if check:
        low, high = float(np.min(targets)), float(np.max(targets))
        if high - low <= band and low <= r <= high:
            # The ideal joint starts between the targets' extremes and they span less than the band: a
            # first-order lag stays between them, so |target - r| <= band throughout and the setpoints are the
            # targets.
            return targets
    a = gain * dt
    step = vmax * dt
    out = targets.tolist()
    for k, t in enumerate(out):
        e = t - r
        if e > band:
            out[k] = r + band
            r += step
        elif e < -band:
            out[k] = r - band
            r -= step
        else:
            r += a * e
    return np.asarray(out)


#: Steps per block of the linear recursion at most, and the largest c^-block within a block: c^-j scales the
#: targets up before the cumulative sum and c^j back down after it, so a trajectory value's rounding error is
#: at most about (steps per block) ulps of the targets' magnitude: at c = 0.98 (P dt = 0.02) a block is 343
#: steps, an error below 1e-13 of r, four orders below ``MARGIN`` (blocks of 128 steps, c^-128 = 13, gave
#: the same bound with 2.7 times as many Python iterations of the carry).
BLOCK = 4096
GROWTH = 1024.0


def linear_trajectory(targets: np.ndarray, a: np.ndarray, start: np.ndarray) -> np.ndarray:
    """r_k (before step k) of r_(k+1) = (1 - a) r_k + a target_k, per column; ``targets`` is (steps x
    columns), every a in (0, 1).

    Within a block, r_(k0+j) = c^j (r_k0 + sum_(i<j) a target_(k0+i) c^-(i+1)) with c = 1 - a: one cumulative
    sum; across blocks a scalar carry (the block keeps c^-block <= GROWTH)."""
    n, m = targets.shape
    c = 1.0 - np.asarray(a, dtype=float)
    block = int(max(1, min(BLOCK, math.floor(math.log(GROWTH) / -math.log(float(np.min(c)))))))
    blocks = -(-n // block)
    padded = np.zeros((blocks * block, m))
    padded[:n] = targets
    t = padded.reshape(blocks, block, m)
    j = np.arange(block + 1)[:, None]
    grow = c[None, :] ** -(j[1:])  # c^-(i+1), (block, columns)
    grow *= np.asarray(a, dtype=float)[None, :]
    sums = np.empty((blocks, block + 1, m))
    sums[:, 0] = 0.0
    np.multiply(t, grow[None], out=t)
    np.cumsum(t, axis=1, out=sums[:, 1:])
    shrink = c[None, :] ** j  # c^j, j = 0..block
    starts = np.empty((blocks, m))
    r = np.asarray(start, dtype=float).copy()
    last, ends = shrink[block], sums[:, block]
    for b in range(blocks):
        starts[b] = r
        r = last * (r + ends[b])
    sums = sums[:, :block]
    sums += starts[:, None, :]
    sums *= shrink[None, :block]
    return sums.reshape(blocks * block, m)[:n]


#: Saturated stretches of one servo after which the scalar rule runs to the end without further checks.
SCALAR_AFTER = 16
#: Relative margin inside the band within which the numpy trajectory's verdict "linear" is trusted: the two
#: summation orders differ by about 1e-16 of r, so no decision of the scalar rule can differ beyond it.
MARGIN = 1e-9
#: The correction of the numpy trajectory for the scalar rule's position after a stretch is followed until it
#: is below this fraction of the margin: beyond it the uncorrected verdict holds (the band minus the margin
#: plus this remainder is still inside the band).
NEGLIGIBLE = 1e-2
#: Steps read from numpy into floats at a time within a saturated stretch (most stretches are a few dozen).
STRETCH_READ = 64


def _column(
    out: np.ndarray,
    ideal: np.ndarray,
    deviation: np.ndarray,
    leaves: np.ndarray,
    dt: float,
    gain: float,
    vmax: float,
    r: float,
) -> None:
    """One servo's setpoints along its ideal trajectory r, r' = clip(P (target - r), +-vmax), from r = start,
    written into ``out`` (its targets on entry).

    ``ideal`` is ``linear_trajectory`` of the targets from the start, ``deviation`` the targets less it and
    ``leaves`` the steps where it may be outside the band (ascending). The scalar rule is ``_rate_limited``'s,
    operation for operation, and it runs without a gap from the first step: r is always its exact value.
    numpy only answers, from the scalar rule's current r at step k, whether any later step leaves the band:
    the linear law from r is the numpy trajectory plus (r - ideal_k) c^j (c = 1 - P dt), a correction
    followed until it is negligible against the margin; beyond that the precomputed ``leaves`` answer. Where
    no later step leaves it, the rest of the setpoints are the targets."""
    band, a, step = vmax / gain, gain * dt, vmax * dt
    c = 1.0 - a
    limit = band * (1.0 - MARGIN)
    negligible = band * MARGIN * NEGLIGIBLE
    n = out.shape[0]
    powers: np.ndarray = np.ones(0)  # c^j, j = 0, 1, ..., as far as a correction has been followed
    k, stretches = 0, 0
    while k < n:
        if stretches < SCALAR_AFTER:
            delta = r - float(ideal[k])  # 0 at the start: the trajectory's first row is the start itself
            window = 0
            if abs(delta) > negligible:
                window = min(n - k, math.ceil(math.log(negligible / abs(delta)) / math.log(c)) + 1)
            if window > powers.size:
                powers = c ** np.arange(window)
            corrected = deviation[k : k + window] - delta * powers[:window]
            near = np.flatnonzero(~(np.abs(corrected) <= limit))
            if near.size:
                stop = k + int(near[0])
            else:
                later = int(np.searchsorted(leaves, k + window))
                if later == leaves.size:
                    return  # no later step leaves the band: the setpoints from k on are the targets
                stop = int(leaves[later])
            stretches += 1
            # the scalar rule up to that step (linear there), then through the stretch outside the band
            for value in out[k:stop].tolist():
                r += a * (value - r)
            k = stop
            while k < n:
                values = out[k : k + STRETCH_READ].tolist()
                for value in values:
                    e = value - r
                    if e > band:
                        out[k] = r + band
                        r += step
                    elif e < -band:
                        out[k] = r - band
                        r -= step
                    else:
                        r += a * e
                        k += 1
                        break
                    k += 1
                else:
                    continue
                break
        else:
            out[k:] = _rate_limited(out[k:], dt, gain, vmax, r, check=False)
            return


def tick_setpoints(targets: list[float], positions: list[float], bands: list[float]) -> list[float]:
    """``ServoBank.setpoints`` in plain floats, for one control tick of a dozen servos (a third of numpy's
    cost there): the target itself in the linear regime, else ``q +- maxVelocity / P``."""
    return [
        q + band if target - q > band else (q - band if q - target > band else target)
        for target, q, band in zip(targets, positions, bands, strict=True)
    ]
