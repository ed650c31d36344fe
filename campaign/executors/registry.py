"""The executors by name: what ``[execution] executor`` and ``--executor`` may say, and how each is built.

A kind is a name and a factory that builds the executor from ``ExecutorSettings`` (the campaign file, the
command line's overrides, the store and the live display). The factories import their executor only when
called, so naming the kinds (the spec's validation does) never imports Ray. ``make_executor`` and
``get_executor`` refuse an unknown kind with one line listing the known ones (``UnknownExecutorError``, a
UsageError: exit code 2).

Adding an executor: a subclass of ``campaign.executors.base.Executor`` in its own module, a factory here
decorated with ``@register("name")``, and a driver for it in ``tests/executors/test_contract.py`` (that test
fails for a registered kind it has no driver for).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

from campaign.errors import UsageError

if TYPE_CHECKING:
    from campaign.executors.base import Executor
    from campaign.spec import CampaignSpec
    from campaign.store.engine import Store


@dataclass(frozen=True)
class ExecutorSettings:
    """What a factory may use. ``spec`` gives the file's ``[execution]`` settings; ``workers`` and
    ``address`` override them (the command line's ``--workers``/``--ray-address``); ``progress`` is the live
    display (``campaign.display``), which an executor may tell what it waits for."""

    spec: CampaignSpec | None = None
    workers: int | None = None
    address: str | None = None
    verbose: bool = False
    store: Store | None = None
    progress: Any = None


Factory = Callable[[ExecutorSettings], "Executor"]

_FACTORIES: dict[str, Factory] = {}
_NEEDS_STORE: set[str] = set()


class UnknownExecutorError(UsageError):
    """An executor name that no factory is registered under; the message lists the known ones."""

    def __init__(self, kind: object) -> None:
        super().__init__(unknown_executor_message(kind))
        self.kind = kind


def register(name: str, needs_store: bool = False) -> Callable[[Factory], Factory]:
    """Register the decorated factory under ``name`` (a name registered twice is a programming error).
    ``needs_store``: the factory uses ``ExecutorSettings.store``, so the store must be open before it is
    called; the others are made first, so that their ``prepare_early`` overlaps the store's opening."""

    def decorate(factory: Factory) -> Factory:
        if name in _FACTORIES:
            raise ValueError(f"executor {name!r} is registered already")
        _FACTORIES[name] = factory
        if needs_store:
            _NEEDS_STORE.add(name)
        return factory

    return decorate


def needs_store(kind: str) -> bool:
    """Whether the factory registered under ``kind`` needs ``ExecutorSettings.store`` (``register``)."""
    get_executor(kind)
    return kind in _NEEDS_STORE


def executor_kinds() -> tuple[str, ...]:
    """The registered names, sorted."""
    return tuple(sorted(_FACTORIES))


def unknown_executor_message(kind: object) -> str:
    return f"unknown executor {kind!r}; known: {', '.join(executor_kinds())}"


def get_executor(kind: str) -> Factory:
    """The factory registered under ``kind``; UnknownExecutorError if none is."""
    try:
        return _FACTORIES[kind]
    except (KeyError, TypeError):
        raise UnknownExecutorError(kind) from None


def make_executor(kind: str, settings: ExecutorSettings | None = None) -> Executor:
    """Build the executor ``kind`` from ``settings`` (default: no file, no overrides)."""
    return get_executor(kind)(settings or ExecutorSettings())


# --- the shipped kinds ------------------------------------------------------------------------------


@register("inline")
def _inline(settings: ExecutorSettings) -> Executor:
    from campaign.executors.inline import InlineExecutor

    return InlineExecutor()


@register("ray")
def _ray(settings: ExecutorSettings) -> Executor:
    from campaign.executors.ray_executor import RayExecutor
    from campaign.spec import ExecutionSection

    execution = settings.spec.execution if settings.spec is not None else ExecutionSection()
    return RayExecutor(
        workers=settings.workers or execution.workers,
        address=settings.address or execution.ray_address,
        max_retries=execution.retries,
        trial_timeout_s=execution.timeout_s,
        batch_size=execution.batch_size,
        verbose=settings.verbose,
        report=settings.progress.message if settings.progress is not None else None,
    )


@register("external", needs_store=True)
def _external(settings: ExecutorSettings) -> Executor:
    from campaign.executors.external import ExternalExecutor

    if settings.store is None:
        raise UsageError("the external executor needs the store")
    progress = settings.progress

    def waiting(done: int, claimed: int, total: int) -> None:
        if progress is not None:
            progress.message(
                f"{done}/{total} trials reported, {claimed} claimed, {total - done - claimed} waiting for a "
                "robot (campaign trials next NAME)"
            )

    return ExternalExecutor(settings.store, on_wait=waiting)


@register("warp")
def _warp(settings: ExecutorSettings) -> Executor:
    from campaign.executors.warp_executor import WarpExecutor
    from campaign.spec import ExecutionSection

    execution = settings.spec.execution if settings.spec is not None else ExecutionSection()
    return WarpExecutor(
        device=execution.device, batch_size=execution.batch_size, trial_timeout_s=execution.timeout_s
    )
