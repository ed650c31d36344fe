"""Shared fixtures: a fresh store per test on SQLite and, where a server answers, on PostgreSQL.

The PostgreSQL server is named by ``CAMPAIGN_TEST_PG`` (default: the local one, trust auth, database
``test``). Each test gets a database of its own, dropped afterwards. When no server answers, the PostgreSQL
variants are skipped and the run says so in its summary.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable, Iterator
from contextlib import AbstractContextManager, contextmanager
from pathlib import Path
from typing import Any

import pytest

PG_ADMIN_URL = os.environ.get("CAMPAIGN_TEST_PG", "postgresql://postgres@127.0.0.1:5432/test")

_pg_available: bool | None = None


def pg_available() -> bool:
    global _pg_available
    if _pg_available is None:
        try:
            import psycopg

            with psycopg.connect(PG_ADMIN_URL, connect_timeout=3):
                _pg_available = True
        except Exception:  # noqa: BLE001 - any failure means "no server to test against"
            _pg_available = False
    return _pg_available


@pytest.fixture
def sqlite_url(tmp_path) -> str:
    return f"sqlite:///{tmp_path / 'campaigns.db'}"


@contextmanager
def _pg_database(prefix: str) -> Iterator[str]:
    """A fresh PostgreSQL database named ``prefix`` and a random suffix, dropped afterwards; the test that
    asks for one is skipped (and says so) when no server answers."""
    if not pg_available():
        pytest.skip(f"PostgreSQL tests skipped: no server answers at {PG_ADMIN_URL}")
    import psycopg

    name = f"{prefix}_{uuid.uuid4().hex[:12]}"
    with psycopg.connect(PG_ADMIN_URL, autocommit=True) as conn:
        conn.execute(f'CREATE DATABASE "{name}"')
    base = PG_ADMIN_URL.rsplit("/", 1)[0].replace("postgresql://", "postgresql+psycopg://", 1)
    try:
        yield f"{base}/{name}"
    finally:
        with psycopg.connect(PG_ADMIN_URL, autocommit=True) as conn:
            conn.execute(f'DROP DATABASE IF EXISTS "{name}" WITH (FORCE)')


@pytest.fixture(scope="session")
def pg_database() -> Callable[[str], AbstractContextManager[str]]:
    """``with pg_database(prefix) as url``: a fresh PostgreSQL database for a fixture wider than one test
    (``pg_url`` is the per-test one)."""
    return _pg_database


@pytest.fixture
def pg_url() -> Iterator[str]:
    with _pg_database("campaign_test") as url:
        yield url


@pytest.fixture(params=["sqlite", pytest.param("postgres", marks=pytest.mark.postgres)])
def store_url(request) -> str:
    """The same test against both backends."""
    return request.getfixturevalue("sqlite_url" if request.param == "sqlite" else "pg_url")


# Columns that legitimately differ between two runs of the same campaign: wall-clock times and lease
# bookkeeping. Everything else must be equal, bit for bit, between an interrupted and an uninterrupted run.
VOLATILE_COLUMNS = {
    "created_at",
    "updated_at",
    "finished_at",
    "closed_at",
    "started_at",
    "wall_seconds",
    "owner",
    "lease_expires_at",
    "lease_owner",
    "epoch",
    "versions",
}


def store_snapshot(url: str, *, ignore: set[str] = frozenset()) -> dict[str, list[tuple]]:
    """Every table's rows keyed by natural keys (campaign name, generation, member, repeat), in that order.

    Surrogate ids are left out: a PostgreSQL sequence is not rolled back with a crashed transaction, so ids
    may differ between runs that stored identical results.
    """
    from sqlalchemy import create_engine, select

    from campaign.store.models import Campaign, Generation, Individual, Trial

    skip = VOLATILE_COLUMNS | set(ignore)

    def cols(model):  # type: ignore[no-untyped-def]
        return [
            c
            for c in model.__table__.columns
            if c.name not in skip and c.name != "id" and not c.name.endswith("_id")
        ]

    engine = create_engine(url)
    try:
        with engine.connect() as conn:
            snapshot = {
                "campaigns": conn.execute(select(*cols(Campaign)).order_by(Campaign.name)).all(),
                "generations": conn.execute(
                    select(Campaign.name, *cols(Generation))
                    .join(Campaign, Campaign.id == Generation.campaign_id)
                    .order_by(Campaign.name, Generation.number)
                ).all(),
                "individuals": conn.execute(
                    select(Campaign.name, Generation.number, *cols(Individual))
                    .join(Generation, Generation.id == Individual.generation_id)
                    .join(Campaign, Campaign.id == Individual.campaign_id)
                    .order_by(Campaign.name, Generation.number, Individual.member)
                ).all(),
                "trials": conn.execute(
                    select(Campaign.name, Generation.number, Individual.member, *cols(Trial))
                    .join(Individual, Individual.id == Trial.individual_id)
                    .join(Generation, Generation.id == Trial.generation_id)
                    .join(Campaign, Campaign.id == Trial.campaign_id)
                    .order_by(Campaign.name, Generation.number, Individual.member, Trial.repeat)
                ).all(),
            }
    finally:
        engine.dispose()
    return {k: [tuple(r) for r in v] for k, v in snapshot.items()}


@pytest.fixture
def snapshot():
    return store_snapshot


# -- Ray: one local instance for the whole test session ------------------------------------------------------
# ray.init costs 3-5 s and ray.shutdown 1-2 s on this machine, so tests share one instance. A test that needs
# a Ray of its own (a multi-node Cluster, an executor that starts Ray itself) shuts this one down; the next
# test asking for ``ray_local`` starts it again. Token authentication is off for tests: Ray reads the
# setting when it is imported, so it is set here, before any test can import it.
os.environ.setdefault("RAY_AUTH_MODE", "disabled")


def ray_init_local() -> None:
    """Start the shared local instance: 2 CPUs, no dashboard, Ray's logs kept quiet."""
    import logging

    import ray

    root = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
    paths = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep) if p]
    if root not in paths:
        os.environ["PYTHONPATH"] = os.pathsep.join([root, *paths])  # workers import this checkout
    ray.init(
        address="local",
        num_cpus=2,
        include_dashboard=False,
        log_to_driver=False,
        logging_level=logging.WARNING,
    )
    _ray_session_dirs.append(ray._private.worker._global_node.get_session_dir_path())


