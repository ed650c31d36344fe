"""What Ray's start costs on one machine, component by component: prints figures, asserts nothing.

    python -m bench.ray_start_cost [--repeats 2]

Each variant runs in a fresh process under a Ray temp folder of its own (``RAY_TMPDIR``), so that no other
Ray of the machine is met:

* ``before``: ``ray.init(include_dashboard=False)``, what the ray executor did before issue 17;
* ``own``: what it does now for a Ray it starts (``OWN_SYSTEM_CONFIG``: workers at the driver's niceness, no
  metrics; usage statistics off);
* ``kept``: joining a Ray that ``ray start --head`` left running (its start not counted);
* ``kept-lean``: the same, the kept Ray started with ``--no-monitor --include-log-monitor=false``;
* ``kept-events``: ``kept`` with the driver keeping its task events (``DRIVER_ENVIRONMENT`` left out), as
  before issue 17: its disconnect waits to flush them;
* ``kept-later``: ``kept`` with the actors asked for ``LATER_S`` after ``ray.init``: if a kept Ray started
  workers for a new job when its driver connects, they would be ready sooner (they are not).

Per variant: ``ray.init``'s wall, two actors' readiness, the CPU seconds each process kind used by then (the
driver and everything it started; for a kept Ray, the cluster's processes too), their CPU over the next
``IDLE_S`` seconds with nothing to do, and the round trip of ``CALLS`` sequential actor calls with and
without task events (``enable_task_events``), and the driver's ``ray.shutdown`` (for a Ray of its own, the
instance's end; for a kept one, the disconnect). The machine is noisy: compare variants of one run.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench.campaign_overhead import _kind, _processes, _tree, end_ray, start_head

IDLE_S = 5.0
#: How long ``kept-later`` waits between ``ray.init`` and asking for the actors.
LATER_S = 1.5
CALLS = 300


def probe(variant: str) -> dict[str, object]:
    """One variant, in this (fresh) process: its figures as a JSON-able dict."""
    import logging

    import ray

    from campaign.executors.ray_executor import DRIVER_ENVIRONMENT, OWN_SYSTEM_CONFIG

    def cpu_by_kind() -> dict[str, float]:
        procs = _processes()
        pids = _tree(os.environ["RAY_TMPDIR"], procs) | {os.getpid()}
        pids |= {p for p, (parent, _, _) in procs.items() if parent in pids}
        out: dict[str, float] = {}
        for pid in pids:
            if pid in procs:
                kind = "driver" if pid == os.getpid() else _kind(procs[pid][2])
                out[kind] = out.get(kind, 0.0) + procs[pid][1]
        return out

    if variant not in ("before", "kept-events"):
        os.environ.update(DRIVER_ENVIRONMENT)
    before = cpu_by_kind()
    quiet = {"log_to_driver": False, "logging_level": logging.WARNING}
    start = time.perf_counter()
    if variant == "before":
        ray.init(address="local", num_cpus=2, include_dashboard=False, **quiet)
    elif variant == "own":
        os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
        ray.init(
            address="local", num_cpus=2, include_dashboard=False, _system_config=OWN_SYSTEM_CONFIG, **quiet
        )
    else:
        address = (Path(os.environ["RAY_TMPDIR"]) / "ray" / "ray_current_cluster").read_text().strip()
        ray.init(address=address, **quiet)
    init = time.perf_counter() - start
    if variant == "kept-later":
        time.sleep(LATER_S)  # what is measured is the actors' start after it, not this wait
        start = time.perf_counter() - init

    class Probe:
        def nice(self) -> int:
            return os.getpriority(os.PRIO_PROCESS, 0)

    actor_class = ray.remote(num_cpus=1)(Probe)
    lean_options: dict[str, object] = {"num_cpus": 1, "enable_task_events": False}
    lean_class = ray.remote(**lean_options)(Probe)  # type: ignore[call-overload]
    actors = [actor_class.remote(), lean_class.remote()]
    niceness = ray.get([a.nice.remote() for a in actors])
    ready = time.perf_counter() - start - init
    started = cpu_by_kind()
    time.sleep(IDLE_S)
    idle = cpu_by_kind()
    trips = {}
    for label, actor in (("task events", actors[0]), ("no task events", actors[1])):
        begin = time.perf_counter()
        for _ in range(CALLS):
            ray.get(actor.nice.remote())
        trips[label] = (time.perf_counter() - begin) / CALLS * 1e3
    begin = time.perf_counter()
    ray.shutdown()
    shutdown = time.perf_counter() - begin

    def delta(a: dict[str, float], b: dict[str, float]) -> dict[str, float]:
        return {
            k: round(b.get(k, 0.0) - a.get(k, 0.0), 2) for k in b if b.get(k, 0.0) - a.get(k, 0.0) > 0.005
        }

    return {
        "init_s": init,
        "actors_s": ready,
        "niceness": niceness,
        "start_cpu": delta(before, started),
        "idle_cpu": delta(started, idle),
        "trip_ms": trips,
        "shutdown_s": shutdown,
    }


def kept_ray(folder: Path, lean: bool) -> None:
    """``ray start --head`` under ``folder``; ``lean``: without its autoscaler monitor and log monitor."""
    start_head(folder, 2, ["--no-monitor", "--include-log-monitor=false"] if lean else [])


def end(folder: Path) -> None:
    """End the processes of the Ray under ``folder`` (``ray stop`` would end every Ray of this user)."""
    end_ray(folder)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=2)
    parser.add_argument("--variant", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.variant:
        print(json.dumps(probe(args.variant)))
        return
    print(f"cores {os.cpu_count()}, load average {os.getloadavg()[0]:.2f}")
    for repeat in range(args.repeats):
        for variant in ("before", "own", "kept", "kept-lean", "kept-events", "kept-later"):
            folder = Path(tempfile.mkdtemp(prefix="rs", dir="/tmp"))
            try:
                if variant.startswith("kept"):
                    kept_ray(folder, lean=variant == "kept-lean")
                env = dict(os.environ, RAY_TMPDIR=str(folder))
                command = [sys.executable, "-m", "bench.ray_start_cost", "--variant", variant]
                done = subprocess.run(command, env=env, capture_output=True, text=True, check=True)
                got = json.loads(done.stdout.strip().splitlines()[-1])
            finally:
                end(folder)
            start_cpu: dict[str, float] = got["start_cpu"]
            idle_cpu: dict[str, float] = got["idle_cpu"]
            print(
                f"[{repeat}] {variant:9s} load {os.getloadavg()[0]:.2f}  init {got['init_s']:.2f} s  actors "
                f"{got['actors_s']:.2f} s  worker niceness {got['niceness']}  start CPU "
                f"{sum(start_cpu.values()):.2f} s  idle CPU over {IDLE_S:.0f} s "
                f"{sum(idle_cpu.values()):.2f} s  "
                + "  ".join(f"{k} {v:.2f} ms/call" for k, v in got["trip_ms"].items())
                + f"  shutdown {got['shutdown_s']:.2f} s"
            )
            print(f"      start CPU by process: {json.dumps(dict(sorted(start_cpu.items())))}")
            print(f"      idle CPU by process:  {json.dumps(dict(sorted(idle_cpu.items())))}")


if __name__ == "__main__":
    main()
