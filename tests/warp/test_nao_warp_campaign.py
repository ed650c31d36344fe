"""A whole Nao campaign on the batched executor (Warp's CPU device, the Nao's closed-loop rollout): every
trial recorded on the batched backend, and a coordinator killed with SIGKILL in the middle of a batch resumes
to the rows of an uninterrupted run.

The Nao's default world, as in ``test_nao_batched.py``: the file shares that model's compiled kernels.
"""

from __future__ import annotations

import signal
import subprocess
import sys
from pathlib import Path

import pytest
from sqlalchemy import create_engine, text

CRASHER = Path(__file__).resolve().parents[1] / "reliability" / "crasher.py"

#: Two generations of two members, one batch each; trials of 0.2 s settling and 0.3 s walking: 50 motion
#: steps of 5 physics steps each.
SPEC = """
[campaign]
name = "nao_batched"
seed = 3

[task]
name = "nao.beacon_walk"
time_limit_s = 0.3

[strategy]
kind = "es"
population = 2
parents = 1

[stop]
generations = 2

[execution]
executor = "warp"
device = "cpu"
batch_size = 2
"""

pytestmark = pytest.mark.usefixtures("warp_cpu")


def _start(path: Path, url: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "campaign.cli", "start", str(path), "--store", url],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )


def _statuses(url: str) -> dict[tuple[str, str | None], int]:
    engine = create_engine(url)
    try:
        with engine.connect() as connection:
            rows = connection.execute(text("SELECT status, backend, count(*) FROM trials GROUP BY 1, 2"))
            return {(status, backend): count for status, backend, count in rows}
    finally:
        engine.dispose()


def test_a_nao_campaign_killed_mid_batch_resumes_to_the_uninterrupted_rows(tmp_path: Path, snapshot) -> None:  # type: ignore[no-untyped-def]
    """SIGKILL between two chunks of the second generation's batch. The crasher counts chunks of 20 physics
    steps (4 motion steps): 12 per batch of 50 motion steps, so the 18th is in the middle of generation 1's
    batch. Then ``campaign start`` resumes."""
    path = tmp_path / "nao_batched.toml"
    path.write_text(SPEC)
    reference = f"sqlite:///{tmp_path / 'reference.db'}"
    done = _start(path, reference)
    assert done.returncode == 0, done.stderr
    assert _statuses(reference) == {("ok", "mujoco_warp"): 4}

    crashed_url = f"sqlite:///{tmp_path / 'crashed.db'}"
    crashed = subprocess.run(
        [sys.executable, str(CRASHER), crashed_url, str(path), "inside_batch", "18", "warp"],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )
    assert crashed.returncode == -signal.SIGKILL, crashed.stderr
    # generation 0 recorded, generation 1 written and not yet told
    assert _statuses(crashed_url) == {("ok", "mujoco_warp"): 2, ("pending", None): 2}
    resumed = _start(path, crashed_url)
    assert resumed.returncode == 0, resumed.stderr
    assert snapshot(crashed_url) == snapshot(reference)
