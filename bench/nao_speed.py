"""One 60 s simulated nao.beacon_walk trial against the same physics replayed through ``mujoco.rollout``.

The trial (base set, seed 0, ``end_on_arrival = false``: it arrives, stops, switches, turns and walks back)
runs once recording the ``ctrl`` it writes at every 10 ms motion tick (the servo setpoints, workers/servo.py).
The replay starts from the same initial state (the trial's placement, rebuilt the same way) and steps the same
compiled model through the recorded controls, each held for its tick's physics steps, in one
``mujoco.rollout.rollout`` call: the same physics with no Python in the loop. Prints the time of each and
their ratio (target <= 1.05, issue 17: what the walk engine, the behaviour, the servo setpoints, the
supervisor checks and the health checks add to the physics), and whether the replay ended in the trial's state
bit for bit (it must: the base set does not fall, so no supervisor reset interrupts the controls).

Both are timed in CPU time of the process (``time.process_time``) and in wall time: on a shared machine the
CPU time leaves out the time the process waited for a core, so its ratio is the steadier one; the fastest of
the interleaved repeats is reported for each, and every repeat's ratio beside it.

A bare loop with constant controls is cheaper per step than a walking robot (fewer contacts, no solver
work for a moving foot) and is not the limit; it is not used.

    python -m bench.nao_speed [--repeats 3]     (from the repository root, or with the package installed)
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco
import numpy as np
from mujoco import rollout

from workers.nao.constants import BEACONS, PARAMETERS
from workers.nao.rollout import BeaconTrial
from workers.nao.task import BEACON_WALK
from workers.nao.walk import WalkParameters

SIM_SECONDS = 60.0


def new_trial(model: mujoco.MjModel, options: dict, world: dict) -> BeaconTrial:
    params = WalkParameters.from_mapping({p.name: p.base for p in PARAMETERS})
    return BeaconTrial(model, params, seed=0, options=options, world=world)


def timed_trial(
    model: mujoco.MjModel, options: dict, world: dict
) -> tuple[tuple[float, float], float, list, np.ndarray]:
    """A trial run twice: once recording its controls (untimed: the copies are the benchmark's, not the
    trial's), once timed as a campaign runs it ((CPU, wall) seconds); both end in the same state (checked)."""
    recording = new_trial(model, options, world)
    record: list[np.ndarray] = []
    recording.run(deadline=None, record=record)
    trial = new_trial(model, options, world)
    start, start_wall = time.process_time(), time.perf_counter()
    result = trial.run(deadline=None)
    wall = (time.process_time() - start, time.perf_counter() - start_wall)
    if not np.array_equal(recording.data.qpos, trial.data.qpos):
        raise SystemExit("the recording run and the timed run differ: the trial is not deterministic")
    if result.metrics["falls"]:
        raise SystemExit("the base set fell: its controls cannot be replayed without the supervisor's resets")
    state = np.empty(mujoco.mj_stateSize(model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(model, trial.data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    return wall, result.sim_seconds, record, state


def timed_replay(
    model: mujoco.MjModel, options: dict, world: dict, record: list[np.ndarray]
) -> tuple[tuple[float, float], np.ndarray]:
    """The recorded controls stepped through mujoco.rollout from the trial's initial state: ((CPU, wall)
    seconds, end state)."""
    trial = new_trial(model, options, world)
    trial.place(BEACONS[0][0] + 1.0, BEACONS[0][1], trial.start_yaw)
    spec = mujoco.mjtState.mjSTATE_FULLPHYSICS
    initial = np.empty(mujoco.mj_stateSize(model, spec))
    mujoco.mj_getState(model, trial.data, initial, spec)
    controls = np.repeat(np.asarray(record), trial.substeps, axis=0)[None]
    data = mujoco.MjData(model)
    start, start_wall = time.process_time(), time.perf_counter()
    states, _ = rollout.rollout(
        model, data, initial[None], controls, initial_warmstart=np.zeros((1, model.nv))
    )
    return (time.process_time() - start, time.perf_counter() - start_wall), states[0, -1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args()
    options = BEACON_WALK.resolve_options({"time_limit_s": SIM_SECONDS, "end_on_arrival": False})
    world = BEACON_WALK.resolve_world({})
    model = BEACON_WALK.model(world)
    trials: list[tuple[float, float]] = []
    replays: list[tuple[float, float]] = []
    sims = []
    identical = True
    for _ in range(args.repeats):
        times, sim, record, end = timed_trial(model, options, world)
        trials.append(times)
        sims.append(sim)
        replay, replay_end = timed_replay(model, options, world, record)
        replays.append(replay)
        identical = identical and bool(np.array_equal(end, replay_end))
    sim = statistics.median(sims)
    steps = sim / model.opt.timestep
    print(f"nao.beacon_walk, base set, {sim:.1f} s simulated (fastest of {args.repeats} interleaved repeats)")
    # The fastest of interleaved repeats: on a shared machine other load only ever adds time.
    for clock, label in ((0, "CPU time"), (1, "wall time")):
        trial = min(t[clock] for t in trials)
        replay = min(r[clock] for r in replays)
        print(f"  {label}:")
        print(f"    trial   {trial:6.3f} s   x{sim / trial:6.1f} real time")
        rate = f"{steps / replay:,.0f} steps/s"
        print(f"    replay  {replay:6.3f} s   x{sim / replay:6.1f} real time   ({rate})")
        print(f"    ratio trial / replay = {trial / replay:.3f}  (target <= 1.05)")
        ratios = sorted(t[clock] / r[clock] for t, r in zip(trials, replays, strict=True))
        print(f"    per-repeat ratios: {', '.join(f'{r:.3f}' for r in ratios)}")
    print(f"  replay ends in the trial's state bit for bit: {identical}")


if __name__ == "__main__":
    main()
