"""``campaign table`` (seed 001, Table 3 of section 8.6): counts and maxima read back from the store."""

from __future__ import annotations

from pathlib import Path

import pytest
from rich.console import Console
from typer.testing import CliRunner

from campaign import spec as spec_module
from campaign.cli import app
from campaign.errors import UsageError
from campaign.executors.inline import InlineExecutor
from campaign.loop import CampaignRunner
from campaign.results import Results
from campaign.store.engine import open_store
from campaign.table import parse_thresholds, render_table, table_rows
from workers.cheetah.constants import TABLE3_THRESHOLDS as DEFAULT_THRESHOLDS

SPHERE = """
[campaign]
name = "table_sphere"
seed = 3

[task]
name = "bench.sphere"
dimensions = 2

[strategy]
kind = "grid"
batch = 4
values = { x0 = [-1.0, -0.5, 0.0, 0.5, 1.0], x1 = [-0.3, 0.0, 0.3] }

[evaluation]
repeats = 1

[execution]
executor = "inline"
"""

CHEETAH = """
[campaign]
name = "table_cheetah"
seed = 1

[task]
name = "cheetah.run"
gait = "pace"
settle_s = 0.2
actuate_s = 0.3

[task.world]
spring_fore = 2100.0
spring_hind = 3500.0
foot_friction = -1.0

[strategy]
kind = "grid"
values = { omega_swing = [9.0, 12.0], amplitude = [0.7, 1.0] }

[evaluation]
repeats = 1

[execution]
executor = "inline"
"""


def run(url: str, text: str) -> None:
    store = open_store(url)
    try:
        CampaignRunner(store, spec_module.loads(text, "table.toml"), InlineExecutor()).run()
    finally:
        store.dispose()


@pytest.fixture()
def url(tmp_path: Path) -> str:
    return f"sqlite:///{tmp_path / 'table.db'}"


def test_rows_count_configurations_and_thresholds(url: str) -> None:
    run(url, SPHERE)
    store = open_store(url, create=False)
    try:
        fitness = Results(store).individuals("table_sphere")["fitness"].astype(float)
        # bench.sphere scores -sum(x^2): thresholds between its values split the grid
        (row,) = table_rows(store, ["table_sphere"], (-0.1, -0.3, -1.0))
    finally:
        store.dispose()
    assert row.tested == 15 and row.pending == 0
    assert row.max_fitness == pytest.approx(float(fitness.max())) == pytest.approx(0.0, abs=1e-12)
    assert row.mean_fitness == pytest.approx(float(fitness.mean())) and row.mean_fitness < -0.1
    assert [n for _, n in row.above] == [int((fitness > t).sum()) for t in (-0.1, -0.3, -1.0)]
    # > -0.1: x0 = 0 (three x1); > -0.3: and x0 = +-0.5 with x1 = 0; > -1: every |x0| <= 0.5 (strictly above)
    assert [n for _, n in row.above] == [3, 5, 9]


def test_a_short_cheetah_grid_summarises_forward_speed(url: str) -> None:
    run(url, CHEETAH)
    store = open_store(url, create=False)
    try:
        trials = Results(store).trials("table_cheetah")
        (row,) = table_rows(store, ["table_cheetah"])
    finally:
        store.dispose()
    speeds = trials["metric.speed"].astype(float)
    assert row.tested == 4
    assert row.max_fitness == pytest.approx(float(speeds.max()))
    assert row.mean_fitness == pytest.approx(float(speeds.mean()))
    assert [t for t, _ in row.above] == list(DEFAULT_THRESHOLDS)
    assert [n for _, n in row.above] == [int((speeds > t).sum()) for t in DEFAULT_THRESHOLDS]


def test_the_command_prints_one_line_per_campaign_and_refuses_unknown_names(url: str) -> None:
    run(url, SPHERE)
    cli = CliRunner()
    result = cli.invoke(app, ["table", "table_sphere", "--store", url, "--thresholds", "-0.1,-0.3"])
    assert result.exit_code == 0, result.output
    assert "table_sphere" in result.output and "15" in result.output and "> -0.3" in result.output
    # into a pipe (80 columns for rich) the table is printed whole, never squeezed into ellipses
    many = ",".join(f"-{k / 10:g}" for k in range(1, 12))
    wide = cli.invoke(app, ["table", "table_sphere", "--store", url, "--thresholds", many])
    assert (
        wide.exit_code == 0
        and "…" not in wide.output
        and "> -1.1" in wide.output
        and "configs" in wide.output
    )
    missing = cli.invoke(app, ["table", "nope", "--store", url])
    assert missing.exit_code == 2
    bad = cli.invoke(app, ["table", "table_sphere", "--store", url, "--thresholds", "fast"])
    assert bad.exit_code == 2


def test_unknown_campaign_is_a_usage_error(url: str) -> None:
    run(url, SPHERE)
    store = open_store(url, create=False)
    try:
        with pytest.raises(UsageError, match="table_sphere"):
            table_rows(store, ["nope"])
    finally:
        store.dispose()


def test_thresholds_parse() -> None:
    assert parse_thresholds("0.09,0.12, 0.15") == (0.09, 0.12, 0.15)
    with pytest.raises(ValueError):
        parse_thresholds(",")


def test_thresholds_default_from_the_task_and_mixed_defaults_are_refused(url: str) -> None:
    run(url, SPHERE)
    run(url, CHEETAH)
    store = open_store(url, create=False)
    try:
        (sphere,) = table_rows(store, ["table_sphere"])  # bench.sphere declares no thresholds
        (cheetah,) = table_rows(store, ["table_cheetah"])
        with pytest.raises(UsageError, match="different default thresholds.*--thresholds"):
            table_rows(store, ["table_sphere", "table_cheetah"])
        both = table_rows(store, ["table_sphere", "table_cheetah"], (0.0,))
    finally:
        store.dispose()
    assert sphere.above == () and (sphere.fitness_name, sphere.fitness_unit) == ("-f(x)", "")
    assert [t for t, _ in cheetah.above] == list(DEFAULT_THRESHOLDS)
    assert (cheetah.task, cheetah.fitness_name, cheetah.fitness_unit) == (
        "cheetah.run",
        "forward speed",
        "m/s",
    )
    assert [len(row.above) for row in both] == [1, 1]
    console = Console(width=200, record=True)
    console.print(render_table([cheetah]))
    assert "forward speed, m/s" in console.export_text()


def test_rows_of_different_tasks_name_each_rows_fitness_and_unit(url: str) -> None:
    run(url, SPHERE)
    run(url, CHEETAH)
    store = open_store(url, create=False)
    try:
        rows = table_rows(store, ["table_sphere", "table_cheetah"], (0.0,))
    finally:
        store.dispose()
    console = Console(width=200, record=True)
    console.print(render_table(rows))
    lines = console.export_text().splitlines()
    # The title claims no unit for both, and each row says what its numbers are.
    assert "m/s" not in lines[0] and "bench.sphere, cheetah.run" in lines[0]
    sphere = next(line for line in lines if "table_sphere" in line)
    cheetah = next(line for line in lines if "table_cheetah" in line)
    assert "-f(x)" in sphere and "m/s" not in sphere
    assert "forward speed (m/s)" in cheetah
    alone = Console(width=200, record=True)
    alone.print(render_table(rows[:1]))
    header = next(line for line in alone.export_text().splitlines() if "configs" in line)
    assert "m/s" not in alone.export_text() and "fitness" not in header  # one task: the title says it
