"""The ray executor on a two-node ``ray.cluster_utils.Cluster``: a node removed mid-generation.

Marked slow: starting the two nodes takes 12-15 s on the 2-core development machine, more than the whole rest
of the executor suite. Run it with ``python -m pytest tests/executors -m slow``.
"""

from __future__ import annotations

import shutil
import time

import pytest

from campaign.executors.base import Retry
from campaign.executors.ray_executor import RayExecutor

pytestmark = [pytest.mark.ray, pytest.mark.slow]


def test_a_node_removed_mid_generation_and_every_trial_finishes(helpers) -> None:
    import ray
    from ray.cluster_utils import Cluster

    if ray.is_initialized():
        ray.shutdown()  # a cluster cannot share the session's local instance
    # Neither node_ip_address="127.0.0.1" nor a custom temp dir: with either, Cluster hangs or crashes here.
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 1, "include_dashboard": False})
    try:
        doomed = cluster.add_node(num_cpus=1)
        cluster.wait_for_nodes()
        specs = [helpers.sphere(i, delay_s=0.15) for i in range(16)]
        items = []
        # One CPU per node and SPREAD placement: each node holds one of the two actors.
        with RayExecutor(workers=2, address=cluster.address, batch_size=1) as executor:
            warm_up = time.monotonic() + 60
            while len(executor.worker_pids()) < 2 and time.monotonic() < warm_up:
                helpers.collect(executor, [helpers.sphere(900, delay_s=0.05)])  # both actors up
            assert len(executor.worker_pids()) == 2
            for item in executor.run(specs):
                items.append(item)
                if len(items) == 3:
                    assert len([n for n in ray.nodes() if n["Alive"]]) == 2
                    cluster.remove_node(doomed)
            assert executor.stats.worker_deaths == 1
        assert not ray.is_initialized(), "close() disconnects the driver it connected"
        assert len(cluster.list_all_nodes()) == 1
    finally:
        if ray.is_initialized():
            ray.shutdown()
        session_dir = cluster.head_node.get_session_dir_path()
        cluster.shutdown()
        shutil.rmtree(session_dir, ignore_errors=True)

    retries = [i for i in items if isinstance(i, Retry)]
    outcomes = {i.trial_id: i for i in items if not isinstance(i, Retry)}
    assert retries, "the removed node's actor was running a trial"
    assert sorted(outcomes) == list(range(16))
    assert all(outcomes[r.trial_id].attempt == r.attempt for r in retries)
    assert {k: helpers.comparable(v) for k, v in outcomes.items()} == helpers.inline_outcomes(specs)
