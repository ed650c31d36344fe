"""The coordinator's write path: campaigns, generations with their trials, outcomes, closing a generation.

Every write but ``create_campaign``, ``adopt_model_digest`` and the operator's writes at the end
(description, rename, delete, notes, tags; ``store_campaign_file`` without a lease) is fenced by the
coordinator's lease (``campaign.store.leases.fence``). Recording is exactly-once: an outcome is accepted only
for the current attempt of a trial that is not final (``OPEN_TRIAL_STATUSES``).
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from sqlalchemy import bindparam, delete, func, insert, select, update
from sqlalchemy.orm import Session

from campaign.errors import LeaseHeldError, UsageError
from campaign.scoring import trial_score
from campaign.store.engine import Store
from campaign.store.leases import Lease, fence, is_live
from campaign.store.models import (
    FINAL_TRIAL_STATUSES,
    MAX_TAGS,
    OPEN_TRIAL_STATUSES,
    Campaign,
    CampaignNote,
    CampaignRequest,
    CampaignTag,
    Generation,
    Individual,
    Trial,
)
from campaign.store.records import CampaignInfo, GenerationResult, NewIndividual, affected, utcnow
from workers.contract import TrialOutcome


def create_campaign(
    store: Store,
    *,
    name: str,
    description: str,
    task: str,
    strategy: str,
    spec_text: str,
    spec_json: dict[str, Any],
    spec_hash: str,
    seed: int,
    versions: dict[str, Any],
    parent_id: int | None = None,
    seeded_from_individual_id: int | None = None,
    model_digest: str | None = None,
    world_from: dict[str, Any] | None = None,
) -> CampaignInfo:
    """A new campaign row; ``world_from`` is what ``[task] world_from`` took (its ``individual_id`` is kept
    as the foreign key ``world_from_individual_id`` too)."""
    now = utcnow()
    with store.session() as session:
        if session.scalar(select(Campaign.id).where(Campaign.name == name)) is not None:
            raise UsageError(f"a campaign named {name!r} already exists in the store")
        refuse_case_twin(session, name)
        row = Campaign(
            name=name,
            description=description,
            task=task,
            strategy=strategy,
            spec_text=spec_text,
            spec_json=spec_json,
            spec_hash=spec_hash,
            seed=seed,
            status="created",
            versions=versions,
            parent_id=parent_id,
            seeded_from_individual_id=seeded_from_individual_id,
            epoch=0,
            created_at=now,
            updated_at=now,
            model_digest=model_digest,
            world_from=world_from,
            world_from_individual_id=world_from["individual_id"] if world_from else None,
        )
        session.add(row)
        session.flush()
        return CampaignInfo.of(row)


def refuse_case_twin(session: Session, name: str, campaign_id: int | None = None) -> None:
    """UsageError when another campaign's name differs from ``name`` only in case: the two would share an
    export folder on a case-insensitive file system (see ``campaign.names``)."""
    twin = session.scalar(
        select(Campaign.name).where(
            func.lower(Campaign.name) == name.lower(), Campaign.id != (campaign_id or -1)
        )
    )
    if twin is not None:
        raise UsageError(
            f"a campaign named {twin!r} already exists in the store; names that differ only in case are "
            "refused (their exports would share a folder on a case-insensitive file system)"
        )


def adopt_model_digest(store: Store, campaign_id: int, digest: str) -> CampaignInfo:
    """Record ``digest`` for a campaign that has none; a campaign with a recorded digest keeps it.

    Refuses (UsageError) when a digest is recorded already, also one written meanwhile by another process:
    a recorded model is never replaced, only a missing one filled in.
    """
    with store.session() as session:
        done = affected(
            session.execute(
                update(Campaign)
                .where(Campaign.id == campaign_id, Campaign.model_digest.is_(None))
                .values(model_digest=digest, updated_at=utcnow())
            )
        )
        row = session.get_one(Campaign, campaign_id)
        if not done and row.model_digest != digest:
            raise UsageError(
                f"campaign {row.name!r} has a recorded model digest already; it is never replaced"
            )
        return CampaignInfo.of(row)


def create_generation(
    store: Store,
    lease: Lease,
    *,
    number: int,
    ask_state: dict[str, Any],
    individuals: Sequence[NewIndividual],
    panel: dict[str, Any] | None = None,
) -> int:
    """Write a generation, all its individuals and all their trials in one transaction, before any runs
    (with a calibration's ``panel``: the points its trials run)."""
    now = utcnow()
    with store.session() as session:
        fence(session, lease)
        generation = Generation(
            campaign_id=lease.campaign_id,
            number=number,
            status="open",
            ask_state=ask_state,
            population=len(individuals),
            trials_total=sum(len(i.seeds) for i in individuals),
            created_at=now,
            panel=panel,
        )
        session.add(generation)
        session.flush()
        if individuals:
            session.execute(
                insert(Individual),
                [
                    {
                        "campaign_id": lease.campaign_id,
                        "generation_id": generation.id,
                        "member": ind.member,
                        "params": ind.params,
                        "origin": ind.origin,
                        "status": "pending",
                        "repeats": len(ind.seeds),
                        "successes": 0,
                    }
                    for ind in individuals
                ],
            )
            ids = dict(
                session.execute(
                    select(Individual.member, Individual.id).where(Individual.generation_id == generation.id)
                ).all()
            )
            session.execute(
                insert(Trial),
                [
                    {
                        "campaign_id": lease.campaign_id,
                        "generation_id": generation.id,
                        "individual_id": ids[ind.member],
                        "repeat": r,
                        "seed": seed,
                        "status": "pending",
                        "attempt": 0,
                    }
                    for ind in individuals
                    for r, seed in enumerate(ind.seeds)
                ],
            )
        return generation.id


#: The outcome UPDATE, run through the driver directly: building SQLAlchemy parameters row by row costs
#: more than the UPDATE itself at the batch sizes the loop writes. Columns, in parameter order.
_RECORD_COLUMNS = (
    "status",
    "fitness",
    "score",
    "success",
    "metrics",
    "error",
    "sim_seconds",
    "wall_seconds",
    "backend",
    "device",
    "finished_at",
)


def _record_sql(dialect: str) -> str:
    mark, json_mark = ("?", "?") if dialect == "sqlite" else ("%s", "%s::json")
    sets = ", ".join(f"{c} = {json_mark if c == 'metrics' else mark}" for c in _RECORD_COLUMNS)
    # Spelled out rather than IN (...): the statement is run once per row by executemany.
    still_open = " OR ".join(f"status = '{s}'" for s in OPEN_TRIAL_STATUSES)
    return (
        f"UPDATE trials SET {sets}, lease_owner = NULL, lease_expires_at = NULL "
        f"WHERE id = {mark} AND attempt = {mark} AND ({still_open})"
    )


def outcome_values(outcome: TrialOutcome, failure_score: float) -> dict[str, Any]:
    """The trial columns an outcome sets (all of ``_RECORD_COLUMNS`` but ``finished_at``).

    ``score`` follows ``campaign.scoring.trial_score``: the fitness of an ``ok`` trial, the task's failure
    score for every other status.
    """
    ok = outcome.status == "ok"
    return {
        "status": outcome.status,
        "fitness": outcome.fitness if ok else None,
        "score": trial_score(outcome.status, outcome.fitness, failure_score),
        "success": bool(outcome.success) if ok else False,
        "metrics": outcome.metrics,
        "error": outcome.error,
        "sim_seconds": outcome.sim_seconds,
        "wall_seconds": outcome.wall_seconds,
        "backend": outcome.backend,
        "device": outcome.device,
    }


def outcome_row(outcome: TrialOutcome, failure_score: float, finished: Any) -> tuple[Any, ...]:
    """One outcome as the UPDATE's parameters (see ``_RECORD_COLUMNS``, then id and attempt)."""
    values = outcome_values(outcome, failure_score)
    values["metrics"] = json.dumps(values["metrics"])
    values["finished_at"] = finished
    return (*(values[c] for c in _RECORD_COLUMNS), outcome.trial_id, outcome.attempt)


def record_outcomes(
    store: Store,
    lease: Lease | None,
    outcomes: Iterable[TrialOutcome],
    failure_score: float,
    during: Callable[[], None] | None = None,
) -> None:
    """Write a batch of outcomes in one transaction (the store's normal write path).

    ``during`` runs after the writes and before the commit (a seam for the crash tests).

    ``score`` is the value aggregation uses: the fitness of an ``ok`` trial, the task's failure score for
    every other status, so no NaN ever reaches a strategy. ``lease`` is None only for operator reports
    (external trials), which are fenced by the trial's own claim instead.
    """
    now = utcnow()
    dialect = store.engine.dialect.name
    # SQLite keeps DateTime as text in SQLAlchemy's own format; PostgreSQL takes the datetime itself.
    finished = now.strftime("%Y-%m-%d %H:%M:%S.%f") if dialect == "sqlite" else now
    rows = [outcome_row(o, failure_score, finished) for o in outcomes]
    if not rows:
        return
    with store.session() as session:
        if lease is not None:
            fence(session, lease)
        session.connection().exec_driver_sql(_record_sql(dialect), rows)
        if during is not None:
            during()


def bump_attempt(store: Store, lease: Lease, trial_id: int, attempt: int) -> None:
    with store.session() as session:
        fence(session, lease)
        session.execute(
            update(Trial)
            .where(Trial.id == trial_id, Trial.status.not_in(FINAL_TRIAL_STATUSES), Trial.attempt < attempt)
            .values(attempt=attempt)
        )


def close_generation(
    store: Store,
    lease: Lease,
    generation_id: int,
    result: GenerationResult,
    during: Callable[[], None] | None = None,
) -> None:
    """Store individual fitness, the strategy state after tell and the summary, in one transaction."""
    now = utcnow()
    with store.session() as session:
        fence(session, lease)
        session.connection().execute(
            update(Individual)
            .where(Individual.generation_id == generation_id, Individual.member == bindparam("m"))
            .values(fitness=bindparam("f"), successes=bindparam("s"), status="done"),
            [{"m": m, "f": f, "s": result.successes.get(m, 0)} for m, f in result.fitness.items()],
        )
        best_member = max(result.fitness, key=lambda m: (result.fitness[m], -m)) if result.fitness else None
        best_id = None
        if best_member is not None:
            best_id = session.scalar(
                select(Individual.id).where(
                    Individual.generation_id == generation_id, Individual.member == best_member
                )
            )
        values = list(result.fitness.values())
        generation = session.get_one(Generation, generation_id)
        generation.status = "closed"
        generation.state = result.state
        generation.trials_done = result.trials_done
        generation.successes = sum(result.successes.values())
        generation.failures = result.failures
        generation.best_fitness = max(values) if values else None
        generation.mean_fitness = sum(values) / len(values) if values else None
        generation.best_individual_id = best_id
        generation.closed_at = now
        campaign = session.get_one(Campaign, lease.campaign_id)
        if generation.best_fitness is not None and (
            campaign.best_fitness is None or generation.best_fitness > campaign.best_fitness
        ):
            campaign.best_fitness = generation.best_fitness
            campaign.best_individual_id = best_id
        if during is not None:
            session.flush()
            during()


# --- operating a campaign: its file on an extension, description, rename, delete, notes, tags ---------------


def store_campaign_file(
    store: Store,
    campaign_id: int,
    *,
    spec_text: str,
    spec_json: dict[str, Any],
    spec_hash: str,
    description: str,
    lease: Lease | None = None,
) -> CampaignInfo:
    """Keep an accepted changed file as the campaign's file (and its description). With ``lease`` (a change
    of ``stop.*`` that extends the campaign; fenced) a finished campaign is reopened: running again, its stop
    reason and finish time cleared, so the loop goes on from its last closed generation. Without one (a
    changed description only, which cannot change results) nothing else changes."""
    with store.session() as session:
        if lease is not None:
            fence(session, lease)
        row = session.get_one(Campaign, campaign_id)
        row.spec_text, row.spec_json, row.spec_hash, row.description = (
            spec_text,
            spec_json,
            spec_hash,
            description,
        )
        row.updated_at = utcnow()
        if lease is not None and row.status == "finished":
            row.status, row.stop_reason, row.finished_at = "running", None, None
        session.flush()
        return CampaignInfo.of(row)


def describe_campaign(store: Store, campaign_id: int, description: str) -> None:
    """``campaign describe``: the campaign's description (its results do not depend on it)."""
    with store.session() as session:
        session.execute(
            update(Campaign)
            .where(Campaign.id == campaign_id)
            .values(description=description, updated_at=utcnow())
        )


def _refuse_live(row: Campaign, doing: str) -> None:
    if is_live(row.owner, row.lease_expires_at):
        raise LeaseHeldError(
            f"campaign {row.name!r} is running (held by {row.owner}); stop it first (campaign stop "
            f"{row.name}), then {doing} it"
        )


def rename_campaign(store: Store, campaign_id: int, new_name: str, author: str) -> CampaignInfo:
    """``campaign rename``: the new name (already checked against the name rule) in the campaign row and in
    its stored file's document, and a ``renamed`` note with the old name (so a start of the file under the old
    name is told where the campaign went). Refuses a taken name, and a campaign a live coordinator holds."""
    from campaign.spec import spec_hash

    with store.session() as session:
        row = session.scalar(select(Campaign).where(Campaign.id == campaign_id).with_for_update())
        if row is None:
            raise UsageError(f"campaign {campaign_id} does not exist")
        if row.name == new_name:
            raise UsageError(f"campaign {new_name!r} has that name already")
        if session.scalar(select(Campaign.id).where(Campaign.name == new_name)) is not None:
            raise UsageError(f"a campaign named {new_name!r} already exists in the store")
        refuse_case_twin(session, new_name, campaign_id)
        _refuse_live(row, "rename")
        old, now = row.name, utcnow()
        document = json.loads(json.dumps(row.spec_json))
        if isinstance(document.get("campaign"), dict):
            document["campaign"]["name"] = new_name
            row.spec_json, row.spec_hash = document, spec_hash(document)
        row.name, row.updated_at = new_name, now
        session.add(
            CampaignNote(campaign_id=campaign_id, kind="renamed", text=old, author=author, created_at=now)
        )
        session.flush()
        return CampaignInfo.of(row)


def delete_campaigns(store: Store, campaign_id: int, *, with_children: bool) -> list[str]:
    """``campaign delete``: the campaign with its generations, individuals, trials, notes, tags and requests,
    in one transaction; its child campaigns (and theirs) too with ``with_children``, else refused while it
    has any. Refused while a live coordinator holds any campaign to delete. Returns the names, children
    first."""
    with store.session() as session:
        row = session.scalar(select(Campaign).where(Campaign.id == campaign_id).with_for_update())
        if row is None:
            raise UsageError(f"campaign {campaign_id} does not exist")
        subtree, frontier = [row], [row.id]
        while frontier:
            children = list(session.scalars(select(Campaign).where(Campaign.parent_id.in_(frontier))))
            if children and not with_children:
                listed = ", ".join(c.name for c in children)
                raise UsageError(
                    f"campaign {row.name!r} has child campaigns ({listed}); delete them first, or give "
                    "--with-children to delete them with it"
                )
            subtree.extend(c for c in children if c not in subtree)
            frontier = [c.id for c in children]
        for member in subtree:
            _refuse_live(member, "delete")
        ids = [c.id for c in subtree]
        names = [c.name for c in reversed(subtree)]
        # references between the rows to delete first, so no statement meets a dangling foreign key
        session.execute(
            update(Campaign)
            .where(Campaign.id.in_(ids))
            .values(parent_id=None, seeded_from_individual_id=None, best_individual_id=None)
        )
        session.execute(
            update(Generation).where(Generation.campaign_id.in_(ids)).values(best_individual_id=None)
        )
        for model in (Trial, Individual, Generation, CampaignNote, CampaignTag, CampaignRequest):
            session.execute(delete(model).where(model.campaign_id.in_(ids)))
        session.execute(delete(Campaign).where(Campaign.id.in_(ids)))
        return names


def add_note(store: Store, campaign_id: int, text: str, author: str) -> None:
    """``campaign note``: a timestamped note (at most MAX_NOTE_CHARS characters, checked by the caller)."""
    with store.session() as session:
        session.add(
            CampaignNote(campaign_id=campaign_id, kind="note", text=text, author=author, created_at=utcnow())
        )


def tag_campaign(store: Store, campaign_id: int, tag: str, *, remove: bool = False) -> bool:
    """``campaign tag``: add (or remove) a tag; False when there was nothing to do. At most MAX_TAGS a
    campaign."""
    with store.session() as session:
        session.scalar(select(Campaign.id).where(Campaign.id == campaign_id).with_for_update())
        held = session.scalar(
            select(CampaignTag).where(CampaignTag.campaign_id == campaign_id, CampaignTag.tag == tag)
        )
        if remove:
            if held is None:
                return False
            session.delete(held)
            return True
        if held is not None:
            return False
        count = session.scalar(
            select(func.count()).select_from(CampaignTag).where(CampaignTag.campaign_id == campaign_id)
        )
        if (count or 0) >= MAX_TAGS:
            raise UsageError(
                f"a campaign carries at most {MAX_TAGS} tags; remove one first (campaign tag NAME TAG "
                "--remove)"
            )
        session.add(CampaignTag(campaign_id=campaign_id, tag=tag, created_at=utcnow()))
        return True
