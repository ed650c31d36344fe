"""Replay GIFs of stored trials, rendered on demand in a child process and kept in a cache folder.

A replay is the trial run again from its stored spec and seed (``campaign.replay.record``: the trial's own
rollout, drawn offscreen through MuJoCo's EGL or OSMesa context), so it costs about the trial's simulated
time in CPU. It runs in a child process (``python -m campaign.dashboard.render``): a GL context and a
rollout of MuJoCo never share the server's process, a crash there is one failed replay, and the server's
event loop only waits on a pipe. One replay renders at a time; at most ``MAX_WAITING`` more wait, and any
beyond that are refused (the page says to try again), so a page of replay links cannot queue up hours of
work.

The cache is the folder the user names (``campaign dashboard --cache DIR``), else
``$XDG_CACHE_HOME/gait-campaign/replays`` (``~/.cache/...``), else one under the system temp folder. A file
is named by a digest of everything its pixels depend on (the store, the campaign's id, creation time and
file digest, the trial's id and seed, the size and frame rate), never by anything a request supplies, so a
request can name no path, and a campaign deleted and made again under the same id does not find the old
one's replays. Next to each GIF a small JSON file keeps what the replay found: whether it reproduced the
stored outcome bit for bit.
"""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import json
import os
import re
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from campaign.errors import CampaignError

#: GIF size and frame rate: small enough to render in about a trial's own time without a GPU.
WIDTH, HEIGHT, FPS = 320, 240, 10.0
#: Replays that may wait behind the one rendering; more are refused.
MAX_WAITING = 4
#: A replay that takes longer is stopped (a trial of the robot tasks simulates seconds, not minutes).
TIMEOUT_S = 600.0
#: What a cached file is called: the digest, hex.
NAME = re.compile(r"^[0-9a-f]{40}$")


class ReplayError(CampaignError):
    """A replay could not be made (no GL backend, an analytic task, a trial without an outcome, ...)."""


class ReplayBusyError(ReplayError):
    """Too many replays are waiting already."""


@dataclass(frozen=True)
class Replay:
    """A rendered replay: the GIF's cache name and what the replay found."""

    key: str
    frames: int
    #: ``exact`` (reproduced bit for bit), ``differs`` (with ``differences``), or ``model-changed``
    verdict: str
    message: str
    cached: bool


def default_folder() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "gait-campaign" / "replays"


def usable_folder(folder: Path | None) -> Path:
    """``folder`` (made if missing) or the default cache, else a folder under the system temp folder."""
    candidates = [folder] if folder is not None else [default_folder()]
    if folder is None:
        candidates.append(Path(tempfile.gettempdir()) / f"gait-campaign-replays-{os.getuid()}")
    for candidate in candidates:
        try:
            candidate.mkdir(mode=0o700, parents=True, exist_ok=True)
        except OSError:
            continue
        if os.access(candidate, os.W_OK | os.X_OK):
            return candidate
    named = candidates[0]
    raise ReplayError(f"--cache: cannot write to {named}")


def cache_key(store: str, campaign: dict[str, Any], trial_id: int, seed: int) -> str:
    """The digest a replay's files are named by (``NAME``)."""
    parts = [
        store,
        str(campaign["id"]),
        str(campaign["created_at"]),
        str(campaign["spec_hash"]),
        str(campaign.get("model_digest")),
        str(trial_id),
        str(seed),
        f"{WIDTH}x{HEIGHT}@{FPS:g}",
    ]
    return hashlib.sha1("\0".join(parts).encode(), usedforsecurity=False).hexdigest()


