"""Fixtures of the dashboard tests: small campaigns run through the real loop, and the dashboard served over
real HTTP (uvicorn in a thread, on a free port of 127.0.0.1).

``serving(url)`` serves a store in this process; the browser tests start ``campaign dashboard`` itself as a
child process where the command line is part of what they test.
"""

from __future__ import annotations

import json
import threading
import urllib.error
import urllib.request
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from campaign import spec as spec_module
from campaign.executors.inline import InlineExecutor
from campaign.loop import CampaignRunner
from campaign.store import repository as repo
from campaign.store.engine import open_store

ES = """
[campaign]
name = "es_noisy"
seed = 5
[task]
name = "bench.sphere"
dimensions = 3
noise = 0.05
[strategy]
kind = "es"
population = 6
parents = 2
[evaluation]
repeats = 3
[stop]
generations = 4
[execution]
executor = "inline"
"""

CHILD = """
[campaign]
name = "es_child"
seed = 6
[task]
name = "bench.sphere"
dimensions = 3
noise = 0.05
[strategy]
kind = "es"
population = 4
[evaluation]
repeats = 2
[stop]
generations = 2
[start]
kind = "from"
from = "es_noisy"
spread = 0.05
[execution]
executor = "inline"
"""

GRID = """
[campaign]
name = "sweep"
seed = 3
[task]
name = "bench.rastrigin"
dimensions = 3
diverge_probability = 0.2
[strategy]
kind = "grid"
batch = 12
values = { x0 = [-1.0, 0.0, 1.0], x1 = { low = -1.0, high = 1.0, count = 4 }, x2 = [0.0, 0.5] }
[execution]
executor = "inline"
"""

#: A physics campaign small enough to replay in about a second: one Nao walk of 0.6 simulated seconds.
NAO = """
[campaign]
name = "nao_short"
seed = 4
[task]
name = "nao.beacon_walk"
time_limit_s = 0.6
[strategy]
kind = "grid"
values = { frequency = [1.15] }
[execution]
executor = "inline"
"""


def build(url: str, text: str) -> repo.CampaignInfo:
    store = open_store(url)
    try:
        return CampaignRunner(store, spec_module.loads(text, "test.toml"), InlineExecutor()).run().campaign
    finally:
        store.dispose()


def fill(url: str, physics: bool = False) -> None:
    """The analytic campaigns (an ES with repeats, its child, a sweep with failures), and with ``physics``
    a one-trial Nao sweep; notes and tags on the ES campaign."""
    for text in (ES, CHILD, GRID):
        build(url, text)
    if physics:
        build(url, NAO)
    store = open_store(url)
    try:
        info = repo.require_campaign(store, "es_noisy")
        repo.add_note(store, info.id, "first <b>look</b>: sigma too small?", "tester@host")
        repo.tag_campaign(store, info.id, "baseline")
    finally:
        store.dispose()


@dataclass
class Served:
    base: str

    def get(
        self, path: str, host: str | None = None, headers: dict[str, str] | None = None
    ) -> tuple[int, dict[str, str], bytes]:
        request = urllib.request.Request(self.base + path, headers=headers or {})
        if host is not None:
            request.add_header("Host", host)
        try:
            with urllib.request.urlopen(request, timeout=60) as response:
                return response.status, dict(response.headers.items()), response.read()
        except urllib.error.HTTPError as error:
            return error.code, dict(error.headers.items()), error.read()

    def json(self, path: str, status: int = 200) -> Any:
        code, _, payload = self.get(path)
        assert code == status, (path, code, payload[:500])
        return json.loads(payload)


@contextmanager
def serving(url: str, cache: Path) -> Iterator[Served]:
    """The dashboard of ``url`` on a free port, served by uvicorn in a thread of this process."""
    import uvicorn

    from campaign.dashboard import bind
    from campaign.dashboard.app import LOOPBACK_HOSTS, create_app

    store = open_store(url, create=False)
    app = create_app(store, cache=cache, poll_s=0.3, allowed_hosts=LOOPBACK_HOSTS)
    sock = bind("127.0.0.1", 0)
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning", access_log=False, lifespan="off"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    started = threading.Event()

    def wait() -> None:
        while not server.started and thread.is_alive():
            started.wait(0.02)

    wait()
    assert server.started, "the dashboard did not start"
    try:
        yield Served(f"http://127.0.0.1:{sock.getsockname()[1]}")
    finally:
        server.should_exit = True
        thread.join(timeout=30)
        sock.close()
        store.dispose()


@pytest.fixture(scope="module")
def sqlite_store(tmp_path_factory: pytest.TempPathFactory) -> str:
    url = f"sqlite:///{tmp_path_factory.mktemp('dashboard') / 'campaigns.db'}"
    fill(url)
    return url
