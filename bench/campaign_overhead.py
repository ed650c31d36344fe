"""Whole campaigns of CPU-bound trials: the Ray executor against ``multiprocessing.Pool`` and the physics.

    python -m bench.runner_overhead --mode campaign --only nao_smoke       # one scenario (about 1 min)
    python -m bench.runner_overhead --mode campaign                        # nao_smoke and cheetah64
    python -m bench.runner_overhead --mode campaign --only table2          # the full Table-2 sweep (~10 min)
    python -m bench.campaign_overhead --only nao_smoke --rounds 3          # the same, this module directly

What ``bench.runner_overhead``'s other modes cannot see (they leave ``ray.init`` out and their trials sleep):
Ray's start, the CPU its own processes take from the trials, the priority its workers run at. Here every
figure is a whole campaign, from the process's start to its exit, on real MuJoCo trials. Per round and
scenario:

* **ray**: ``campaign start FILE --workers N`` in a fresh process on a fresh SQLite store, the default
  executor starting its own Ray (``--ray fresh``), or joining a local Ray kept running between campaigns
  (``--ray kept``: the bench starts one with ``ray start --head`` under a temp folder of its own, so it never
  meets another Ray on the machine, and the campaign finds it the way a researcher's would), or the executor
  as committed before issue 17 (``--ray before``, its module taken from git; ``pair``: before and fresh,
  ``all``: the three, ``both``: fresh and kept).
* **pool**: the very trials the campaign stored (their specs rebuilt by ``campaign.loop.trial_spec``), run
  by ``multiprocessing.Pool(N).map(run_trial, ...)`` in a fresh process, one ``map`` per generation (the
  campaign cannot start a generation before the last one is told, so neither does the pool). Every
  outcome's status and fitness must equal the stored one, bit for bit (checked, printed).
* **limit**, the bare physics: each trial's own controls replayed through ``mujoco.rollout`` from its own
  initial state (bench/nao_speed.py, bench/cheetah_speed.py), by the same Pool; the limit is the sum of the
  replays' walls / N. A Nao trial that falls is replayed in segments, one per stand-up (each segment from
  the state the supervisor put the robot in); every segment must end in the trial's own state bit for bit
  (checked, printed). ``ideal`` is the stored trial walls / N.

Printed: walls, the paired ratio ray / pool of each round (odd rounds run the pool first), the share of the
limit (limit / wall), and the CPU seconds of each process tree by process kind (the campaign and all it
started; for a kept Ray, the cluster's processes too), sampled from /proc: on a shared machine the CPU
figures are what other users' load cannot inflate. Read the load printed beside them.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import os
import shutil
import signal
import socket
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
CAMPAIGNS = ROOT / "campaigns.d"


# -- scenarios -----------------------------------------------------------------------------------------------


def _nao_smoke() -> str:
    return (CAMPAIGNS / "nao_smoke.toml").read_text()


def _table2() -> str:
    return (CAMPAIGNS / "cheetah_t2_walk1.toml").read_text()


def _cheetah64() -> str:
    """Table 2's walk-1 grid, a seeded sample of 64 of its 1,024 configurations, in one generation."""
    text = _table2().replace('name = "cheetah_t2_walk1"', 'name = "cheetah64"', 1)
    return text.replace("batch = 256\n", "batch = 64\nsample = 64\nsample_seed = 1\n", 1)


@dataclass(frozen=True)
class Scenario:
    text: Callable[[], str]
    #: Replay at most this many trials (a seeded sample, scaled to all) unless --replay-sample says.
    replay_sample: int | None = None


SCENARIOS: dict[str, Scenario] = {
    "nao_smoke": Scenario(_nao_smoke),
    "cheetah64": Scenario(_cheetah64),
    "table2": Scenario(_table2, replay_sample=128),
}
DEFAULT = ("nao_smoke", "cheetah64")


# -- what runs in the child processes ------------------------------------------------------------------


