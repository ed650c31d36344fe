"""The queries every reader uses: campaigns and their lineage, generations, individuals, trials, counts.

Read-only transactions (``Store.read``), records out (``campaign.store.records``). The CLI, the display,
replay, the report, the table and the loop's reads all come here; nothing outside ``campaign/store`` builds
SQL. The DataFrame reads are ``campaign.store.frames`` (behind ``campaign.results``).
"""

from __future__ import annotations

from collections.abc import Sequence
from datetime import datetime
from typing import Any

from sqlalchemy import func, select
from sqlalchemy.orm import Session, defer

from campaign.errors import UsageError
from campaign.store.engine import Store
from campaign.store.models import (
    FINAL_TRIAL_STATUSES,
    Campaign,
    CampaignNote,
    CampaignTag,
    Generation,
    Individual,
    Trial,
)
from campaign.store.records import (
    CampaignInfo,
    GenerationInfo,
    IndividualInfo,
    NoteInfo,
    PendingTrial,
    StoredTrial,
    TrialCounts,
    as_utc,
)

#: ``lineage`` follows at most this many parents (a guard: a chain is acyclic by construction).
MAX_LINEAGE = 1000

# --- campaigns -----------------------------------------------------------------------------------------


def get_campaign(store: Store, name: str) -> CampaignInfo | None:
    with store.read() as session:
        row = session.scalar(select(Campaign).where(Campaign.name == name))
        return CampaignInfo.of(row) if row is not None else None


def get_campaign_by_id(store: Store, campaign_id: int) -> CampaignInfo:
    with store.read() as session:
        return CampaignInfo.of(session.get_one(Campaign, campaign_id))


def require_campaign(store: Store, name: str) -> CampaignInfo:
    info = get_campaign(store, name)
    if info is None:
        known = [c.name for c in list_campaigns(store)]
        hint = f"; campaigns in this store: {', '.join(known)}" if known else "; the store holds no campaign"
        raise UsageError(f"no campaign named {name!r}{hint}")
    return info


def list_campaigns(store: Store) -> list[CampaignInfo]:
    with store.read() as session:
        return [CampaignInfo.of(r) for r in session.scalars(select(Campaign).order_by(Campaign.id))]


def lineage(store: Store, info: CampaignInfo) -> list[CampaignInfo]:
    """The campaign and its ancestors, nearest first: ``[info, parent, grandparent, ...]``, read in one
    transaction; at most MAX_LINEAGE entries, and a campaign met twice ends the chain."""
    chain = [info]
    seen = {info.id}
    with store.read() as session:
        while (
            chain[-1].parent_id is not None and chain[-1].parent_id not in seen and len(chain) < MAX_LINEAGE
        ):
            chain.append(CampaignInfo.of(session.get_one(Campaign, chain[-1].parent_id)))
            seen.add(chain[-1].id)
    return chain


def finished_trial_count(store: Store, campaign_id: int) -> int:
    """How many of the campaign's trials have an outcome (any final status)."""
    with store.read() as session:
        return (
            session.scalar(
                select(func.count())
                .select_from(Trial)
                .where(Trial.campaign_id == campaign_id, Trial.status.in_(FINAL_TRIAL_STATUSES))
            )
            or 0
        )


def trial_backends(store: Store, campaign_id: int) -> list[tuple[str | None, str | None]]:
    """The distinct (backend, device) pairs the campaign's finished trials recorded (revision 0006; NULL:
    not recorded), sorted with NULL first."""
    with store.read() as session:
        rows = session.execute(
            select(Trial.backend, Trial.device)
            .where(Trial.campaign_id == campaign_id, Trial.status.in_(FINAL_TRIAL_STATUSES))
            .distinct()
        ).all()
    return sorted(((b, d) for b, d in rows), key=lambda p: (p[0] or "", p[1] or "", p[0] is not None))


def trial_rate(store: Store, campaign_id: int) -> float | None:
    """Finished trials per second, from the first finish to the last (None before two finishes apart)."""
    with store.read() as session:
        first, last, n = session.execute(
            select(
                func.min(Trial.finished_at), func.max(Trial.finished_at), func.count(Trial.finished_at)
            ).where(Trial.campaign_id == campaign_id)
        ).one()
    if not n or first is None or last is None:
        return None
    span = (_dt(last) - _dt(first)).total_seconds()
    return n / span if span > 0 else None


