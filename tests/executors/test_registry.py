"""The executor registry: every kind by name, one line listing the kinds for an unknown one, from the
registry to the campaign file's ``execution.executor`` and the CLI's ``--executor``."""

from __future__ import annotations

from pathlib import Path

import pytest
from typer.testing import CliRunner

from campaign import spec as spec_module
from campaign.cli import app
from campaign.errors import UsageError
from campaign.executors import (
    ExecutorSettings,
    UnknownExecutorError,
    executor_kinds,
    get_executor,
    make_executor,
    needs_store,
)
from campaign.executors.base import Executor
from campaign.executors.inline import InlineExecutor

SPEC = """
[campaign]
name = "reg"

[task]
name = "bench.sphere"

[strategy]
kind = "es"
population = 2

[stop]
generations = 1

[execution]
executor = "inline"
"""


def test_the_shipped_kinds_are_registered() -> None:
    assert executor_kinds() == ("external", "inline", "ray", "warp")
    assert all(callable(get_executor(kind)) for kind in executor_kinds())
    assert isinstance(make_executor("inline"), InlineExecutor)


@pytest.mark.parametrize("kind", ["carrier_pigeon", "", "Ray"])
def test_an_unknown_kind_is_one_line_listing_the_kinds(kind: str) -> None:
    with pytest.raises(UnknownExecutorError) as caught:
        make_executor(kind)
    assert isinstance(caught.value, UsageError) and caught.value.exit_code == 2
    message = str(caught.value)
    assert message == f"unknown executor {kind!r}; known: external, inline, ray, warp"
    assert "\n" not in message


def test_the_external_executor_needs_the_store() -> None:
    with pytest.raises(UsageError, match="needs the store"):
        make_executor("external", ExecutorSettings())
    # said by the registry, so that the CLI opens the store first for it, and after the others are made
    assert [kind for kind in executor_kinds() if needs_store(kind)] == ["external"]
    with pytest.raises(UsageError, match="unknown executor"):
        needs_store("nope")


def test_ray_settings_come_from_the_file_and_the_command_line_overrides_them() -> None:
    text = SPEC.replace('executor = "inline"', 'executor = "ray"\nworkers = 3\nretries = 5\nbatch_size = 7')
    spec = spec_module.loads(text, "reg.toml")
    executor: Executor = make_executor("ray", ExecutorSettings(spec=spec))
    assert (executor.workers, executor.max_retries, executor.batch_size) == (3, 5, 7)  # type: ignore[attr-defined]
    executor = make_executor("ray", ExecutorSettings(spec=spec, workers=2, address="ray://head:10001"))
    assert (executor.workers, executor.address) == (2, "ray://head:10001")  # type: ignore[attr-defined]
    executor.close()  # never started: nothing to release


def test_the_spec_accepts_every_registered_kind() -> None:
    for kind in executor_kinds():
        text = SPEC.replace('executor = "inline"', f'executor = "{kind}"')
        if kind == "warp":  # a batched task only (tests/warp checks the refusal of the others)
            text = text.replace('name = "bench.sphere"', 'name = "cheetah.run"')
        spec = spec_module.loads(text, "reg.toml")
        assert spec.execution.executor == kind


def test_an_unknown_executor_option_is_refused_before_anything_is_written(tmp_path: Path) -> None:
    path = tmp_path / "reg.toml"
    path.write_text(SPEC)
    db = tmp_path / "campaigns.db"
    result = CliRunner().invoke(
        app, ["start", str(path), "--store", f"sqlite:///{db}", "--executor", "pigeon"]
    )
    assert result.exit_code == 2, result.output
    lines = [line for line in result.output.splitlines() if line.strip()]
    expected = "error: --executor: unknown executor 'pigeon'; known: external, inline, ray, warp"
    assert lines == [expected], lines
    assert not db.exists()