def pool_job(generations: list[list[dict[str, Any]]], workers: int) -> dict[str, Any]:
    """``Pool(workers).map(run_trial, ...)`` per generation; the outcomes by trial id and the pool's wall."""
    import multiprocessing

    from workers.contract import TrialSpec
    from workers.tasks import run_trial

    start = time.perf_counter()
    outcomes: dict[str, Any] = {}
    with multiprocessing.Pool(workers) as pool:
        for generation in generations:
            specs = [TrialSpec.from_dict(s) for s in generation]
            for outcome in pool.map(run_trial, specs, chunksize=1):
                outcomes[str(outcome.trial_id)] = [outcome.status, outcome.fitness, outcome.wall_seconds]
    return {"outcomes": outcomes, "wall_s": time.perf_counter() - start}


def replay_job(specs: list[dict[str, Any]], workers: int) -> dict[str, Any]:
    """Each trial's controls replayed (``replay``) by a Pool: the replays' walls and if they were exact."""
    import multiprocessing

    start = time.perf_counter()
    with multiprocessing.Pool(workers) as pool:
        results = pool.map(replay, specs, chunksize=1)
    return {"replays": results, "wall_s": time.perf_counter() - start}


def replay(spec_dict: dict[str, Any]) -> dict[str, Any]:
    """One trial's physics alone: its recorded controls stepped through ``mujoco.rollout`` (timed), and
    whether the replay ended where the trial did."""
    from workers.contract import TrialSpec

    spec = TrialSpec.from_dict(spec_dict)
    if spec.task == "cheetah.run":
        wall, cpu, exact, segments = _replay_cheetah(spec)
    elif spec.task == "nao.beacon_walk":
        wall, cpu, exact, segments = _replay_nao(spec)
    else:
        raise SystemExit(f"no replay for task {spec.task}")
    return {"trial_id": spec.trial_id, "wall_s": wall, "cpu_s": cpu, "exact": exact, "segments": segments}


def _replay_cheetah(spec: Any) -> tuple[float, float, bool, int]:
    """The open-loop control sequence in one rollout from the model's initial state (bench/cheetah_speed)."""
    import mujoco
    import numpy as np
    from mujoco import rollout

    from workers.cheetah.model import CheetahWorld, load_model
    from workers.cheetah.rollout import open_loop
    from workers.cheetah.task import RUN

    opts = RUN.resolve_options(spec.options)
    model = load_model(CheetahWorld(**RUN.resolve_world(spec.world)))
    controls, _ = RUN._controls(model, dict(spec.params), opts)
    data = mujoco.MjData(model)
    kind = mujoco.mjtState.mjSTATE_FULLPHYSICS
    state0 = np.empty(mujoco.mj_stateSize(model, kind))
    mujoco.mj_getState(model, data, state0, kind)
    start, cpu = time.perf_counter(), time.thread_time()
    states, _ = rollout.rollout(model, data, state0[None], controls[None])
    wall, cpu = time.perf_counter() - start, time.thread_time() - cpu
    trial_end = open_loop(model, controls, None)[-1]  # what the trial itself computes (untimed)
    return wall, cpu, bool(np.array_equal(states[0, -1], trial_end)), 1


def _replay_nao(spec: Any) -> tuple[float, float, bool, int]:
    """The trial run once recording every motion tick's controls with the state before and after it
    (untimed), then each stretch between two stand-ups replayed in one rollout (timed)."""
    import mujoco
    import numpy as np
    from mujoco import rollout

    from workers.nao.task import BEACON_WALK

    trial = BEACON_WALK.trial(dict(spec.params), spec.seed, spec.options, spec.world)
    model, data = trial.model, trial.data
    kind = mujoco.mjtState.mjSTATE_FULLPHYSICS
    size = mujoco.mj_stateSize(model, kind)
    before: list[np.ndarray] = []
    after: list[np.ndarray] = []

    def snapshot() -> np.ndarray:
        state = np.empty(size)
        mujoco.mj_getState(model, data, state, kind)
        return state

    class Record(list):  # type: ignore[type-arg]
        def append(self, ctrl: Any) -> None:
            before.append(snapshot())
            super().append(ctrl)

    record = Record()
    trial.run(deadline=None, observer=lambda m, d: after.append(snapshot()), record=record)
    if not (len(record) == len(before) == len(after)):
        raise SystemExit("nao replay: the recorded ticks and the observed ones differ in number")
    # a stretch ends where the next tick does not start from the state the last one ended in (a stand-up)
    starts = [0] + [i for i in range(1, len(before)) if not np.array_equal(before[i], after[i - 1])]
    bounds = list(zip(starts, [*starts[1:], len(before)], strict=True))
    controls = np.repeat(np.asarray(record), trial.substeps, axis=0)
    work = mujoco.MjData(model)
    warm = np.zeros((1, model.nv))
    wall = cpu = 0.0
    exact = True
    for first, stop in bounds:
        segment = controls[first * trial.substeps : stop * trial.substeps][None]
        begin, begin_cpu = time.perf_counter(), time.thread_time()
        states, _ = rollout.rollout(model, work, before[first][None], segment, initial_warmstart=warm)
        wall += time.perf_counter() - begin
        cpu += time.thread_time() - begin_cpu
        exact = exact and bool(np.array_equal(states[0, -1], after[stop - 1]))
    return wall, cpu, exact, len(bounds)


