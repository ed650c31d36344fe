"""One 25 s ``cheetah.run`` trial against a bare ``mj_step`` loop on the same model (target <= 1.25x).

    python bench/cheetah_speed.py [--gait pace] [--repeats 5]

Baselines, same model, same 25 s of simulated time:
  loop   a plain Python loop of ``mj_step`` that replays the trial's own control sequence (same contacts),
  stand  ``mj_step(model, data, nstep=n)`` with the robot standing (no Python per step, fewer contacts).
The trial is timed cold (its CPG trajectory integrated, as for the first configuration of a
(gait, omega_swing, omega_stance)) and warm (trajectory cached, as for the other configurations of a sweep).
Medians of ``--repeats`` runs; the machine is noisy, so compare the ratios, not the seconds.
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco

from workers.cheetah import cpg
from workers.cheetah.model import CheetahWorld, load_model
from workers.cheetah.task import BASE_PARAMETERS, RUN


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--gait", default="pace", choices=cpg.GAITS)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    world = CheetahWorld()
    model = load_model(world)
    params = dict(BASE_PARAMETERS[args.gait])
    options = {"gait": args.gait}
    controls, _ = RUN._controls(model, params, RUN.resolve_options(options))
    n = controls.shape[0]

    def loop() -> float:
        data = mujoco.MjData(model)
        start = time.perf_counter()
        for row in controls:
            data.ctrl[:] = row
            mujoco.mj_step(model, data)
        return time.perf_counter() - start

    def stand() -> float:
        data = mujoco.MjData(model)
        start = time.perf_counter()
        mujoco.mj_step(model, data, nstep=n)
        return time.perf_counter() - start

    def trial(cold: bool) -> float:
        if cold:
            cpg.trajectory.cache_clear()
        start = time.perf_counter()
        RUN.evaluate(params, seed=0, options=options, world={}, deadline=None)
        return time.perf_counter() - start

    times: dict[str, list[float]] = {"loop": [], "stand": [], "cold": [], "warm": []}
    for _ in range(args.repeats):  # interleaved, so that machine noise hits every variant alike
        times["loop"].append(loop())
        times["stand"].append(stand())
        times["cold"].append(trial(cold=True))
        times["warm"].append(trial(cold=False))
    med = {k: statistics.median(v) for k, v in times.items()}
    sim_s = n * model.opt.timestep
    print(
        f"cheetah.run, gait {args.gait}, {sim_s:.0f} s simulated, dt {model.opt.timestep * 1e3:.0f} ms, {n} steps"
    )
    for key, label in [
        ("loop", "bare mj_step loop (same controls)"),
        ("stand", "bare mj_step(nstep) standing"),
        ("cold", "trial, CPG integrated"),
        ("warm", "trial, CPG cached"),
    ]:
        print(f"  {label:36s} {med[key]:7.3f} s  ({sim_s / med[key]:5.0f}x real time)")
    print(f"ratio cold / loop {med['cold'] / med['loop']:.2f}x, warm / loop {med['warm'] / med['loop']:.2f}x")
    print(
        f"ratio cold / stand {med['cold'] / med['stand']:.2f}x, warm / stand {med['warm'] / med['stand']:.2f}x"
    )


if __name__ == "__main__":
    main()
