"""Where a short campaign's time goes before its first trial and after its last: prints, asserts nothing.

    python -m bench.campaign_timeline                         # nao_smoke, a kept Ray (the bench starts one)
    python -m bench.campaign_timeline --ray fresh             # the campaign starts its own Ray
    python -m bench.campaign_timeline --file campaigns.d/cheetah_t2_walk1.toml --repeats 2

``bench.campaign_overhead`` measures whole campaigns against ``multiprocessing.Pool``; this shows what the
difference is made of. ``campaign start FILE --workers N`` runs in a fresh process on a fresh SQLite store,
with the coordinator's steps wrapped (``--job``: the wrapped CLI, in that process) so that each prints when
it begins and ends: the wall seconds since the process started (from ``/proc``: the interpreter's own start
is included) and the process's CPU seconds by then. The steps: the CLI's import, ``start`` (the campaign
file read and validated), the store opened (created and migrated), the campaign prepared, Ray joined or
started (on its own thread), the actors' readiness, the first call sent and answered, each generation, the
executor closed. Compare the first call's time with a ``Pool``'s first trial (about 0.3 s after its
process starts: an interpreter, ``workers.tasks`` imported, the workers forked).
"""

from __future__ import annotations

import argparse
import functools
import importlib
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from bench.campaign_overhead import CAMPAIGNS, KeptRay, end_ray

#: (module, attribute path, label, once): the coordinator's steps that ``--job`` wraps.
STEPS = [
    ("campaign.cli.running", "_run", "the run (after the file is read and validated)", True),
    ("campaign.store.engine", "open_store", "open the store (create and migrate)", True),
    ("campaign.loop", "prepare_campaign", "prepare the campaign", True),
    ("campaign.executors.ray_executor", "RayExecutor.prepare_early", "prepare_early (a kept Ray?)", True),
    ("campaign.executors.ray_executor", "RayExecutor._init_ray", "ray.init (on the starter thread)", True),
    (
        "campaign.executors.ray_executor",
        "RayExecutor._on_ready",
        "an actor answers its readiness probe",
        False,
    ),
    ("campaign.executors.ray_executor", "RayExecutor._send", "the first call sent", True),
    ("campaign.executors.ray_executor", "RayExecutor._on_returned", "the first call answered", True),
    ("campaign.loop", "CampaignRunner._turn", "a generation (or the last look)", False),
    ("campaign.executors.ray_executor", "RayExecutor.close", "close the executor", True),
]


def _process_start() -> float:
    """This process's start, in ``time.time()`` seconds (Linux: its start tick in /proc, against uptime)."""
    fields = Path(f"/proc/{os.getpid()}/stat").read_text().rsplit(")", 1)[1].split()
    started = float(fields[19]) / os.sysconf("SC_CLK_TCK")
    uptime = float(Path("/proc/uptime").read_text().split()[0])
    return time.time() - (uptime - started)


def job(argv: list[str]) -> None:
    """``campaign start`` with the steps of ``STEPS`` wrapped to print when they begin and end."""
    origin = _process_start()

    def mark(what: str) -> None:
        print(f"  {time.time() - origin:7.3f} s  cpu {time.process_time():5.2f} s  {what}", file=sys.stderr)

    mark("interpreter up; importing the CLI")
    from campaign.cli import main

    mark("CLI imported; start: the campaign file read and validated")
    for module_name, path, label, once in STEPS:
        owner: Any = importlib.import_module(module_name)
        *parents, name = path.split(".")
        for parent in parents:
            owner = getattr(owner, parent)
        setattr(owner, name, _wrapped(getattr(owner, name), label, once, mark))
    sys.argv = ["campaign", *argv]
    try:
        main()
    finally:
        mark("the command returns (the interpreter's exit follows)")


def _wrapped(function: Any, label: str, once: bool, mark: Any) -> Any:
    said = [False]

    @functools.wraps(function)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        loud = not (once and said[0])
        if loud:
            mark(f"> {label}")
        try:
            return function(*args, **kwargs)
        finally:
            if loud:
                mark(f"< {label}")
            said[0] = True

    return wrapper


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--file", default=str(CAMPAIGNS / "nao_smoke.toml"))
    parser.add_argument("--ray", choices=("kept", "fresh"), default="kept")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--job", nargs=argparse.REMAINDER, help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.job is not None:
        job(args.job)
        return
    print(f"cores {os.cpu_count()}, load average {os.getloadavg()[0]:.2f}; {args.file}, {args.ray} Ray")
    kept = KeptRay(args.workers) if args.ray == "kept" else None
    if kept is not None:
        kept.__enter__()
    try:
        for repeat in range(args.repeats):
            with tempfile.TemporaryDirectory(prefix="ct") as tmp:
                env = dict(os.environ, COLUMNS="200")
                env.pop("RAY_ADDRESS", None)
                env["RAY_TMPDIR"] = str(kept.folder) if kept else tempfile.mkdtemp(prefix="rt", dir="/tmp")
                store = f"sqlite:///{Path(tmp) / 'store.db'}"
                command = [sys.executable, "-m", "bench.campaign_timeline", "--job", "start", args.file]
                command += ["--store", store, "--workers", str(args.workers)]
                began = time.perf_counter()
                done = subprocess.run(command, env=env, capture_output=True, text=True)
                wall = time.perf_counter() - began
                if kept is None:
                    end_ray(Path(env["RAY_TMPDIR"]))
                load = os.getloadavg()[0]
                print(f"[{repeat}] exit {done.returncode}, process wall {wall:.2f} s, load {load:.2f}")
                print("\n".join(line for line in done.stderr.splitlines() if line.startswith("  ")))
                if done.returncode:
                    print(done.stderr[-2000:])
    finally:
        if kept is not None:
            kept.__exit__(None, None, None)


if __name__ == "__main__":
    main()
