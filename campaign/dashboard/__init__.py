"""``campaign dashboard``: a live, read-only web view of a store, in the browser.

The campaign list, one campaign's progress (best so far, generation mean with the spread over repeats),
its trials (filtered, sorted and paged in SQL), parallel coordinates, parameter importance, fitness against
each parameter, a sweep's heatmaps and threshold counts, the lineage, notes and tags, replay GIFs rendered
on demand, and campaigns compared. ``app`` is the Starlette application, ``views`` what each page shows,
``figures`` the plotly figure documents, ``replays`` the replay renderer and its cache, ``render`` the
child process a replay runs in; ``serve`` runs it all under uvicorn.

Imported only by ``campaign dashboard`` (Starlette, uvicorn and pandas load with it, not with the CLI).
"""

from __future__ import annotations

import ipaddress
import socket
from pathlib import Path

from campaign.errors import UsageError

__all__ = ["bind", "is_loopback", "serve"]


def is_loopback(host: str) -> bool:
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host.strip("[]")).is_loopback
    except ValueError:
        return False


def bind(host: str, port: int) -> socket.socket:
    """A listening socket on ``host``:``port`` (0: any free port); UsageError in one line if it cannot be."""
    try:
        infos = socket.getaddrinfo(host.strip("[]"), port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE)
    except (socket.gaierror, UnicodeError) as exc:
        raise UsageError(f"--host: cannot listen on {host!r}: {exc}") from None
    family, kind, proto, _, address = infos[0]
    sock = socket.socket(family, kind, proto)
    try:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(address)
        sock.listen(128)
    except OSError as exc:
        sock.close()
        raise UsageError(f"--port: cannot listen on {host}:{port}: {exc.strerror or exc}") from None
    sock.set_inheritable(True)
    return sock


def serve(
    store_url: str | None,
    host: str,
    port: int,
    cache: Path | None,
    poll_s: float,
    announce: object = print,
) -> None:
    """Open the store (read-only use; never created), listen, and serve until Ctrl-C or SIGTERM."""
    import uvicorn

    from campaign.dashboard.app import LOOPBACK_HOSTS, create_app
    from campaign.store.engine import display_url, open_store

    store = open_store(store_url, create=False)
    try:
        loopback = is_loopback(host)
        app = create_app(
            store, cache=cache, poll_s=poll_s, allowed_hosts=LOOPBACK_HOSTS if loopback else None
        )
        sock = bind(host, port)
        where = sock.getsockname()
        shown = f"[{where[0]}]" if ":" in where[0] else where[0]
        assert callable(announce)
        announce(
            f"dashboard of {display_url(store.url)} at http://{shown}:{where[1]}/ "
            "(read-only; Ctrl-C stops it)"
        )
        if not loopback:
            announce(
                f"warning: listening on {host}: anyone who can reach this address reads every campaign in "
                "the store, and can make it render replays (CPU time)"
            )
        config = uvicorn.Config(app, log_level="warning", access_log=False, lifespan="off")
        uvicorn.Server(config).run(sockets=[sock])
    finally:
        store.dispose()
