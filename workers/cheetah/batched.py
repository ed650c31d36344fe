"""``cheetah.run`` batched on MuJoCo Warp: one world per trial, scored by the CPU path's own fitness code.

The Cheetah's controls are open loop (``task.py``), so every world's whole control sequence is the CPU
path's (``CheetahRun._controls``, the same servo setpoints bit for bit) and is known before the rollout.
Trials that share their options and world share one model and run as one batch; a batch of another world is
another model (``load_model``'s cache) and another simulation. A Table-2 sweep is one world, so one model.

Each world's recorded trajectory (time and the free joint's position and orientation, the columns
``fitness.evaluation`` reads) is handed to ``fitness.evaluation`` as the CPU path hands it its states: the
row before actuation starts, then every actuated row. The fitness, metrics and ``sim_seconds`` are therefore
computed by the same code from a single-precision trajectory.
"""

from __future__ import annotations

import concurrent.futures
import functools
import json
import multiprocessing
import os
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from workers import warp_backend as wb
from workers.cheetah.fitness import evaluation
from workers.cheetah.model import CheetahWorld, load_model
from workers.cheetah.task import RUN
from workers.contract import TrialOutcome, TrialSpec
from workers.tasks.base import TaskOptionError, TrialTimeoutError

#: The state columns ``fitness.evaluation`` reads: time, then qpos x, y, z and the quaternion's w, x, y.
_QPOS_COLUMNS = 6


def evaluate_batch(
    specs: Sequence[TrialSpec],
    device: str,
    *,
    deadline: float | None = None,
    should_stop: Callable[[], bool] | None = None,
    graphs: bool = True,
    chunk_steps: int | None = None,
) -> list[TrialOutcome]:
    """The outcome of every spec (all ``cheetah.run``), in order; raises ``warp_backend.Cancelled`` if
    ``should_stop`` says so between chunks (nothing is reported then)."""
    outcomes: dict[int, TrialOutcome] = {}
    groups: dict[str, list[int]] = {}
    for i, spec in enumerate(specs):
        key = json.dumps({"options": spec.options, "world": spec.world}, sort_keys=True, default=str)
        groups.setdefault(key, []).append(i)
    for members in groups.values():
        group = [specs[i] for i in members]
        for i, result in zip(
            members, _group(group, device, deadline, should_stop, graphs, chunk_steps), strict=True
        ):
            outcomes[i] = result
    return [outcomes[i] for i in range(len(specs))]


#: Specs per worker process below which the control sequences are computed in this process (a worker costs
#: a process start; the sequences cost about 5-10 ms per trial, 5-10 s for a 1,024-world batch on one core).
POOL_MIN_SPECS = 128
#: At most this many worker processes compute control sequences.
POOL_MAX_WORKERS = 16


