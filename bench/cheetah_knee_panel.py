"""How the knee's timing against the hip changes a Table-2 grid: a seeded panel of its points per delay.

    python -m bench.cheetah_knee_panel --gait pace --points 32 --delays 0.1,0.15,0.2,0.25,0.3

For each ``knee_delay_s`` the same ``--points`` configurations, drawn (with ``--seed``) from the gait's
Table-2 grid as ``campaigns.d/cheetah_t2_{walk1,pace,trot,bound}.toml`` define it, run in the Table-2 world on
``--workers`` processes; prints how many tipped over, the fastest upright speed and the mean speed. A panel is
a quick look (seconds), not a sweep: run the ``*_knee_delay`` campaign files for the whole grid.
"""

from __future__ import annotations

import argparse
import random
import tomllib
from multiprocessing import Pool
from pathlib import Path
from typing import Any

from campaign.strategies.grid import even_values
from workers.cheetah.task import RUN

CAMPAIGNS = Path(__file__).resolve().parents[1] / "campaigns.d"
FILES = {"walk": "cheetah_t2_walk1", "pace": "cheetah_t2_pace", "trot": "cheetah_t2_trot", "bound": "cheetah_t2_bound"}


def grid_and_world(gait: str) -> tuple[dict[str, list[float]], dict[str, Any]]:
    doc = tomllib.loads((CAMPAIGNS / f"{FILES[gait]}.toml").read_text())
    axes = {
        name: axis if isinstance(axis, list) else even_values(axis["low"], axis["high"], axis["count"])
        for name, axis in doc["strategy"]["values"].items()
    }
    return axes, doc["task"]["world"]


def trial(job: tuple[str, dict[str, float], dict[str, Any], float]) -> tuple[float, bool]:
    gait, params, world, delay = job
    result = RUN.evaluate(params, seed=0, options={"gait": gait, "knee_delay_s": delay}, world=world, deadline=None)
    return result.fitness, bool(result.metrics["tipped_over"])


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--gait", default="pace", choices=sorted(FILES))
    parser.add_argument("--points", type=int, default=32)
    parser.add_argument("--delays", default="0,0.1,0.15,0.2,0.25,0.3")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()

    axes, world = grid_and_world(args.gait)
    rng = random.Random(args.seed)
    panel = [{name: rng.choice(values) for name, values in axes.items()} for _ in range(args.points)]
    with Pool(args.workers) as pool:
        for delay in (float(d) for d in args.delays.split(",")):
            runs = pool.map(trial, [(args.gait, p, world, delay) for p in panel])
            upright = [speed for speed, tipped in runs if not tipped]
            best = f"{max(upright):+.3f}" if upright else "   -  "
            mean = sum(speed for speed, _ in runs) / len(runs)
            print(
                f"{args.gait} knee_delay_s {delay:.2f}: tipped {len(runs) - len(upright)}/{len(runs)}, "
                f"fastest upright {best} m/s, mean {mean:+.3f} m/s"
            )


if __name__ == "__main__":
    main()
