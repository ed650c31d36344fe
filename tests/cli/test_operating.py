"""Operating campaigns from the command line: ``stop`` (a real coordinator process stopped through the
store), ``delete``, ``rename``, ``describe``, ``note``, ``tag``, ``list --tag``, ``--version``, and the one
name rule wherever a name enters."""

from __future__ import annotations

import json
import threading
from pathlib import Path

import pytest
from sqlalchemy import create_engine, func, select
from typer.testing import CliRunner

from campaign import __version__
from campaign.cli import app
from campaign.store import repository as repo
from campaign.store.engine import open_store
from campaign.store.models import Trial

SPEC = """
[campaign]
name = "ops"
seed = 3

[task]
name = "bench.rosenbrock"
dimensions = 2

[strategy]
kind = "es"
population = 5
parents = 2

[evaluation]
repeats = 2

[stop]
generations = 3

[execution]
executor = "inline"
"""

#: Slow enough trials (10 ms each, 6 * 3 per generation, 6 generations) to stop one in the middle.
SLOW = """
[campaign]
name = "slow"
seed = 21

[task]
name = "bench.sphere"
dimensions = 3
delay_s = 0.01

[strategy]
kind = "es"
population = 6
parents = 2

[evaluation]
repeats = 3
aggregate = "trimmed_mean"

[stop]
generations = 6

[execution]
executor = "inline"
"""


def cli(*args: str, code: int = 0) -> str:
    result = CliRunner().invoke(app, list(args))
    assert result.exit_code == code, result.output
    return result.output


@pytest.fixture
def started(tmp_path: Path) -> tuple[Path, str]:
    path = tmp_path / "ops.toml"
    path.write_text(SPEC)
    url = f"sqlite:///{tmp_path / 'store.db'}"
    cli("start", str(path), "--store", url)
    return path, url


def test_version_prints_the_package_version() -> None:
    assert cli("--version").strip() == f"gait-campaign {__version__}"


@pytest.mark.parametrize("name", ["", " ", "..", "a/b", "a\nb", "x" * 300, "-a", "a.", "a b", "ü"])
def test_start_name_follows_the_name_rule(name: str, tmp_path: Path) -> None:
    path = tmp_path / "ops.toml"
    path.write_text(SPEC)
    url = f"sqlite:///{tmp_path / 'store.db'}"
    output = cli("start", str(path), "--store", url, "--name", name, code=2)
    assert output.startswith("error: --name: a campaign name is 1 to 200 characters")
    assert output.count("\n") == 1
    assert not (tmp_path / "store.db").exists() or not repo.list_campaigns(open_store(url, create=False))


def test_names_differing_only_in_case_are_refused(started) -> None:  # type: ignore[no-untyped-def]
    path, url = started
    assert "differ only in case" in cli("start", str(path), "--store", url, "--name", "OPS", code=2)
    cli("start", str(path), "--store", url, "--name", "ops2")
    assert "differ only in case" in cli("rename", "ops2", "Ops", "--store", url, code=2)


