"""MuJoCo Warp, batched: many rollouts of one model as one simulation, one world per trial.

The batched executor (``campaign.executors.warp_executor``) hands a batch of trial specs to a task's batched
evaluator (``BATCHED``: task name -> ``"module:function"``); the evaluator computes every world's control
sequence, runs them here through ``open_loop`` and scores each world's trajectory with the task's own fitness
code. A task whose controller reads the state (the Nao's) steps its worlds through ``ClosedLoop`` instead,
one control period at a time. Everything Warp-specific is in this module: the device, the model on the
device, the rollout loops.

Numerics. MuJoCo Warp computes in single precision and its solver is not C MuJoCo's, so a trajectory here is
not the CPU's bit for bit (``bench/warp_gpu.py`` and the agreement test measure by how much). On Warp's CPU
device the kernels run one thread after another, so a world's trajectory depends on its own inputs only: the
same spec gives the same outcome in a batch of 1 or of 1,000 and after a resume that batches the pending
trials differently (``tests/warp`` checks it bit for bit). On a CUDA device the model is put with
``DeterminismType.ALL`` (stable contact order, canonical constraint rows, invariant atomic sums) for the same
property; ``bench/warp_gpu.py`` checks it there.

Time. Warp keeps ``data.time`` in single precision; the rollout reports each recorded state's time as C
MuJoCo would hold it (the step's ``timestep`` added in double, step by step), so a trial's ``sim_seconds`` is
the CPU path's exactly.

Health. C MuJoCo raises a warning when its contact or constraint buffers fill (the CPU path reports the trial
``diverged``); Warp drops what does not fit and sets a bit in ``data.overflow``. A world with an overflow bit
other than the solver's iteration limits, or with a non-finite state, is reported ``diverged`` the same way.

Kernels are compiled once per model structure and device and cached on disk by Warp (``WARP_CACHE_PATH``,
default the user's cache directory), so only the first batch of a machine pays for compiling them (50-90 s
on 2 loaded cores, about 20 s on a quiet one; seconds after that).
"""

from __future__ import annotations

import contextlib
import functools
import importlib
import logging
import os
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import mujoco
import numpy as np

from workers.contract import TrialOutcome, TrialSpec
from workers.tasks import evaluated
from workers.tasks.base import Evaluation, TrialTimeoutError

log = logging.getLogger(__name__)

#: ``TrialOutcome.backend`` of an outcome simulated here.
BACKEND = "mujoco_warp"
#: What ``device`` may say besides a Warp device name: the first GPU if there is one, else the CPU.
AUTO = "auto"

#: Tasks with a batched evaluator: name -> "module:function" of ``(specs, device, deadline, should_stop) ->
#: outcomes`` (one per spec, in order).
BATCHED: dict[str, str] = {
    "cheetah.run": "workers.cheetah.batched:evaluate_batch",
    "nao.beacon_walk": "workers.nao.batched:evaluate_batch",
}

#: Overflow bits (mujoco_warp.OverflowType) that invalidate a world: contacts or constraint rows dropped.
#: The solver's iteration limits (ITERATIONS, LS_ITERATIONS) are not among them: C MuJoCo stops there too.
_FATAL_OVERFLOW = {
    1 << 0: "constraint rows (njmax)",
    1 << 1: "constraint Jacobian non-zeros (njmax_nnz)",
    1 << 2: "broadphase contacts (naconmax)",
    1 << 3: "narrowphase contacts (naconmax)",
    1 << 4: "CCD contacts (naccdmax)",
}
#: Whether a model put on a CUDA device runs with ``DeterminismType.ALL`` (see the module text). Only a
#: benchmark of its cost turns it off; a campaign needs it for its resume to give the uninterrupted rows.
CUDA_DETERMINISM = True
#: Simulated steps per chunk of a rollout on a GPU (2.5 s of the Cheetah's 2 ms steps, its CPU path's
#: ``CHUNK_S``): the controls go to the device and the records come back a chunk at a time, and cancel and
#: the deadline are looked at in between. On Warp's CPU device a step of a large batch costs tens of
#: milliseconds, so its chunks are shorter (a Ctrl-C is answered within seconds); there is no transfer to
#: save there.
CHUNK_STEPS = 1250
CPU_CHUNK_STEPS = 100
#: Steps captured in one CUDA graph (the rollout replays it; a chunk's remainder runs uncaptured).
GRAPH_STEPS = 25