_ray_session_dirs: list[str] = []


@pytest.fixture(scope="session")
def _ray_session() -> Iterator[None]:
    """Shuts the shared instance down at the end and removes the session folders it left under /tmp/ray."""
    yield
    import shutil

    import ray

    if ray.is_initialized():
        ray.shutdown()
    for path in _ray_session_dirs:
        shutil.rmtree(path, ignore_errors=True)


@pytest.fixture
def ray_local(_ray_session: None) -> None:
    """A running local Ray instance shared with the other tests (started on first use)."""
    import ray

    if not ray.is_initialized():
        ray_init_local()


_REFERENCES: dict[str, str] = {}


def reference_snapshot(text: str, directory, ignore: set[str] = frozenset()) -> dict[str, list[tuple]]:  # type: ignore[no-untyped-def]
    """The store snapshot of an uninterrupted inline run of a campaign file; the run happens once a
    session."""
    if text not in _REFERENCES:
        from campaign import spec as spec_module
        from campaign.executors.inline import InlineExecutor
        from campaign.loop import CampaignRunner
        from campaign.store.engine import open_store

        url = f"sqlite:///{directory / f'reference-{len(_REFERENCES)}.db'}"
        store = open_store(url)
        try:
            CampaignRunner(store, spec_module.loads(text, "reference.toml"), InlineExecutor()).run()
        finally:
            store.dispose()
        _REFERENCES[text] = url
    return store_snapshot(_REFERENCES[text], ignore=ignore)


@pytest.fixture
def reference(tmp_path_factory):  # type: ignore[no-untyped-def]
    """``reference(text, ignore=...)``: the snapshot of an uninterrupted run of that campaign file."""
    directory = tmp_path_factory.mktemp("references")
    return lambda text, ignore=frozenset(): reference_snapshot(text, directory, ignore)


# -- model files: a copy the tasks load, to edit in a test (the model part of a campaign's identity) ---------


def clear_model_caches() -> None:
    """Forget every compiled model a worker module keeps (``functools`` caches), as a new process would."""
    for name, module in list(sys.modules.items()):
        if name.startswith("workers.") and module is not None:
            for value in list(vars(module).values()):
                if callable(getattr(value, "cache_clear", None)):
                    value.cache_clear()


@pytest.fixture
def model_files(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Callable[[str, str, str], None]]:
    """A copy of the model files that the tasks load; ``edit(relative, old, new)`` changes one of them."""
    import models

    copy = tmp_path / "models"
    shutil.copytree(Path(models.__file__).parent, copy, ignore=shutil.ignore_patterns("__pycache__", "*.py"))
    monkeypatch.setattr(models, "_ROOT", copy)
    clear_model_caches()

    def edit(relative: str, old: str, new: str) -> None:
        path = copy / relative
        text = path.read_text()
        assert text.count(old) == 1, f"{old!r} not found once in {relative}"
        path.write_text(text.replace(old, new))
        clear_model_caches()

    yield edit
    clear_model_caches()  # the next test loads the package's own files again


