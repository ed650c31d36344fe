"""Run a stored trial again and check that it reproduces its stored outcome bit for bit.

A trial is a pure function of its spec (DESIGN.md), so the store holds all it takes to rebuild it: task,
parameters and seed from the trial's rows, options, world and limits from the campaign file text kept with
the campaign (parsed again by ``repository.stored_spec``), through the loop's own ``trial_spec``. The replay
runs through ``workers.tasks.run_trial``, the very function a worker runs, and every recorded field (status,
fitness, success, each metric, simulated seconds, the error of a failed trial) is compared bit for bit: floats
by their IEEE bytes, NaN equal to NaN.

A replay can also be shown: ``--video`` draws it offscreen (``workers.render``), ``--viewer`` opens MuJoCo's
interactive viewer. Both use ``Task.observe``; its outcome is compared just the same. Wall-clock time is the
one input that is not in the spec: a shown replay runs without the per-trial timeout, and a stored
``timeout`` outcome cannot be expected to repeat.

The backend is recorded too (``trials.backend``/``device``, ``campaign.backends``): a trial simulated on
MuJoCo Warp is replayed on MuJoCo Warp, on the device it ran on, and compared bit for bit (a world's outcome
does not depend on the batch it ran in). Where that device is not here (a GPU trial on a machine without
one), MuJoCo Warp is not installed, or the replay is shown (a video or the viewer draw C MuJoCo's rollout),
the replay says so and runs on the CPU instead, and the comparison is within ``CROSS_BACKEND_TOLERANCE``:
status and success equal, each number within ``atol + rtol * |stored|``.

The model is the other input that lives outside the store: the campaign records the digest of the model and
world its trials ran on (``campaign.identity``). When this code builds another model (``model_check``), a
replay cannot reproduce the stored outcome and is not compared: ``campaign replay`` says so in one line and
exits with code 2 (a video or the viewer still shows the same parameters under the current model).
"""

from __future__ import annotations

import dataclasses
import math
import os
import struct
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from campaign import identity
from campaign import spec as spec_module
from campaign.errors import UsageError
from campaign.loop import trial_spec as loop_trial_spec
from campaign.store import repository as repo
from campaign.store.engine import Store
from campaign.store.repository import StoredTrial
from workers import warp_backend
from workers.contract import TrialOutcome, TrialSpec
from workers.tasks import Observer, get_task, run_trial

__all__ = ["StoredTrial"]  # re-exported: the trial records replay works on are the store's


@dataclass(frozen=True)
class Difference:
    """One recorded field whose replayed value is not the stored one."""

    field: str
    stored: Any
    replayed: Any

    def describe(self) -> str:
        text = f"{self.field}: stored {self.stored!r}, replayed {self.replayed!r}"
        if _is_float(self.stored) and _is_float(self.replayed):
            text += f" (replayed - stored = {float(self.replayed) - float(self.stored):.3g})"
        return text


#: How close a replay on C MuJoCo must come to an outcome MuJoCo Warp recorded: (atol, rtol) per number. The
#: Cheetah's fitness on the two agrees to about 1e-6 m/s over 1-3 s; over 25 s (64 Table-2 configurations,
#: Warp's CPU device) to 0.001 m/s on average and 0.010 m/s at worst (a gait that hardly moves, 0.0003
#: against 0.0107 m/s): this admits twice the worst fitness difference measured, and reports the rest.
CROSS_BACKEND_TOLERANCE = (0.02, 0.05)


@dataclass(frozen=True)
class ReplayResult:
    trial: StoredTrial
    outcome: TrialOutcome
    differences: list[Difference] = field(default_factory=list)
    wall_s: float = 0.0
    #: Why the trial was not replayed on its own backend (then it was compared within ``tolerance``).
    note: str | None = None
    #: (atol, rtol) of the comparison; None: bit for bit.
    tolerance: tuple[float, float] | None = None

    @property
    def exact(self) -> bool:
        return not self.differences