class WarpUnavailableError(RuntimeError):
    """MuJoCo Warp is not installed, or the device asked for does not exist."""


class Cancelled(Exception):
    """The rollout was asked to stop between chunks (``should_stop``): no outcome is reported."""


@functools.cache
def modules() -> tuple[Any, Any]:
    """``(warp, mujoco_warp)``, imported and initialised once per process, with Warp's module-load
    messages off (they would fill a campaign's log)."""
    try:
        import warp as wp
    except ImportError as exc:  # pragma: no cover - depends on the install
        raise WarpUnavailableError(
            f"MuJoCo Warp is not installed ({exc}); install it with pip install 'gait-campaign[warp]'"
        ) from None
    wp.config.log_level = wp.LOG_WARNING
    with _native_stderr_to_log():
        wp.init()  # on a machine without a GPU its native library says so on stderr
    import mujoco_warp as mjw

    return wp, mjw


@contextlib.contextmanager
def _native_stderr_to_log() -> Iterator[None]:
    """What native code writes to file descriptor 2 meanwhile goes to this module's logger instead (a
    command's error output stays its one line)."""
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as sink:
        os.dup2(sink.fileno(), 2)
        try:
            yield
        finally:
            os.dup2(saved, 2)
            os.close(saved)
            sink.seek(0)
            text = sink.read().decode(errors="replace").strip()
    if text:
        log.info("%s", text)


def available() -> str | None:
    """None if MuJoCo Warp can be used here, else why not (one line)."""
    try:
        modules()
    except WarpUnavailableError as exc:
        return str(exc)
    return None


def resolve_device(requested: str | None = AUTO) -> str:
    """Warp's name of the device a batch runs on: ``auto`` (or None) is the first CUDA device if there is
    one, else ``cpu``; ``cuda`` is ``cuda:0``; ``cpu`` and ``cuda:N`` must exist here."""
    wp, _ = modules()
    if requested in (None, AUTO):
        return "cuda:0" if wp.get_cuda_device_count() > 0 else "cpu"
    name = "cuda:0" if requested == "cuda" else str(requested)
    known = [str(d) for d in wp.get_devices()]
    if name not in known:
        raise WarpUnavailableError(f"no Warp device {name!r} on this machine (devices: {', '.join(known)})")
    return name


def versions() -> dict[str, str]:
    """The versions that shape a batched trajectory (for notes and benches)."""
    wp, mjw = modules()
    try:
        from importlib.metadata import version

        mjw_version = version("mujoco-warp")
    except Exception:  # noqa: BLE001 - only for display
        mjw_version = getattr(mjw, "__version__", "?")
    return {"mujoco": mujoco.__version__, "mujoco_warp": mjw_version, "warp": wp.config.version}


def evaluator(task: str) -> Callable[..., list[TrialOutcome]] | None:
    """The batched evaluator of ``task``, or None if it has none."""
    target = BATCHED.get(task)
    if target is None:
        return None
    module_name, attr = target.split(":")
    return getattr(importlib.import_module(module_name), attr)


# --- the model on a device ------------------------------------------------------------------------------


_PUT: dict[tuple[int, str], tuple[mujoco.MjModel, Any]] = {}


def put_model(mjm: mujoco.MjModel, device: str) -> Any:
    """``mjm`` on ``device``, cached per (model object, device); the model must stay unchanged (the tasks'
    ``load_model`` caches give such models). On CUDA with ``DeterminismType.ALL`` (see the module text)."""
    key = (id(mjm), device)
    cached = _PUT.get(key)
    if cached is not None and cached[0] is mjm:
        return cached[1]
    m = put_model_uncached(mjm, device)
    _PUT[key] = (mjm, m)
    return m


