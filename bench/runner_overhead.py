"""What the runner costs beside the trials themselves: prints figures, asserts nothing.

    python -m bench.runner_overhead                 # all three scenarios, 2 workers
    python -m bench.runner_overhead --only trivial  # one of: sleep, trivial, cpu
    python -m bench.runner_overhead --mode campaign --only nao_smoke   # whole campaigns

Scenarios (issue 4, "Measure"):

* ``sleep``: bench.sphere trials that each sleep 50 ms, on 2 workers; wall time against the ideal
  ``trials x 50 ms / workers``. Target <= 1.10x.
* ``trivial``: trials that do next to nothing; the runner's cost per trial, amortised. Target <= 2 ms.
* ``cpu``: a CPU-bound trial (``busy_s``) on 1 and on 2 workers; the speedup. Target >= 1.8x (the machine's
  cores are shared with whatever else runs, so read it as a lower bound).

Each scenario is measured through a *mode*: ``executor`` times ``RayExecutor.run`` alone, with its actors
already up (a campaign pays the actor start once; it is printed separately); ``loop`` (``--mode loop``)
times the same trials as a whole campaign through the coordinator, the SQLite store and the executor.

``campaign`` (``--mode campaign``) is what the two cannot see, because they leave ``ray.init`` out and
their trials sleep: whole campaigns of real, CPU-bound MuJoCo trials (``nao_smoke``, ``cheetah64``,
``table2``), Ray's start included, against ``multiprocessing.Pool`` over the same trials and against their
bare physics replayed (``bench/campaign_overhead.py``, which takes ``--rounds``, ``--ray fresh|kept|both``
and ``--replay-sample``).

The machine is noisy (10-40 % between passes): compare the ratios printed in one run, not absolute times.
"""

from __future__ import annotations

import argparse
import logging
import os
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from campaign.executors.inline import InlineExecutor
from campaign.executors.ray_executor import RayExecutor
from workers.contract import TrialOutcome, TrialSpec


@dataclass(frozen=True)
class Timing:
    wall_s: float
    trials: int
    calls: int
    startup_s: float


#: A mode runs ``specs`` on ``workers`` workers and says how long it took.
Mode = Callable[[list[TrialSpec], int, dict[str, Any]], Timing]


def time_executor(specs: list[TrialSpec], workers: int, executor_options: dict[str, Any]) -> Timing:
    """Time one ``run`` over ``specs``, after a warm-up that brings every actor up."""
    with RayExecutor(workers=workers, **executor_options) as executor:
        start = time.perf_counter()
        deadline = time.monotonic() + 60
        warm_up = [_sphere(-1 - i, {}) for i in range(workers)]
        while len(executor.worker_pids()) < workers and time.monotonic() < deadline:
            _drain(executor.run(warm_up))
        startup = time.perf_counter() - start
        calls_before = executor.stats.calls
        start = time.perf_counter()
        outcomes = _drain(executor.run(specs))
        wall = time.perf_counter() - start
        calls = executor.stats.calls - calls_before
    bad = [o for o in outcomes if o.status != "ok"]
    if len(outcomes) != len(specs) or bad:
        raise SystemExit(f"benchmark trials did not all succeed: {len(outcomes)} outcomes, {bad[:3]}")
    return Timing(wall_s=wall, trials=len(specs), calls=calls, startup_s=startup)


def time_loop(specs: list[TrialSpec], workers: int, executor_options: dict[str, Any]) -> Timing:
    """The same trials as a whole campaign: coordinator, SQLite store and Ray executor together.

    The trials become a ``grid`` over ``x0`` with the specs' task options, 100 points per generation, so
    the figure includes writing every generation, recording every outcome and closing every generation.
    """
    import tempfile
    from pathlib import Path

    from campaign import spec as spec_module
    from campaign.loop import CampaignRunner
    from campaign.store.engine import open_store

    options = "\n".join(f"{k} = {v!r}" for k, v in specs[0].options.items())
    text = f"""
[campaign]
name = "overhead"
[task]
name = "bench.sphere"
dimensions = 2
{options}
[strategy]
kind = "grid"
batch = 100
values = {{ x0 = {{ low = -1.0, high = 1.0, count = {len(specs)} }} }}
fixed = {{ x1 = 0.5 }}
"""
    with (
        tempfile.TemporaryDirectory() as folder,
        RayExecutor(workers=workers, **executor_options) as executor,
    ):
        start = time.perf_counter()
        deadline = time.monotonic() + 60
        warm_up = [_sphere(-1 - i, {}) for i in range(workers)]
        while len(executor.worker_pids()) < workers and time.monotonic() < deadline:
            _drain(executor.run(warm_up))
        startup = time.perf_counter() - start
        store = open_store(f"sqlite:///{Path(folder) / 'overhead.db'}")
        calls_before = executor.stats.calls
        start = time.perf_counter()
        CampaignRunner(store, spec_module.loads(text, "overhead.toml"), executor).run()
        wall = time.perf_counter() - start
        calls = executor.stats.calls - calls_before
        store.dispose()
    return Timing(wall_s=wall, trials=len(specs), calls=calls, startup_s=startup)