# --- finding the stored trials ---------------------------------------------------------------------------


def trials_of(
    store: Store, info: repo.CampaignInfo, *, trial_id: int | None = None, individual: str | int | None = None
) -> list[StoredTrial]:
    """The trial ``trial_id``, or every trial of ``individual`` (an id or ``"best"``), in repeat order.

    Only finished trials are returned: a pending or claimed trial has no outcome to reproduce.
    """
    if (trial_id is None) == (individual is None):
        raise UsageError("give one of --trial ID or --individual ID|best")
    if individual is not None:
        trials = repo.stored_trials(store, info.id, individual_id=_individual_id(store, info, individual))
    else:
        trials = repo.stored_trials(store, info.id, trial_id=trial_id)
    if not trials:
        what = f"trial {trial_id}" if trial_id is not None else f"individual {individual}"
        raise UsageError(f"campaign {info.name!r} has no {what}")
    unfinished = [t for t in trials if t.status not in repo.FINAL_TRIAL_STATUSES]
    if unfinished:
        ids = ", ".join(str(t.id) for t in unfinished)
        raise UsageError(
            f"trial(s) {ids} of campaign {info.name!r} have no outcome yet ({unfinished[0].status})"
        )
    return [_with_point(store, info, t) for t in trials]


def _with_point(store: Store, info: repo.CampaignInfo, trial: StoredTrial) -> StoredTrial:
    """A calibration trial with its panel point attached (its generation's recorded panel, point
    ``repeat``): what the loop ran it with."""
    panel = repo.panel_of_generation(store, info.id, trial.generation)
    if panel is None:
        return trial
    return dataclasses.replace(trial, point=panel["points"][trial.repeat])


def _individual_id(store: Store, info: repo.CampaignInfo, individual: str | int) -> int:
    if str(individual) == "best":
        best = repo.best_individual(store, info.id)
        if best is None:
            raise UsageError(f"campaign {info.name!r} has no finished generation, so no best individual yet")
        return best.id
    try:
        return int(individual)
    except ValueError:
        raise UsageError(f"--individual: expected an individual id or 'best', got {individual!r}") from None


def showcase(trials: list[StoredTrial]) -> StoredTrial:
    """The trial to show of an individual's repeats: the best score, the first repeat on ties."""
    return max(trials, key=lambda t: (t.score if t.score is not None else -math.inf, -t.repeat))


# --- the model it ran on ----------------------------------------------------------------------------------


class ModelChangedError(UsageError):
    """The stored trials were made under another model than the one this code builds: no replay can
    reproduce them, so none is compared."""


@dataclass(frozen=True)
class ModelCheck:
    """The model digest recorded with the campaign and the one this code builds for its file."""

    campaign: str
    task: str
    stored: str | None
    current: str | None

    @property
    def changed(self) -> bool:
        """The trials were made under a recorded model that this code no longer builds."""
        return self.stored is not None and self.stored != self.current

    @property
    def unrecorded(self) -> bool:
        """The campaign recorded no model (made before digests were), so a change cannot be ruled out."""
        return self.stored is None and self.current is not None

    def message(self) -> str:
        return (
            f"campaign {self.campaign!r}: its trials were made under model {identity.short(self.stored)} of "
            f"task {self.task}, this code builds model {identity.short(self.current)} (its model file, "
            "model code or world changed), so a replay cannot reproduce them and is not compared"
        )


def model_check(info: repo.CampaignInfo, spec: spec_module.CampaignSpec) -> ModelCheck:
    return ModelCheck(info.name, spec.task, info.model_digest, identity.current_digest(spec))


# --- running and comparing -------------------------------------------------------------------------------


def campaign_spec(info: repo.CampaignInfo) -> spec_module.CampaignSpec:
    """The campaign file kept with the campaign (``repository.stored_spec``)."""
    return repo.stored_spec(info)