def put_model_uncached(mjm: mujoco.MjModel, device: str) -> Any:
    """``put_model`` without its cache: for a model used once (a per-trial model of the Nao's reality-gap
    world, which the cache would keep alive for the rest of the process)."""
    wp, mjw = modules()
    with wp.ScopedDevice(device):
        m = mjw.put_model(mjm)
        m.opt.warn_overflow = 0  # reported per world through data.overflow instead of printed
        if wp.get_device(device).is_cuda and CUDA_DETERMINISM:
            m.opt.deterministic = int(mjw.DeterminismType.ALL)
    return m


# --- the rollout ----------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Recording:
    """What ``open_loop`` recorded: ``qpos[r, w]`` is world w's ``qpos[:columns]`` after step
    ``first + r + 1`` (so row r matches the CPU rollout's state row ``first + r``), ``time[r]`` its time as
    C MuJoCo holds it, ``overflow[w]`` the world's overflow bits over the whole rollout."""

    first: int
    qpos: np.ndarray
    time: np.ndarray
    overflow: np.ndarray
    wall_s: float

    def problem(self, world: int) -> str | None:
        """Why world ``world``'s trajectory cannot be trusted, or None."""
        bits = int(self.overflow[world])
        dropped = [what for bit, what in _FATAL_OVERFLOW.items() if bits & bit]
        if dropped:
            return f"MuJoCo Warp ran out of {', '.join(dropped)}: the simulation dropped constraints"
        if not np.isfinite(self.qpos[:, world]).all():
            bad = int(np.argmin(np.isfinite(self.qpos[:, world]).all(axis=1)))
            return f"non-finite state before t={self.time[bad]:.3f} s"
        return None