def _dt(value: datetime | str) -> datetime:
    return datetime.fromisoformat(value) if isinstance(value, str) else value


# --- generations ---------------------------------------------------------------------------------------


def last_generation(store: Store, campaign_id: int) -> GenerationInfo | None:
    with store.read() as session:
        row = session.scalar(
            select(Generation)
            .where(Generation.campaign_id == campaign_id)
            .order_by(Generation.number.desc())
            .limit(1)
        )
        return GenerationInfo.of(row) if row is not None else None


def generation_history(store: Store, campaign_id: int) -> tuple[list[float | None], list[int]]:
    """Best fitness and trial count of every closed generation, oldest first (what the stop rules read)."""
    with store.read() as session:
        rows = session.execute(
            select(Generation.best_fitness, Generation.trials_total)
            .where(Generation.campaign_id == campaign_id, Generation.status == "closed")
            .order_by(Generation.number)
        ).all()
    return [r[0] for r in rows], [r[1] for r in rows]


def generations(store: Store, campaign_id: int) -> list[GenerationInfo]:
    """Every generation's summary row, oldest first (the strategy states are not loaded)."""
    with store.read() as session:
        rows = session.scalars(
            select(Generation)
            .options(defer(Generation.ask_state), defer(Generation.state))
            .where(Generation.campaign_id == campaign_id)
            .order_by(Generation.number)
        )
        return [GenerationInfo.summary(r) for r in rows]


# --- individuals ---------------------------------------------------------------------------------------


def best_individual(store: Store, campaign_id: int) -> IndividualInfo | None:
    """The campaign's best individual: highest aggregated fitness, the earliest on ties."""
    with store.read() as session:
        campaign = session.get_one(Campaign, campaign_id)
        if campaign.best_individual_id is None:
            return None
        return _individual(session, campaign.best_individual_id)


def get_individual(store: Store, individual_id: int) -> IndividualInfo | None:
    with store.read() as session:
        return _individual(session, individual_id)


def _individual(session: Session, individual_id: int) -> IndividualInfo | None:
    row = session.execute(
        select(Individual, Generation.number)
        .join(Generation, Generation.id == Individual.generation_id)
        .where(Individual.id == individual_id)
    ).first()
    return IndividualInfo.of(*row) if row is not None else None


# --- trials --------------------------------------------------------------------------------------------


def pending_trials(store: Store, generation_id: int) -> list[PendingTrial]:
    """The generation's trials that have no final outcome yet, in (member, repeat) order."""
    with store.read() as session:
        rows = session.execute(
            select(Trial.id, Individual.member, Trial.repeat, Trial.seed, Trial.attempt, Individual.params)
            .join(Individual, Individual.id == Trial.individual_id)
            .where(Trial.generation_id == generation_id, Trial.status.not_in(FINAL_TRIAL_STATUSES))
            .order_by(Individual.member, Trial.repeat)
        ).all()
        return [PendingTrial(*row) for row in rows]


def trial_scores(store: Store, generation_id: int) -> dict[int, list[tuple[int, str, float | None, bool]]]:
    """member -> [(repeat, status, score, success)] for every trial of the generation."""
    with store.read() as session:
        rows = session.execute(
            select(Individual.member, Trial.repeat, Trial.status, Trial.score, Trial.success)
            .join(Individual, Individual.id == Trial.individual_id)
            .where(Trial.generation_id == generation_id)
            .order_by(Individual.member, Trial.repeat)
        ).all()
    scores: dict[int, list[tuple[int, str, float | None, bool]]] = {}
    for member, repeat, status, score, success in rows:
        scores.setdefault(member, []).append((repeat, status, score, bool(success)))
    return scores


def trial_counts(store: Store, generation_id: int) -> TrialCounts:
    with store.read() as session:
        rows = session.execute(
            select(Trial.status, func.count())
            .where(Trial.generation_id == generation_id)
            .group_by(Trial.status)
        ).all()
    by_status = {s: n for s, n in rows}
    return TrialCounts(
        total=sum(by_status.values()),
        done=sum(n for s, n in by_status.items() if s in FINAL_TRIAL_STATUSES),
        failed=sum(n for s, n in by_status.items() if s in FINAL_TRIAL_STATUSES and s != "ok"),
        claimed=by_status.get("claimed", 0),
    )