def trial_spec(spec: spec_module.CampaignSpec, trial: StoredTrial, *, timeout: bool = True) -> TrialSpec:
    """The spec the campaign loop sent for this trial, built by the loop's own ``trial_spec``
    (``timeout=False`` leaves the wall-clock limit out)."""
    return loop_trial_spec(spec, trial.id, dict(trial.params), trial.seed, timeout=timeout, point=trial.point)


def replay(
    spec: spec_module.CampaignSpec, trial: StoredTrial, observer: Observer | None = None, fps: float = 25.0
) -> ReplayResult:
    """Run the trial again (shown to ``observer`` if given) and compare the outcome with the stored one."""
    if observer is not None and not get_task(spec.task).observable:
        raise UsageError(f"task {spec.task} is analytic: it has no simulated rollout to show")
    start = time.perf_counter()
    note = None
    if trial.backend == warp_backend.BACKEND:
        device, note = _warp_device(trial.device)
        if observer is not None:
            note = "a shown replay draws C MuJoCo's rollout"
        if note is None:
            assert device is not None
            outcome = warp_backend.evaluate([trial_spec(spec, trial)], device)[0]
            return ReplayResult(trial, outcome, compare(trial, outcome), time.perf_counter() - start)
    outcome = run_trial(trial_spec(spec, trial, timeout=observer is None), observer=observer, fps=fps)
    if note is not None:
        tolerance = CROSS_BACKEND_TOLERANCE
        differences = compare(trial, outcome, tolerance)
        note = (
            f"cannot replay on {warp_backend.BACKEND} ({trial.device}): {note}; replayed on C MuJoCo (cpu) "
            f"and compared within atol {tolerance[0]:g}, rtol {tolerance[1]:g}"
        )
        return ReplayResult(trial, outcome, differences, time.perf_counter() - start, note, tolerance)
    return ReplayResult(trial, outcome, compare(trial, outcome), time.perf_counter() - start)


def _warp_device(device: str | None) -> tuple[str | None, str | None]:
    """The Warp device a trial recorded, if it is here: (device, None), or (None, why not)."""
    why = warp_backend.available()
    if why is not None:
        return None, why
    try:
        return warp_backend.resolve_device(device or "cpu"), None
    except warp_backend.WarpUnavailableError as exc:
        return None, str(exc)


def compare(
    stored: StoredTrial, outcome: TrialOutcome, tolerance: tuple[float, float] | None = None
) -> list[Difference]:
    """Every recorded field that differs, as the store would have recorded ``outcome`` (outcome_row); with a
    ``tolerance`` (atol, rtol), numbers within it count as equal and the error text is not compared (it
    names the backend's own diagnostics)."""
    ok = outcome.status == "ok"
    pairs: list[tuple[str, Any, Any]] = [
        ("status", stored.status, outcome.status),
        ("fitness", stored.fitness, outcome.fitness if ok else None),
        ("success", bool(stored.success), bool(outcome.success) if ok else False),
        ("sim_seconds", stored.sim_seconds, outcome.sim_seconds),
    ]
    if stored.status != "timeout" and tolerance is None:  # a timeout's message names the moment it fired
        pairs.append(("error", stored.error, outcome.error))
    differences = [Difference(name, a, b) for name, a, b in pairs if not same(a, b, tolerance)]
    stored_metrics, replayed_metrics = stored.metrics or {}, outcome.metrics
    for key in sorted(set(stored_metrics) | set(replayed_metrics)):
        a, b = stored_metrics.get(key, _MISSING), replayed_metrics.get(key, _MISSING)
        if not same(a, b, tolerance):
            differences.append(Difference(f"metrics.{key}", a, b))
    return differences


class _Missing:
    def __repr__(self) -> str:
        return "(missing)"


_MISSING = _Missing()


