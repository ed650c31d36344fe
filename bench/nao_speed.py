"""One 60 s simulated nao.beacon_walk trial against a bare ``mj_step`` loop on the same model.

Prints the wall time of each, their ratio (target <= 1.25) and the real-time factors, on one core. The bare
loop steps the same compiled model for the same simulated time with constant controls (the halt pose) in one
``mj_step(model, data, nstep)`` call, the strictest baseline; replaying the trial's own controls costs the
same within noise (checked by hand), so the ratio is what the walk engine, the behaviour, the supervisor and the health checks add to the physics.

    python -m bench.nao_speed [--repeats 3]     (from the repository root, or with the package installed)
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco

from workers.nao.task import BEACON_WALK, PARAMETERS, BeaconTrial
from workers.nao.walk import WalkParameters

SIM_SECONDS = 60.0


def timed_trial(model: mujoco.MjModel, options: dict, world: dict) -> tuple[float, float]:
    params = WalkParameters.from_mapping({p.name: p.base for p in PARAMETERS})
    trial = BeaconTrial(model, params, seed=0, options=options, world=world)
    start = time.perf_counter()
    result = trial.run(deadline=None)
    return time.perf_counter() - start, result.sim_seconds


def timed_bare_loop(model: mujoco.MjModel, sim_seconds: float) -> float:
    data = mujoco.MjData(model)
    params = WalkParameters.from_mapping({p.name: p.base for p in PARAMETERS})
    trial = BeaconTrial(model, params, seed=0, options=BEACON_WALK.resolve_options({}), world={})
    trial.data = data
    trial.place(0.0, 0.0, 0.0)
    steps = round(sim_seconds / model.opt.timestep)
    start = time.perf_counter()
    mujoco.mj_step(model, data, steps)  # the whole run in C: the strictest baseline
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    # The base set arrives in about 20 s: keep the behaviour running (stop, switch, turn, walk back) to 60 s.
    options = BEACON_WALK.resolve_options({"time_limit_s": SIM_SECONDS, "end_on_arrival": False})
    world = BEACON_WALK.resolve_world({})
    model = BEACON_WALK.model(world)
    trial_walls, bare_walls, sims = [], [], []
    for _ in range(args.repeats):
        wall, sim = timed_trial(model, options, world)
        trial_walls.append(wall)
        sims.append(sim)
        bare_walls.append(timed_bare_loop(model, sim))
    # The fastest of interleaved repeats: on a shared machine other load only ever adds time.
    trial = min(trial_walls)
    bare = min(bare_walls)
    sim = statistics.median(sims)
    print(f"nao.beacon_walk, base set, {sim:.1f} s simulated (fastest of {args.repeats} interleaved repeats)")
    print(f"  trial     {trial:6.3f} s wall   x{sim / trial:6.1f} real time")
    print(
        f"  bare loop {bare:6.3f} s wall   x{sim / bare:6.1f} real time   ({sim / model.opt.timestep / bare:,.0f} steps/s)"
    )
    print(f"  ratio trial / bare = {trial / bare:.3f}  (target <= 1.25)")
    ratios = sorted(t / b for t, b in zip(trial_walls, bare_walls, strict=True))
    print(f"  per-repeat ratios: {', '.join(f'{r:.3f}' for r in ratios)}")


if __name__ == "__main__":
    main()
