"""The Nao trial's trajectory pinned bit for bit: digests recorded from the trial before its hot path was
restructured for speed (issue 17, part 2), so that every stored Nao result stays reproducible.

Each configuration runs one trial twice: with an observer that hashes the physics state (qpos, qvel) and the
servo setpoints (ctrl) after every motion step, and plainly, as a campaign runs it (final full-physics state
and the Evaluation). The configurations cover the base set walking to the beacon and back (arrival, stop,
switch, turn), a gait that falls (supervisor resets), the real-world get-up rule with a heading error, the
reality-gap proxy world (latency, perception bias/noise/dropout, per-trial model draws), other cognition
rates, random Table-1 sets and commands, and the envelope probe (physics stepped one step at a time).

A changed digest means a changed trajectory: every stored Nao trial would replay differently. Do not update
the expected values unless the change is unavoidable and documented (see /work/notes or the commit message).
``python tests/nao/test_nao_trajectory_pin.py`` prints the digests of the code as it is. The digests hold for
the platform they were recorded on (MuJoCo 4.0.1's Linux x86-64 wheel, glibc's libm), where the stored
results were made; elsewhere the physics and libm may round differently, and the test is skipped.
"""

from __future__ import annotations

import hashlib
import platform
import random
import struct
import tomllib
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from workers.nao.constants import PARAMETERS
from workers.nao.envelope import EnvelopeProbe
from workers.nao.rollout import BeaconTrial
from workers.nao.task import BEACON_WALK
from workers.nao.walk import WalkParameters
from workers.tasks.base import Evaluation

ROOT = Path(__file__).resolve().parents[2]
BASE = {p.name: p.base for p in PARAMETERS}
#: tests/nao/test_nao_task.py's gait that keeps falling.
FALLING = dict(BASE, frequency=1.0, short_constant=0.25, shift_constant=0.06)
PROXY_WORLD: dict[str, Any] = tomllib.loads((ROOT / "campaigns.d/nao_real_proxy.toml").read_text())["task"][
    "world"
]


def _uniform(seed: int) -> dict[str, float]:
    rng = random.Random(seed)
    return {p.name: rng.uniform(p.low, p.high) for p in PARAMETERS}


#: name -> (parameters, seed, options, world, with the envelope probe)
CONFIGS: dict[str, tuple[dict[str, float], int, dict[str, Any], dict[str, Any], bool]] = {
    "base_there_and_back": (BASE, 0, {"time_limit_s": 60.0, "end_on_arrival": False}, {}, False),
    "base_arrives": (BASE, 2, {"time_limit_s": 40.0}, {}, False),
    "falling_supervisor": (FALLING, 0, {"time_limit_s": 12.0}, {}, False),
    "falling_getup": (
        FALLING,
        1,
        {"time_limit_s": 12.0},
        {"getup_time_s": 3.0, "getup_yaw_noise": 0.1},
        False,
    ),
    "proxy_world": (BASE, 5, {"time_limit_s": 12.0}, PROXY_WORLD, False),
    "proxy_world_falling": (FALLING, 3, {"time_limit_s": 12.0}, PROXY_WORLD, False),
    "latency_cognition_10": (
        BASE,
        4,
        {"time_limit_s": 10.0, "cognition_hz": 10, "forward_command": 0.16, "max_turn_command": 0.2},
        {"latency_steps": 2},
        False,
    ),
    "uniform_cognition_100": (_uniform(11), 7, {"time_limit_s": 8.0, "cognition_hz": 100}, {}, False),
    "uniform_turning": (
        _uniform(12),
        8,
        {"time_limit_s": 8.0, "turn_gain": 1.0, "max_turn_command": 0.2, "start_yaw_noise": 0.5},
        {},
        False,
    ),
    "base_probe": (BASE, 1, {"time_limit_s": 8.0}, {}, True),
}

#: The platform the digests were recorded on.
RECORDED_ON = pytest.mark.skipif(
    not (mujoco.__version__ == "4.0.1" and platform.system() == "Linux" and platform.machine() == "x86_64"),
    reason="trajectory digests recorded with MuJoCo 4.0.1 on Linux x86-64",
)

