"""The Cheetah trial's trajectory pinned bit for bit: digests recorded from the trial before its rollout,
servo setpoints and targets were restructured for speed (issue 17), so that every stored ``cheetah.run``
result stays reproducible.

Each configuration runs one trial as a campaign runs it and digests (a) the control sequence of
``CheetahRun._controls`` (what the Warp batched path steps too), (b) the qpos at the end of every 2.5 s of
simulated time (the rollout's chunks when the digests were recorded), (c) the full-physics state after every
physics step, the final one included, and (d) the Evaluation (fitness, success, sim_seconds, every metric).
The configurations cover members of the Table-2 trot, pace and bound sweeps, the stiff Table-1 world
(friction 1), a world with every calibration constant of ``campaigns.d/cheetah_calibrate.toml``'s search (and
the other two) off its default, gaits that tip over, a servo-saturating amplitude, the mirrored stance mapping
with CPG sub-steps, no settling, and a trial whose length is not a whole number of chunks.

A changed digest means a changed trajectory: every stored Cheetah trial would replay differently. Do not
update the expected values unless the change is unavoidable and documented (see /work/notes or the commit
message). ``python tests/cheetah/test_cheetah_trajectory_pin.py`` prints the digests of the code as it is. The
digests hold for the platform they were recorded on (MuJoCo 4.0.1's Linux x86-64 wheel, glibc's libm), where
the stored results were made; elsewhere the physics and libm may round differently, and the test is skipped.
"""

from __future__ import annotations

import hashlib
import platform
import struct
import tomllib
from pathlib import Path
from typing import Any

import mujoco
import numpy as np
import pytest

from workers.cheetah import cpg
from workers.cheetah.model import CheetahWorld, load_model
from workers.cheetah.task import RUN
from workers.tasks.base import Evaluation

ROOT = Path(__file__).resolve().parents[2]
#: The Table-2 sweeps' world (campaigns.d/cheetah_t2_*.toml): 2100 / 3500 N/m, infinite friction.
TABLE2: dict[str, Any] = tomllib.loads((ROOT / "campaigns.d/cheetah_t2_trot.toml").read_text())["task"][
    "world"
]
#: Table 1's stiff world (the task's defaults: 3000 / 5000 N/m, friction 1).
STIFF: dict[str, Any] = {}
_CALIBRATE = tomllib.loads((ROOT / "campaigns.d/cheetah_calibrate.toml").read_text())
#: Every constant the calibration searches, at a point inside its bounds (a third of the way up), plus the two
#: it leaves at their defaults: every ``_apply_calibration`` edit is exercised.
CALIBRATED: dict[str, Any] = dict(
    _CALIBRATE["task"]["world"],
    **{key: low + (high - low) / 3 for key, (low, high) in _CALIBRATE["calibrate"]["world"].items()},
    servo_block_mass=0.07,
    knee_horn_radius=0.012,
)
#: Simulated seconds between the qpos samples of digest (b).
SAMPLE_S = 2.5

