"""The batched rollout on a CUDA device: what kill -9 and resume rely on there (a world's outcome does not
depend on its batch, run to run), and agreement with C MuJoCo. Skipped, with the reason, without a GPU."""

from __future__ import annotations

import dataclasses

import pytest

from workers import warp_backend as wb
from workers.cheetah.batched import agreement
from workers.cheetah.constants import TABLE3_THRESHOLDS
from workers.tasks import run_trial

pytestmark = pytest.mark.gpu


@pytest.fixture(scope="module")
def cuda(warp_cpu: str) -> str:
    wp, _ = wb.modules()
    if wp.get_cuda_device_count() == 0:
        pytest.skip("CUDA tests skipped: no CUDA device on this machine")
    return wb.resolve_device("cuda")


def test_a_world_on_the_gpu_does_not_depend_on_its_batch(cuda: str, cheetah_specs) -> None:  # type: ignore[no-untyped-def]
    specs = cheetah_specs(0.2, 0.5)
    whole, again = wb.evaluate(specs, cuda), wb.evaluate(specs, cuda)
    part = wb.evaluate([specs[3], specs[0]], cuda, chunk_steps=97)

    def bare(o):  # type: ignore[no-untyped-def]
        return dataclasses.replace(o, wall_seconds=0.0)

    assert [bare(o) for o in whole] == [bare(o) for o in again]
    assert [bare(o) for o in part] == [bare(whole[3]), bare(whole[0])]
    assert {(o.backend, o.device) for o in whole} == {(wb.BACKEND, cuda)}


def test_the_gpu_agrees_with_the_cpu(cuda: str, cheetah_specs) -> None:  # type: ignore[no-untyped-def]
    specs = cheetah_specs(0.2, 0.5)
    result = agreement([run_trial(s) for s in specs], wb.evaluate(specs, cuda), TABLE3_THRESHOLDS)
    assert result.max_abs_diff < 1e-4 and result.rank_correlation > 0.99, result
