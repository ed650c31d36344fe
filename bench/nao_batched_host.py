"""The host's part of a batched Nao rollout at GPU batch sizes, measured without a GPU: prints figures.

    python -m bench.nao_batched_host                      # 256, 1,024 and 4,096 worlds x 1 s
    python -m bench.nao_batched_host --worlds 4096 --time-limit 2

On a GPU the Nao's physics runs on the device, but its controller runs on the host every motion step:
``workers/nao/batched.py``'s walk engine, setpoints and checks over all worlds (numpy), and each world's own
perception, behaviour and command ramp at the cognition rate (Python). This probe runs that controller for
``--worlds`` worlds on Warp's CPU device with the physics left out (``ClosedLoop``'s ``mjw.step`` calls
skipped: the robots stand where they were placed, so nobody falls and every tick is a walking tick), and
prints the setup (every world's trial built and placed, the device's data made) apart, then the host's
seconds per motion step and per world and motion step, with the share of them spent moving the controls to
the device and the state back. Set against a GPU's physics step for the same batch
(``bench.warp_gpu``'s Nao section prints both there), it says whether the host or the device bounds a batch.
"""

from __future__ import annotations

import argparse
import os
import time
from typing import Any

from bench.nao_warp_agreement import sample, specs_of


def run(worlds: int, time_limit: float) -> dict[str, Any]:
    """One batch of ``worlds`` worlds without physics: the host's cost per motion step."""
    from workers import warp_backend as wb
    from workers.nao.constants import MOTION_DT, SETTLE_S

    device = wb.resolve_device("cpu")
    spent = {"transfers": 0.0, "first": 0.0}
    original_physics, original_step = wb.ClosedLoop._physics, wb.ClosedLoop.step  # noqa: SLF001

    def step(self: Any, ctrl: Any) -> None:
        begin = time.perf_counter()
        spent["first"] = spent["first"] or begin
        original_step(self, ctrl)
        spent["transfers"] += time.perf_counter() - begin

    wb.ClosedLoop._physics = lambda self: None  # type: ignore[method-assign]  # noqa: SLF001
    wb.ClosedLoop.step = step  # type: ignore[method-assign]
    try:
        specs = specs_of(sample(min(worlds, 256), 0.15, 20261215), {"time_limit_s": time_limit})
        specs = [specs[i % len(specs)] for i in range(worlds)]
        start = time.perf_counter()
        outcomes = wb.evaluate(specs, device)
        end = time.perf_counter()
    finally:
        wb.ClosedLoop._physics, wb.ClosedLoop.step = original_physics, original_step  # type: ignore[method-assign]  # noqa: SLF001
    motion_steps = round((SETTLE_S + time_limit) / MOTION_DT)
    wall = end - spent["first"]  # from the first motion step: the trials' and the device data's setup apart
    return {
        "worlds": worlds,
        "motion_steps": motion_steps,
        "setup_s": spent["first"] - start,
        "wall_s": wall,
        "per_motion_step_ms": wall / motion_steps * 1e3,
        "per_world_step_us": wall / (motion_steps * worlds) * 1e6,
        "transfer_share": spent["transfers"] / wall,
        "statuses": sorted({o.status for o in outcomes}),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", type=int, action="append", help="repeatable (default 256, 1024, 4096)")
    parser.add_argument("--time-limit", type=float, default=1.0)
    args = parser.parse_args()
    print(f"cores {os.cpu_count()}, load average {os.getloadavg()[0]:.2f}; physics left out")
    for worlds in args.worlds or [256, 1024, 4096]:
        got = run(worlds, args.time_limit)
        print(
            f"{got['worlds']:>5} worlds x {got['motion_steps']} motion steps: setup {got['setup_s']:5.2f} s, "
            f"then {got['wall_s']:6.2f} s, "
            f"{got['per_motion_step_ms']:6.2f} ms per motion step, {got['per_world_step_us']:5.2f} us per "
            f"world and step ({got['transfer_share']:.0%} of it moving controls and state), "
            f"statuses {got['statuses']}"
        )


if __name__ == "__main__":
    main()