#: name -> (parameters, options, world)
CONFIGS: dict[str, tuple[dict[str, float], dict[str, Any], dict[str, Any]]] = {
    # grid points of cheetah_t2_trot / _pace / _bound (their 4-value grids)
    "t2_trot": (
        {"omega_swing": 7.0, "omega_stance": 5.0, "amplitude": 0.8, "offset_fore": 0.0, "offset_hind": -0.2},
        {"gait": "trot"},
        TABLE2,
    ),
    "t2_trot_corner": (
        {"omega_swing": 9.0, "omega_stance": 4.0, "amplitude": 1.0, "offset_fore": 0.4, "offset_hind": 0.2},
        {"gait": "trot"},
        TABLE2,
    ),
    "t2_pace": (
        {
            "omega_swing": 10.0,
            "omega_stance": 16.0,
            "amplitude": 0.8,
            "offset_fore": 0.13,
            "offset_hind": -0.2,
        },
        {"gait": "pace"},
        TABLE2,
    ),
    "t2_bound": (
        {
            "omega_swing": 23.0,
            "omega_stance": 18.0,
            "amplitude": 0.8,
            "offset_fore": 0.13,
            "offset_hind": -0.2,
        },
        {"gait": "bound"},
        TABLE2,
    ),
    # Table 1's naive pace p3 (the base point) in the stiff world: saturates the servos, tips over
    "naive_pace_stiff": (
        {
            "omega_swing": 10.0,
            "omega_stance": 17.0,
            "amplitude": 3.1,
            "offset_fore": 0.37,
            "offset_hind": 0.12,
        },
        {"gait": "pace"},
        STIFF,
    ),
    "calibrated_pace": (
        {
            "omega_swing": 10.0,
            "omega_stance": 16.0,
            "amplitude": 1.2,
            "offset_fore": 0.13,
            "offset_hind": -0.2,
        },
        {"gait": "pace"},
        CALIBRATED,
    ),
    "tipping_bound": (
        {
            "omega_swing": 25.0,
            "omega_stance": 15.0,
            "amplitude": 3.1,
            "offset_fore": 0.8,
            "offset_hind": -0.8,
        },
        {"gait": "bound"},
        TABLE2,
    ),
    "tipping_trot_mirrored_substeps": (
        {
            "omega_swing": 20.0,
            "omega_stance": 20.0,
            "amplitude": 3.2,
            "offset_fore": -0.8,
            "offset_hind": 0.8,
        },
        {"gait": "trot", "stance_frequency": "omega_stance", "cpg_substeps": 2},
        TABLE2,
    ),
    "walk_no_settle_odd_length": (
        {"omega_swing": 8.0, "omega_stance": 3.0, "amplitude": 0.9, "offset_fore": 0.2, "offset_hind": -0.2},
        {"gait": "walk", "settle_s": 0.0, "actuate_s": 6.3, "min_retract": -0.003, "max_retract": -0.01},
        STIFF,
    ),
}

#: The platform the digests were recorded on.
RECORDED_ON = pytest.mark.skipif(
    not (mujoco.__version__ == "4.0.1" and platform.system() == "Linux" and platform.machine() == "x86_64"),
    reason="trajectory digests recorded with MuJoCo 4.0.1 on Linux x86-64",
)

#: Recorded from the code before the restructuring: name -> (controls, qpos every 2.5 s, every state,
#: evaluation), each the first 32 hex digits of a SHA-256.
EXPECTED: dict[str, tuple[str, str, str, str]] = {
    "t2_trot": (
        "67d2275289d478ea4a2eaf46fa03c27e",
        "9b5c00d69be426d92b1ff1ad885f1b8a",
        "0a4b61ee7e3a691fe5b5905ab05341f7",
        "d2868ab717fcd32c357f1195af30b502",
    ),
    "t2_trot_corner": (
        "55fe05fbf1820d0a9ce38831656afb8d",
        "8c747ac9a14462c733da54f32b53e431",
        "17dd4832174d661ab48dd3647c07e0a2",
        "e5c73dee996b647e3fe8810ed272c446",
    ),
    "t2_pace": (
        "8ba7805813ddb31ffbac39d64c4eaeb0",
        "4963a070fed61d9ea42687211b29e9d5",
        "1b7bc86444c0b04ba722d457912b33e3",
        "74378fb8f6ca19d7856509dffcadffc5",
    ),
    "t2_bound": (
        "d3443c4749741d232a905b94e1d7b5a7",
        "645d94cf07c699a0b91c7aa5404670f2",
        "57c67f9eeda7f0f1e64cb03cefbf11cb",
        "5dd2f6b4c86330d420a9b0bd5f74bad3",
    ),
    "naive_pace_stiff": (
        "4db3d2b51509c306e5b18f4d1601ec84",
        "0b70525adee3fcb32e8ddb4f2967c37d",
        "ceea195b28499fc2e6b95219b7192c6d",
        "d3125b92bab0658813445687371a2ab1",
    ),
    "calibrated_pace": (
        "4d161515d0696b31eea4e73f9b93754c",
        "1bde166526f7838501c89549ef9f3e90",
        "da3e3fdb51578387e2ceb3fce9e85c65",
        "54af191933b3f8a9f86d6f63d195cca0",
    ),
    "tipping_bound": (
        "cb050de0f591de6567bcfc1c8c35df3d",
        "e6ec0325a55da0b6a105f39a391b0c0b",
        "c875df3a6366ad608e7a95679ebf5b62",
        "1dcab4fd4cf17bc54c7d94bc59dda240",
    ),
    "tipping_trot_mirrored_substeps": (
        "ecc02c7f7098ae18236432ad34d91a7c",
        "66da3cb8eb83e1647435b7da099070a3",
        "6d1c561e27e38a06a99a13ffbdcaad25",
        "db67e2d5bbbe55fb4db800e749448bfc",
    ),
    "walk_no_settle_odd_length": (
        "4eae8552db09fa88bd6ac52159ea6bf8",
        "5d5a029890a5a75bce5982b7bf47211c",
        "bb95e4f11e6eb39dbf97ea5d8d2ce2e4",
        "5f945f6f29dc65dff42d1edad7993e57",
    ),
}


