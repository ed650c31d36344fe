"""``campaign status --watch``: the status lines, refreshed from the store until the campaigns finish.

It reads the store alone, so it runs from any shell while a coordinator writes. On a terminal the block is
redrawn in place (rich Live); on a pipe or file a timestamped block is printed every interval instead.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from datetime import datetime

from rich.console import Console
from rich.live import Live
from rich.text import Text

from campaign.display import status_lines
from campaign.store import repository as repo
from campaign.store.engine import Store


def snapshot(store: Store, names: Sequence[str] | None) -> tuple[list[str], bool]:
    """The status lines of the named campaigns (every campaign if None) and whether all are finished."""
    infos = [repo.require_campaign(store, n) for n in names] if names else repo.list_campaigns(store)
    if not infos:
        return ["the store holds no campaign"], True
    lines = [line for info in infos for line in status_lines(store, info)]
    return lines, all(info.status == "finished" for info in infos)


def watch(
    store: Store,
    names: Sequence[str] | None,
    console: Console,
    interval: float = 2.0,
    sleep: Callable[[float], None] = time.sleep,
) -> None:
    """Show the status until every watched campaign is finished; Ctrl-C ends it early, quietly."""
    try:
        if console.is_terminal:
            _live(store, names, console, interval, sleep)
        else:
            _plain(store, names, console, interval, sleep)
    except KeyboardInterrupt:
        return


def _live(
    store: Store,
    names: Sequence[str] | None,
    console: Console,
    interval: float,
    sleep: Callable[[float], None],
) -> None:
    lines, finished = snapshot(store, names)
    with Live(_block(lines), console=console, auto_refresh=False, transient=False) as live:
        while not finished:
            sleep(interval)
            lines, finished = snapshot(store, names)
            live.update(_block(lines), refresh=True)


def _plain(
    store: Store,
    names: Sequence[str] | None,
    console: Console,
    interval: float,
    sleep: Callable[[float], None],
) -> None:
    while True:
        lines, finished = snapshot(store, names)
        console.print(f"--- {datetime.now():%H:%M:%S}", markup=False, highlight=False)
        for line in lines:
            console.print(line, markup=False, highlight=False, soft_wrap=True)
        if finished:
            return
        sleep(interval)


def _block(lines: list[str]) -> Text:
    return Text("\n".join(lines + [f"(refreshed {datetime.now():%H:%M:%S}; Ctrl-C to stop watching)"]))