def control_workers(n_specs: int) -> int:
    """Worker processes for ``n_specs`` control sequences: one core is left to this process (and to the
    GPU's driver thread); none on a machine of two cores or for a small batch."""
    return max(0, min((os.cpu_count() or 1) - 1, n_specs // POOL_MIN_SPECS, POOL_MAX_WORKERS))


def control_sequences(
    world: dict[str, Any], opts: dict[str, Any], params: list[dict[str, float]], model: Any = None
) -> list[np.ndarray | str]:
    """Each configuration's whole control sequence (``CheetahRun._controls``, as float32, the width the
    device takes), or the error text of a configuration that has none. Large batches are spread over worker
    processes, configurations of one CPG (``omega_swing``, ``omega_stance``) kept together so that each
    worker integrates each CPG once; the sequences are the same either way (the same code on the same
    inputs)."""
    workers = control_workers(len(params))
    if workers < 2:
        if model is None:
            model = load_model(CheetahWorld(**RUN.resolve_world(world)))
        return _sequences(model, opts, params)
    order = sorted(
        range(len(params)), key=lambda i: repr((params[i].get("omega_swing"), params[i].get("omega_stance")))
    )
    parts = [[int(i) for i in part] for part in np.array_split(np.array(order), workers)]
    pool = _pool(workers)
    futures = [pool.submit(_worker_sequences, world, opts, [params[i] for i in part]) for part in parts]
    out: list[np.ndarray | str] = [""] * len(params)
    for part, future in zip(parts, futures, strict=True):
        for i, sequence in zip(part, future.result(), strict=True):
            out[i] = sequence
    return out


def _sequences(model: Any, opts: dict[str, Any], params: list[dict[str, float]]) -> list[np.ndarray | str]:
    out: list[np.ndarray | str] = []
    for p in params:
        try:
            sequence, _ = RUN._controls(model, p, opts)  # noqa: SLF001 - the task's own control sequence
            out.append(sequence.astype(np.float32))
        except Exception as exc:  # noqa: BLE001 - a trial must report, never crash the batch
            out.append(wb.error_text(exc))
    return out


def _worker_sequences(
    world: dict[str, Any], opts: dict[str, Any], params: list[dict[str, float]]
) -> list[np.ndarray | str]:
    """``_sequences`` in a worker process (its model loaded and cached there)."""
    return _sequences(load_model(CheetahWorld(**RUN.resolve_world(world))), opts, params)


@functools.cache
def _pool(workers: int) -> concurrent.futures.ProcessPoolExecutor:
    """Worker processes for control sequences, started once per process. Spawned, not forked: this process
    may hold a CUDA context, which a forked child must not inherit."""
    return concurrent.futures.ProcessPoolExecutor(workers, mp_context=multiprocessing.get_context("spawn"))


def _group(
    specs: list[TrialSpec],
    device: str,
    deadline: float | None,
    should_stop: Callable[[], bool] | None,
    graphs: bool,
    chunk_steps: int | None,
) -> list[TrialOutcome]:
    """One batch: specs with the same options and world."""
    start = time.perf_counter()
    try:
        opts = RUN.resolve_options(specs[0].options)
        model = load_model(CheetahWorld(**RUN.resolve_world(specs[0].world)))
    except (TaskOptionError, TypeError, ValueError) as exc:
        return [wb.failed(s, "failed", wb.error_text(exc), None) for s in specs]
    n_settle = round(opts["settle_s"] / float(model.opt.timestep))  # as ``CheetahRun._targets`` counts
    computed = control_sequences(specs[0].world, opts, [s.params for s in specs], model)
    runnable = [i for i, c in enumerate(computed) if not isinstance(c, str)]
    results: dict[int, TrialOutcome] = {
        i: wb.failed(specs[i], "failed", c, None, time.perf_counter() - start)
        for i, c in enumerate(computed)
        if isinstance(c, str)
    }
    if runnable:
        batch = np.stack([computed[i] for i in runnable])
        # the row before actuation starts (the CPU path's ``states[n_settle - 1]``), then every actuated row
        first = max(n_settle - 1, 0)
        try:
            recording = wb.open_loop(
                model,
                batch,
                device=device,
                record_from=first,
                columns=_QPOS_COLUMNS,
                deadline=deadline,
                should_stop=should_stop,
                graphs=graphs,
                chunk_steps=chunk_steps,
            )
        except TrialTimeoutError as exc:
            wall = (time.perf_counter() - start) / len(specs)
            return [
                results.get(i) or wb.failed(s, "timeout", str(exc), device, wall) for i, s in enumerate(specs)
            ]
        wall = (time.perf_counter() - start) / len(specs)
        for w, i in enumerate(runnable):
            problem = recording.problem(w)
            if problem is not None:
                results[i] = wb.failed(specs[i], "diverged", problem, device, wall)
                continue
            states = np.empty((recording.time.size, 1 + _QPOS_COLUMNS))
            states[:, 0] = recording.time
            states[:, 1:] = recording.qpos[:, w]
            result = evaluation(model, states, 1 if n_settle > 0 else 0, opts)
            results[i] = wb.outcome(specs[i], result, wall, device)
    return [results[i] for i in range(len(specs))]


@dataclass(frozen=True)
class Agreement:
    """The batched backend's fitness against the CPU's over one sample of configurations."""

    n: int
    max_abs_diff: float
    mean_abs_diff: float
    rank_correlation: float
    #: Per Table-3 threshold: (threshold, share of the sample above it on the CPU, on the batched backend).
    shares: tuple[tuple[float, float, float], ...]
    #: Configurations whose status differs (ok on one side, not on the other).
    status_mismatches: int


def agreement(
    cpu: Sequence[TrialOutcome], batched: Sequence[TrialOutcome], thresholds: Sequence[float]
) -> Agreement:
    """Compare two runs of the same specs, in the same order: the per-configuration fitness difference (a
    trial that is not ``ok`` scores the task's failure score, as aggregation scores it), Spearman's rank
    correlation (average ranks for ties) and the share of the sample at or above each threshold (Table 3
    counts configurations "with a speed of at least" each)."""
    a = np.array([_score(o) for o in cpu])
    b = np.array([_score(o) for o in batched])
    diff = np.abs(a - b)
    return Agreement(
        n=len(a),
        max_abs_diff=float(diff.max()) if len(a) else 0.0,
        mean_abs_diff=float(diff.mean()) if len(a) else 0.0,
        rank_correlation=wb.spearman(a, b),
        shares=tuple((t, float(np.mean(a >= t)), float(np.mean(b >= t))) for t in thresholds),
        status_mismatches=sum(
            (x.status == "ok") != (y.status == "ok") for x, y in zip(cpu, batched, strict=True)
        ),
    )


def _score(outcome: TrialOutcome) -> float:
    return (
        float(outcome.fitness)
        if outcome.status == "ok" and outcome.fitness is not None
        else RUN.failure_score
    )