def _evaluation_bytes(result: Evaluation) -> bytes:
    numbers = [result.fitness, float(result.success), result.sim_seconds]
    numbers += [result.metrics[k] for k in sorted(result.metrics)]
    return b"".join(struct.pack("<d", float(v)) for v in numbers) + ",".join(sorted(result.metrics)).encode()


def _hex(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()[:32]


def digests(name: str, *, cold: bool = True) -> tuple[tuple[str, str, str, str], Evaluation]:
    """The four digests of one configuration's trial (its CPG integrated afresh unless ``cold`` is false) and
    its Evaluation."""
    params, options, world = CONFIGS[name]
    if cold:
        cpg.cache_clear()
    result = RUN.evaluate(params, seed=0, options=options, world=world, deadline=None)
    # the same trial's states and controls through the task's own path (``evaluate`` is ``_run``'s first item)
    again, model, states = RUN._run(params, options, world, None)  # noqa: SLF001 - the trial's own states
    opts = RUN.resolve_options(options)
    controls, _ = RUN._controls(model, params, opts)  # noqa: SLF001 - the sequence the Warp path steps too
    assert _evaluation_bytes(again) == _evaluation_bytes(result)
    sample = round(SAMPLE_S / model.opt.timestep)
    rows = list(range(sample - 1, states.shape[0], sample))
    if not rows or rows[-1] != states.shape[0] - 1:
        rows.append(states.shape[0] - 1)
    qpos = states[rows, 1 : 1 + model.nq]  # FULLPHYSICS: time, then qpos
    return (
        _hex(np.ascontiguousarray(controls).tobytes()),
        _hex(np.ascontiguousarray(qpos).tobytes()),
        _hex(np.ascontiguousarray(states).tobytes()),
        _hex(_evaluation_bytes(result)),
    ), result


@RECORDED_ON
@pytest.mark.parametrize("name", list(CONFIGS))
def test_trajectory_is_bit_for_bit_the_recorded_one(name: str) -> None:
    assert digests(name)[0] == EXPECTED[name]


@RECORDED_ON
def test_a_cached_cpg_gives_the_same_trial() -> None:
    """The second trial of a (gait, omega_swing, omega_stance) reads the cached CPG and commands: same
    digests."""
    name = "t2_pace"
    digests(name)
    assert digests(name, cold=False)[0] == EXPECTED[name]


def test_the_configurations_cover_what_they_claim() -> None:
    """Tipping trials tip, the Table-2 member stays up, the calibrated world compiles to a different model,
    the odd-length trial ends off a sample boundary."""
    outcomes = {
        name: digests(name, cold=False)[1] for name in ("t2_pace", "tipping_bound", "naive_pace_stiff")
    }
    assert outcomes["t2_pace"].metrics["tipped_over"] == 0.0
    assert outcomes["tipping_bound"].metrics["tipped_over"] == 1.0
    assert outcomes["naive_pace_stiff"].metrics["tipped_over"] == 1.0
    calibrated = load_model(CheetahWorld(**RUN.resolve_world(CALIBRATED)))
    table2 = load_model(CheetahWorld(**RUN.resolve_world(TABLE2)))
    assert calibrated.nbody == table2.nbody and not np.array_equal(calibrated.body_mass, table2.body_mass)
    _, options, _ = CONFIGS["walk_no_settle_odd_length"]
    assert (options["actuate_s"] / SAMPLE_S) % 1 != 0


if __name__ == "__main__":
    for key in CONFIGS:
        d, r = digests(key)
        print(f'    "{key}": {d!r},  # fitness {r.fitness:.6f}, tipped {r.metrics["tipped_over"]:g}')