@pytest.fixture
def cheetah_digest(monkeypatch: pytest.MonkeyPatch) -> None:
    """``cheetah.run``'s own digest; a stand-in over the real compiled model if the task gives none yet."""
    from workers.tasks import get_task

    task = get_task("cheetah.run")
    if task.model_digest(options=task.resolve_options({}), world=task.resolve_world({})) is not None:
        return

    def stand_in(self: Any, *, options: dict[str, Any], world: dict[str, Any]) -> str:
        from workers.cheetah.model import CheetahWorld, compile_model
        from workers.physics import model_digest

        wld = self.resolve_world(world)
        model = compile_model(CheetahWorld(wld["spring_fore"], wld["spring_hind"], wld["foot_friction"]))
        settings = json.dumps({"options": self.resolve_options(options), "world": wld}, sort_keys=True)
        return hashlib.sha256(f"{model_digest(model)}\0{settings}".encode()).hexdigest()

    monkeypatch.setattr(type(task), "model_digest", stand_in)


SMALL_CAMPAIGN = """
[campaign]
name = "{name}"
seed = 1

[task]
name = "bench.sphere"
dimensions = 2

[strategy]
kind = "es"
population = 4
parents = 2

[evaluation]
repeats = 1

[stop]
generations = 2

[execution]
executor = "inline"
"""


@pytest.fixture(scope="session")
def small_campaign() -> Callable[..., str]:
    """The text of a small inline campaign file (bench.sphere, 4 members, 2 generations) named ``name``."""

    def text(name: str = "t") -> str:
        return SMALL_CAMPAIGN.replace("{name}", name)

    return text


# -- a coordinator run that a test stops at a known point, without racing it ---------------------------------
# The campaign's ``bench.sphere`` trials pass a turnstile (``hold_dir``, ``hold_after``: see
# ``workers/tasks/analytic.py``): the first ``hold_after`` pass, the next ones wait in a trial until the
# test releases them. So the test knows the run is mid-way (a ``held-*`` file appears) however fast or slow
# the machine is, asks it to stop, waits until the coordinator says it took the stop (its ``stopping (...)``
# line on stderr), and only then lets the held trials finish: the run cannot end before the stop is taken.

#: Generous limits for a loaded machine; a healthy run meets each event in well under a second.
EVENT_TIMEOUT_S = 120.0


class HeldRun:
    """``campaign start FILE --store URL`` in its own process group, its stderr read line by line."""

    def __init__(self, path: Path, url: str, gate: Path) -> None:
        self.gate = gate
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "campaign.cli", "start", str(path), "--store", url],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
            start_new_session=True,
        )
        self._lines: list[str] = []
        self._changed = threading.Condition()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            with self._changed:
                self._lines.append(line)
                self._changed.notify_all()
        with self._changed:
            self._lines.append("")  # end of stream
            self._changed.notify_all()

    @property
    def stderr(self) -> str:
        with self._changed:
            return "".join(self._lines)

    def wait_until_held(self) -> None:
        """Until a trial waits at the turnstile (the run is mid-way and cannot finish on its own)."""
        deadline = time.monotonic() + EVENT_TIMEOUT_S
        while not any(p.name.startswith("held-") for p in self.gate.iterdir()):
            assert self.proc.poll() is None, f"the run ended before a trial was held:\n{self.stderr}"
            assert time.monotonic() < deadline, "no trial reached the turnstile"
            time.sleep(0.01)

    def wait_for_line(self, text: str) -> None:
        """Until the coordinator has written a stderr line containing ``text``."""
        with self._changed:
            taken = self._changed.wait_for(
                lambda: any(text in line for line in self._lines) or (self._lines[-1:] == [""]),
                timeout=EVENT_TIMEOUT_S,
            )
            assert taken and any(text in line for line in self._lines), (
                f"no line with {text!r}:\n{''.join(self._lines)}"
            )

    def release(self) -> None:
        (self.gate / "release").touch()

    def finish(self) -> int:
        code = self.proc.wait(timeout=EVENT_TIMEOUT_S)
        self._reader.join(timeout=EVENT_TIMEOUT_S)
        return code

    def kill(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


@pytest.fixture
def held_run():  # type: ignore[no-untyped-def]
    """``held_run(path, url, gate)``: a ``HeldRun``, killed at the end of the test if it still runs."""
    runs: list[HeldRun] = []

    def make(path: Path, url: str, gate: Path) -> HeldRun:
        runs.append(HeldRun(path, url, gate))
        return runs[-1]

    yield make
    for run in runs:
        run.kill()