# -- the parent: rounds, processes, figures ------------------------------------------------------------


@dataclass
class Run:
    wall_s: float
    cpu_s: float
    #: CPU seconds by process kind (``_kind``).
    by_kind: dict[str, float] = field(default_factory=dict)


@dataclass
class Round:
    load: float
    ray: Run
    pool: Run
    limit_s: float
    ideal_s: float
    equal: bool
    replay_exact: bool
    extra: dict[str, Any] = field(default_factory=dict)


def _timed(argv: Sequence[str], env: dict[str, str], what: str, marker: str | None = None) -> Run:
    """Run a command to its end: its wall from start to exit, and the CPU seconds of its process tree (and of
    the processes naming ``marker``, a kept Ray's), sampled every ``SAMPLE_S`` (a lower bound: what a process
    does after the last sample before it ends is missed)."""
    start = time.perf_counter()
    child = subprocess.Popen(
        list(argv), env=env, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    seen: dict[int, float] = {}
    first: dict[int, float] = {}
    kinds: dict[int, str] = {}
    sample = 0
    while True:
        done = child.poll() is not None
        procs = _processes()
        tree = _descendants({child.pid}, procs) | (_tree(marker, procs) if marker else set())
        for pid in tree:
            cpu = procs[pid][1]
            first.setdefault(pid, cpu if sample == 0 else 0.0)  # what ran before the command is not its
            seen[pid] = cpu
            kind = "coordinator" if pid == child.pid else _kind(procs[pid][2])
            if kind != "?" or pid not in kinds:  # an ending process's command line reads empty
                kinds[pid] = kind
        if done:
            break
        sample += 1
        time.sleep(SAMPLE_S)
    wall = time.perf_counter() - start
    _, stderr = child.communicate()
    if child.returncode != 0:
        raise SystemExit(f"{what} failed ({child.returncode}): {stderr[-2000:]}")
    by_kind: dict[str, float] = {}
    for pid, cpu in seen.items():
        by_kind[kinds[pid]] = by_kind.get(kinds[pid], 0.0) + cpu - first[pid]
    return Run(wall, sum(by_kind.values()), by_kind)


def _kind(command: str) -> str:
    """What a process is, from its command line: a Ray worker (``ray::...``), one of Ray's own processes
    (its script or binary), or the Python module it runs."""
    parts = command.split()
    if not parts:
        return "?"
    if parts[0].startswith("ray::"):
        name = parts[0].removeprefix("ray::")
        return "ray worker" if name in ("TrialWorker", "IDLE") or "." in name else f"ray {name}"
    for part in parts[:3]:
        base = part.rsplit("/", 1)[-1]
        if base in ("gcs_server", "raylet") or base.endswith(".py"):
            return f"ray {base}" if "site-packages/ray" in part else base
    if "-m" in parts:
        return parts[parts.index("-m") + 1] if parts.index("-m") + 1 < len(parts) else "?"
    return parts[0].rsplit("/", 1)[-1]


#: How often ``_timed`` samples the CPU time of a command's processes.
SAMPLE_S = 0.2


#: ``python -c BEFORE_SHIM FILE start ...``: the command line with ``campaign.executors.ray_executor`` loaded
#: from FILE (the module as committed before issue 17, ``git show``), its executor taking the newer
#: factory's ``report`` and ignoring it; ``--ray before`` measures the executor the issue measured.
BEFORE_SHIM = """
import importlib.util, sys
name = "campaign.executors.ray_executor"
spec = importlib.util.spec_from_file_location(name, sys.argv[1])
module = importlib.util.module_from_spec(spec)
sys.modules[name] = module
spec.loader.exec_module(module)
init = module.RayExecutor.__init__
def __init__(self, *args, report=None, **kwargs):
    init(self, *args, **kwargs)
module.RayExecutor.__init__ = __init__
sys.argv = ["campaign", *sys.argv[2:]]
from campaign.cli import main
main()
"""


def _before_module(folder: Path) -> Path:
    """The ray executor as committed before issue 17 (this checkout's ``git`` history), in ``folder``."""
    done = subprocess.run(
        ["git", "log", "--format=%H", "-1", "--", "campaign/executors/ray_executor.py"],
        cwd=ROOT, capture_output=True, text=True, check=True,
    )  # fmt: skip
    commit = done.stdout.strip()
    source = subprocess.run(
        ["git", "show", f"{commit}:campaign/executors/ray_executor.py"],
        cwd=ROOT, capture_output=True, text=True, check=True,
    ).stdout  # fmt: skip
    if "OWN_SYSTEM_CONFIG" in source:
        raise SystemExit("--ray before: the last commit of ray_executor.py has issue 17's changes already")
    path = folder / "ray_executor_before.py"
    path.write_text(source)
    return path


def _env(ray_tmp: Path | None) -> dict[str, str]:
    env = dict(os.environ)
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(ROOT), env.get("PYTHONPATH")) if p)
    env["COLUMNS"] = "200"
    env.pop("RAY_ADDRESS", None)
    if ray_tmp is not None:
        env["RAY_TMPDIR"] = str(ray_tmp)  # where `ray start` wrote its address (and nowhere else looked)
    else:
        env["RAY_TMPDIR"] = tempfile.mkdtemp(prefix="rt", dir="/tmp")  # no kept Ray to find: a fresh start
    return env


