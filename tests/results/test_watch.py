"""``campaign status --watch``: refreshes from the store while a campaign runs and exits once it finishes."""

from __future__ import annotations

import io
import subprocess
import sys
import time
from pathlib import Path

from rich.console import Console
from sqlalchemy import create_engine, update

from campaign.errors import StoreError, UsageError
from campaign.store import repository as repo
from campaign.store.engine import open_store
from campaign.store.models import Campaign
from campaign.watch import watch

from .campaigns import ES_SPHERE, build

SLOW = """
[campaign]
name = "slow_sphere"
seed = 1
[task]
name = "bench.sphere"
delay_s = 0.15
[strategy]
kind = "es"
population = 4
[stop]
generations = 3
[execution]
executor = "inline"
"""


def campaign_cli(*args: str) -> list[str]:
    return [sys.executable, "-c", "from campaign.cli import main; main()", *args]


def test_watch_follows_a_running_campaign_to_its_end(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'watch.db'}"
    spec = tmp_path / "slow.toml"
    spec.write_text(SLOW)
    running = subprocess.Popen(campaign_cli("start", str(spec), "--store", url), stdout=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            try:
                store = open_store(url, create=False)
                found = repo.get_campaign(store, "slow_sphere")
                store.dispose()
                if found is not None:
                    break
            except (StoreError, UsageError):
                pass
            time.sleep(0.1)
        watched = subprocess.run(
            campaign_cli("status", "slow_sphere", "--watch", "--interval", "0.3", "--store", url),
            capture_output=True,
            text=True,
            timeout=90,
            check=False,
        )
    finally:
        assert running.wait(timeout=90) == 0
    assert watched.returncode == 0, watched.stderr
    blocks = watched.stdout.split("--- ")[1:]
    assert blocks and blocks[-1].splitlines()[1].startswith("slow_sphere: finished")
    assert "generation 2/3 (closed): trials 4/4 done" in blocks[-1]


def test_watch_keeps_refreshing_until_the_campaign_is_finished(tmp_path: Path) -> None:
    url = f"sqlite:///{tmp_path / 'live.db'}"
    info = build(url, ES_SPHERE)
    engine = create_engine(url)

    def set_status(status: str) -> None:
        with engine.begin() as conn:
            conn.execute(update(Campaign).where(Campaign.id == info.id).values(status=status))

    set_status("running")
    sleeps: list[float] = []

    def sleep(seconds: float) -> None:  # the third refresh finds the campaign finished
        sleeps.append(seconds)
        if len(sleeps) == 2:
            set_status("finished")

    for terminal in (False, True):
        sleeps.clear()
        set_status("running")
        buffer = io.StringIO()
        console = Console(file=buffer, force_terminal=terminal, width=120)
        store = open_store(url, create=False)
        watch(store, [info.name], console, interval=0.5, sleep=sleep)
        store.dispose()
        assert sleeps == [0.5, 0.5]
        assert "es_sphere: finished" in buffer.getvalue()
        if not terminal:
            assert buffer.getvalue().count("--- ") == 3
    engine.dispose()
