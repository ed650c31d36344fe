"""What the batched-executor tests share: Warp's CPU device, started once a session, and brief Cheetah trials.

Every test here runs one model (the Table-2 world of ``cheetah.run``) on Warp's CPU device, so the session
compiles its kernels once, or loads them from Warp's kernel cache (``WARP_CACHE_PATH``, default the user's
cache directory, shared by every test process and session: the first run on a machine pays 20-90 s, later
ones a few seconds). Trials are fractions of a second of simulated time: on the CPU device a step of a few
worlds costs milliseconds, about a hundred times C MuJoCo's.
"""

from __future__ import annotations

from collections.abc import Callable

import pytest

from workers.contract import TrialSpec

#: The Table-2 world (seed 001, section 8): one compiled model for every test here.
WORLD = {"spring_fore": 2100.0, "spring_hind": 3500.0, "foot_friction": -1.0}
#: Table-2 trot configurations (grid points of campaigns.d/cheetah_t2_trot.toml), a fixed sample.
POINTS = [
    {"omega_swing": 6.0, "omega_stance": 4.0, "amplitude": 0.7, "offset_fore": -0.2, "offset_hind": -0.4},
    {"omega_swing": 7.0, "omega_stance": 5.0, "amplitude": 0.8, "offset_fore": 0.0, "offset_hind": -0.2},
    {"omega_swing": 8.0, "omega_stance": 6.0, "amplitude": 0.9, "offset_fore": 0.2, "offset_hind": 0.0},
    {"omega_swing": 9.0, "omega_stance": 7.0, "amplitude": 1.0, "offset_fore": 0.4, "offset_hind": 0.2},
    {"omega_swing": 9.0, "omega_stance": 4.0, "amplitude": 0.7, "offset_fore": 0.4, "offset_hind": -0.4},
    {"omega_swing": 6.0, "omega_stance": 7.0, "amplitude": 1.0, "offset_fore": -0.2, "offset_hind": 0.2},
]


@pytest.fixture(scope="session")
def warp_cpu() -> str:
    """Warp's CPU device, initialised once for the session; the tests are skipped without MuJoCo Warp."""
    from workers import warp_backend

    why = warp_backend.available()
    if why is not None:
        pytest.skip(f"MuJoCo Warp tests skipped: {why}")
    return warp_backend.resolve_device("cpu")


@pytest.fixture(scope="session")
def cheetah_specs() -> Callable[..., list[TrialSpec]]:
    """``cheetah_specs(settle_s, actuate_s, points=POINTS)``: one spec per point, trial ids from 1."""

    def make(
        settle_s: float, actuate_s: float, points: list[dict[str, float]] | None = None
    ) -> list[TrialSpec]:
        options = {"gait": "trot", "settle_s": settle_s, "actuate_s": actuate_s}
        return [
            TrialSpec(trial_id=i + 1, task="cheetah.run", params=p, seed=0, options=options, world=WORLD)
            for i, p in enumerate(POINTS if points is None else points)
        ]

    return make
