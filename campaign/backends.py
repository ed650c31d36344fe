"""Which simulator a campaign's trials ran on, and the rule that a campaign does not mix them unasked.

Every outcome records its backend and device (``trials.backend``/``device``, revision 0006): ``mujoco`` on
``cpu`` from the CPU executors (``inline``, ``ray``: ``workers.tasks.run_trial``), ``mujoco_warp`` on Warp's
device from the batched executor, nothing from a robot's report. Their numerics differ (single precision, a
different solver), so trials of one campaign from two of them do not compare like trials of one: a campaign
whose finished trials ran on one backend and device continues only on the same, unless its file says
``[execution] mix_backends = true``.

A trial finished before revision 0006 recorded nothing; only C MuJoCo on the CPU simulated trials then, so a
NULL backend reads as ``mujoco`` on ``cpu`` (``RECORDED_BEFORE``) for a task with a model, and as the
analytic backend for one without.
"""

from __future__ import annotations

from campaign.errors import UsageError
from campaign.executors.base import Executor
from campaign.spec import CampaignSpec
from campaign.store import repository as repo
from campaign.store.engine import Store
from workers.tasks import ANALYTIC_BACKEND, CPU_BACKEND, CPU_DEVICE, get_task

#: What a trial that recorded no backend ran on, for a task with a model (see the module text).
RECORDED_BEFORE = (CPU_BACKEND, CPU_DEVICE)


def describe(backend: str | None, device: str | None) -> str:
    """``mujoco_warp (cuda:0)``; ``not recorded`` for a trial that recorded none."""
    if backend is None:
        return "not recorded"
    return f"{backend} ({device})" if device else backend


def read_as(task: str, backend: str | None, device: str | None) -> tuple[str, str | None]:
    """A trial's recorded backend and device, a NULL backend read as what ran before revision 0006."""
    if backend is not None:
        return backend, device
    return RECORDED_BEFORE if get_task(task).observable else (ANALYTIC_BACKEND, CPU_DEVICE)


def check_not_mixed(store: Store, spec: CampaignSpec, campaign_id: int, executor: Executor) -> None:
    """Refuse, in one line naming the file and ``execution.mix_backends``, to run the campaign's trials on
    another backend or device than its finished trials ran on, unless the file allows mixing."""
    if spec.execution.mix_backends:
        return
    here = executor.simulates_on(spec.task)
    if here is None:
        return
    stored = {read_as(spec.task, b, d) for b, d in repo.trial_backends(store, campaign_id)}
    others = sorted(p for p in stored if p != here)
    if others:
        there = ", ".join(describe(b, d) for b, d in others)
        raise UsageError(
            f"{spec.source}: execution.mix_backends: campaign {spec.name!r} has trials run on {there}, "
            f"executor {executor.name} runs on {describe(*here)}; their numerics differ, so resume it on the "
            "same backend and device, or set mix_backends = true in [execution] to mix them"
        )
