"""The Nao's batched rollout on MuJoCo Warp against its CPU path: fitness agreement and speed on one sample.

    python -m bench.nao_warp_agreement                          # 32 sets x 10 s on Warp's CPU device
    python -m bench.nao_warp_agreement --sets 8 --time-limit 3  # a smaller sample
    python -m bench.nao_warp_agreement --device cuda --sets 256 # on a GPU, one batch of 256 worlds
    python -m bench.nao_warp_agreement --out result.json        # the figures as JSON as well

A fixed seeded sample of Table-1 parameter sets (the base set moved by up to ``--spread`` of each
parameter's range, uniformly, clipped to the bounds: a mix of walkers and fallers, so that the supervisor's
get-up is in the comparison) is evaluated on the CPU path (``workers.tasks.run_trial``, C MuJoCo, one trial
after another) and as one batch on Warp (``workers.warp_backend.evaluate``: ``workers/nao/batched.py``),
each trial with its own seed (start heading, perception noise). Printed: every set's fitness on each side,
their difference, falls and success; the largest and median absolute difference, Spearman's rank
correlation, how many sets agree on success and on the number of falls; each side's wall time and physics
steps per second (the steps each trial took, from its ``sim_seconds``, over the side's wall time), and the
share of the Warp side's wall spent by the host's controller outside ``ClosedLoop.step`` (``device_time``).

Warp's kernels for the Nao model are compiled (or loaded from Warp's kernel cache) by a one-world warm-up
batch first, timed apart, so that the batch's wall is the rollout's. Timings on a shared machine vary:
compare the two sides of one run.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import random
import statistics
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from workers.contract import TrialOutcome, TrialSpec
from workers.nao.constants import PARAMETERS
from workers.tasks import run_trial

TASK = "nao.beacon_walk"
#: The Nao model's physics step (models/nao/nao.xml), for steps per second.
TIMESTEP = 0.002


def sample(sets: int, spread: float, seed: int) -> list[dict[str, float]]:
    """``sets`` parameter sets: the base set first, then the base moved by U(-spread, spread) x range."""
    rng = random.Random(seed)
    out = [{p.name: p.base for p in PARAMETERS}]
    while len(out) < sets:
        out.append(
            {
                p.name: min(p.high, max(p.low, p.base + rng.uniform(-spread, spread) * (p.high - p.low)))
                for p in PARAMETERS
            }
        )
    return out[:sets]


def specs_of(points: list[dict[str, float]], options: dict[str, Any]) -> list[TrialSpec]:
    return [
        TrialSpec(trial_id=i + 1, task=TASK, params=p, seed=i, options=options) for i, p in enumerate(points)
    ]


def score(outcome: TrialOutcome) -> float:
    """A trial's fitness, or the task's failure score (0) if it is not ``ok`` (as aggregation scores it)."""
    return float(outcome.fitness) if outcome.status == "ok" and outcome.fitness is not None else 0.0


def steps(outcomes: list[TrialOutcome]) -> int:
    return sum(round(o.sim_seconds / TIMESTEP) for o in outcomes)


@contextlib.contextmanager
def device_time() -> Iterator[list[float]]:
    """The seconds spent in ``warp_backend.ClosedLoop.step`` meanwhile (the controls to the device, the
    physics, the state back), in ``[0]``: the rest of a batched Nao run's wall is the host's controller
    (walk engine, setpoints, checks, each world's cognition and get-ups), which a GPU does not speed up."""
    from workers import warp_backend as wb

    spent = [0.0]
    original = wb.ClosedLoop.step

    def step(self: Any, ctrl: Any) -> None:
        begin = time.perf_counter()
        try:
            original(self, ctrl)
        finally:
            spent[0] += time.perf_counter() - begin

    wb.ClosedLoop.step = step  # type: ignore[method-assign]
    try:
        yield spent
    finally:
        wb.ClosedLoop.step = original  # type: ignore[method-assign]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--device", default="cpu", help="Warp's device: cpu, cuda, cuda:N, auto")
    parser.add_argument("--sets", type=int, default=32, help="parameter sets in the sample")
    parser.add_argument("--time-limit", type=float, default=10.0, help="each trial's time_limit_s")
    parser.add_argument(
        "--spread", type=float, default=0.15, help="the sample's spread, a share of each range"
    )
    parser.add_argument("--seed", type=int, default=20261215, help="the sample's seed")
    parser.add_argument("--out", type=Path, help="write the figures to this JSON file too")
    args = parser.parse_args(argv)

    from workers import warp_backend as wb

    why = wb.available()
    if why is not None:
        print(why, file=sys.stderr)
        return 2
    device = wb.resolve_device(args.device)
    options = {"time_limit_s": args.time_limit}
    specs = specs_of(sample(args.sets, args.spread, args.seed), options)
    print(f"{len(specs)} sets x {args.time_limit:g} s, device {device}, versions {wb.versions()}", flush=True)

    start = time.perf_counter()
    warm = wb.evaluate(specs_of(sample(1, 0.0, 0), {"time_limit_s": 0.05}), device)
    warm_wall = time.perf_counter() - start
    print(f"warm-up (kernels compiled or loaded): {warm_wall:.1f} s, {warm[0].status}", flush=True)

    start = time.perf_counter()
    cpu = [run_trial(s) for s in specs]
    cpu_wall = time.perf_counter() - start
    print(f"CPU path: {cpu_wall:.1f} s", flush=True)
    start = time.perf_counter()
    with device_time() as on_device:
        warp = wb.evaluate(specs, device)
    warp_wall = time.perf_counter() - start
    print(f"Warp ({device}), one batch of {len(specs)}: {warp_wall:.1f} s", flush=True)

    print(f"\n{'set':>4} {'cpu':>9} {'warp':>9} {'diff':>10} {'falls c/w':>10} {'success c/w':>12}  status")
    rows = []
    for spec, c, w in zip(specs, cpu, warp, strict=True):
        diff = score(w) - score(c)
        falls = (c.metrics.get("falls"), w.metrics.get("falls"))
        print(
            f"{spec.trial_id:>4} {score(c):>9.5f} {score(w):>9.5f} {diff:>+10.2e} "
            f"{falls[0]!s:>4}/{falls[1]!s:<5} {c.success!s:>5}/{w.success!s:<6}  {c.status}/{w.status}"
            + (f" {w.error}" if w.error else "")
        )
        rows.append({"set": spec.trial_id, "cpu": score(c), "warp": score(w), "diff": diff, "falls": falls})
    a = np.array([score(o) for o in cpu])
    b = np.array([score(o) for o in warp])
    diff = np.abs(a - b)
    figures = {
        "device": device,
        "versions": wb.versions(),
        "sets": len(specs),
        "time_limit_s": args.time_limit,
        "max_abs_diff": float(diff.max()),
        "median_abs_diff": float(statistics.median(diff.tolist())),
        "spearman": wb.spearman(a, b),
        "success_agree": sum(c.success == w.success for c, w in zip(cpu, warp, strict=True)),
        "falls_agree": sum(
            c.metrics.get("falls") == w.metrics.get("falls") for c, w in zip(cpu, warp, strict=True)
        ),
        "status_agree": sum(c.status == w.status for c, w in zip(cpu, warp, strict=True)),
        "cpu_wall_s": cpu_wall,
        "warp_wall_s": warp_wall,
        "warp_warmup_s": warm_wall,
        "cpu_steps_per_s": steps(cpu) / cpu_wall,
        "warp_steps_per_s": steps(warp) / warp_wall,
        "warp_host_share": (warp_wall - on_device[0]) / warp_wall,
        "rows": rows,
    }
    print(
        f"\nmax |diff| {figures['max_abs_diff']:.3e}, median |diff| {figures['median_abs_diff']:.3e}, "
        f"Spearman {figures['spearman']:.4f}\n"
        f"success agrees {figures['success_agree']}/{len(specs)}, falls agree {figures['falls_agree']}/"
        f"{len(specs)}, status agrees {figures['status_agree']}/{len(specs)}\n"
        f"CPU path {cpu_wall:.1f} s ({figures['cpu_steps_per_s']:.0f} physics steps/s), Warp {device} "
        f"{warp_wall:.1f} s ({figures['warp_steps_per_s']:.0f} physics steps/s; the host's controller "
        f"{figures['warp_host_share']:.1%} of it, the rest in ClosedLoop.step)"
    )
    if args.out:
        args.out.write_text(json.dumps(figures, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
