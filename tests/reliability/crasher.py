"""A coordinator that SIGKILLs itself at a named point: run as a subprocess by the reliability tests.

Usage: python crasher.py STORE_URL CAMPAIGN_FILE POINT NTH [inline|ray|warp] [--pause MARKER]

POINT is one of the loop's hook names, or ``inside_tell`` (the middle of the strategy's tell), or, with the
warp executor, ``inside_batch`` (between two chunks of a batch's simulation, 20 steps each). The process
kills itself with SIGKILL the NTH time it reaches POINT, exactly as ``kill -9`` from outside would. With
``--pause MARKER`` it instead creates the file MARKER there and waits, alive and holding its lease, until it
is killed from outside: a test can then act while the coordinator is known to be mid-campaign, whatever the
machine's speed.
"""

from __future__ import annotations

import os
import signal
import sys


def main() -> None:
    args = sys.argv[1:]
    marker = None
    if "--pause" in args:
        at = args.index("--pause")
        marker = args[at + 1]
        del args[at : at + 2]
    url, path, point, nth = args[0], args[1], args[2], int(args[3])
    kind = args[4] if len(args) > 4 else "inline"
    from campaign import spec as spec_module
    from campaign.executors import ExecutorSettings, make_executor
    from campaign.loop import CampaignRunner
    from campaign.store.engine import open_store

    calls = {"n": 0}

    def maybe_die() -> None:
        calls["n"] += 1
        if calls["n"] == nth:
            if marker is None:
                os.kill(os.getpid(), signal.SIGKILL)
            open(marker, "w").close()
            signal.pause()  # until killed

    spec = spec_module.load(path)
    store = open_store(url)
    with make_executor(kind, ExecutorSettings(spec=spec, workers=2)) as executor:
        runner = CampaignRunner(store, spec, executor, hooks={point: maybe_die})
        if point == "inside_batch":
            executor.chunk_steps = 20  # type: ignore[attr-defined]
            executor.on_chunk = maybe_die  # type: ignore[attr-defined]
        if point == "inside_tell":
            tell = runner.strategy.tell

            def dying_tell(state, fitness):  # type: ignore[no-untyped-def]
                result = tell(state, fitness)
                maybe_die()
                return result

            runner.strategy.tell = dying_tell  # type: ignore[method-assign]
        runner.run()


if __name__ == "__main__":
    main()