def _stored(url: str, name: str) -> tuple[list[list[dict[str, Any]]], dict[str, Any], float]:
    """The campaign's trials as specs per generation, their stored (status, fitness), and their walls' sum."""
    from sqlalchemy import create_engine, select

    from campaign import spec as spec_module
    from campaign.loop import trial_spec
    from campaign.store.models import Campaign, Generation, Individual, Trial

    engine = create_engine(url)
    try:
        with engine.connect() as conn:
            text = conn.execute(select(Campaign.spec_text).where(Campaign.name == name)).scalar_one()
            rows = conn.execute(
                select(Generation.number, Trial.id, Individual.params, Trial.seed, Trial.status)
                .add_columns(Trial.fitness, Trial.wall_seconds)
                .join(Individual, Individual.id == Trial.individual_id)
                .join(Generation, Generation.id == Trial.generation_id)
                .join(Campaign, Campaign.id == Trial.campaign_id)
                .where(Campaign.name == name)
                .order_by(Generation.number, Trial.id)
            ).all()
    finally:
        engine.dispose()
    spec = spec_module.loads(text, f"{name}.toml")
    generations: dict[int, list[dict[str, Any]]] = {}
    stored: dict[str, Any] = {}
    walls = 0.0
    for number, trial_id, params, seed, status, fitness, wall in rows:
        generations.setdefault(number, []).append(trial_spec(spec, trial_id, params, seed).to_dict())
        stored[str(trial_id)] = [status, fitness]
        walls += wall or 0.0
    return [generations[n] for n in sorted(generations)], stored, walls


def _child(job: str, payload: Any, workers: int, folder: Path, env: dict[str, str]) -> tuple[Run, Any]:
    """A job of this module in a fresh process (``--job``): its Run and its JSON result."""
    source, target = folder / f"{job}-in.json", folder / f"{job}-out.json"
    source.write_text(json.dumps(payload))
    argv = [sys.executable, "-m", "bench.campaign_overhead", "--job", job, "--workers", str(workers)]
    run = _timed([*argv, "--input", str(source), "--output", str(target)], env, job)
    return run, json.loads(target.read_text())


