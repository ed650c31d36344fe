"""A coordinator run in a subprocess that a test stops at a known point, without racing it.

The campaign's ``bench.sphere`` trials pass a turnstile (``hold_dir``, ``hold_after``: see
``workers/tasks/analytic.py``): the first ``hold_after`` pass, the next ones wait in a trial until the test
releases them. So the test knows the run is mid-way (a ``held-*`` file appears) however fast or slow the
machine is, asks it to stop, waits until the coordinator says it took the stop (its ``stopping (...)`` line on
stderr), and only then lets the held trials finish: the run cannot end before the stop is taken, and it stops
with some trials done and others never started.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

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