MODES: dict[str, Mode] = {"executor": time_executor, "loop": time_loop}


def _drain(items: Any) -> list[TrialOutcome]:
    return [item for item in items if isinstance(item, TrialOutcome)]


def _sphere(trial_id: int, options: dict[str, float]) -> TrialSpec:
    return TrialSpec(trial_id, "bench.sphere", {"x0": 0.5, "x1": -0.5}, seed=trial_id, options=options)


def _specs(n: int, **options: float) -> list[TrialSpec]:
    return [_sphere(i, options) for i in range(n)]


def scenario_sleep(mode: Mode, workers: int, scale: float) -> None:
    n = int(200 * scale)
    delay = 0.05
    ideal = n * delay / workers
    for label, options in (("adaptive batches", {}), ("one trial per call", {"batch_size": 1})):
        t = mode(_specs(n, delay_s=delay), workers, options)
        print(
            f"sleep   {n} x {delay * 1e3:.0f} ms on {workers} workers, {label}: {t.wall_s:.2f} s, "
            f"ideal {ideal:.2f} s, ratio {t.wall_s / ideal:.3f}x (target <= 1.10), {t.calls} calls, "
            f"actor start {t.startup_s:.2f} s"
        )


def scenario_trivial(mode: Mode, workers: int, scale: float) -> None:
    specs = _specs(int(5000 * scale))
    start = time.perf_counter()
    _drain(InlineExecutor().run(specs))
    inline = (time.perf_counter() - start) / len(specs)
    print(f"trivial the trial itself, inline in this process: {inline * 1e3:.3f} ms per trial")
    for label, n, options in (
        ("adaptive batches", int(5000 * scale), {}),
        ("one trial per call", int(500 * scale), {"batch_size": 1}),
    ):
        t = mode(_specs(n), workers, options)
        print(
            f"trivial {n} trials on {workers} workers, {label}: {t.wall_s:.2f} s, "
            f"{t.wall_s / n * 1e3:.3f} ms per trial (target <= 2), {t.calls} calls"
        )


def scenario_cpu(mode: Mode, workers: int, scale: float) -> None:
    n = int(60 * scale)
    busy = 0.05
    one = mode(_specs(n, busy_s=busy), 1, {})
    many = mode(_specs(n, busy_s=busy), workers, {})
    print(
        f"cpu     {n} x {busy * 1e3:.0f} ms busy: 1 worker {one.wall_s:.2f} s, {workers} workers "
        f"{many.wall_s:.2f} s, speedup {one.wall_s / many.wall_s:.2f}x (target >= 1.8; cores: "
        f"{os.cpu_count()}, load average {os.getloadavg()[0]:.1f})"
    )


SCENARIOS = {"sleep": scenario_sleep, "trivial": scenario_trivial, "cpu": scenario_cpu}


def main() -> None:
    from bench import campaign_overhead

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--only",
        choices=sorted([*SCENARIOS, *campaign_overhead.SCENARIOS]),
        action="append",
        help="repeatable",
    )
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--mode", choices=sorted([*MODES, "campaign"]), default="executor")
    parser.add_argument("--scale", type=float, default=1.0, help="multiply the number of trials")
    args, rest = parser.parse_known_args()
    campaign_mode = args.mode == "campaign"
    wrong = [n for n in args.only or () if (n in campaign_overhead.SCENARIOS) != campaign_mode]
    if wrong:
        parser.error(f"--only {wrong[0]} is not a scenario of --mode {args.mode}")
    if campaign_mode:
        only = [f"--only={name}" for name in args.only or ()]
        campaign_overhead.main([*only, f"--workers={args.workers}", *rest])
        return
    if rest:
        parser.error(f"unrecognized arguments: {' '.join(rest)}")

    import ray

    start = time.perf_counter()
    # One instance for every scenario, so that each executor joins it and none pays ray.init.
    ray.init(
        address="local",
        num_cpus=args.workers,
        include_dashboard=False,
        log_to_driver=False,
        logging_level=logging.WARNING,
    )
    print(f"ray.init {time.perf_counter() - start:.2f} s (paid once per campaign, not counted below)")
    session_dir = ray._private.worker._global_node.get_session_dir_path()
    try:
        for name in args.only or list(SCENARIOS):
            SCENARIOS[name](MODES[args.mode], args.workers, args.scale)
    finally:
        ray.shutdown()
        shutil.rmtree(session_dir, ignore_errors=True)  # Ray never deletes its session logs


if __name__ == "__main__":
    main()
