"""One 25 s ``cheetah.run`` trial against the same physics replayed (target <= 1.03x warm, issue 17).

    python -m bench.cheetah_speed [--gait pace] [--repeats 9]

Baseline: the trial's own control sequence (the servo law's setpoints, recorded once) stepped through one
``mujoco.rollout`` call from the same initial state on the same model: the same physics in C with nothing
else. The trial (``RUN.evaluate``, Table-2 world) is timed warm (its CPG trajectory and commands cached, as
for every configuration of a sweep but the first of each (gait, omega_swing, omega_stance)) and cold (the
CPG integrated). Its parts are timed too: the section 6.3 targets, the servo law's open-loop setpoints
(``ServoBank.open_loop_setpoints``) and the chunked rollout.

Paired rounds: each round times the replay, the cold and the warm trial back to back (the order alternating
from round to round), in CPU time of the process (``time.process_time``: on a shared machine it leaves out
the time spent waiting for a core) and in wall time. Printed: the median of the rounds' own ratios, the
ratio of the medians and that of the fastest runs. The machine is noisy, so compare the ratios, not the
seconds; on a loaded machine read the CPU-time ones.
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import mujoco
import numpy as np
from mujoco import rollout

from workers.cheetah import cpg
from workers.cheetah.model import CheetahWorld, load_model
from workers.cheetah.rollout import open_loop as _rollout
from workers.cheetah.task import RUN

#: A Table-2 point of each gait (its grid's middle values).
POINTS = {
    "walk": {
        "omega_swing": 7.0,
        "omega_stance": 5.0,
        "amplitude": 0.8,
        "offset_fore": 0.0,
        "offset_hind": -0.2,
    },
    "pace": {
        "omega_swing": 10.0,
        "omega_stance": 16.0,
        "amplitude": 0.8,
        "offset_fore": 0.13,
        "offset_hind": -0.2,
    },
    "trot": {
        "omega_swing": 7.0,
        "omega_stance": 5.0,
        "amplitude": 0.8,
        "offset_fore": 0.0,
        "offset_hind": 0.0,
    },
    "bound": {
        "omega_swing": 23.0,
        "omega_stance": 18.0,
        "amplitude": 0.8,
        "offset_fore": 0.13,
        "offset_hind": -0.2,
    },
}
WORLD = {"spring_fore": 2100.0, "spring_hind": 3500.0, "foot_friction": -1.0}


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--gait", default="pace", choices=cpg.GAITS)
    parser.add_argument("--repeats", type=int, default=9)
    args = parser.parse_args()

    model = load_model(CheetahWorld(WORLD["spring_fore"], WORLD["spring_hind"], WORLD["foot_friction"]))
    params = POINTS[args.gait]
    options = {"gait": args.gait}
    opts = RUN.resolve_options(options)
    controls, _ = RUN._controls(model, params, opts)
    n = controls.shape[0]
    data = mujoco.MjData(model)
    state0 = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, data, state0, mujoco.mjtState.mjSTATE_FULLPHYSICS)

    def timed(run: Callable[[], object]) -> tuple[float, float]:
        cpu, wall = time.process_time(), time.perf_counter()
        run()
        return time.process_time() - cpu, time.perf_counter() - wall

    def replay() -> None:
        rollout.rollout(model, data, state0, controls[None])

    def trial(cold: bool) -> None:
        if cold:
            cpg.cache_clear()
        RUN.evaluate(params, seed=0, options=options, world=WORLD, deadline=None)

    def parts() -> tuple[float, float, float]:
        t0 = time.process_time()
        RUN._targets(model, params, opts)
        t1 = time.process_time()
        RUN._controls(model, params, opts)  # the targets again, then their setpoints
        t2 = time.process_time()
        _rollout(model, controls, None)
        return t1 - t0, (t2 - t1) - (t1 - t0), time.process_time() - t2

    runs: dict[str, Callable[[], None]] = {
        "replay": replay,
        "cold": lambda: trial(cold=True),
        "warm": lambda: trial(cold=False),
    }
    cpu: dict[str, list[float]] = {k: [] for k in (*runs, "targets", "setpoints", "rollout")}
    wall: dict[str, list[float]] = {k: [] for k in runs}
    trial(cold=False)  # the first call compiles and caches the model
    for round_ in range(args.repeats):  # paired rounds, the order alternating, so that noise hits all alike
        for key in list(runs) if round_ % 2 == 0 else list(runs)[::-1]:
            c, w = timed(runs[key])
            cpu[key].append(c)
            wall[key].append(w)
        for key, value in zip(("targets", "setpoints", "rollout"), parts(), strict=True):
            cpu[key].append(value)
    med = {k: statistics.median(v) for k, v in cpu.items()}
    replayed = rollout.rollout(model, data, state0, controls[None])[0][0, -1]
    same = bool(np.array_equal(replayed, RUN._run(params, options, WORLD, None)[2][-1]))
    sim_s = n * model.opt.timestep
    print(f"cheetah.run, gait {args.gait} {params}, Table-2 world, {sim_s:.0f} s simulated, {n} steps")
    for key, label in [
        ("replay", "replay: recorded controls, one rollout"),
        ("cold", "trial, CPG integrated"),
        ("warm", "trial, CPG cached"),
        ("targets", "  part: section 6.3 targets (cached CPG)"),
        ("setpoints", "  part: servo-law setpoints (actuated rows)"),
        ("rollout", "  part: chunked rollout"),
    ]:
        share = med[key] / med["warm"] * 100
        print(f"  {label:42s} {med[key] * 1e3:8.1f} ms CPU ({share:5.1f} % of a warm trial)")
    print(f"  the replay ends in the trial's final state bit for bit: {same}")
    for clock, times in (("CPU", cpu), ("wall", wall)):
        for variant in ("warm", "cold"):
            pairs = [t / r for t, r in zip(times[variant], times["replay"], strict=True)]
            print(
                f"{clock:4s} {variant} / replay: {statistics.median(pairs):.3f}x median of {len(pairs)}"
                f" rounds (rounds {min(pairs):.3f}-{max(pairs):.3f}), "
                f"{statistics.median(times[variant]) / statistics.median(times['replay']):.3f}x of medians, "
                f"{min(times[variant]) / min(times['replay']):.3f}x of fastest"
                + ("  (target <= 1.03)" if variant == "warm" else "")
            )


if __name__ == "__main__":
    main()