#: Recorded from the code before the restructuring: name -> (per-motion-step digest, final-state digest).
EXPECTED: dict[str, tuple[str, str]] = {
    "base_there_and_back": ("0c502d7a485a84c1fe9e8db127f6894c", "9e7a0db57c36c7f4af79d1b16d5609a9"),
    "base_arrives": ("1fb3e9725d5329e3bd9b40179b00d156", "f9a6132546b29150716d24701762e770"),
    "falling_supervisor": ("0978fac141b8f9744f106a7345848f8e", "1b4494091caaaf2eeb98cff8957aa291"),
    "falling_getup": ("fe2288d69ac5bef1052e5f4df40db7fd", "f307412f5510cdbee7b8ad85690f4994"),
    "proxy_world": ("4900a4b80b864278d7e67a7a69fdb0e7", "1be0932536b63547fd09b6d8d9bbe469"),
    "proxy_world_falling": ("c8477efead1a4019eb46ecd0802636dd", "4effbe0ce456da48d631b7b482586c45"),
    "latency_cognition_10": ("3707df33a2a9bc6b01b1741e780d2498", "a5d0ae3f16bfac46e1ca483c983bbe96"),
    "uniform_cognition_100": ("e134e7a9123b12ea43a6eb750d7081a9", "50875c3e713ee4a44e7b3da33c0aa2d1"),
    "uniform_turning": ("8758c56ad7e749452e1b6a42385b012f", "44cb9ddcbe7db6f49fc99fe46cd93fdf"),
    "base_probe": ("89bee2ee65f433bd1de72c1ba4b4f146", "978867a10d09d6dd6d29d7f4cd224aef"),
}


def _evaluation_bytes(result: Evaluation) -> bytes:
    numbers = [result.fitness, float(result.success), result.sim_seconds]
    numbers += [result.metrics[k] for k in sorted(result.metrics)]
    return b"".join(struct.pack("<d", float(v)) for v in numbers) + ",".join(sorted(result.metrics)).encode()


def _trial(name: str) -> tuple[BeaconTrial, bool]:
    params, seed, options, world, probe = CONFIGS[name]
    options = BEACON_WALK.resolve_options(options)
    full = BEACON_WALK.full_world(world)
    perturbation = BEACON_WALK.perturbation(full, seed)
    model = BEACON_WALK.model(full, seed)
    walk = WalkParameters.from_mapping(params)
    return BeaconTrial(model, walk, seed, options, full, perturbation=perturbation), probe


def digests(name: str) -> tuple[str, str, Evaluation]:
    """(per-motion-step digest, final digest, the plain run's Evaluation) of one configuration."""
    trial, with_probe = _trial(name)
    steps = hashlib.sha256()

    def observer(m: mujoco.MjModel, d: mujoco.MjData) -> None:
        steps.update(d.qpos.tobytes())
        steps.update(d.qvel.tobytes())
        steps.update(d.ctrl.tobytes())

    probe = EnvelopeProbe(trial.model) if with_probe else None
    observed = trial.run(None, observer=observer, probe=probe)
    steps.update(_evaluation_bytes(observed))
    if probe is not None:
        summary = probe.summary(observed.metrics["forward_speed"] * probe.walk_time)
        steps.update(repr(sorted(summary.items())).encode())

    plain, _ = _trial(name)
    result = plain.run(None, probe=EnvelopeProbe(plain.model) if with_probe else None)
    final = hashlib.sha256()
    state = np.empty(mujoco.mj_stateSize(plain.model, mujoco.mjtState.mjSTATE_FULLPHYSICS))
    mujoco.mj_getState(plain.model, plain.data, state, mujoco.mjtState.mjSTATE_FULLPHYSICS)
    final.update(state.tobytes())
    final.update(plain.data.ctrl.tobytes())
    final.update(_evaluation_bytes(result))
    return steps.hexdigest()[:32], final.hexdigest()[:32], result


@RECORDED_ON
@pytest.mark.parametrize("name", list(CONFIGS))
def test_trajectory_is_bit_for_bit_the_recorded_one(name: str) -> None:
    per_step, final, result = digests(name)
    assert (per_step, final) == EXPECTED[name]


def test_the_configurations_cover_falls_and_arrivals() -> None:
    """The pinned set exercises what it claims to (recorded with the digests)."""
    falls = {name: digests(name)[2].metrics["falls"] for name in ("falling_supervisor", "falling_getup")}
    assert all(f >= 1 for f in falls.values()), falls
    assert digests("base_arrives")[2].success


if __name__ == "__main__":
    for key in CONFIGS:
        a, b, r = digests(key)
        print(f'    "{key}": ("{a}", "{b}"),  # falls {r.metrics["falls"]:g}, success {r.success}')