def same(a: Any, b: Any, tolerance: tuple[float, float] | None = None) -> bool:
    """Equal bit for bit: floats by their IEEE 754 bytes (so -0.0 differs from 0.0), NaN equal to NaN; with
    a ``tolerance`` (atol, rtol), numbers within ``atol + rtol * |a|`` of each other."""
    if isinstance(a, bool) or isinstance(b, bool):
        return type(a) is type(b) and a == b
    if isinstance(a, float) or isinstance(b, float):
        if not (_is_float(a) and _is_float(b)):
            return False
        x, y = float(a), float(b)
        if tolerance is not None and math.isfinite(x) and math.isfinite(y):
            return abs(x - y) <= tolerance[0] + tolerance[1] * abs(x)
        return (math.isnan(x) and math.isnan(y)) or struct.pack("<d", x) == struct.pack("<d", y)
    return a == b


def _is_float(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


# --- showing it --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Video:
    path: Path
    frames: int
    backend: str | None
    render_s: float


def record(
    spec: spec_module.CampaignSpec,
    trial: StoredTrial,
    path: str | Path,
    fps: float = 25.0,
    width: int = 320,
    height: int = 240,
    quality: bool = False,
) -> tuple[ReplayResult, Video]:
    """Replay the trial, drawing it offscreen, and write the frames to ``path`` (.gif or .mp4)."""
    from workers.render import FrameRecorder, RenderError, VideoFile

    try:
        video = VideoFile(path, fps)
        if not get_task(spec.task).observable:
            raise UsageError(f"task {spec.task} is analytic: it has no simulated rollout, so no video")
        with FrameRecorder(width, height, quality=quality, sink=video.append) as recorder:
            result = replay(spec, trial, observer=recorder, fps=fps)
            recorder.check()
            backend = recorder.backend
        start = time.perf_counter()
        written = video.close()
    except RenderError as exc:
        raise UsageError(str(exc)) from None
    render_s = result.wall_s + time.perf_counter() - start
    return result, Video(written, video.count, backend, render_s)


def view(spec: spec_module.CampaignSpec, trial: StoredTrial) -> ReplayResult:
    """Replay the trial in MuJoCo's interactive viewer, in real time; returns when its window is closed."""
    if not get_task(spec.task).observable:
        raise UsageError(f"task {spec.task} is analytic: it has no simulated rollout to show")
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise UsageError(
            "--viewer needs a display and none is set (DISPLAY / WAYLAND_DISPLAY); "
            "on a headless machine use --video FILE.mp4 instead"
        )
    viewer = _ViewerObserver()
    try:
        result = replay(spec, trial, observer=viewer, fps=60.0)
        if viewer.error is not None:
            raise UsageError(f"the viewer failed: {viewer.error}")
        viewer.wait()
    finally:
        viewer.close()
    return result


class _ViewerObserver:
    """Shows each frame in mujoco.viewer's passive window, paced to simulated time. Mouse perturbations
    in the window would act on the rollout: the comparison afterwards says whether it stayed exact."""

    def __init__(self) -> None:
        self.handle: Any = None
        self.error: Exception | None = None
        self._t0 = 0.0

    def __call__(self, model: Any, data: Any) -> None:
        if self.error is not None:
            return
        try:
            if self.handle is None:
                import mujoco.viewer

                self.handle = mujoco.viewer.launch_passive(
                    model, data, show_left_ui=False, show_right_ui=False
                )
                self._t0 = time.perf_counter() - data.time
            if not self.handle.is_running():
                return
            self.handle.sync()
            ahead = data.time - (time.perf_counter() - self._t0)
            if ahead > 0:
                time.sleep(ahead)
        except Exception as exc:  # noqa: BLE001 - reported after the rollout, never inside it
            self.error = exc

    def wait(self) -> None:
        while self.handle is not None and self.handle.is_running():
            time.sleep(0.1)

    def close(self) -> None:
        if self.handle is not None:
            self.handle.close()
