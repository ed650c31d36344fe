"""The ``campaign`` command line: a Typer app whose commands live in modules by use.

``common`` (the apps, consoles, shared options, the one error-to-exit-code mapping), ``running`` (start,
resume, validate), ``inspecting`` (list, status, show, best, lineage, table), ``trials`` (trials next/report),
``results`` (export, import, plot, replay, report), ``operating`` (stop, delete, rename, describe, note,
tag), ``db`` (db upgrade/current), ``dashboard`` (the web dashboard); ``--version``. What the commands
print is rendered by ``campaign.display``; the exit codes are listed in ``common``'s docstring and the README.
"""

from __future__ import annotations

import sys
from typing import Annotated

import typer

from campaign import __version__
from campaign.cli import dashboard, db, inspecting, operating, results, running, trials
from campaign.cli.common import EXIT_REPLAY_DIFFERS, EXIT_SIGNAL, app, err, out

__all__ = ["EXIT_REPLAY_DIFFERS", "EXIT_SIGNAL", "app", "err", "main", "out"]
_COMMANDS = (dashboard, db, inspecting, operating, results, running, trials)  # for the commands they register


def _print_version(value: bool) -> None:
    if value:
        out.print(f"gait-campaign {__version__}", markup=False)
        raise typer.Exit(0)


@app.callback()
def _root(
    version: Annotated[
        bool,
        typer.Option("--version", callback=_print_version, is_eager=True, help="print the version and exit"),
    ] = False,
) -> None:
    """Run gait-optimisation campaigns: MuJoCo trials on Ray, every result in SQLite or PostgreSQL."""


def main() -> None:
    try:
        app()
    except KeyboardInterrupt:
        err.print("interrupted")
        sys.exit(130)
