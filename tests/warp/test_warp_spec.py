"""The campaign file's side of the batched executor, and what the CPU path records: no Warp needed."""

from __future__ import annotations

import pytest

from campaign import spec as spec_module
from campaign.errors import SpecError
from workers.contract import TrialOutcome, TrialSpec
from workers.tasks import run_trial

SPEC = """
[campaign]
name = "w"

[task]
name = "cheetah.run"

[strategy]
kind = "es"
population = 2

[execution]
executor = "warp"
"""


def problems(text: str) -> list[str]:
    with pytest.raises(SpecError) as caught:
        spec_module.loads(text, "w.toml")
    return str(caught.value).splitlines()


def test_the_warp_executor_takes_a_batched_task_and_a_device() -> None:
    spec = spec_module.loads(SPEC + 'device = "cuda:1"\nmix_backends = true\n', "w.toml")
    assert (spec.execution.device, spec.execution.mix_backends) == ("cuda:1", True)
    assert spec_module.loads(SPEC, "w.toml").execution.mix_backends is False


@pytest.mark.parametrize(
    ("edit", "line"),
    [
        (
            ("cheetah.run", "bench.sphere"),
            "w.toml: execution.executor: task bench.sphere has no batched rollout on mujoco_warp "
            "(batched tasks: cheetah.run, nao.beacon_walk); use ray or inline",
        ),
        (
            ('executor = "warp"', 'executor = "warp"\ndevice = "gpu"'),
            'w.toml: execution.device: expected "auto", "cpu", "cuda" or "cuda:N", got \'gpu\'',
        ),
        (
            ('executor = "warp"', 'executor = "ray"\ndevice = "cpu"'),
            "w.toml: execution.device: only the warp executor runs on one (executor is 'ray')",
        ),
    ],
)
def test_a_wrong_warp_setting_is_one_line_naming_the_key(edit: tuple[str, str], line: str) -> None:
    assert problems(SPEC.replace(*edit)) == [line]


def test_the_cpu_path_records_its_backend() -> None:
    sphere = run_trial(TrialSpec(1, "bench.sphere", {"x0": 0.5, "x1": 0.0}, seed=1))
    assert (sphere.status, sphere.backend, sphere.device) == ("ok", "analytic", "cpu")
    unknown = run_trial(TrialSpec(2, "bench.nope", {"x0": 0.5}, seed=1))
    assert (unknown.status, unknown.backend, unknown.device) == ("failed", None, None)  # nothing ran


def test_an_outcome_from_before_the_backend_fields_still_reads() -> None:
    old = {"trial_id": 3, "status": "ok", "fitness": 1.0, "metrics": {}, "attempt": 0}
    assert TrialOutcome.from_dict(old).backend is None
