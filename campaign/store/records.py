"""What the store hands out and takes in: plain frozen records, never ORM rows, plus the time helpers.

Every function of the store returns these (or plain values), so that nothing outside ``campaign/store``
holds a session or builds a query. ``stored_spec`` is the one way to read the campaign file kept with a
campaign back as a ``CampaignSpec``.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import TYPE_CHECKING, Any, cast

from sqlalchemy.engine import CursorResult

from campaign.store.models import Campaign, Generation, Individual, Trial

if TYPE_CHECKING:  # imported by stored_spec: reading a store needs no campaign file models
    from campaign import spec as spec_module


def utcnow() -> datetime:
    return datetime.now(UTC)


def as_utc(value: datetime | None) -> datetime | None:
    """SQLite hands back naive datetimes; everything this store writes is UTC."""
    if value is None or value.tzinfo is not None:
        return value
    return value.replace(tzinfo=UTC)


def affected(result: Any) -> int:
    """Rows an UPDATE or DELETE matched (``Session.execute`` types its result as a plain ``Result``)."""
    return int(cast(CursorResult[Any], result).rowcount)


def _utc(value: datetime) -> datetime:
    """``as_utc`` of a timestamp the schema never leaves empty."""
    return value if value.tzinfo is not None else value.replace(tzinfo=UTC)


@dataclass(frozen=True)
class CampaignInfo:
    id: int
    name: str
    task: str
    strategy: str
    status: str
    seed: int
    spec_text: str
    spec_json: dict[str, Any]
    spec_hash: str
    parent_id: int | None
    seeded_from_individual_id: int | None
    owner: str | None
    lease_expires_at: datetime | None
    epoch: int
    stop_reason: str | None
    best_fitness: float | None
    best_individual_id: int | None
    created_at: datetime
    updated_at: datetime
    finished_at: datetime | None
    description: str = ""
    #: Digest of the compiled model and world the campaign runs on; None when not recorded (see loop).
    model_digest: str | None = None
    #: The calibration constants its world took (``[task] world_from``), as recorded at its creation.
    world_from: dict[str, Any] | None = None

    @classmethod
    def of(cls, row: Campaign) -> CampaignInfo:
        return cls(
            id=row.id,
            name=row.name,
            task=row.task,
            strategy=row.strategy,
            status=row.status,
            seed=row.seed,
            spec_text=row.spec_text,
            spec_json=row.spec_json,
            spec_hash=row.spec_hash,
            parent_id=row.parent_id,
            seeded_from_individual_id=row.seeded_from_individual_id,
            owner=row.owner,
            lease_expires_at=as_utc(row.lease_expires_at),
            epoch=row.epoch,
            stop_reason=row.stop_reason,
            best_fitness=row.best_fitness,
            best_individual_id=row.best_individual_id,
            created_at=_utc(row.created_at),
            updated_at=_utc(row.updated_at),
            finished_at=as_utc(row.finished_at),
            description=row.description,
            model_digest=row.model_digest,
            world_from=row.world_from,
        )


def stored_spec(info: CampaignInfo) -> spec_module.CampaignSpec:
    """The campaign file kept with the campaign, parsed again by this version of the loader, under the
    campaign's stored name (a campaign started with ``--name NEW`` keeps the file's text), with the calibrated
    constants its world took at its creation (``world_from``). SpecError if this loader no longer accepts
    it."""
    from campaign import spec as spec_module

    spec = spec_module.loads(info.spec_text, source=f"<stored spec of {info.name}>")
    spec = spec if spec.name == info.name else spec.with_name(info.name)
    return spec.with_world_from(info.world_from)


@dataclass(frozen=True)
class GenerationInfo:
    id: int
    number: int
    status: str
    ask_state: dict[str, Any]
    state: dict[str, Any] | None
    population: int
    trials_total: int
    best_fitness: float | None
    mean_fitness: float | None
    trials_done: int
    successes: int
    failures: int

    @classmethod
    def summary(cls, row: Generation) -> GenerationInfo:
        """Without the strategy states (empty ``ask_state``, no ``state``)."""
        return cls.of(row, states=False)

    @classmethod
    def of(cls, row: Generation, states: bool = True) -> GenerationInfo:
        return cls(
            id=row.id,
            number=row.number,
            status=row.status,
            ask_state=row.ask_state if states else {},
            state=row.state if states else None,
            population=row.population,
            trials_total=row.trials_total,
            best_fitness=row.best_fitness,
            mean_fitness=row.mean_fitness,
            trials_done=row.trials_done,
            successes=row.successes,
            failures=row.failures,
        )


@dataclass(frozen=True)
class IndividualInfo:
    id: int
    generation: int
    member: int
    params: dict[str, float]
    origin: str
    fitness: float | None
    successes: int
    repeats: int

    @classmethod
    def of(cls, row: Individual, generation: int) -> IndividualInfo:
        return cls(
            id=row.id,
            generation=generation,
            member=row.member,
            params=row.params,
            origin=row.origin,
            fitness=row.fitness,
            successes=row.successes,
            repeats=row.repeats,
        )


@dataclass(frozen=True)
class NewIndividual:
    member: int
    params: dict[str, float]
    origin: str
    #: One seed per repeat, in repeat order.
    seeds: Sequence[int]


@dataclass(frozen=True)
class PendingTrial:
    id: int
    member: int
    repeat: int
    seed: int
    attempt: int
    params: dict[str, float]


@dataclass(frozen=True)
class StoredTrial:
    """One trial as the store holds it: where it sits, what it ran with and what it recorded."""

    id: int
    individual_id: int
    generation: int
    member: int
    repeat: int
    seed: int
    params: dict[str, float]
    status: str
    fitness: float | None
    score: float | None
    success: bool | None
    metrics: dict[str, Any] | None
    sim_seconds: float | None
    error: str | None
    #: A calibration trial's panel point (its generation's panel, point ``repeat``), where the reader
    #: attached it (``campaign.replay.trials_of``); None otherwise.
    point: dict[str, Any] | None = None
    #: The backend and device its outcome recorded (revision 0006; None: not recorded).
    backend: str | None = None
    device: str | None = None

    @classmethod
    def of(cls, t: Trial, member: int, params: dict[str, float], generation: int) -> StoredTrial:
        return cls(
            id=t.id,
            individual_id=t.individual_id,
            generation=generation,
            member=member,
            repeat=t.repeat,
            seed=t.seed,
            params=params,
            status=t.status,
            fitness=t.fitness,
            score=t.score,
            success=t.success,
            metrics=t.metrics,
            sim_seconds=t.sim_seconds,
            error=t.error,
            backend=t.backend,
            device=t.device,
        )

    @property
    def where(self) -> str:
        return f"generation {self.generation}, member {self.member}, repeat {self.repeat}, seed {self.seed}"


@dataclass(frozen=True)
class TrialCounts:
    total: int
    done: int
    failed: int
    claimed: int


@dataclass(frozen=True)
class GenerationResult:
    """What closing a generation writes: per-member fitness, the strategy's new state, the summary."""

    fitness: dict[int, float]
    successes: dict[int, int]
    state: dict[str, Any]
    trials_done: int
    failures: int


@dataclass(frozen=True)
class NoteInfo:
    """A campaign's note (``kind`` ``note``), or the record of a rename (``renamed``: ``text`` the old
    name)."""

    kind: str
    text: str
    author: str
    created_at: datetime