def test_an_export_folder_holding_another_campaign_is_refused(started, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    _path, url = started
    out = tmp_path / "exports"
    (out / "ops").mkdir(parents=True)
    (out / "ops" / "manifest.json").write_text(json.dumps({"campaign": "OPS"}))
    output = cli("export", "ops", "--out", str(out), "--store", url, code=2)
    assert "holds the export of campaign 'OPS'" in output
    (out / "ops" / "manifest.json").unlink()
    cli("export", "ops", "--out", str(out), "--store", url)
    cli("export", "ops", "--out", str(out), "--store", url)  # the same campaign again: overwritten
    # an import checks the name rule too
    assert "--name: a campaign name" in cli(
        "import", str(out / "ops"), "--store", url, "--name", "a/b", code=2
    )
    assert "imported b1" in cli("import", str(out / "ops"), "--store", url, "--name", "b1")


def test_rename_then_resume_under_the_new_name(started) -> None:  # type: ignore[no-untyped-def]
    path, url = started
    assert "resume it with: campaign resume renamed" in cli("rename", "ops", "renamed", "--store", url)
    output = cli("start", str(path), "--store", url, code=2)
    assert "renamed to 'renamed'" in output and output.count("error:") == 1
    assert "campaign renamed resumed and finished" in cli("resume", "renamed", "--store", url)
    assert "no campaign named 'ops'" in cli("resume", "ops", "--store", url, code=2)
    cli("start", str(path), "--store", url, "--name", "taken")
    assert "already exists" in cli("rename", "renamed", "taken", "--store", url, code=2)
    cli("rename", "renamed", "renamed2", "--store", url)
    assert "renamed from ops" in cli("show", "renamed2", "--store", url)
    assert "a campaign name is" in cli("rename", "renamed2", "../x", "--store", url, code=2)


def test_notes_tags_and_description(started) -> None:  # type: ignore[no-untyped-def]
    path, url = started
    cli("start", str(path), "--store", url, "--name", "other")
    assert "note added" in cli("note", "ops", "first [bold]try[/bold]", "--store", url)
    cli("note", "ops", "second", "--store", url)
    assert "tagged nao" in cli("tag", "ops", "nao", "--store", url)
    assert "already" in cli("tag", "ops", "nao", "--store", url)
    assert "a tag is" in cli("tag", "ops", "bad tag", "--store", url, code=2)
    assert "at most" in cli("note", "ops", "x" * 10_001, "--store", url, code=2)
    cli("describe", "ops", "the new words", "--store", url)
    listed = cli("list", "--tag", "nao", "--store", url)
    assert "ops" in listed and "other" not in listed
    assert "other" in cli("list", "--store", url)
    shown = cli("show", "ops", "--store", url)
    assert "first [bold]try[/bold]" in shown and "second" in shown and "tags: nao" in shown
    assert "description: the new words" in shown
    status = cli("status", "ops", "--store", url)
    assert "tags: nao" in status and "second" in status and "first" not in status and "notes: 2" in status
    assert "removed" in cli("tag", "ops", "nao", "--remove", "--store", url)
    assert "ops" not in cli("list", "--tag", "nao", "--store", url)
    store = open_store(url, create=False)
    info = repo.require_campaign(store, "ops")
    for n in range(repo.MAX_TAGS):
        repo.tag_campaign(store, info.id, f"t{n}")
    store.dispose()
    assert f"at most {repo.MAX_TAGS} tags" in cli("tag", "ops", "one-more", "--store", url, code=2)


def test_delete_asks_refuses_children_and_deletes_a_subtree(started, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    _path, url = started
    child = tmp_path / "child.toml"
    child.write_text(SPEC.replace('name = "ops"', 'name = "child"') + '\n[start]\nfrom = "ops"\n')
    cli("start", str(child), "--store", url)
    cli("note", "ops", "kept until deleted", "--store", url)
    output = cli("delete", "ops", "--store", url, code=2)
    assert "give --yes" in output and output.count("\n") == 1
    assert "child campaigns (child)" in cli("delete", "ops", "--yes", "--store", url, code=2)
    assert "deleted child, ops" in cli("delete", "ops", "--yes", "--with-children", "--store", url)
    assert "holds no campaign" in cli("status", "--store", url)
    engine = create_engine(url)
    with engine.connect() as conn:
        assert conn.execute(select(func.count()).select_from(Trial)).scalar_one() == 0
    engine.dispose()


def test_stop_on_a_finished_campaign_and_one_without_a_coordinator(started) -> None:  # type: ignore[no-untyped-def]
    _path, url = started
    assert "finished already" in cli("stop", "ops", "--store", url)
    store = open_store(url, create=False)
    info = repo.require_campaign(store, "ops")
    # a crashed coordinator: status running, its lease expired
    from sqlalchemy import update

    from campaign.store.models import Campaign

    with store.session() as session:
        session.execute(
            update(Campaign).where(Campaign.id == info.id).values(status="running", owner="gone:1")
        )
    store.dispose()
    assert "marked stopped (no live coordinator; it was running)" in cli("stop", "ops", "--store", url)
    assert "ops: stopped" in cli("status", "ops", "--store", url)


def _trials_done(url: str) -> int:
    try:
        engine = create_engine(url)
        with engine.connect() as conn:
            return conn.execute(
                select(func.count()).select_from(Trial).where(Trial.status == "ok")
            ).scalar_one()
    except Exception:  # noqa: BLE001 - the store may not exist yet
        return 0
    finally:
        engine.dispose()


def test_stop_a_running_coordinator_through_the_store(
    store_url: str, tmp_path: Path, snapshot, reference, held_run
) -> None:  # type: ignore[no-untyped-def]
    """``campaign stop`` asks through the store; the coordinator's lease keeper sees the request and the run
    stops as on Ctrl-C. The run is asked while a trial is held at the turnstile (tests/cli/conftest.py) and
    released once the coordinator said it took the request, so it cannot finish first."""
    gate = tmp_path / "gate"
    gate.mkdir()
    text = SLOW.replace("delay_s = 0.01\n", f'delay_s = 0.01\nhold_dir = "{gate}"\nhold_after = 20\n')
    path = tmp_path / "slow.toml"
    path.write_text(text)
    run = held_run(path, store_url, gate)
    run.wait_until_held()
    outputs: list[str] = []
    asking = threading.Thread(
        target=lambda: outputs.append(cli("stop", "slow", "--wait", "--store", store_url))
    )
    asking.start()
    run.wait_for_line("stopping (campaign stop (requested by")
    run.release()
    returncode = run.finish()
    asking.join(timeout=120)
    assert outputs and "stop requested" in outputs[0] and "slow: stopped" in outputs[0], outputs
    stderr = run.stderr
    assert returncode == 130, stderr
    assert (
        "stopped by campaign stop (requested by" in stderr and f"Resume with: campaign start {path}" in stderr
    )
    assert 0 < _trials_done(store_url) < 6 * 6 * 3
    store = open_store(store_url, create=False)
    info = repo.require_campaign(store, "slow")
    assert info.status == "stopped" and info.owner is None and repo.stop_requested(store, info.id) is None
    store.dispose()
    assert "resumed and finished" in cli("start", str(path), "--store", store_url)
    assert snapshot(store_url) == reference(text)
