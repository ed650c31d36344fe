"""Running campaigns: ``start``, ``resume``, ``validate``; the run itself, with its signal handling."""

from __future__ import annotations

import contextlib
import dataclasses
import os
import signal
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Any

import typer

from campaign.cli.common import (
    EXIT_SIGNAL,
    AdoptOption,
    ExecutorOption,
    RayAddressOption,
    StoreOption,
    VerboseOption,
    WorkersOption,
    app,
    check_executor,
    command,
    err,
    out,
)
from campaign.errors import UsageError
from campaign.names import check_name

if TYPE_CHECKING:
    from campaign import spec as spec_module


@command(app)
def start(
    file: Annotated[Path, typer.Argument(help="campaign file (TOML)")],
    store: StoreOption = None,
    name: Annotated[str | None, typer.Option(help="store under this name instead of [campaign] name")] = None,
    executor: ExecutorOption = None,
    workers: WorkersOption = None,
    ray_address: RayAddressOption = None,
    verbose: VerboseOption = False,
    adopt_model: AdoptOption = False,
) -> None:
    """Start a campaign, or resume it if the store already holds it."""
    from campaign import spec as spec_module

    spec = spec_module.load(file)
    if name is not None:
        spec = spec.with_name(check_name(name, "--name"))
    _run(spec, store, executor, workers, ray_address, verbose, f"campaign start {file}", adopt_model)


@command(app)
def resume(
    name: Annotated[str, typer.Argument(help="campaign name")],
    store: StoreOption = None,
    executor: ExecutorOption = None,
    workers: WorkersOption = None,
    ray_address: RayAddressOption = None,
    verbose: VerboseOption = False,
    adopt_model: AdoptOption = False,
) -> None:
    """Resume a stored campaign from the campaign file text kept in the store."""
    from campaign.store import repository as repo
    from campaign.store.engine import open_store

    st = open_store(store, create=False)
    spec = repo.stored_spec(repo.require_campaign(st, name))
    st.dispose()
    _run(spec, store, executor, workers, ray_address, verbose, f"campaign resume {name}", adopt_model)


@command(app)
def validate(file: Annotated[Path, typer.Argument(help="campaign file (TOML)")]) -> None:
    """Check a campaign file; writes nothing."""
    from campaign import spec as spec_module

    spec = spec_module.load(file)
    out.print(
        f"{file}: ok: campaign {spec.name}, task {spec.task} ({spec.space.dim} searched parameters), "
        f"strategy {spec.strategy_kind}, {spec.evaluation.repeats} repeat(s) by {spec.evaluation.aggregate}"
    )


def _run(
    spec: spec_module.CampaignSpec,
    store_url: str | None,
    executor_kind: str | None,
    workers: int | None,
    address: str | None,
    verbose: bool,
    resume_hint: str,
    adopt_model: bool = False,
) -> None:
    from campaign.display import make_progress, print_summary
    from campaign.executors.registry import ExecutorSettings, make_executor, needs_store
    from campaign.loop import CampaignRunner, Interrupted, StopFlag
    from campaign.store.engine import display_url, open_store, resolve_url

    check_executor(executor_kind)
    _refuse_before_creating(spec, store_url)
    flag = StopFlag()
    flag.on_set.append(lambda: _say_stopping(flag.signal_name))
    previous = _install_signals(flag)
    kind = executor_kind or spec.execution.executor
    store = None
    try:
        with make_progress(out, spec) as progress:
            settings = ExecutorSettings(
                spec=spec, workers=workers, address=address, verbose=verbose, progress=progress
            )
            if needs_store(kind):
                store = open_store(store_url, create=True)
                settings = dataclasses.replace(settings, store=store)
            with make_executor(kind, settings) as executor:
                executor.prepare_early()  # a kept Ray's actors come up while the store opens
                if store is None:
                    store = open_store(store_url, create=True)
                progress.message(
                    f"campaign {spec.name}: store {display_url(resolve_url(store_url))}, executor {kind}"
                )
                runner = CampaignRunner(
                    store, spec, executor, progress=progress, stop_flag=flag, adopt_model=adopt_model
                )
                result = runner.run()
    except Interrupted as stop:
        err.print(
            f"stopped by {stop.signal_name}; what finished is stored. Resume with: {resume_hint}",
            soft_wrap=True,
        )
        raise typer.Exit(EXIT_SIGNAL.get(stop.signal_name, 130)) from None
    finally:
        _restore_signals(previous)
    assert store is not None  # opened before the runner ran
    info = result.campaign
    print_summary(out, store, info)
    verb = "resumed and finished" if result.resumed else "finished"
    out.print(f"campaign {info.name} {verb}: {result.stop_reason}")
    store.dispose()


def _refuse_before_creating(spec: spec_module.CampaignSpec, store_url: str | None) -> None:
    """What refuses a start on a store that does not exist yet, checked before the file is made, so that a
    refused start leaves no empty store behind: a ``start.from`` campaign cannot be in it."""
    from campaign.store.engine import resolve_url, sqlite_path

    path = sqlite_path(resolve_url(store_url))
    if path is not None and not path.exists() and spec.start.resolved_kind == "from":
        raise UsageError(
            f"{spec.source}: start.from: no campaign named {spec.start.from_!r}; the store {path} does not "
            "exist yet"
        )


def _install_signals(flag: Any) -> dict[signal.Signals, Any]:
    """SIGINT/SIGTERM set ``flag`` (the loop stops dispatching and records what finished); a second one
    raises KeyboardInterrupt. The previous handlers are returned for ``_restore_signals``."""
    previous: dict[signal.Signals, Any] = {}

    def handler(signum: int, _frame: Any) -> None:
        name = signal.Signals(signum).name
        if flag.is_set():
            raise KeyboardInterrupt
        flag.set(name)

    for sig in (signal.SIGINT, signal.SIGTERM):
        previous[sig] = signal.signal(sig, handler)
    return previous


def _say_stopping(reason: str | None) -> None:
    """Tell the terminal at once that a stop was taken (the run may take a while to finish its trials in
    flight). Called from a signal handler or the lease keeper's thread, so it writes the descriptor itself:
    a buffered stream that the progress display is writing may not be entered again."""
    line = f"stopping ({reason}): no new trials start; those in flight finish and are stored\n"
    with contextlib.suppress(OSError):
        os.write(2, line.encode())


def _restore_signals(previous: dict[signal.Signals, Any]) -> None:
    for sig, handler in previous.items():
        signal.signal(sig, handler)