def _sample(specs: list[dict[str, Any]], count: int | None) -> list[dict[str, Any]]:
    if count is None or count >= len(specs):
        return specs
    import random

    return sorted(random.Random(1).sample(specs, count), key=lambda s: s["trial_id"])


def one_round(
    name: str,
    scenario: Scenario,
    workers: int,
    folder: Path,
    ray_tmp: Path | None,
    replay_sample: int | None,
    pool_first: list[list[dict[str, Any]]] | None = None,
    before: Path | None = None,
) -> tuple[Round, list[list[dict[str, Any]]]]:
    """One round: the campaign on Ray, the same trials on the pool, their replays. ``pool_first``: the
    trials of an earlier round (a campaign is deterministic: every round's are the same; checked), run on the
    pool before the campaign, so that rounds alternate which goes first on a machine whose load drifts."""
    text = scenario.text()
    campaign = text.split('name = "', 1)[1].split('"', 1)[0]
    path = folder / f"{campaign}.toml"
    path.write_text(text)
    url = f"sqlite:///{folder / 'store.db'}"
    load = os.getloadavg()[0]
    env = _env(ray_tmp)
    if pool_first is not None:
        pool, result = _child("pool", pool_first, workers, folder, env)
    argv = [sys.executable, "-m", "campaign.cli", "start", str(path), "--store", url]
    if before is not None:  # the executor as it was before issue 17, through the shim below
        argv[1:3] = ["-c", BEFORE_SHIM, str(before)]
    argv += ["--workers", str(workers)]
    try:
        ray = _timed(argv, env, "campaign start", str(ray_tmp) if ray_tmp is not None else None)
    finally:
        if ray_tmp is None:  # the fresh Ray's session folder (Ray never deletes one)
            shutil.rmtree(env["RAY_TMPDIR"], ignore_errors=True)
    generations, stored, walls = _stored(url, campaign)
    if pool_first is None:
        pool, result = _child("pool", generations, workers, folder, env)
    elif pool_first != generations:
        raise SystemExit(f"{name}: the campaign's trials differ between rounds")
    outcomes = result["outcomes"]
    equal = outcomes.keys() == stored.keys() and all(outcomes[k][:2] == stored[k] for k in stored)
    every = [s for g in generations for s in g]
    sample = _sample(every, replay_sample if replay_sample is not None else scenario.replay_sample)
    _, replays = _child("replay", sample, workers, folder, env)
    replayed = sum(r["wall_s"] for r in replays["replays"])
    replayed_cpu = sum(r["cpu_s"] for r in replays["replays"])
    if len(sample) < len(every):  # scaled by the sample's share of the stored trial time
        share = sum(stored_wall(url, campaign, [s["trial_id"] for s in sample]))
        replayed *= walls / share
        replayed_cpu *= walls / share
    (folder / "store.db").unlink()
    done = Round(
        load=load,
        ray=ray,
        pool=pool,
        limit_s=replayed / workers,
        ideal_s=walls / workers,
        equal=equal,
        replay_exact=all(r["exact"] for r in replays["replays"]),
        extra={
            "trials": len(every),
            "replayed": len(sample),
            "limit_cpu_s": replayed_cpu / workers,
            "segments": sum(r["segments"] for r in replays["replays"]),
            "pool_first": pool_first is not None,
        },
    )
    return done, generations


def stored_wall(url: str, name: str, ids: list[int]) -> list[float]:
    from sqlalchemy import create_engine, select

    from campaign.store.models import Trial

    engine = create_engine(url)
    try:
        with engine.connect() as conn:
            return [
                w or 0.0 for w in conn.execute(select(Trial.wall_seconds).where(Trial.id.in_(ids))).scalars()
            ]
    finally:
        engine.dispose()


