"""Seeing and moving results: ``export``, ``import``, ``plot``, ``replay``, ``report``."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from campaign.cli.common import EXIT_REPLAY_DIFFERS, INT64_MAX, StoreOption, app, command, out
from campaign.errors import UsageError

# The store and the modules doing the work are imported by the commands that use them: the command line
# starts without SQLAlchemy, pandas or MuJoCo.


@command(app)
def export(
    name: Annotated[str, typer.Argument()],
    format: Annotated[str, typer.Option("--format", help="csv or parquet")] = "csv",
    out_dir: Annotated[Path, typer.Option("--out", help="directory to write into")] = Path("exports"),
    store: StoreOption = None,
) -> None:
    """Write the campaign's tables as CSV or Parquet files."""
    from campaign.export import export_campaign
    from campaign.store import repository as repo
    from campaign.store.engine import open_store

    if format not in ("csv", "parquet"):
        raise UsageError(f"--format: expected csv or parquet, got {format!r}")
    st = open_store(store, create=False)
    repo.require_campaign(st, name)
    for path in export_campaign(st, name, format, out_dir):
        out.print(str(path))


@command(app, "import")
def import_(
    folder: Annotated[
        Path, typer.Argument(help="an export folder (campaign export ... --out DIR gives DIR/NAME)")
    ],
    store: StoreOption = None,
    name: Annotated[
        str | None, typer.Option(help="store under this name instead of the exported one")
    ] = None,
) -> None:
    """Read a campaign export (CSV or Parquet) into the store, in one transaction; ids are reassigned."""
    from campaign.importer import import_campaign
    from campaign.store.engine import display_url, resolve_url

    done = import_campaign(store, folder, name)
    rows = ", ".join(f"{n} {table}" for table, n in done.rows.items())
    out.print(f"imported {done.name} into {display_url(resolve_url(store))}: {rows}")


@command(app)
def plot(
    names: Annotated[
        list[str], typer.Argument(help="one or more campaigns: one panel per task, never a shared unit")
    ],
    out_file: Annotated[Path, typer.Option("--out", help="image file to write (.png)")],
    kind: Annotated[
        str | None,
        typer.Option(
            help="progress | heatmap | scatter | sorted | parallel | importance "
            "[default: progress; sorted for sweeps; given --x: heatmap for sweeps, else scatter]"
        ),
    ] = None,
    x: Annotated[
        str | None,
        typer.Option("--x", help="heatmap, scatter: parameter across (without --y: fitness against it)"),
    ] = None,
    y: Annotated[str | None, typer.Option("--y", help="heatmap, scatter: parameter up")] = None,
    store: StoreOption = None,
) -> None:
    """Plot campaigns: best so far per generation, a sweep's heatmap, fitness against parameters (scatter),
    sorted fitness, parallel coordinates or parameter importance, labelled in the task's fitness and unit.

    A heatmap needs a grid (grid, staged); the continuous values of es and cmaes campaigns get a scatter.
    """
    from campaign.plots import plot_campaigns
    from campaign.store.engine import open_store

    st = open_store(store, create=False)
    out.print(str(plot_campaigns(st, names, out_file, kind, x, y)))


@command(app)
def replay(
    name: Annotated[str, typer.Argument(help="campaign name")],
    individual: Annotated[
        str | None, typer.Option("--individual", help="an individual's id or 'best' (all its repeats)")
    ] = None,
    trial: Annotated[int | None, typer.Option("--trial", help="a trial's id", min=1, max=INT64_MAX)] = None,
    video: Annotated[
        Path | None, typer.Option("--video", help="render to FILE.mp4 or FILE.gif, offscreen")
    ] = None,
    viewer: Annotated[bool, typer.Option("--viewer", help="show it in MuJoCo's interactive viewer")] = False,
    fps: Annotated[float, typer.Option(help="video frames per simulated second", min=1.0, max=1000.0)] = 25.0,
    width: Annotated[int, typer.Option(help="video width in pixels", min=16, max=8192)] = 320,
    height: Annotated[int, typer.Option(help="video height in pixels", min=16, max=8192)] = 240,
    quality: Annotated[
        bool, typer.Option("--quality", help="shadows, reflections, antialiasing (slow without a GPU)")
    ] = False,
    store: StoreOption = None,
) -> None:
    """Run stored trials again and check they reproduce the stored outcome bit for bit (exit 6 if not).

    A campaign whose recorded model is not the one this code builds is not compared (exit 2).
    """
    from campaign import replay as rp
    from campaign.display import print_replay
    from campaign.store import repository as repo
    from campaign.store.engine import open_store

    if video is not None and viewer:
        raise UsageError("--video and --viewer: choose one")
    if individual is not None and individual.isdigit() and int(individual) > INT64_MAX:
        raise UsageError(f"--individual: no individual has id {individual[:40]}")
    st = open_store(store, create=False)
    info = repo.require_campaign(st, name)
    trials = rp.trials_of(st, info, trial_id=trial, individual=individual)
    spec = rp.campaign_spec(info)
    check = rp.model_check(info, spec)
    shown = rp.showcase(trials) if video is not None or viewer else None
    if check.changed:
        # Nothing to compare; a video or the viewer still shows these parameters under today's model.
        if shown is not None and video is not None:
            _, shown_clip = rp.record(spec, shown, video, fps, width, height, quality)
            out.print(f"trial {shown.id} of {info.name} ({shown.where}), under the current model")
            out.print(
                f"  video: {shown_clip.path} ({shown_clip.frames} frames at {fps:g} fps, "
                f"{shown_clip.backend})"
            )
        elif shown is not None:
            rp.view(spec, shown)
        raise rp.ModelChangedError(check.message())
    exact = True
    for t in trials:
        clip: rp.Video | None = None
        if t is shown and video is not None:
            result, clip = rp.record(spec, t, video, fps, width, height, quality)
        elif t is shown:
            result = rp.view(spec, t)
        else:
            result = rp.replay(spec, t)
        exact = print_replay(out, info.name, result) and exact
        if clip is not None:
            out.print(f"  video: {clip.path} ({clip.frames} frames at {fps:g} fps, {clip.backend})")
    if not exact and check.unrecorded:
        out.print(
            f"  (campaign {info.name} recorded no model digest: a model changed since it ran would explain "
            "this too)"
        )
    if not exact:
        raise typer.Exit(EXIT_REPLAY_DIFFERS)


@command(app)
def report(
    name: Annotated[str, typer.Argument(help="campaign name")],
    out_dir: Annotated[Path, typer.Option("--out", help="directory for index.html")],
    no_video: Annotated[bool, typer.Option("--no-video", help="leave the replay GIF out")] = False,
    store: StoreOption = None,
) -> None:
    """One self-contained HTML page: settings, lineage, generations, plots, best parameters, replay GIF."""
    from campaign.report import write_report
    from campaign.store.engine import open_store

    st = open_store(store, create=False)
    written = write_report(st, name, out_dir, video=not no_video)
    out.print(f"{written.path} ({written.seconds:.1f} s; {written.video})")
