"""``campaign dashboard``: serve the live, read-only web dashboard of a store (``campaign.dashboard``)."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from campaign.cli.common import StoreOption, app, command, out

# Starlette, uvicorn, plotly and pandas are imported by the command: the command line starts without them.


@command(app)
def dashboard(
    store: StoreOption = None,
    host: Annotated[
        str,
        typer.Option(
            help="address to listen on; anything but a loopback address lets whoever reaches it read every "
            "campaign in the store and render replays (CPU time)"
        ),
    ] = "127.0.0.1",
    port: Annotated[int, typer.Option(help="port to listen on (0: any free one)", min=0, max=65535)] = 8080,
    cache: Annotated[
        Path | None,
        typer.Option(help="folder for replay GIFs [default: ~/.cache/gait-campaign/replays]"),
    ] = None,
    poll: Annotated[
        float, typer.Option(help="seconds between the pages' reads of the store", min=0.2, max=3600.0)
    ] = 2.0,
) -> None:
    """Serve a live web dashboard of the store: campaigns, progress, trials, charts, replays. Read-only."""
    from campaign.dashboard import serve

    def announce(line: str) -> None:
        out.print(line, markup=False, highlight=False)
        out.file.flush()

    serve(store, host, port, cache, poll, announce=announce)
