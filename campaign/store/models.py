"""The store's tables as SQLAlchemy 2 typed models.

``campaigns`` -> ``generations`` -> ``individuals`` -> ``trials``. Unique keys make recording exactly-once:
one generation per (campaign, number), one individual per (generation, member), one trial per (individual,
repeat). ``campaign_id`` is repeated on individuals and trials so that per-campaign queries on a store with a
million trials need no joins.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any, ClassVar

from sqlalchemy import (
    JSON,
    BigInteger,
    Boolean,
    DateTime,
    Float,
    ForeignKey,
    Index,
    Integer,
    MetaData,
    String,
    Text,
    UniqueConstraint,
)
from sqlalchemy.orm import DeclarativeBase, Mapped, mapped_column

from workers.contract import OUTCOME_STATUSES

NAMING = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}

#: Trial statuses, the one definition the store and every reader use. ``pending`` waits to be run,
#: ``claimed`` is leased by a robot or worker; the final ones are the outcome statuses of the trial contract
#: (``workers.contract.OUTCOME_STATUSES``), of which only ``ok`` succeeded.
OPEN_TRIAL_STATUSES = ("pending", "claimed")
FINAL_TRIAL_STATUSES: tuple[str, ...] = OUTCOME_STATUSES
FAILED_TRIAL_STATUSES = tuple(s for s in FINAL_TRIAL_STATUSES if s != "ok")
TRIAL_STATUSES = OPEN_TRIAL_STATUSES + FINAL_TRIAL_STATUSES
CAMPAIGN_STATUSES = ("created", "running", "stopped", "finished")


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING)
    type_annotation_map: ClassVar[dict[Any, Any]] = {dict[str, Any]: JSON, int: Integer}


class Campaign(Base):
    __tablename__ = "campaigns"

    id: Mapped[int] = mapped_column(primary_key=True)
    name: Mapped[str] = mapped_column(String(200), unique=True)
    description: Mapped[str] = mapped_column(Text, default="")
    parent_id: Mapped[int | None] = mapped_column(ForeignKey("campaigns.id"))
    seeded_from_individual_id: Mapped[int | None] = mapped_column(
        ForeignKey(
            "individuals.id", use_alter=True, name="fk_campaigns_seeded_from_individual_id_individuals"
        )
    )
    task: Mapped[str] = mapped_column(String(200))
    strategy: Mapped[str] = mapped_column(String(50))
    spec_text: Mapped[str] = mapped_column(Text)
    spec_json: Mapped[dict[str, Any]] = mapped_column(JSON)
    spec_hash: Mapped[str] = mapped_column(String(64))
    #: SHA-256 (hex) of the compiled model and world the campaign runs on (``Task.model_digest``); NULL for a
    #: task without a simulated model, or a campaign created before digests were recorded (revision 0002).
    model_digest: Mapped[str | None] = mapped_column(String(64))
    seed: Mapped[int] = mapped_column(BigInteger)
    status: Mapped[str] = mapped_column(String(20), default="created")
    stop_reason: Mapped[str | None] = mapped_column(Text)
    versions: Mapped[dict[str, Any]] = mapped_column(JSON)
    owner: Mapped[str | None] = mapped_column(String(200))
    lease_expires_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    epoch: Mapped[int] = mapped_column(Integer, default=0)
    best_fitness: Mapped[float | None] = mapped_column(Float)
    best_individual_id: Mapped[int | None] = mapped_column(
        ForeignKey("individuals.id", use_alter=True, name="fk_campaigns_best_individual_id_individuals")
    )
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    updated_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    #: The calibration individual whose constants this campaign's world took (``[task] world_from``), and
    #: what it took: calibration name, generation, member, agreement, constants (revision 0005).
    world_from_individual_id: Mapped[int | None] = mapped_column(
        ForeignKey("individuals.id", use_alter=True, name="fk_campaigns_world_from_individual_id_individuals")
    )
    world_from: Mapped[dict[str, Any] | None] = mapped_column(JSON)


class Generation(Base):
    __tablename__ = "generations"
    __table_args__ = (UniqueConstraint("campaign_id", "number"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    campaign_id: Mapped[int] = mapped_column(ForeignKey("campaigns.id", ondelete="CASCADE"))
    number: Mapped[int] = mapped_column(Integer)
    status: Mapped[str] = mapped_column(String(20), default="open")
    #: The strategy state returned by ``ask``: ``tell`` is applied to it when the generation closes.
    ask_state: Mapped[dict[str, Any]] = mapped_column(JSON)
    #: The strategy state after ``tell``; the next generation's ``ask`` starts from it.
    state: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    population: Mapped[int] = mapped_column(Integer)
    trials_total: Mapped[int] = mapped_column(Integer)
    trials_done: Mapped[int] = mapped_column(Integer, default=0)
    successes: Mapped[int] = mapped_column(Integer, default=0)
    failures: Mapped[int] = mapped_column(Integer, default=0)
    best_fitness: Mapped[float | None] = mapped_column(Float)
    mean_fitness: Mapped[float | None] = mapped_column(Float)
    best_individual_id: Mapped[int | None] = mapped_column(
        ForeignKey("individuals.id", use_alter=True, name="fk_generations_best_individual_id_individuals")
    )
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
    closed_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    #: A calibration campaign's panel for this generation: the points its trials run, trial ``repeat`` r
    #: being point r (``campaign.calibration``); NULL for every other campaign (revision 0005).
    panel: Mapped[dict[str, Any] | None] = mapped_column(JSON)


class Individual(Base):
    __tablename__ = "individuals"
    __table_args__ = (UniqueConstraint("generation_id", "member"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    campaign_id: Mapped[int] = mapped_column(ForeignKey("campaigns.id", ondelete="CASCADE"), index=True)
    generation_id: Mapped[int] = mapped_column(ForeignKey("generations.id", ondelete="CASCADE"))
    member: Mapped[int] = mapped_column(Integer)
    params: Mapped[dict[str, Any]] = mapped_column(JSON)
    origin: Mapped[str] = mapped_column(String(20))
    status: Mapped[str] = mapped_column(String(20), default="pending")
    fitness: Mapped[float | None] = mapped_column(Float)
    successes: Mapped[int] = mapped_column(Integer, default=0)
    repeats: Mapped[int] = mapped_column(Integer)


class Trial(Base):
    __tablename__ = "trials"
    __table_args__ = (
        UniqueConstraint("individual_id", "repeat"),
        Index("ix_trials_campaign_status", "campaign_id", "status"),
        # Covers the per-generation counts (trials done, successes, failures; pending trials) without
        # reading the rows: generation_summary on a million trials reads this index only.
        Index("ix_trials_generation_status", "generation_id", "status", "success"),
        # The dashboard's trial table sorted by fitness or by id, paged in the index (revision 0007).
        Index("ix_trials_campaign_fitness", "campaign_id", "fitness", "id"),
        Index("ix_trials_campaign_id", "campaign_id", "id"),
    )

    id: Mapped[int] = mapped_column(primary_key=True)
    campaign_id: Mapped[int] = mapped_column(ForeignKey("campaigns.id", ondelete="CASCADE"))
    generation_id: Mapped[int] = mapped_column(ForeignKey("generations.id", ondelete="CASCADE"))
    individual_id: Mapped[int] = mapped_column(ForeignKey("individuals.id", ondelete="CASCADE"))
    repeat: Mapped[int] = mapped_column(Integer)
    seed: Mapped[int] = mapped_column(BigInteger)
    status: Mapped[str] = mapped_column(String(20), default="pending")
    attempt: Mapped[int] = mapped_column(Integer, default=0)
    lease_owner: Mapped[str | None] = mapped_column(String(200))
    lease_expires_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    fitness: Mapped[float | None] = mapped_column(Float)
    score: Mapped[float | None] = mapped_column(Float)
    success: Mapped[bool | None] = mapped_column(Boolean)
    #: The outcome's metrics (``falls`` among them where the task counts falls; a column of its own before
    #: revision 0003).
    metrics: Mapped[dict[str, Any] | None] = mapped_column(JSON)
    error: Mapped[str | None] = mapped_column(Text)
    sim_seconds: Mapped[float | None] = mapped_column(Float)
    wall_seconds: Mapped[float | None] = mapped_column(Float)
    started_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    finished_at: Mapped[datetime | None] = mapped_column(DateTime(timezone=True))
    #: The simulator and device of the outcome (revision 0006): ``"mujoco"``/``"cpu"`` for C MuJoCo,
    #: ``"mujoco_warp"`` with Warp's device for the batched executor; NULL where not recorded (trials
    #: finished before 0006, which only C MuJoCo on the CPU simulated; pending trials; a robot's report).
    backend: Mapped[str | None] = mapped_column(String(40))
    device: Mapped[str | None] = mapped_column(String(80))


#: What a ``campaign note`` may hold, and how many tags a campaign may carry (a tag follows the name rule).
MAX_NOTE_CHARS = 10_000
MAX_TAGS = 50
#: Kinds of ``campaign_notes`` rows: a user's note, and the record of a rename (its text is the old name).
NOTE_KINDS = ("note", "renamed")


class CampaignRequest(Base):
    """A request to a campaign's coordinator made through the store (``campaign stop``): one per kind, taken
    back when the coordinator that was asked releases its lease (revision 0004)."""

    __tablename__ = "campaign_requests"
    __table_args__ = (UniqueConstraint("campaign_id", "kind"),)

    id: Mapped[int] = mapped_column(primary_key=True)
    campaign_id: Mapped[int] = mapped_column(ForeignKey("campaigns.id", ondelete="CASCADE"))
    kind: Mapped[str] = mapped_column(String(20))
    requested_by: Mapped[str] = mapped_column(String(200))
    requested_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


class CampaignNote(Base):
    """A timestamped note on a campaign (``campaign note``), or the record of a rename (revision 0004)."""

    __tablename__ = "campaign_notes"

    id: Mapped[int] = mapped_column(primary_key=True)
    campaign_id: Mapped[int] = mapped_column(ForeignKey("campaigns.id", ondelete="CASCADE"), index=True)
    kind: Mapped[str] = mapped_column(String(20), default="note")
    text: Mapped[str] = mapped_column(Text)
    author: Mapped[str] = mapped_column(String(200))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))


class CampaignTag(Base):
    """A tag on a campaign (``campaign tag``, ``campaign list --tag``), unique per campaign (revision
    0004)."""

    __tablename__ = "campaign_tags"
    __table_args__ = (UniqueConstraint("campaign_id", "tag"), Index("ix_campaign_tags_tag", "tag"))

    id: Mapped[int] = mapped_column(primary_key=True)
    campaign_id: Mapped[int] = mapped_column(ForeignKey("campaigns.id", ondelete="CASCADE"))
    tag: Mapped[str] = mapped_column(String(200))
    created_at: Mapped[datetime] = mapped_column(DateTime(timezone=True))
