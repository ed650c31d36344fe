"""The batched executor on MuJoCo Warp, in one go: determinism, agreement with the CPU, a Table-2 sweep.

    python -m bench.warp_gpu                      # on the first GPU (else Warp's CPU device), full size
    python -m bench.warp_gpu --device cpu --smoke # a few short trials on Warp's CPU device (minutes)
    python -m bench.warp_gpu --out result.json    # the figures as JSON as well

Written to be run once on a machine with a GPU, with a timeout that leaves room to run it again; every
section prints as it finishes and a failing section does not stop the next one. The sections:

1. **Determinism** on the device: a batch of Table-2 configurations run twice, and its first half alone,
   must give the same outcomes bit for bit (what kill -9 and resume rely on: a world's trajectory depends
   on its own spec only).
2. **Agreement**: ``--sample`` configurations of the Table-2 trot grid (seeded), each run on the CPU (C
   MuJoCo, ``run_trial``) and batched: the largest and mean per-configuration fitness difference, Spearman's
   rank correlation, and the share of the sample at or above each Table-3 speed on each side.
3. **Split**: one batch of ``--batch`` worlds, the host's part (every control sequence, in worker processes
   on a machine with cores to spare) timed apart from the device's (the rollout and its records).
4. **Sweep**: the Table-2 trot sweep (``campaigns.d/cheetah_t2_trot.toml``, 1,024 configurations x 25 s)
   through the campaign runner on the warp executor, ``--batch`` worlds per batch (one generation per
   batch), into a fresh SQLite store: wall time and simulated steps per second. Against the CPU: by default
   ``--cpu-sample`` of the configurations run inline on one core (per-trial time, extrapolated to the sweep
   on 2 cores, labelled as such); ``--cpu-baseline ray`` runs the whole sweep through Ray with
   ``--cpu-workers`` workers instead (about 2.5 minutes on 2 cores).
5. **Nao**: one batch of ``--nao-worlds`` worlds (default 4,096; the issue's size) of ``--nao-time-limit``
   seconds each (a seeded sample of Table-1 sets around the base set, ``bench.nao_warp_agreement``'s), its
   wall and physics steps per second; its first ``--nao-check`` worlds run again alone (the same outcomes bit
   for bit: determinism) and on the CPU (``run_trial``: per-trial time, extrapolated to 2 cores, and the
   fitness differences).

Timings on a shared machine vary: compare ratios taken in the same run.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import json
import os
import random
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
TABLE2_FILE = ROOT / "campaigns.d" / "cheetah_t2_trot.toml"
#: The Table-2 trot grid (campaigns.d/cheetah_t2_trot.toml): 4 values per parameter, 1,024 points.
GRID = {
    "omega_swing": (6.0, 9.0),
    "omega_stance": (4.0, 7.0),
    "amplitude": (0.7, 1.0),
    "offset_fore": (-0.2, 0.4),
    "offset_hind": (-0.4, 0.2),
}
WORLD = {"spring_fore": 2100.0, "spring_hind": 3500.0, "foot_friction": -1.0}


def grid_points() -> list[dict[str, float]]:
    axes = [[lo + (hi - lo) * i / 3 for i in range(4)] for lo, hi in GRID.values()]
    return [dict(zip(GRID, values, strict=True)) for values in itertools.product(*axes)]


def specs_of(points: list[dict[str, float]], options: dict[str, Any]) -> list[Any]:
    from workers.contract import TrialSpec

    return [
        TrialSpec(trial_id=i + 1, task="cheetah.run", params=p, seed=0, options=options, world=WORLD)
        for i, p in enumerate(points)
    ]


def section(name: str, results: dict[str, Any], body: Callable[[], dict[str, Any]]) -> None:
    print(f"\n== {name}", flush=True)
    start = time.perf_counter()
    try:
        figures = body()
    except Exception as exc:  # noqa: BLE001 - one failing section must not cost the others
        traceback.print_exc()
        figures = {"error": f"{type(exc).__name__}: {exc}"}
    figures["section_wall_s"] = round(time.perf_counter() - start, 2)
    results[name] = figures
    for key, value in figures.items():
        print(f"  {key}: {value}", flush=True)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--device", default="auto", help="auto (a GPU if there is one), cpu, cuda, cuda:N")
    parser.add_argument("--smoke", action="store_true", help="short trials and small batches (CPU device)")
    parser.add_argument("--sample", type=int, default=128, help="configurations compared with the CPU")
    parser.add_argument("--batch", type=int, default=1024, help="worlds per batch in the sweep")
    parser.add_argument("--cpu-baseline", choices=("sample", "ray", "none"), default="sample")
    parser.add_argument("--cpu-sample", type=int, default=32, help="configurations timed inline on the CPU")
    parser.add_argument("--cpu-workers", type=int, default=2)
    parser.add_argument("--no-graphs", action="store_true", help="launch steps one by one, no CUDA graph")
    parser.add_argument(
        "--nondeterministic", action="store_true", help="CUDA without DeterminismType.ALL (its cost, only)"
    )
    parser.add_argument("--nao-worlds", type=int, default=4096, help="Nao worlds in one batch")
    parser.add_argument("--nao-time-limit", type=float, default=10.0, help="each Nao trial's time_limit_s")
    parser.add_argument("--nao-check", type=int, default=16, help="Nao worlds re-run alone and on the CPU")
    parser.add_argument("--skip", default="", help="comma-separated sections to skip: determinism,...")
    parser.add_argument("--out", type=Path, help="write the figures to this JSON file too")
    args = parser.parse_args(argv)

    from workers import warp_backend as wb

    t0 = time.perf_counter()
    wb.CUDA_DETERMINISM = not args.nondeterministic
    device = wb.resolve_device(args.device)
    results: dict[str, Any] = {
        "device": device,
        "versions": wb.versions(),
        "argv": sys.argv[1:] if argv is None else argv,
        "cpus": os.cpu_count(),
        "load": os.getloadavg(),
    }
    print(f"device {device}, {results['versions']}, {os.cpu_count()} CPUs, load {os.getloadavg()}")
    options = {"gait": "trot", "settle_s": 5.0, "actuate_s": 20.0}
    points = grid_points()
    if args.smoke:
        options = {"gait": "trot", "settle_s": 0.2, "actuate_s": 0.6}
        args.sample, args.batch, args.cpu_sample = (
            min(args.sample, 6),
            min(args.batch, 4),
            min(args.cpu_sample, 4),
        )
        points = random.Random(3).sample(points, 8)
        args.nao_worlds, args.nao_time_limit, args.nao_check = min(args.nao_worlds, 6), 0.5, 3
    skip = set(filter(None, args.skip.split(",")))
    graphs = not args.no_graphs

    def first_batch() -> dict[str, Any]:
        # compiles (or loads from the cache) every kernel of the model on the device
        start = time.perf_counter()
        wb.evaluate(
            specs_of(points[:2], {**options, "settle_s": 0.01, "actuate_s": 0.02}), device, graphs=graphs
        )
        return {"first_batch_s (kernel compile or cache load)": round(time.perf_counter() - start, 2)}

    section("warm-up", results, first_batch)

    if "determinism" not in skip:

        def determinism() -> dict[str, Any]:
            n = 4 if args.smoke else 64
            sample = specs_of(random.Random(1).sample(points, min(n, len(points))), options)
            one = wb.evaluate(sample, device, graphs=graphs)
            two = wb.evaluate(sample, device, graphs=graphs)
            half = wb.evaluate(sample[: len(sample) // 2], device, graphs=graphs)

            def same(a: Any, b: Any) -> bool:
                return dataclasses.replace(a, wall_seconds=0.0) == dataclasses.replace(b, wall_seconds=0.0)

            return {
                "worlds": len(sample),
                "run_to_run_identical": all(same(a, b) for a, b in zip(one, two, strict=True)),
                "half_batch_identical": all(same(a, b) for a, b in zip(one, half, strict=False)),
            }

        section("determinism", results, determinism)

    if "agreement" not in skip:

        def agreement() -> dict[str, Any]:
            from workers.cheetah.batched import agreement as compare
            from workers.cheetah.constants import TABLE3_THRESHOLDS
            from workers.tasks import run_trial

            sample = specs_of(random.Random(2).sample(points, min(args.sample, len(points))), options)
            start = time.perf_counter()
            cpu = [run_trial(s) for s in sample]
            cpu_s = time.perf_counter() - start
            start = time.perf_counter()
            batched = wb.evaluate(sample, device, graphs=graphs)
            batched_s = time.perf_counter() - start
            a = compare(cpu, batched, TABLE3_THRESHOLDS)
            worst = max(
                range(len(sample)),
                key=lambda i: abs((cpu[i].fitness or 0.0) - (batched[i].fitness or 0.0)),
            )
            return {
                "configurations": a.n,
                "max_abs_diff_m_per_s": a.max_abs_diff,
                "mean_abs_diff_m_per_s": a.mean_abs_diff,
                "rank_correlation": a.rank_correlation,
                "table3_shares (threshold, cpu, batched)": [list(s) for s in a.shares],
                "status_mismatches": a.status_mismatches,
                "worst": {
                    "params": sample[worst].params,
                    "cpu": cpu[worst].fitness,
                    "batched": batched[worst].fitness,
                },
                "cpu_inline_s": round(cpu_s, 2),
                "batched_s": round(batched_s, 2),
            }

        section("agreement", results, agreement)

    if "split" not in skip:

        def split() -> dict[str, Any]:
            """One batch of the sweep's size, its host part (control sequences) and device part apart."""
            import numpy as np

            from workers.cheetah import batched
            from workers.cheetah.model import CheetahWorld, load_model
            from workers.cheetah.task import RUN

            chosen = (points * (args.batch // len(points) + 1))[: args.batch]
            opts = RUN.resolve_options(options)
            model = load_model(CheetahWorld(**RUN.resolve_world(WORLD)))
            start = time.perf_counter()
            sequences = batched.control_sequences(WORLD, opts, chosen, model)
            controls_s = time.perf_counter() - start
            stacked = np.stack([q for q in sequences if not isinstance(q, str)])
            start = time.perf_counter()
            recording = wb.open_loop(model, stacked, device=device, record_from=0, columns=6, graphs=graphs)
            rollout_s = time.perf_counter() - start
            steps = stacked.shape[0] * stacked.shape[1]
            return {
                "worlds": stacked.shape[0],
                "control_workers": batched.control_workers(len(chosen)),
                "controls_s (host)": round(controls_s, 2),
                "rollout_s (device, records included)": round(rollout_s, 2),
                "rollout_steps_per_s": round(steps / rollout_s),
                "overflow_bits (any world; mujoco_warp.OverflowType)": int(
                    np.bitwise_or.reduce(recording.overflow)
                ),
            }

        section("split", results, split)

    if "sweep" not in skip:

        def sweep() -> dict[str, Any]:
            return _sweep(args, device, options, points, graphs)

        section("sweep", results, sweep)

    if "nao" not in skip:

        def nao() -> dict[str, Any]:
            return _nao(args, device)

        section("nao", results, nao)
    results["total_s"] = round(time.perf_counter() - t0, 1)
    print(f"\ntotal {results['total_s']} s")
    if args.out is not None:
        args.out.write_text(json.dumps(results, indent=2, default=str))
    return 0


def _sweep(
    args: argparse.Namespace,
    device: str,
    options: dict[str, Any],
    points: list[dict[str, float]],
    graphs: bool,
) -> dict[str, Any]:
    """The Table-2 sweep through the campaign runner on the warp executor (and the CPU baseline)."""
    from campaign import spec as spec_module
    from campaign.executors.warp_executor import WarpExecutor
    from campaign.loop import CampaignRunner
    from campaign.store.engine import open_store
    from workers.tasks import run_trial

    text = TABLE2_FILE.read_text().replace("batch = 256", f"batch = {args.batch}")
    text = text.replace('executor = "ray"', 'executor = "warp"')
    if args.smoke:
        text = text.replace("settle_s = 5.0", f"settle_s = {options['settle_s']}")
        text = text.replace("actuate_s = 20.0", f"actuate_s = {options['actuate_s']}")
        text = _smoke_grid(text)
    figures: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as tmp:
        spec = spec_module.loads(text, "cheetah_t2_trot_warp.toml")
        store = open_store(f"sqlite:///{tmp}/sweep.db")
        executor = WarpExecutor(device=device, batch_size=args.batch, graphs=graphs)
        start = time.perf_counter()
        result = CampaignRunner(store, spec, executor).run()
        wall = time.perf_counter() - start
        store.dispose()
        trials = executor.trials
        steps = round((options["settle_s"] + options["actuate_s"]) / 0.002)
        figures.update(
            {
                "configurations": trials,
                "batches": executor.batches,
                "worlds_per_batch": args.batch,
                "wall_s": round(wall, 2),
                "simulated_steps_per_s": round(trials * steps / wall),
                "stop_reason": result.stop_reason,
            }
        )
    if args.cpu_baseline == "sample":
        sample = specs_of(random.Random(4).sample(points, min(args.cpu_sample, len(points))), options)
        start = time.perf_counter()
        for s in sample:
            run_trial(s)
        per_trial = (time.perf_counter() - start) / len(sample)
        cpu_sweep = per_trial * figures["configurations"] / 2
        figures.update(
            {
                "cpu_per_trial_s (inline, one core)": round(per_trial, 5),
                "cpu_sweep_s (extrapolated: 2 cores at 1 trial/core, no Ray overhead)": round(cpu_sweep, 3),
                "speedup_vs_2_cpu_cores (extrapolated)": round(cpu_sweep / figures["wall_s"], 4),
            }
        )
    elif args.cpu_baseline == "ray":
        from campaign.executors.ray_executor import RayExecutor

        ray_text = text.replace('executor = "warp"', 'executor = "ray"')
        with tempfile.TemporaryDirectory() as tmp:
            spec = spec_module.loads(ray_text, "cheetah_t2_trot_ray.toml")
            store = open_store(f"sqlite:///{tmp}/sweep.db")
            with RayExecutor(workers=args.cpu_workers) as ray_executor:
                start = time.perf_counter()
                CampaignRunner(store, spec, ray_executor).run()
                ray_wall = time.perf_counter() - start
            store.dispose()
        figures.update(
            {
                f"cpu_sweep_s (ray, {args.cpu_workers} workers)": round(ray_wall, 1),
                "speedup_vs_ray": round(ray_wall / figures["wall_s"], 2),
            }
        )
    return figures


def _nao(args: argparse.Namespace, device: str) -> dict[str, Any]:
    """One batch of Nao worlds: its wall and steps per second; its first worlds alone and on the CPU."""
    from bench.nao_warp_agreement import device_time, sample, score, steps
    from bench.nao_warp_agreement import specs_of as nao_specs
    from workers import warp_backend as wb
    from workers.tasks import run_trial

    options = {"time_limit_s": args.nao_time_limit}
    points = sample(min(args.nao_worlds, 256), 0.15, 20261215)
    specs = nao_specs([points[i % len(points)] for i in range(args.nao_worlds)], options)
    start = time.perf_counter()
    wb.evaluate(nao_specs(points[:1], {"time_limit_s": 0.05}), device)
    warm = time.perf_counter() - start
    start = time.perf_counter()
    with device_time() as on_device:
        batch = wb.evaluate(specs, device)
    wall = time.perf_counter() - start
    check = specs[: args.nao_check]
    alone = wb.evaluate(check, device)
    start = time.perf_counter()
    cpu = [run_trial(s) for s in check]
    per_trial = (time.perf_counter() - start) / len(check)
    cpu_batch = per_trial * len(specs) / 2
    diffs = [abs(score(w) - score(c)) for w, c in zip(batch, cpu, strict=False)]
    return {
        "worlds": len(specs),
        "time_limit_s": args.nao_time_limit,
        "warm_up_s (kernels compiled or loaded)": round(warm, 2),
        "batch_wall_s": round(wall, 2),
        "physics_steps_per_s": round(steps(batch) / wall),
        "host_controller_share (outside ClosedLoop.step)": round((wall - on_device[0]) / wall, 3),
        "statuses": dict(sorted({o.status: sum(b.status == o.status for b in batch) for o in batch}.items())),
        "alone_equals_batch (bit for bit)": all(
            dataclasses.replace(a, wall_seconds=0.0) == dataclasses.replace(b, wall_seconds=0.0)
            for a, b in zip(alone, batch, strict=False)
        ),
        "cpu_per_trial_s (run_trial, one core)": round(per_trial, 4),
        "cpu_batch_s (extrapolated: 2 cores)": round(cpu_batch, 2),
        "speedup_vs_2_cpu_cores (extrapolated)": round(cpu_batch / wall, 2),
        "max_abs_fitness_diff_vs_cpu": max(diffs),
    }


def _smoke_grid(text: str) -> str:
    """The smoke run's grid: two values of three parameters, one of the other two (8 configurations)."""
    lines = []
    for line in text.splitlines():
        if line.startswith("values = {"):
            line = (
                "values = { omega_swing = { low = 6.0, high = 9.0, count = 2 }, "
                "omega_stance = { low = 4.0, high = 7.0, count = 2 }, amplitude = { low = 0.7, high = 1.0, "
                "count = 2 }, offset_fore = [0.0], offset_hind = [0.0] }"
            )
        lines.append(line)
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.exit(main())