def open_loop(
    mjm: mujoco.MjModel,
    controls: np.ndarray,
    *,
    device: str,
    record_from: int = 0,
    columns: int | None = None,
    deadline: float | None = None,
    should_stop: Callable[[], bool] | None = None,
    chunk_steps: int | None = None,
    graphs: bool = True,
) -> Recording:
    """Run ``controls`` (nworld x nsteps x nu: world w applies ``controls[w, k]`` during step k) from the
    model's initial state, one world per row, and record ``qpos[:columns]`` after every step from
    ``record_from`` on.

    The controls go to the device and the records come back one chunk of ``chunk_steps`` at a time (default
    ``CHUNK_STEPS`` on CUDA, ``CPU_CHUNK_STEPS`` on the CPU), with the deadline (TrialTimeoutError) and
    ``should_stop`` (Cancelled) looked at between chunks. On CUDA the steps of a chunk replay a captured
    graph (``graphs=False``: launched one by one, for a device whose capture fails).
    """
    wp, mjw = modules()
    from workers.warp_kernels import advance, record, set_ctrl

    nworld, nsteps, nu = controls.shape
    if nu != mjm.nu:
        raise ValueError(f"controls have {nu} columns, the model {mjm.nu} actuators")
    ncols = mjm.nq if columns is None else columns
    start = time.perf_counter()
    recorded = max(0, nsteps - record_from)
    out = np.empty((recorded, nworld, ncols), dtype=np.float32)
    with wp.ScopedDevice(device):
        m = put_model(mjm, device)
        d = mjw.make_data(mjm, nworld=nworld)
        if chunk_steps is None:
            chunk_steps = CHUNK_STEPS if wp.get_device(device).is_cuda else CPU_CHUNK_STEPS
        chunk = max(1, min(chunk_steps, nsteps))
        buffer = wp.zeros((nworld, chunk, nu), dtype=wp.float32)
        rows = wp.zeros((chunk, nworld, ncols), dtype=wp.float32)
        counter = wp.zeros(1, dtype=wp.int32)
        # captures left to try: a failed one (say, a kernel module loading inside the capture) is tried once
        # more in the next chunk, when the uncaptured launches have loaded every module
        use_graphs = [2 if graphs and wp.get_device(device).is_cuda else 0]
        captured: dict[int, Any] = {}

        def launch(steps: int) -> None:
            for _ in range(steps):
                wp.launch(set_ctrl, dim=(nworld, nu), inputs=[buffer, counter], outputs=[d.ctrl])
                mjw.step(m, d)
                wp.launch(record, dim=(nworld, ncols), inputs=[d.qpos, counter], outputs=[rows])
                wp.launch(advance, dim=1, inputs=[counter])

        def run(steps: int) -> None:
            if not use_graphs[0] or (GRAPH_STEPS not in captured and steps < GRAPH_STEPS):
                launch(steps)
                return
            full, rest = divmod(steps, GRAPH_STEPS)
            if full:
                if GRAPH_STEPS not in captured:
                    try:
                        with wp.ScopedCapture() as capture:
                            launch(GRAPH_STEPS)
                    except Exception as exc:  # noqa: BLE001 - the same steps, launched one by one
                        # a capture records the launches without running them: nothing has stepped yet
                        log.warning("CUDA graph capture failed (%s); launching the steps one by one", exc)
                        use_graphs[0] -= 1
                        launch(steps)
                        return
                    captured[GRAPH_STEPS] = capture.graph
                for _ in range(full):
                    wp.capture_launch(captured[GRAPH_STEPS])
            launch(rest)

        for first in range(0, nsteps, chunk):
            stop = min(nsteps, first + chunk)
            n = stop - first
            part = np.zeros((nworld, chunk, nu), dtype=np.float32)
            part[:, :n] = controls[:, first:stop]
            buffer.assign(part)
            counter.zero_()
            run(n)
            lo = max(first, record_from)
            if lo < stop:
                host = rows.numpy()
                out[lo - record_from : stop - record_from] = host[lo - first : n]
            if deadline is not None and time.monotonic() > deadline:
                raise TrialTimeoutError(
                    f"the batch ran past its deadline at step {stop} of {nsteps} ({nworld} worlds)"
                )
            if should_stop is not None and should_stop():
                raise Cancelled(f"stopped at step {stop} of {nsteps}")
        overflow = d.overflow.numpy().copy()
        wp.synchronize_device(device)
    return Recording(
        first=record_from,
        qpos=out,
        time=step_times(float(mjm.opt.timestep), nsteps)[record_from:],
        overflow=overflow,
        wall_s=time.perf_counter() - start,
    )


def step_times(dt: float, nsteps: int) -> np.ndarray:
    """The time after each of ``nsteps`` steps as C MuJoCo accumulates it (``time += timestep`` in double)."""
    times = np.empty(nsteps)
    t = 0.0
    for k in range(nsteps):
        t += dt
        times[k] = t
    return times


# --- the closed loop ------------------------------------------------------------------------------------


def world_problem(bits: int, finite: bool, sim_time: float) -> str | None:
    """Why a world of a ``ClosedLoop`` cannot be trusted, or None: ``bits`` its overflow bits (only dropped
    contacts or constraint rows count, as for ``Recording.problem``), ``finite`` whether its state is
    finite, ``sim_time`` the simulated time the state was read at."""
    dropped = [what for bit, what in _FATAL_OVERFLOW.items() if bits & bit]
    if dropped:
        return f"MuJoCo Warp ran out of {', '.join(dropped)}: the simulation dropped constraints"
    if not finite:
        return f"non-finite state at t={sim_time:.3f} s"
    return None


#: The overflow bits ``world_problem`` reports, as one mask.
FATAL_OVERFLOW_MASK = sum(_FATAL_OVERFLOW)