def _processes() -> dict[int, tuple[int, float, str]]:
    """Every process of this machine (Linux /proc): parent, CPU seconds so far, command line."""
    tick = os.sysconf("SC_CLK_TCK")
    procs: dict[int, tuple[int, float, str]] = {}
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            line = Path(f"/proc/{entry}/cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
            stat = Path(f"/proc/{entry}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        procs[int(entry)] = (int(stat[1]), (int(stat[11]) + int(stat[12])) / tick, line)
    return procs


def _tree(marker: str, procs: dict[int, tuple[int, float, str]] | None = None) -> set[int]:
    """The processes whose command line holds ``marker``, and all their descendants."""
    procs = _processes() if procs is None else procs
    return _descendants({pid for pid, (_, _, line) in procs.items() if marker in line}, procs)


def _descendants(roots: set[int], procs: dict[int, tuple[int, float, str]]) -> set[int]:
    """``roots`` (those alive) and all their descendants."""
    keep = {pid for pid in roots if pid in procs}
    grown = True
    while grown:
        more = {pid for pid, (parent, _, _) in procs.items() if parent in keep and pid not in keep}
        keep |= more
        grown = bool(more)
    return keep


class KeptRay:
    """``ray start --head`` under a folder of its own, the way a researcher keeps one between campaigns."""

    def __init__(self, workers: int) -> None:
        self.folder = Path(tempfile.mkdtemp(prefix="rk", dir="/tmp"))
        self.workers = workers
        self.env = dict(os.environ, RAY_TMPDIR=str(self.folder))
        self.pids: set[int] = set()

    def __enter__(self) -> KeptRay:
        start = time.perf_counter()
        start_head(self.folder, self.workers)
        self.pids = _tree(str(self.folder))
        print(
            f"  kept Ray: `ray start --head` took {time.perf_counter() - start:.2f} s (once, not per round)"
        )
        return self

    def __exit__(self, *exc: object) -> None:
        end_ray(self.folder, self.pids)


def start_head(folder: Path, workers: int, extra: Sequence[str] = ()) -> None:
    """``ray start --head`` with its files under ``folder``, on a free port (another user's service may hold
    Ray's default). Ray 2.59+ runs local instances with token authentication, and ``ray start`` (unlike
    ``ray.init``) refuses to make the token: on a machine that has never run a Ray it is made first, in
    ``~/.ray/auth_token`` where every Ray of this user finds it."""
    ray = str(Path(sys.executable).with_name("ray"))
    env = dict(os.environ, RAY_TMPDIR=str(folder))
    subprocess.run([ray, "get-auth-token", "--generate"], env=env, check=True, capture_output=True)
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    subprocess.run(
        [ray, "start", "--head", f"--port={port}", f"--num-cpus={workers}", "--include-dashboard=false",
         "--disable-usage-stats", *extra],
        env=env, check=True, capture_output=True, text=True,
    )  # fmt: skip


def end_ray(folder: Path, pids: Iterable[int] = ()) -> None:
    """End the processes of the Ray whose files are under ``folder`` (and ``pids``), then the folder: ``ray
    stop`` would stop every Ray of this user on the machine."""
    every = set(pids) | _tree(str(folder))
    for sig in (signal.SIGTERM, signal.SIGKILL):
        for pid in every:
            with contextlib.suppress(OSError):
                os.kill(pid, sig)
        deadline = time.monotonic() + 5
        while any(Path(f"/proc/{pid}").exists() for pid in every) and time.monotonic() < deadline:
            time.sleep(0.1)
    shutil.rmtree(folder, ignore_errors=True)


def report(name: str, variant: str, rounds: list[Round], workers: int) -> None:
    """The figures of one scenario and Ray variant: medians, and each round's paired ratios."""

    def med(values: list[float]) -> float:
        return statistics.median(values)

    def each(values: list[str]) -> str:
        return ", ".join(values)

    r0 = rounds[0]
    loads = each([f"{r.load:.2f}" + (" (pool first)" if r.extra["pool_first"] else "") for r in rounds])
    print(
        f"{name}, {r0.extra['trials']} trials, {variant} Ray, {len(rounds)} round(s); load average: {loads}"
    )
    ray, pool = med([r.ray.wall_s for r in rounds]), med([r.pool.wall_s for r in rounds])
    limit, ideal = med([r.limit_s for r in rounds]), med([r.ideal_s for r in rounds])
    physics = med([r.extra["limit_cpu_s"] for r in rounds]) * workers
    print(
        f"  wall    ray {ray:7.2f} s   pool {pool:7.2f} s   ideal (stored trial walls / {workers}) "
        f"{ideal:6.2f} s   limit (replayed physics / {workers}) {limit:6.2f} s   (medians)"
    )
    print(f"  paired ray / pool: {each([f'{r.ray.wall_s / r.pool.wall_s:.3f}' for r in rounds])}")
    shares = [f"{r.limit_s / r.ray.wall_s:.2f} / {r.limit_s / r.pool.wall_s:.2f}" for r in rounds]
    print(f"  share of the limit (limit / wall), ray / pool: {each(shares)}")
    print(
        f"  CPU-s   ray {med([r.ray.cpu_s for r in rounds]):6.1f}   "
        f"pool {med([r.pool.cpu_s for r in rounds]):6.1f}   physics (the replays' CPU time) {physics:6.1f}"
        "   (medians; what load cannot inflate)"
    )
    print(f"  paired CPU ray / pool: {each([f'{r.ray.cpu_s / r.pool.cpu_s:.3f}' for r in rounds])}")
    for label, runs in (("ray", [r.ray for r in rounds]), ("pool", [r.pool for r in rounds])):
        kinds = sorted({k for run in runs for k in run.by_kind}, key=lambda k: -runs[0].by_kind.get(k, 0.0))
        parts = [f"{k} {med([run.by_kind.get(k, 0.0) for run in runs]):.2f}" for k in kinds]
        print(f"    {label} CPU-s by process: {each(parts)}")
    used = [r.extra["limit_cpu_s"] * workers for r in rounds]
    cpu_shares = [
        f"{u / r.ray.cpu_s:.2f} / {u / r.pool.cpu_s:.2f}" for u, r in zip(used, rounds, strict=True)
    ]
    print(f"  share of the physics in the CPU spent, ray / pool: {each(cpu_shares)}")
    print(
        f"  fitness equal to the stored, every round: {all(r.equal for r in rounds)}; replays exact: "
        f"{all(r.replay_exact for r in rounds)} ({r0.extra['replayed']} replayed, "
        f"{r0.extra['segments']} segments)"
    )


def main(argv: Sequence[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--only", choices=sorted(SCENARIOS), action="append", help="repeatable")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--rounds", type=int, default=2)
    parser.add_argument(
        "--ray",
        choices=("fresh", "kept", "both", "before", "pair", "all"),
        default="both",
        help="a Ray the campaign starts, one kept running, both; before: the executor as committed before "
        "issue 17 (from git); pair: before and fresh; all: the three",
    )
    parser.add_argument(
        "--replay-sample", type=int, default=None, help="replay a seeded sample of the trials"
    )
    parser.add_argument("--job", choices=("pool", "replay"), help=argparse.SUPPRESS)
    parser.add_argument("--input", help=argparse.SUPPRESS)
    parser.add_argument("--output", help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.job is not None:
        payload = json.loads(Path(args.input).read_text())
        job = pool_job if args.job == "pool" else replay_job
        Path(args.output).write_text(json.dumps(job(payload, args.workers)))
        return
    run(args.only or list(DEFAULT), args.workers, args.rounds, args.ray, args.replay_sample)


def run(names: Sequence[str], workers: int, rounds: int, variant: str, replay_sample: int | None) -> None:
    print(f"cores {os.cpu_count()}, workers {workers}, load average {os.getloadavg()[0]:.2f} at the start")
    groups = {"both": ("fresh", "kept"), "pair": ("before", "fresh"), "all": ("before", "fresh", "kept")}
    variants = groups.get(variant, (variant,))
    for name in names:
        for which in variants:
            with tempfile.TemporaryDirectory(prefix="co") as tmp, contextlib.ExitStack() as stack:
                kept = stack.enter_context(KeptRay(workers)) if which == "kept" else None
                before = _before_module(Path(tmp)) if which == "before" else None
                done: list[Round] = []
                trials: list[list[dict[str, Any]]] | None = None
                for number in range(rounds):
                    first = trials if number % 2 == 1 else None  # odd rounds: the pool goes first
                    one, trials = one_round(
                        name,
                        SCENARIOS[name],
                        workers,
                        Path(tmp),
                        kept.folder if kept else None,
                        replay_sample,
                        first,
                        before,
                    )
                    done.append(one)
            report(name, which, done, workers)


if __name__ == "__main__":
    main()