def stored_trials(
    store: Store, campaign_id: int, *, trial_id: int | None = None, individual_id: int | None = None
) -> list[StoredTrial]:
    """The campaign's trial ``trial_id``, or every trial of individual ``individual_id``, in repeat order
    (empty when there is none), whatever their status."""
    where = [Trial.individual_id == individual_id] if individual_id is not None else [Trial.id == trial_id]
    query = (
        select(Trial, Individual.member, Individual.params, Generation.number)
        .join(Individual, Individual.id == Trial.individual_id)
        .join(Generation, Generation.id == Trial.generation_id)
        .where(Trial.campaign_id == campaign_id, *where)
        .order_by(Trial.repeat)
    )
    with store.read() as session:
        return [StoredTrial.of(*row) for row in session.execute(query)]


def trial_outcomes(
    store: Store, generation_id: int
) -> dict[int, list[tuple[int, str, float | None, bool, Any]]]:
    """member -> [(repeat, status, score, success, metrics)] for every trial of the generation (a
    calibration's agreement reads the metrics too)."""
    with store.read() as session:
        rows = session.execute(
            select(Individual.member, Trial.repeat, Trial.status, Trial.score, Trial.success, Trial.metrics)
            .join(Individual, Individual.id == Trial.individual_id)
            .where(Trial.generation_id == generation_id)
            .order_by(Individual.member, Trial.repeat)
        ).all()
    found: dict[int, list[tuple[int, str, float | None, bool, Any]]] = {}
    for member, repeat, status, score, success, metrics in rows:
        found.setdefault(member, []).append((repeat, status, score, bool(success), metrics))
    return found


def generation_panel(store: Store, generation_id: int) -> dict[str, Any] | None:
    """A calibration generation's recorded panel (``generations.panel``), None for any other."""
    with store.read() as session:
        return session.scalar(select(Generation.panel).where(Generation.id == generation_id))


def panel_of_generation(store: Store, campaign_id: int, number: int) -> dict[str, Any] | None:
    """``generation_panel`` by the generation's number."""
    with store.read() as session:
        return session.scalar(
            select(Generation.panel).where(Generation.campaign_id == campaign_id, Generation.number == number)
        )


def reported_trials(store: Store, campaign_id: int, statuses: Sequence[str], limit: int) -> list[StoredTrial]:
    """The campaign's first ``limit`` trials (by id) with one of ``statuses``: a calibration's reference."""
    query = (
        select(Trial, Individual.member, Individual.params, Generation.number)
        .join(Individual, Individual.id == Trial.individual_id)
        .join(Generation, Generation.id == Trial.generation_id)
        .where(Trial.campaign_id == campaign_id, Trial.status.in_(list(statuses)))
        .order_by(Trial.id)
        .limit(limit)
    )
    with store.read() as session:
        return [StoredTrial.of(*row) for row in session.execute(query)]


# --- notes, tags, renames ------------------------------------------------------------------------------


def notes(store: Store, campaign_id: int) -> list[NoteInfo]:
    """The campaign's notes and rename records, oldest first."""
    with store.read() as session:
        rows = session.scalars(
            select(CampaignNote).where(CampaignNote.campaign_id == campaign_id).order_by(CampaignNote.id)
        )
        return [NoteInfo(r.kind, r.text, r.author, as_utc(r.created_at)) for r in rows]  # type: ignore[arg-type]


def tags(store: Store, campaign_id: int) -> list[str]:
    with store.read() as session:
        return list(
            session.scalars(
                select(CampaignTag.tag)
                .where(CampaignTag.campaign_id == campaign_id)
                .order_by(CampaignTag.tag)
            )
        )


def campaigns_tagged(store: Store, tag: str) -> list[CampaignInfo]:
    """The campaigns carrying ``tag``, in creation order."""
    with store.read() as session:
        rows = session.scalars(
            select(Campaign)
            .join(CampaignTag, CampaignTag.campaign_id == Campaign.id)
            .where(CampaignTag.tag == tag)
            .order_by(Campaign.id)
        )
        return [CampaignInfo.of(r) for r in rows]


def renamed_from(store: Store, name: str) -> list[CampaignInfo]:
    """The campaigns that were once named ``name`` (``campaign rename``), oldest rename first."""
    with store.read() as session:
        rows = session.scalars(
            select(Campaign)
            .join(CampaignNote, CampaignNote.campaign_id == Campaign.id)
            .where(CampaignNote.kind == "renamed", CampaignNote.text == name)
            .order_by(CampaignNote.id)
        )
        return [CampaignInfo.of(r) for r in rows]