class ClosedLoop:
    """Worlds of one model stepped together by a controller on the host, one world per trial.

    ``open_loop`` knows every control before the rollout; a closed-loop controller (the Nao's servos read
    the measured joints every motion step) does not. So the host drives the rollout one control period at a
    time: ``step(ctrl)`` sets every world's ``ctrl``, runs ``substeps`` physics steps on the device and reads
    back what the controller measures: ``qpos`` and, for one body, the vertical component of its z axis
    (``xmat[body, 2, 2]``, the uprightness C MuJoCo's ``d.xmat`` gives after ``mj_step``: the kinematics of
    the last physics step's start, as here). ``set_state`` writes one world's state between periods (a
    supervisor standing a fallen robot up). A world the controller is done with simply keeps stepping; on
    Warp's CPU device its physics never touches another world's (the module text), and the controller may
    park it in any state.

    On CUDA the ``substeps`` steps of a period replay a captured graph after the first period (``graphs``
    False: launched one by one); the host's values go up and come back once per period, which is where a
    closed loop's transfers are.

    ``nconmax`` and ``njmax`` (per world) size the contact and constraint buffers (MuJoCo Warp's defaults
    when None). A model used once (a per-trial model) is put with ``cached_model=False`` so that the
    model cache does not keep it alive.
    """

    def __init__(
        self,
        mjm: mujoco.MjModel,
        nworld: int,
        *,
        device: str,
        substeps: int = 1,
        body: int = 0,
        nconmax: int | None = None,
        njmax: int | None = None,
        cached_model: bool = True,
        graphs: bool = True,
    ) -> None:
        wp, mjw = modules()
        self._wp, self._mjw = wp, mjw
        self.mjm = mjm
        self.nworld = nworld
        self.device = device
        self.substeps = max(1, int(substeps))
        self.body = body
        self.cuda = bool(wp.get_device(device).is_cuda)
        with wp.ScopedDevice(device):
            self.model = put_model(mjm, device) if cached_model else put_model_uncached(mjm, device)
            self.data = mjw.make_data(mjm, nworld=nworld, nconmax=nconmax, njmax=njmax)
        #: Captures left to try (a failed one is tried once more, as in ``open_loop``).
        self._captures_left = 2 if graphs and self.cuda else 0
        self._graph: Any = None
        self._stepped = False
        #: Every world's qpos after the last period (float64 of the device's float32), and its body's
        #: uprightness (1 before the first period: the model's initial frame is not read).
        self.qpos = np.array(self.data.qpos.numpy(), dtype=np.float64)
        self.upright = np.ones(nworld)
        #: Control periods run.
        self.periods = 0

    def set_state(
        self,
        world: int,
        *,
        qpos: np.ndarray,
        qvel: np.ndarray,
        ctrl: np.ndarray,
        qacc_warmstart: np.ndarray | None = None,
    ) -> None:
        """Write world ``world``'s position, velocity, controls and solver warm start (zero if None), as
        single precision; ``self.qpos`` shows the position as the device holds it."""
        wp = self._wp
        warmstart = np.zeros(self.mjm.nv) if qacc_warmstart is None else qacc_warmstart
        with wp.ScopedDevice(self.device):
            for array, values in (
                (self.data.qpos, qpos),
                (self.data.qvel, qvel),
                (self.data.ctrl, ctrl),
                (self.data.qacc_warmstart, warmstart),
            ):
                array[world].assign(np.asarray(values, dtype=np.float32))
        self.qpos[world] = np.asarray(qpos, dtype=np.float32)

    def step(self, ctrl: np.ndarray) -> None:
        """One control period: ``ctrl`` (nworld x nu) into every world, ``substeps`` physics steps, then
        ``qpos`` and ``upright`` read back."""
        wp = self._wp
        with wp.ScopedDevice(self.device):
            self.data.ctrl.assign(np.asarray(ctrl, dtype=np.float32))
            self._physics()
            self.qpos = np.array(self.data.qpos.numpy(), dtype=np.float64)
            self.upright = np.array(self.data.xmat.numpy()[:, self.body, 2, 2], dtype=np.float64)
        self.periods += 1

    def _launch(self) -> None:
        for _ in range(self.substeps):
            self._mjw.step(self.model, self.data)

    def _physics(self) -> None:
        wp = self._wp
        # the first period runs uncaptured, so that every kernel module is loaded before a capture
        if self._graph is None and self._captures_left and self._stepped:
            try:
                with wp.ScopedCapture() as capture:
                    self._launch()
                self._graph = capture.graph
            except Exception as exc:  # noqa: BLE001 - the same steps, launched one by one
                # a capture records the launches without running them: nothing has stepped yet
                log.warning("CUDA graph capture failed (%s); launching the steps one by one", exc)
                self._captures_left -= 1
        if self._graph is not None:
            wp.capture_launch(self._graph)
        else:
            self._launch()
        self._stepped = True

    def overflow(self) -> np.ndarray:
        """Every world's overflow bits so far (``mujoco_warp.OverflowType``)."""
        with self._wp.ScopedDevice(self.device):
            return np.array(self.data.overflow.numpy(), dtype=np.int64)

    def qvel(self) -> np.ndarray:
        """Every world's qvel now (float64 of the device's float32)."""
        with self._wp.ScopedDevice(self.device):
            return np.array(self.data.qvel.numpy(), dtype=np.float64)


