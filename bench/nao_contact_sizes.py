"""How many contacts and constraint rows the Nao needs per world: the source of ``workers/nao/batched.py``'s
``NCONMAX`` and ``NJMAX``. Prints figures, asserts nothing.

    python -m bench.nao_contact_sizes

MuJoCo Warp sizes its contact pool and constraint rows per simulation before it runs, and drops what does
not fit (the batched rollout reports such a world ``diverged``), so the batch must be sized for the worst
world. Measured here with C MuJoCo, which grows its buffers as needed, after every physics step:

* trials of ``nao.beacon_walk`` (``BeaconTrial.run``'s probe): the base set, a seeded sample around it, and
  a gait that falls (its get-ups included): what walking and falling robots touch before the fall check
  stands them up;
* a robot lying on the floor, held in the halt pose, on its back, front and either side, for 3 s: what a
  fallen robot touches if nothing stands it up (the batched rollout parks finished worlds standing, but a
  world that falls mid-step lies for that step).

Printed: the largest ``ncon`` and ``nefc`` of each case, and MuJoCo Warp's default ``njmax`` for the model
(``mujoco_warp.make_data``'s, when MuJoCo Warp is installed) to compare with.
"""

from __future__ import annotations

import math
import random
from typing import Any

import mujoco

from workers.nao.constants import PARAMETERS
from workers.nao.task import BEACON_WALK

BASE = {p.name: p.base for p in PARAMETERS}
#: The falling gait of the tests (short steps lifted high with little shift).
FALLING = dict(BASE, frequency=1.0, short_constant=0.25, shift_constant=0.06)
LYING_S = 3.0


class Peak:
    """``BeaconTrial.run``'s per-physics-step probe: the largest contact and constraint counts seen."""

    walking = False

    def __init__(self) -> None:
        self.ncon = 0
        self.nefc = 0

    def __call__(self, m: mujoco.MjModel, d: mujoco.MjData) -> None:
        self.ncon = max(self.ncon, d.ncon)
        self.nefc = max(self.nefc, d.nefc)


def trial_peak(params: dict[str, float], seed: int, time_limit: float) -> tuple[Peak, float]:
    trial = BEACON_WALK.trial(params, seed, {"time_limit_s": time_limit}, {})
    peak = Peak()
    result = trial.run(None, probe=peak)
    return peak, result.metrics["falls"]


def lying_peak(roll: float, pitch: float) -> Peak:
    """The robot placed in the halt pose, turned by ``roll`` and ``pitch`` and dropped from just above the
    floor, then held there for ``LYING_S``."""
    trial = BEACON_WALK.trial(BASE, 0, {}, {})
    m, d = trial.model, trial.data
    trial.place(0.0, 0.0, 0.0)
    cr, sr, cp, sp = math.cos(roll / 2), math.sin(roll / 2), math.cos(pitch / 2), math.sin(pitch / 2)
    d.qpos[3:7] = (cr * cp, sr * cp, cr * sp, -sr * sp)
    d.qpos[2] = 0.15
    peak = Peak()
    for _ in range(round(LYING_S / m.opt.timestep)):
        mujoco.mj_step(m, d)
        peak(m, d)
    return peak


def warp_default_njmax(model: mujoco.MjModel) -> Any:
    try:
        import mujoco_warp as mjw
    except ImportError:
        return "MuJoCo Warp not installed"
    from workers import warp_backend as wb

    wb.modules()
    return mjw.make_data(model).njmax


def main() -> None:
    rng = random.Random(7)
    sets = [("base set", BASE), ("falling gait", FALLING)]
    for k in range(6):
        moved = {
            p.name: min(p.high, max(p.low, p.base + rng.uniform(-0.2, 0.2) * (p.high - p.low)))
            for p in PARAMETERS
        }
        sets.append((f"sample {k}", moved))
    print("walking and falling trials (20 s each):")
    for label, params in sets:
        peak, falls = trial_peak(params, 1, 20.0)
        print(f"  {label:12s} falls {falls:3.0f}  max ncon {peak.ncon:3d}  max nefc {peak.nefc:3d}")
    print(f"lying on the floor in the halt pose ({LYING_S:g} s):")
    for label, roll, pitch in (
        ("back", 0.0, -math.pi / 2),
        ("front", 0.0, math.pi / 2),
        ("left side", math.pi / 2, 0.0),
        ("right side", -math.pi / 2, 0.0),
    ):
        peak = lying_peak(roll, pitch)
        print(f"  {label:12s} max ncon {peak.ncon:3d}  max nefc {peak.nefc:3d}")
    model = BEACON_WALK.trial(BASE, 0, {}, {}).model
    print(f"MuJoCo Warp's default njmax for this model: {warp_default_njmax(model)}")


if __name__ == "__main__":
    main()
