"""An executor that starts Ray itself: quiet, and shut down by close(). Costs one ray.init of its own."""

from __future__ import annotations

import logging
import os
import shutil
import signal
import time

import pytest

from campaign.executors.base import Retry
from campaign.executors.ray_executor import RayExecutor

pytestmark = pytest.mark.ray


def test_executor_starts_a_quiet_local_ray_and_shuts_it_down(helpers, capfd, caplog) -> None:
    import ray

    if ray.is_initialized():
        ray.shutdown()  # the session's shared instance; the next test that needs it starts it again
    capfd.readouterr()  # what that instance printed (earlier tests' worker deaths) is not this test's
    caplog.set_level(logging.INFO, logger="campaign.executors.ray_executor")
    specs = [helpers.sphere(i, delay_s=0.3) for i in range(4)]
    executor = RayExecutor(workers=2, batch_size=1)
    try:
        items = []
        for item in executor.run(specs):
            items.append(item)
            if len(items) == 1:
                assert ray.is_initialized()
                killed = executor.worker_pids()[0]
                os.kill(killed, signal.SIGKILL)
        session_dir = ray._private.worker._global_node.get_session_dir_path()
        deadline = time.monotonic() + 3
        while "ray (raylet)" not in caplog.text and time.monotonic() < deadline:
            time.sleep(0.05)  # Ray's own message about the death arrives on a thread of its own
    finally:
        executor.close()
    assert not ray.is_initialized(), "close() must shut down the Ray instance the executor started"
    shutil.rmtree(session_dir, ignore_errors=True)

    assert any(isinstance(i, Retry) for i in items)
    assert sorted(i.trial_id for i in items if not isinstance(i, Retry)) == [0, 1, 2, 3]
    printed = capfd.readouterr()
    terminal = printed.out + printed.err
    assert "ray (raylet)" in caplog.text, "Ray's worker-death message should reach the log"
    for noise in ("died", "INFO", "Started a local Ray"):
        assert noise not in terminal, f"Ray printed (pid {killed} killed): {terminal!r}"