# --- outcomes -------------------------------------------------------------------------------------------


def outcome(spec: TrialSpec, result: Evaluation, wall_s: float, device: str) -> TrialOutcome:
    """A world's evaluation as an outcome, by ``workers.tasks.evaluated``'s rule (a non-finite fitness or
    metric is ``diverged``, its non-finite metrics None)."""
    return evaluated(spec, result, wall_s, BACKEND, device)


def error_text(exc: BaseException) -> str:
    """An exception as ``workers.tasks.run_trial`` records it in a failed outcome's ``error``."""
    return "".join(traceback.format_exception_only(type(exc), exc)).strip()


def failed(spec: TrialSpec, status: str, error: str, device: str | None, wall_s: float = 0.0) -> TrialOutcome:
    """An outcome without a fitness (``status`` failed, diverged or timeout)."""
    return TrialOutcome(
        trial_id=spec.trial_id,
        status=status,
        error=error,
        wall_seconds=wall_s,
        attempt=spec.attempt,
        backend=BACKEND if device is not None else None,
        device=device,
    )


def spearman(a: np.ndarray, b: np.ndarray) -> float:
    """Spearman's rank correlation of two samples (ties share their average rank), for the agreement of a
    batched backend's fitness with the CPU's; NaN for fewer than two values or a sample without spread."""

    def ranks(x: np.ndarray) -> np.ndarray:
        order = np.argsort(x, kind="stable")
        r = np.empty(len(x))
        r[order] = np.arange(len(x), dtype=float)
        for value in np.unique(x):
            tied = x == value
            r[tied] = r[tied].mean()
        return r

    if len(a) < 2:
        return float("nan")
    ra, rb = ranks(a), ranks(b)
    if ra.std() == 0 or rb.std() == 0:
        return float("nan")
    return float(np.corrcoef(ra, rb)[0, 1])


def evaluate(specs: Sequence[TrialSpec], device: str, **kwargs: Any) -> list[TrialOutcome]:
    """Every spec's outcome, one per spec in order: the specs of a task with a batched evaluator run
    through it (one batch per task), any other spec is ``failed`` naming the tasks that have one."""
    outcomes: dict[int, TrialOutcome] = {}
    by_task: dict[str, list[int]] = {}
    for i, spec in enumerate(specs):
        by_task.setdefault(spec.task, []).append(i)
    for task, members in by_task.items():
        batched = evaluator(task)
        if batched is None:
            for i in members:
                outcomes[i] = failed(
                    specs[i],
                    "failed",
                    f"task {task!r} has no batched rollout on {BACKEND} "
                    f"(batched tasks: {', '.join(BATCHED)})",
                    None,
                )
            continue
        for i, result in zip(members, batched([specs[i] for i in members], device, **kwargs), strict=True):
            outcomes[i] = result
    return [outcomes[i] for i in range(len(specs))]