class Replays:
    """The renderer and its cache, for one store (``store_url``, handed to the child by environment, so a
    password in it never appears on a command line)."""

    def __init__(self, store_url: str, store_label: str, folder: Path) -> None:
        self.store_url = store_url
        self.store_label = store_label
        self.folder = folder
        self._rendering = asyncio.Semaphore(1)
        self._waiting = 0
        self._locks: dict[str, asyncio.Lock] = {}

    def gif(self, key: str) -> Path | None:
        """The cached GIF of ``key``, if there is one (``key`` must be a cache name)."""
        if not NAME.match(key):
            return None
        path = self.folder / f"{key}.gif"
        return path if path.is_file() else None

    def _cached(self, key: str) -> Replay | None:
        meta = self.folder / f"{key}.json"
        if not (self.folder / f"{key}.gif").is_file() or not meta.is_file():
            return None
        try:
            found = json.loads(meta.read_text(encoding="utf-8"))
            return Replay(key, int(found["frames"]), str(found["verdict"]), str(found["message"]), True)
        except (OSError, ValueError, KeyError, TypeError):
            return None

    async def replay(self, campaign: dict[str, Any], trial_id: int, seed: int) -> Replay:
        """The replay of trial ``trial_id`` of ``campaign`` (its id, name, created_at, spec_hash,
        model_digest), from the cache or rendered now."""
        key = cache_key(self.store_label, campaign, trial_id, seed)
        found = self._cached(key)
        if found is not None:
            return found
        lock = self._locks.setdefault(key, asyncio.Lock())
        if self._waiting >= MAX_WAITING + 1 and not lock.locked():
            raise ReplayBusyError(f"{self._waiting} replays are rendering or waiting: try again in a while")
        self._waiting += 1
        try:
            async with lock:
                found = self._cached(key)  # rendered by the request this one waited for
                if found is not None:
                    return found
                async with self._rendering:
                    return await self._render(key, int(campaign["id"]), trial_id)
        finally:
            self._waiting -= 1
            if not lock.locked() and self._locks.get(key) is lock:
                self._locks.pop(key, None)

    async def _render(self, key: str, campaign_id: int, trial_id: int) -> Replay:
        fd, partial = tempfile.mkstemp(prefix=f".{key}-", suffix=".gif", dir=self.folder)
        os.close(fd)
        command = [
            sys.executable,
            "-m",
            "campaign.dashboard.render",
            "--campaign-id",
            str(campaign_id),
            "--trial",
            str(trial_id),
            "--out",
            partial,
            "--width",
            str(WIDTH),
            "--height",
            str(HEIGHT),
            "--fps",
            str(FPS),
        ]
        env = {**os.environ, "CAMPAIGN_STORE": self.store_url}
        try:
            process = await asyncio.create_subprocess_exec(
                *command,
                stdout=asyncio.subprocess.PIPE,
                stderr=asyncio.subprocess.PIPE,
                stdin=asyncio.subprocess.DEVNULL,
                env=env,
            )
            try:
                out, err = await asyncio.wait_for(process.communicate(), TIMEOUT_S)
            except TimeoutError:
                process.kill()
                await process.wait()
                raise ReplayError(
                    f"the replay of trial {trial_id} took longer than {TIMEOUT_S:g} s"
                ) from None
            answer = _answer(out)
            if process.returncode != 0 or answer is None or "error" in answer:
                reason = (answer or {}).get("error") or _last_line(err) or f"exit code {process.returncode}"
                raise ReplayError(f"replay of trial {trial_id}: {reason}"[:500])
            meta = {k: answer[k] for k in ("frames", "verdict", "message")}
            meta_partial = self.folder / f".{key}.json.partial"
            meta_partial.write_text(json.dumps(meta), encoding="utf-8")
            os.replace(partial, self.folder / f"{key}.gif")
            os.replace(meta_partial, self.folder / f"{key}.json")
            return Replay(key, int(meta["frames"]), str(meta["verdict"]), str(meta["message"]), False)
        finally:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(partial)


def _answer(out: bytes) -> dict[str, Any] | None:
    lines = out.decode("utf-8", "replace").strip().splitlines()
    if not lines:
        return None
    try:
        answer = json.loads(lines[-1])
    except ValueError:
        return None
    return answer if isinstance(answer, dict) else None


def _last_line(err: bytes) -> str:
    lines = [line for line in err.decode("utf-8", "replace").splitlines() if line.strip()]
    return lines[-1].strip() if lines else ""
