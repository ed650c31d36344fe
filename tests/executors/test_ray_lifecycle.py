"""An executor that starts Ray itself: quiet, its workers at the coordinator's priority, said in the log, and
shut down by close(). Costs one ray.init of its own."""

from __future__ import annotations

import logging
import os
import shutil
import signal
import tempfile
import time

import pytest

from campaign.executors.base import Retry
from campaign.executors.ray_executor import RayExecutor

pytestmark = pytest.mark.ray


def test_executor_starts_a_quiet_local_ray_and_shuts_it_down(helpers, capfd, caplog, monkeypatch) -> None:
    import ray

    # a Ray folder of its own, so that no Ray kept running on this machine is found and joined instead
    folder = tempfile.mkdtemp(prefix="rt", dir="/tmp")
    monkeypatch.setenv("RAY_TMPDIR", folder)

    if ray.is_initialized():
        ray.shutdown()  # the session's shared instance; the next test that needs it starts it again
    capfd.readouterr()  # what that instance printed (earlier tests' worker deaths) is not this test's
    caplog.set_level(logging.INFO, logger="campaign.executors.ray_executor")
    specs = [helpers.sphere(i, delay_s=0.3) for i in range(4)]
    said: list[str] = []
    executor = RayExecutor(workers=2, batch_size=1, report=said.append)
    try:
        items = []
        for item in executor.run(specs):
            items.append(item)
            if len(items) == 1:
                assert ray.is_initialized()
                pids = executor.worker_pids()
                mine = os.getpriority(os.PRIO_PROCESS, 0)
                assert [os.getpriority(os.PRIO_PROCESS, p) for p in pids] == [mine] * len(pids), (
                    "a Ray the executor starts leaves its workers at the coordinator's priority"
                )
                killed = pids[0]
                os.kill(killed, signal.SIGKILL)
        deadline = time.monotonic() + 60  # a hang guard only: the loop ends when the message is there
        while "ray (raylet)" not in caplog.text and time.monotonic() < deadline:
            time.sleep(0.05)  # Ray's own message about the death arrives on a thread of its own
    finally:
        executor.close()
    assert not ray.is_initialized(), "close() must shut down the Ray instance the executor started"
    shutil.rmtree(folder, ignore_errors=True)
    assert executor.ray_origin == "started"
    assert len(said) == 1 and said[0].startswith("ray: started a local Ray for this campaign (2 CPUs)")

    assert any(isinstance(i, Retry) for i in items)
    assert sorted(i.trial_id for i in items if not isinstance(i, Retry)) == [0, 1, 2, 3]
    printed = capfd.readouterr()
    terminal = printed.out + printed.err
    assert "ray (raylet)" in caplog.text, "Ray's worker-death message should reach the log"
    for noise in ("died", "INFO", "Started a local Ray"):
        assert noise not in terminal, f"Ray printed (pid {killed} killed): {terminal!r}"
