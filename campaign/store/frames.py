"""Whole tables of a store as DataFrame columns: the read side behind ``campaign.results`` and export.

Column names in every frame: ``campaign`` (name), ``generation`` (number), ``member`` and ``repeat`` the
individual's and the trial's place; ``campaign_id``, ``generation_id``, ``individual_id`` and ``trial_id`` the
store's row ids; ``param.<name>``, ``metric.<name>``, ``version.<name>`` spread from the JSON columns; every
other column keeps its store name. ``falls`` (trials) is derived from ``metrics["falls"]``, where the column
of that name lived before revision 0003, as a nullable integer.

Each frame comes from single-table selects on indexed columns, read in chunks of rows (``CHUNK_ROWS``; on
PostgreSQL through a server-side cursor, so the driver never holds the whole result). Each chunk becomes
typed arrays at once (numbers and timestamps straight into NumPy arrays of the read's length, counted first;
text through pandas' own inference, Arrow-backed strings under pandas 3; JSON decoded in one parse per
chunk), so that a read holds its frame plus one chunk, not a Python object per value. The frames are the
ones a read of every row at once gives, dtypes included (``_combine`` says how pieces of a JSON key join).

``columns`` selects what is read: a JSON column is decoded only when one of its keys is asked for, and the
individuals behind ``member`` and ``param.*`` only then. ``iter_frames`` hands out the chunks as frames of
their own, for reads bigger than memory.
"""

from __future__ import annotations

import itertools
import json
import operator
import warnings
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import pandas as pd
from sqlalchemy import (
    Boolean,
    ColumnElement,
    DateTime,
    Float,
    Integer,
    Select,
    Text,
    cast,
    func,
    select,
)
from sqlalchemy.orm import InstrumentedAttribute, Session

from campaign.errors import StoreError, UsageError
from campaign.store.engine import Store
from campaign.store.models import Campaign, Generation, Individual, Trial

_loads: Callable[[str | bytes], Any]
try:  # several times faster than json for the many small documents of a big campaign
    from orjson import loads as _loads
except ImportError:  # pragma: no cover - orjson is optional
    from json import loads as _loads

Columns = dict[str, Any]
TIMESTAMP = "datetime64[us, UTC]"
Attribute = InstrumentedAttribute[Any]
#: Rows fetched and turned into arrays at a time: a read holds about one chunk of Python row objects.
CHUNK_ROWS = 20_000

# Frame column -> store column, in frame order, for each table. The child tables get ``campaign`` (and
# ``generation``, and ``member`` on trials) looked up from their ids.
TABLE_COLUMNS: dict[str, dict[str, Attribute]] = {
    "campaigns": {
        "campaign": Campaign.name,
        "campaign_id": Campaign.id,
        "description": Campaign.description,
        "parent_id": Campaign.parent_id,
        "seeded_from_individual_id": Campaign.seeded_from_individual_id,
        "task": Campaign.task,
        "strategy": Campaign.strategy,
        "seed": Campaign.seed,
        "status": Campaign.status,
        "stop_reason": Campaign.stop_reason,
        "best_fitness": Campaign.best_fitness,
        "best_individual_id": Campaign.best_individual_id,
        "owner": Campaign.owner,
        "epoch": Campaign.epoch,
        "lease_expires_at": Campaign.lease_expires_at,
        "created_at": Campaign.created_at,
        "updated_at": Campaign.updated_at,
        "finished_at": Campaign.finished_at,
        "spec_hash": Campaign.spec_hash,
        "model_digest": Campaign.model_digest,
        "world_from_individual_id": Campaign.world_from_individual_id,
        "spec_text": Campaign.spec_text,
    },
    "generations": {
        "generation": Generation.number,
        "status": Generation.status,
        "population": Generation.population,
        "trials_total": Generation.trials_total,
        "trials_done": Generation.trials_done,
        "successes": Generation.successes,
        "failures": Generation.failures,
        "best_fitness": Generation.best_fitness,
        "mean_fitness": Generation.mean_fitness,
        "best_individual_id": Generation.best_individual_id,
        "created_at": Generation.created_at,
        "closed_at": Generation.closed_at,
        "generation_id": Generation.id,
        "campaign_id": Generation.campaign_id,
    },
    "individuals": {
        "member": Individual.member,
        "origin": Individual.origin,
        "status": Individual.status,
        "fitness": Individual.fitness,
        "successes": Individual.successes,
        "repeats": Individual.repeats,
        "individual_id": Individual.id,
        "generation_id": Individual.generation_id,
        "campaign_id": Individual.campaign_id,
    },
    "trials": {
        "repeat": Trial.repeat,
        "seed": Trial.seed,
        "status": Trial.status,
        "attempt": Trial.attempt,
        "fitness": Trial.fitness,
        "score": Trial.score,
        "success": Trial.success,
        "error": Trial.error,
        "sim_seconds": Trial.sim_seconds,
        "wall_seconds": Trial.wall_seconds,
        "started_at": Trial.started_at,
        "finished_at": Trial.finished_at,
        "backend": Trial.backend,
        "device": Trial.device,
        "lease_owner": Trial.lease_owner,
        "lease_expires_at": Trial.lease_expires_at,
        "trial_id": Trial.id,
        "individual_id": Trial.individual_id,
        "generation_id": Trial.generation_id,
        "campaign_id": Trial.campaign_id,
    },
}

#: Each table's JSON columns and the prefix their keys get as columns ("": kept only as text, by export).
JSON_COLUMNS: dict[str, dict[str, tuple[Attribute, str]]] = {
    "campaigns": {
        "versions": (Campaign.versions, "version."),
        "spec_json": (Campaign.spec_json, ""),
        "world_from": (Campaign.world_from, ""),
    },
    "generations": {
        "ask_state": (Generation.ask_state, ""),
        "state": (Generation.state, ""),
        "panel": (Generation.panel, ""),
    },
    "individuals": {"params": (Individual.params, "param.")},
    "trials": {"metrics": (Trial.metrics, "metric.")},
}


#: What a frame derives from its stored columns: frame column -> the stored columns it is made from.
DERIVED: dict[str, dict[str, tuple[str, ...]]] = {
    "campaigns": {"parent": ("parent_id",)},
    "generations": {"campaign": ("campaign_id",)},
    "individuals": {"campaign": ("campaign_id",), "generation": ("generation_id",)},
    "trials": {
        "campaign": ("campaign_id",),
        "generation": ("generation_id",),
        "member": ("individual_id",),
        "falls": ("metrics",),
    },
}
#: The identifying columns that lead every frame that has them, in this order.
FIRST = ["campaign", "parent", "generation", "member"]
#: A trial's ``param.*`` columns are its individual's, looked up rather than stored with it.
_INDIVIDUAL = "individual"


@dataclass(frozen=True)
class Selection:
    """What one frame reads (stored columns, JSON columns and which of their keys) and what it shows.

    ``keys`` maps a JSON column to the keys spread from it (None: every key); ``individual`` (trials) the
    parameters looked up from the trials' individuals, likewise, or False for none; ``shown`` the columns
    asked for, in their order (``prefix*`` for every key of a JSON column), or None for the whole frame.
    """

    table: str
    plain: dict[str, Attribute]
    json: dict[str, tuple[Attribute, str]]
    text: frozenset[str]
    keys: dict[str, list[str] | None]
    individual: list[str] | None | Literal[False]
    shown: list[str] | None


def selection(table: str, columns: Sequence[str] | None, json_text: bool = False) -> Selection:
    """Which stored columns and JSON keys the frame of ``table`` needs for ``columns`` (None: all of it).

    ``columns`` names frame columns: a stored or derived one (``fitness``, ``member``, ``falls``), a JSON
    column as its text (``metrics``), one key (``metric.speed``, ``param.x0``) or every key of one
    (``metric.*``). A name that is none of these is a UsageError listing the frame's columns.
    """
    if table not in TABLE_COLUMNS:
        raise UsageError(f"no table {table!r}; tables: {', '.join(TABLE_COLUMNS)}")
    stored, documents, derived = TABLE_COLUMNS[table], JSON_COLUMNS[table], DERIVED[table]
    prefixes = {prefix: key for key, (_, prefix) in documents.items() if prefix}
    if table == "trials":
        prefixes["param."] = _INDIVIDUAL
    if columns is None:
        return Selection(
            table=table,
            plain=dict(stored),
            json=dict(documents),
            text=frozenset(documents) if json_text else frozenset(),
            keys={key: None for key, (_, prefix) in documents.items() if prefix},
            individual=None if table == "trials" else False,
            shown=None,
        )
    if isinstance(columns, str) or not all(isinstance(c, str) for c in columns):
        raise UsageError(f"columns: a list of column names, got {columns!r}"[:300])
    plain: dict[str, Attribute] = {}
    json_columns: dict[str, tuple[Attribute, str]] = {}
    text: set[str] = set(documents) if json_text else set()
    keys: dict[str, list[str] | None] = {}
    individual: list[str] | None | Literal[False] = False

    def spread(source: str, key: str) -> None:
        nonlocal individual
        if source == _INDIVIDUAL:
            plain["individual_id"] = stored["individual_id"]
            individual = _with_key([] if individual is False else individual, key)
            return
        json_columns[source] = documents[source]
        keys[source] = _with_key(keys.get(source, []), key)

    shown = list(dict.fromkeys(columns))
    for name in shown:
        if name in stored:
            plain[name] = stored[name]
        elif name in derived:
            for need in derived[name]:
                if need == "metrics":
                    spread("metrics", "falls")
                else:
                    plain[need] = stored[need]
            if name == "member":
                individual = individual if individual is not False else []
        elif name in documents:
            json_columns[name] = documents[name]
            text.add(name)
        elif (prefix := next((p for p in prefixes if name.startswith(p) and name != p), None)) is not None:
            rest = name[len(prefix) :]
            spread(prefixes[prefix], "*" if rest == "*" else rest)
        else:
            known = [*(c for c in FIRST if c in derived or c in stored), *stored, *derived, *documents]
            known += [f"{p}*" for p in prefixes]
            raise UsageError(
                f"no column {name!r} in the {table} frame; its columns: {', '.join(dict.fromkeys(known))}"
            )
    if json_text:
        json_columns.update(documents)
    # Stored columns in the table's order, whatever order they were asked in.
    ordered = {key: column for key, column in stored.items() if key in plain}
    ordered_json = {key: documents[key] for key in documents if key in json_columns}
    return Selection(table, ordered, ordered_json, frozenset(text), keys, individual, shown)


def _with_key(keys: list[str] | None, key: str) -> list[str] | None:
    """``keys`` with ``key`` added (``*``: every key, None)."""
    if keys is None or key == "*":
        return None
    return keys if key in keys else [*keys, key]


def read_frames(
    store: Store,
    tables: Sequence[str],
    name: str | None,
    generation: int | None,
    json_text: bool,
    columns: Sequence[str] | None = None,
) -> dict[str, pd.DataFrame]:
    """Several frames read in one transaction, so they agree even while a campaign is running.

    ``columns`` (one table only) selects the columns of its frame, in that order (``selection``)."""
    if columns is not None and len(tables) != 1:
        raise UsageError("columns: select the columns of one table at a time")
    chosen = [selection(table, columns, json_text) for table in tables]
    with store.read() as session:
        _one_snapshot(session)
        reader = _Reader(session, json_text)
        return {s.table: reader.frame(s, name, generation) for s in chosen}


def iter_frames(
    store: Store,
    table: str,
    name: str | None,
    generation: int | None,
    columns: Sequence[str] | None = None,
    batch: int = 100_000,
) -> Iterator[pd.DataFrame]:
    """The frame of ``table`` as consecutive frames of at most ``batch`` rows, read in one transaction.

    Nothing but one batch (and, for trials with ``member`` or ``param.*``, the scope's individuals) is held
    at a time. Each batch has the columns of the whole frame, except that a JSON key spreads into a column
    only in the batches that hold it, unless ``columns`` names it, and is typed on its own. A batch is read
    in chunks of at most ``CHUNK_ROWS`` rows, so it has ``batch`` rows where that is a multiple of the chunks
    (``batch // ceil(batch / CHUNK_ROWS)`` rows a chunk: 100,000 is), a few fewer otherwise; no rows, no
    batch. Bad arguments raise here, before the first batch; the transaction ends with the last batch, or
    when the iterator is closed or dropped.
    """
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise UsageError(f"batch: a number of rows of at least 1, got {batch!r}")
    chosen = selection(table, columns)
    if name is not None:
        with store.read() as session:
            _Reader(session, json_text=False).campaign_id(name)  # an unknown name is refused now
    return _batches(store, chosen, name, generation, batch)


def _batches(
    store: Store, chosen: Selection, name: str | None, generation: int | None, batch: int
) -> Iterator[pd.DataFrame]:
    with store.read() as session:
        _one_snapshot(session)
        yield from _Reader(session, json_text=False).batches(chosen, name, generation, batch)


def _one_snapshot(session: Session) -> None:
    if session.get_bind().dialect.name == "postgresql":
        # One snapshot for every statement, not one per statement (READ COMMITTED).
        session.connection(execution_options={"isolation_level": "REPEATABLE READ"})


_CURSOR_NUMBERS = itertools.count()


@dataclass(frozen=True)
class _Scope:
    """The rows of one table that a read covers."""

    model: Any
    where: list[ColumnElement[bool]]
    campaign_id: int | None
    numbers: dict[int, int]  # generation id -> number, for the generations in scope
    generation_ids: list[int] | None  # when one generation was asked for


class _Reader:
    """Builds frames inside one read transaction, so that their lookups and rows agree."""

    def __init__(self, session: Session, json_text: bool) -> None:
        # Core, not ORM, execution: these are plain column selects and the ORM's row handling costs more
        # than the database on a million rows.
        self.connection = session.connection()
        self.json_text = json_text
        self.sqlite = self.connection.dialect.name == "sqlite"
        self.names: dict[int, str] = dict(self.connection.execute(select(Campaign.id, Campaign.name)).all())

    def frame(self, chosen: Selection, name: str | None, generation: int | None) -> pd.DataFrame:
        scope = self._scope_of(chosen.table, name, generation)
        individuals = self._individuals(scope, chosen)
        parts = _Parts(_kinds(chosen), self._count(scope))
        for rows, pieces in self._chunks(scope, chosen, CHUNK_ROWS):
            parts.add(rows, pieces)
        return self._complete(chosen, scope, parts.finish(chosen), parts.rows, individuals)

    def batches(
        self, chosen: Selection, name: str | None, generation: int | None, batch: int
    ) -> Iterator[pd.DataFrame]:
        scope = self._scope_of(chosen.table, name, generation)
        individuals = self._individuals(scope, chosen)
        kinds, left = _kinds(chosen), self._count(scope)
        # A batch is read in chunks of at most CHUNK_ROWS, as a whole read is: ``per`` chunks of ``size``.
        per = -(-batch // CHUNK_ROWS)
        size = batch // per
        parts = _Parts(kinds, min(left, per * size))
        for rows, pieces in self._chunks(scope, chosen, size):
            parts.add(rows, pieces)
            if len(parts.sizes) == per:
                left -= parts.rows
                yield self._complete(chosen, scope, parts.finish(chosen), parts.rows, individuals)
                parts = _Parts(kinds, min(max(left, 0), per * size))
        if parts.rows:  # the last batch, smaller; a read of no rows yields no batch
            yield self._complete(chosen, scope, parts.finish(chosen), parts.rows, individuals)

    def campaign_id(self, name: str | None) -> int | None:
        if name is None:
            return None
        for campaign_id, known in self.names.items():
            if known == name:
                return campaign_id
        listed = ", ".join(sorted(self.names.values())) or "none"
        raise UsageError(f"no campaign named {name!r} in the store (campaigns: {listed})")

    def _scope_of(self, table: str, name: str | None, generation: int | None) -> _Scope:
        campaign_id = self.campaign_id(name)
        if table == "campaigns":
            where = [] if campaign_id is None else [Campaign.id == campaign_id]
            return _Scope(Campaign, where, None, {}, None)
        numbers = self._generation_numbers(campaign_id, generation)
        model = {"generations": Generation, "individuals": Individual, "trials": Trial}[table]
        generation_ids = list(numbers) if generation is not None else None
        return _Scope(
            model, self._where(model, campaign_id, generation_ids), campaign_id, numbers, generation_ids
        )

    def _complete(
        self,
        chosen: Selection,
        scope: _Scope,
        columns: Columns,
        rows: int,
        individuals: tuple[pd.Index, Columns] | None,
    ) -> pd.DataFrame:
        """The derived columns added to what was read, leading columns first, then what ``columns`` asked."""
        if chosen.table == "campaigns" and "parent_id" in columns:
            columns["parent"] = [self.names.get(p) for p in columns["parent_id"]]
        if chosen.table == "trials":
            if chosen.shown is None or "falls" in chosen.shown:
                columns = _with_falls(columns, rows)
            if individuals is not None:
                columns.update(_take(individuals, columns["individual_id"]))
        if chosen.table != "generations" and "generation_id" in columns:
            columns["generation"] = _lookup(scope.numbers, columns["generation_id"])
        if "campaign_id" in columns and chosen.table != "campaigns":
            columns["campaign"] = _lookup(self.names, columns["campaign_id"])
        leading = [c for c in FIRST if c in columns]
        ordered = {c: columns[c] for c in leading + [c for c in columns if c not in leading]}
        if chosen.shown is not None:
            ordered = _shown(ordered, chosen.shown, rows)
        return pd.DataFrame(ordered, copy=False)

    def _count(self, scope: _Scope) -> int:
        """The rows in scope, counted through an index (``_where(..., indexed=True)``)."""
        where = self._where(scope.model, scope.campaign_id, scope.generation_ids, indexed=True)
        if scope.model is Campaign:
            where = scope.where
        return int(
            self.connection.execute(select(func.count()).select_from(scope.model).where(*where)).scalar_one()
        )

    def _generation_numbers(self, campaign_id: int | None, generation: int | None) -> dict[int, int]:
        """generation id -> number, for the generations in scope."""
        query = select(Generation.id, Generation.number)
        if campaign_id is not None:
            query = query.where(Generation.campaign_id == campaign_id)
        if generation is not None:
            query = query.where(Generation.number == generation)
        return dict(self.connection.execute(query).all())

    def _individuals(self, scope: _Scope, chosen: Selection) -> tuple[pd.Index, Columns] | None:
        """``member`` and ``param.*`` of the trials' individuals, read once per individual (trials only)."""
        if chosen.table != "trials" or chosen.individual is False:
            return None
        keys = chosen.individual if isinstance(chosen.individual, list) else None
        where = self._where(Individual, scope.campaign_id, scope.generation_ids)
        wanted = Selection(
            table="individuals",
            plain={"individual_id": Individual.id, "member": Individual.member},
            json={"params": (Individual.params, "param.")},
            text=frozenset(),
            keys={"params": keys},
            individual=False,
            shown=None,
        )
        individuals = _Scope(Individual, where, scope.campaign_id, {}, scope.generation_ids)
        parts = _Parts(_kinds(wanted), self._count(individuals))
        for rows, pieces in self._chunks(individuals, wanted, CHUNK_ROWS):
            parts.add(rows, pieces)
        found = parts.finish(wanted)
        return pd.Index(found.pop("individual_id")), found

    def _chunks(self, scope: _Scope, chosen: Selection, size: int) -> Iterator[tuple[int, dict[str, Any]]]:
        """The rows in scope, ``size`` at a time: (rows, each column's piece of this chunk)."""
        constant: dict[str, int] = {}
        if scope.campaign_id is not None and scope.model is not Campaign and "campaign_id" in chosen.plain:
            constant["campaign_id"] = scope.campaign_id  # the filter says what it is: no need to read it
        fetched = [key for key in chosen.plain if key not in constant]
        selected: list[Any] = [self._readable(chosen.plain[key]).label(key) for key in fetched]
        selected += [cast(column, Text).label(key) for key, (column, _) in chosen.json.items()]
        if not selected:  # only what the filter gives: count the rows all the same
            selected = [scope.model.id.label("_row")]
        kinds = _kinds(chosen)
        at = {key: offset for offset, key in enumerate(fetched)}

        def pieces_of(rows: list[tuple[Any, ...]]) -> tuple[int, dict[str, Any]]:
            count = len(rows)
            values = _transposed(rows, len(selected))
            pieces: dict[str, Any] = {}
            for key in chosen.plain:
                if key in constant:
                    pieces[key] = np.full(count, constant[key], dtype=np.int64)
                else:
                    pieces[key] = _piece(kinds[key], values[at[key]])
            for offset, (key, (_, prefix)) in enumerate(chosen.json.items(), start=len(fetched)):
                if key in chosen.text:
                    pieces[key] = _inferred(values[offset].tolist())
                if prefix and key in chosen.keys:
                    spread = _spread(_decode_many(values[offset]), chosen.keys[key])
                    pieces.update({f"{prefix}{c}": column for c, column in spread.items()})
            return count, pieces

        # Rows in id order: the order they were created in, (generation, member, repeat) for trials.
        query = select(*selected).where(*scope.where).order_by(scope.model.id)
        read = False
        for rows in self._rows(query, size):
            read = True
            yield pieces_of(rows)
        if not read:  # no rows: one empty chunk, so that the frame still has its columns and their dtypes
            yield pieces_of([])

    def _rows(self, query: Select[Any], size: int) -> Iterator[list[tuple[Any, ...]]]:
        """Run ``query`` on the driver's own cursor, in the session's transaction; ``size`` rows at a time.

        The SQL is SQLAlchemy's, compiled for this dialect; only the rows skip SQLAlchemy, whose Row objects
        cost as much again as the database itself on a million rows. The columns selected need no result
        processing (timestamps and JSON are read as text, see ``_readable``). On PostgreSQL the cursor is a
        server-side one: a client-side cursor would hold every row in the driver until the last is read.
        """
        compiled = query.compile(dialect=self.connection.dialect, compile_kwargs={"render_postcompile": True})
        params: Any = compiled.params
        if compiled.positiontup is not None:  # SQLite's qmark style
            params = tuple(params[name] for name in compiled.positiontup)
        driver = self.connection.connection.driver_connection
        assert driver is not None
        if self.sqlite:
            cursor = driver.cursor()
        else:
            # Binary results: numbers arrive as numbers rather than text to parse (a third faster).
            cursor = driver.cursor(name=f"campaign_frames_{next(_CURSOR_NUMBERS)}", binary=True)
        try:
            cursor.execute(str(compiled), params)
            while rows := cursor.fetchmany(size):
                yield rows
        except self.connection.dialect.loaded_dbapi.Error as exc:
            raise StoreError(f"reading the store failed: {exc}") from exc
        finally:
            cursor.close()

    def _where(
        self, model: Any, campaign_id: int | None, generation_ids: list[int] | None, indexed: bool = False
    ) -> list[ColumnElement[bool]]:
        """The WHERE clause for rows of ``model``: by generation ids when a generation was asked for.

        ``indexed``: for a count, which an index answers without reading the rows."""
        if generation_ids is not None:
            return [(model.id if model is Generation else model.generation_id).in_(generation_ids)]
        if campaign_id is None:
            return []
        if self.sqlite and not indexed and self._is_most_of_the_store(campaign_id):
            # Without statistics (no ANALYZE) SQLite reads a campaign through its index, a row lookup at a
            # time, then sorts; for a campaign that is most of the store, one pass over the table in id order
            # is a third faster. ``+ 0`` is SQLite's way of keeping an index out of a plan.
            return [model.campaign_id + 0 == campaign_id]
        return [model.campaign_id == campaign_id]

    def _is_most_of_the_store(self, campaign_id: int) -> bool:
        trials = select(Generation.campaign_id, func.sum(Generation.trials_total)).group_by(
            Generation.campaign_id
        )
        per_campaign = {c: n or 0 for c, n in self.connection.execute(trials).all()}
        return 2 * per_campaign.get(campaign_id, 0) >= sum(per_campaign.values())

    def _readable(self, column: Attribute) -> ColumnElement[Any] | Attribute:
        # Timestamps come as text in UTC on both backends (SQLite's are naive UTC; PostgreSQL's are put
        # there): one vectorised parse of ISO 8601 text beats building a datetime per value (and pandas
        # converting each of those again).
        if isinstance(column.type, DateTime):
            return cast(column if self.sqlite else func.timezone("UTC", column), Text)
        return column


# --- chunks of rows into columns ---------------------------------------------------------------------
#
# A column is read as one piece per chunk and joined once at the end (``_Parts``). The kind of a stored
# column says how: numbers go straight into NumPy arrays (nullable ones with a mask), timestamps through one
# vectorised parse per chunk, and text and JSON values through pandas' own inference (``_inferred``) -- the
# inference a frame built from every row at once would make, which ``_combine`` keeps when it joins pieces
# that came out differently (an integer chunk and a float one are floats; a key missing from a whole chunk
# is missing there, not a change of type).


def _kinds(chosen: Selection) -> dict[str, str]:
    """Each stored column's kind (``_kind``); a JSON column kept as text is text. Anything else is a key
    spread from a JSON column ("json")."""
    kinds = {key: _kind(column) for key, column in chosen.plain.items()}
    kinds.update({key: "inferred" for key in chosen.text})
    return kinds


def _kind(column: Attribute) -> str:
    """How the values of one store column become a frame column of the right dtype."""
    kind, nullable = column.type, column.expression.nullable
    if isinstance(kind, DateTime):
        return "timestamp"
    if isinstance(kind, Boolean):
        return "boolean"
    if isinstance(kind, Integer):
        return "Int64" if nullable else "int64"
    if isinstance(kind, Float):
        return "float64"
    return "inferred"


def _transposed(rows: list[tuple[Any, ...]], width: int) -> list[np.ndarray]:
    """The rows of a chunk as one object array per column (NumPy builds the table in one pass of
    compiled code, twice as fast as ``zip(*rows)``, and the columns convert from it without a loop)."""
    table = np.empty((len(rows), width), dtype=object)
    if rows:
        table[:] = rows
    return [table[:, offset] for offset in range(width)]


def _nulls(values: np.ndarray) -> Any:
    """Where an object array holds None (SQL NULL), as booleans."""
    return values == None  # noqa: E711 - elementwise, on an object array


def _piece(kind: str, values: np.ndarray) -> Any:
    """One chunk's values of a stored column (an object array), typed (see ``_join`` for the whole
    column)."""
    if kind == "float64":
        return values.astype(np.float64)  # None -> NaN
    if kind == "int64":
        return values.astype(np.int64)
    if kind in ("Int64", "boolean"):
        dtype = np.bool_ if kind == "boolean" else np.int64
        mask = _nulls(values)
        if mask.any():
            values = np.where(mask, 0, values)
        return values.astype(dtype), mask
    if kind == "timestamp":
        return _timestamps(values)
    return _inferred(values.tolist())


def _timestamps(values: np.ndarray) -> np.ndarray:
    """Timestamp text in UTC (see ``_Reader._readable``) -> UTC timestamps, kept without the zone."""
    if _nulls(values).all():
        return np.full(len(values), np.datetime64("NaT"), dtype="datetime64[us]")
    with warnings.catch_warnings():
        # NumPy parses ISO 8601 text several times faster than pandas, but only without a zone (it warns
        # about one): text with a zone (a store written otherwise) goes to pandas.
        warnings.simplefilter("error")
        try:
            return values.astype("datetime64[us]")
        except (ValueError, TypeError, UserWarning, DeprecationWarning):
            pass
    parsed = pd.to_datetime(pd.Series(values, dtype=object), utc=True, format="ISO8601")
    return parsed.dt.tz_convert(None).astype("datetime64[us]").to_numpy()


def _inferred(values: list[Any]) -> pd.Series | None:
    """Values as pandas infers their dtype (text: its strings; JSON: its numbers, booleans, ...); None
    where every value is NULL (a gap for ``_combine``)."""
    if not values:
        return pd.Series([], dtype=np.float64)  # what a frame makes of an empty list
    if values.count(None) == len(values):
        return None
    return pd.Series(values)


#: The kinds of column written straight into one array of the read's length (``_Parts``).
_FILLED = {"float64": np.float64, "int64": np.int64, "timestamp": "datetime64[us]"}
_MASKED = {"Int64": np.int64, "boolean": np.bool_}


class _Parts:
    """The columns of a read, chunk by chunk, until ``finish`` makes them whole.

    With the read's row count known (``total``, counted in the read's own transaction), numbers and
    timestamps, and JSON keys while their values are floats, are written straight into arrays of that
    length, so that a read holds its columns once rather than also their pieces; everything else (text, other
    JSON values) is kept as pieces and joined at the end (``_join``)."""

    def __init__(self, kinds: Mapping[str, str], total: int | None = None) -> None:
        self.kinds = kinds
        self.total = total
        self.sizes: list[int] = []
        self.pieces: dict[str, dict[int, Any]] = {}
        self.filled: dict[str, Any] = {}
        self.seen: dict[str, None] = {}  # every key, in the order first seen

    @property
    def rows(self) -> int:
        return sum(self.sizes)

    def add(self, rows: int, pieces: Mapping[str, Any]) -> None:
        chunk, start = len(self.sizes), self.rows
        self.sizes.append(rows)
        if self.total is not None and start + rows > self.total:
            self._unfill(list(self.filled))  # more rows than counted (not within one transaction)
            self.total = None
        self.seen.update(dict.fromkeys(pieces))
        for key, piece in pieces.items():
            if self.total is not None and key not in self.pieces and self._fill(key, piece, start, rows):
                continue
            if key in self.filled:
                self._unfill([key])
            self.pieces.setdefault(key, {})[chunk] = piece

    def _fill(self, key: str, piece: Any, start: int, rows: int) -> bool:
        """Write ``piece`` into the key's whole array (made on first use); False where it does not go there
        (a JSON key's piece that is not floats)."""
        assert self.total is not None
        kind, stop = self.kinds.get(key, "json"), start + rows
        if kind in _FILLED:
            if key not in self.filled:
                self.filled[key] = np.empty(self.total, dtype=_FILLED[kind])
            self.filled[key][start:stop] = piece
            return True
        if kind in _MASKED:
            if key not in self.filled:
                self.filled[key] = (np.zeros(self.total, _MASKED[kind]), np.ones(self.total, np.bool_))
            data, mask = self.filled[key]
            data[start:stop], mask[start:stop] = piece
            return True
        if kind == "json" and piece is not None and piece.dtype == np.float64:
            if key not in self.filled:
                self.filled[key] = np.full(self.total, np.nan)  # NaN in the chunks without the key
            self.filled[key][start:stop] = piece.to_numpy()
            return True
        return False

    def _unfill(self, keys: list[str]) -> None:
        """Back to pieces: each key's whole array cut into the chunks written before the current one."""
        for key in keys:
            whole, at = self.filled.pop(key), 0
            json_key = self.kinds.get(key, "json") == "json"
            by_chunk = self.pieces.setdefault(key, {})
            for chunk, rows in enumerate(self.sizes[:-1]):
                if isinstance(whole, tuple):
                    by_chunk[chunk] = (whole[0][at : at + rows].copy(), whole[1][at : at + rows].copy())
                elif json_key:
                    by_chunk[chunk] = pd.Series(whole[at : at + rows].copy())
                else:
                    by_chunk[chunk] = whole[at : at + rows].copy()
                at += rows

    def finish(self, chosen: Selection) -> Columns:
        """Every column whole, in the table's order (a JSON column's keys after it, in the order first seen);
        each column's pieces are let go once it is joined."""
        kinds = _kinds(chosen)
        place = {key: n for n, key in enumerate([*chosen.plain, *chosen.json])}
        prefixes = [(prefix, place[key]) for key, (_, prefix) in chosen.json.items() if prefix]

        def group(key: str) -> int:
            if key in place:
                return place[key]
            return next((n for prefix, n in prefixes if key.startswith(prefix)), len(place))

        rows = self.rows
        columns: Columns = {}
        for key in sorted(self.seen, key=group):  # stable: first-seen order within a group
            kind = kinds.get(key, "json")
            if key in self.filled:
                whole = self.filled.pop(key)
                if self.total is not None and rows < self.total:  # fewer rows than counted: cut to size
                    whole = (
                        tuple(w[:rows].copy() for w in whole)
                        if isinstance(whole, tuple)
                        else whole[:rows].copy()
                    )
                columns[key] = _whole(kind, whole)
            else:
                by_chunk = self.pieces.pop(key)
                parts = [(rows, by_chunk.get(chunk)) for chunk, rows in enumerate(self.sizes)]
                columns[key] = _join(kind, parts)
        return columns


def _whole(kind: str, filled: Any) -> Any:
    """A column written whole (``_Parts._fill``) as the frame's column, as ``_join`` makes it."""
    if kind == "Int64":
        return pd.arrays.IntegerArray(*filled)
    if kind == "boolean":
        return pd.arrays.BooleanArray(*filled)
    if kind == "timestamp":
        return pd.DatetimeIndex(filled).tz_localize("UTC").astype(TIMESTAMP).array
    return filled


def _join(kind: str, parts: list[tuple[int, Any]]) -> Any:
    """The pieces of one column (None: the chunk has no value of it) as the frame's column."""
    if kind in ("float64", "int64"):
        pieces = [piece for _, piece in parts]
        return pieces[0] if len(pieces) == 1 else np.concatenate(pieces)
    if kind in ("Int64", "boolean"):
        data = np.concatenate([piece[0] for _, piece in parts])
        mask = np.concatenate([piece[1] for _, piece in parts])
        if kind == "boolean":
            return pd.arrays.BooleanArray(data, mask)
        return pd.arrays.IntegerArray(data, mask)
    if kind == "timestamp":
        pieces = [piece for _, piece in parts]
        joined = pieces[0] if len(pieces) == 1 else np.concatenate(pieces)
        return pd.DatetimeIndex(joined).tz_localize("UTC").astype(TIMESTAMP).array
    combined = _combine(parts, missing=None if kind == "inferred" else np.nan)
    # Text as pandas would infer it from the values as a list; JSON keys as the frame of the documents
    # gives them (NumPy arrays of numbers or objects, strings inferred again by the frame).
    return combined.array if kind == "inferred" else combined.to_numpy()


def _combine(parts: list[tuple[int, pd.Series | None]], missing: Any) -> pd.Series:
    """Pieces inferred chunk by chunk as one column, typed as inferring every value at once would type it.

    A gap (a chunk without the column, or with nothing but missing values in it) takes the column's type:
    missing values in a float column, NaN among the strings of a text one; ints with gaps become floats and
    booleans with gaps objects, as pandas makes them. Pieces of different types go by ``pd.concat``'s rules
    (ints and floats: floats; anything else: objects). With no value anywhere, the values stay as they are
    (None, or ``missing`` for chunks without the column).
    """
    if len(parts) == 1 and parts[0][1] is not None:
        return parts[0][1]
    real = [piece is not None and not bool(piece.isna().all()) for _, piece in parts]
    if not any(real):
        present = [piece for _, piece in parts if piece is not None]
        if present and all(piece.dtype == np.float64 for piece in present):  # NaN values, no None
            return pd.Series(np.full(sum(rows for rows, _ in parts), np.nan))
        return pd.Series(
            np.concatenate(
                [
                    np.full(rows, missing, dtype=object) if piece is None else piece.to_numpy(dtype=object)
                    for rows, piece in parts
                ]
            ),
            dtype=object,
        )
    dtypes = {
        piece.dtype for (_, piece), is_real in zip(parts, real, strict=True) if is_real and piece is not None
    }
    only = next(iter(dtypes))
    text = len(dtypes) == 1 and isinstance(only, pd.StringDtype)
    pieces = []
    for (rows, piece), is_real in zip(parts, real, strict=True):
        if is_real:
            pieces.append(piece)
        else:
            gap = pd.Series(np.full(rows, np.nan))
            pieces.append(gap.astype(only) if text else gap)
    return pd.concat(pieces, ignore_index=True)


def _spread(documents: list[Any], keys: list[str] | None) -> dict[str, pd.Series]:
    """JSON objects -> one column per key (first-seen order; ``keys``: only those), missing (NaN) where a
    document lacks the key; a key no document of the chunk has is left out.

    pandas builds the whole frame from the dicts in one pass of compiled code, several times faster than
    filling one Python list per key and converting those; a few keys are picked out one by one.
    """
    rows = [d if type(d) is dict else {} for d in documents]
    if not rows:
        return {}
    if keys is None:
        first = list(rows[0])
        if first and set(map(len, rows)) == {len(first)} and set().union(*rows) == set(first):
            # Every document has the same keys (the usual case): no document lacks one, so their values
            # go straight into a table, column by column (checked in compiled code, as are the lengths).
            table = np.empty((len(rows), len(first)), dtype=object)
            if len(first) == 1:
                table[:, 0] = [row[first[0]] for row in rows]
            else:
                table[:] = list(map(operator.itemgetter(*first), rows))
            return {key: _typed(table[:, at]) for at, key in enumerate(first)}
        # The keys in first-seen order, gathered in compiled code (pandas would call a function per row).
        found = list(dict.fromkeys(itertools.chain.from_iterable(rows)))
        frame = pd.DataFrame(rows, columns=found)
        return {str(c): frame[c] for c in frame.columns}
    spread = {}
    for key in keys:
        if any(key in row for row in rows):
            spread[key] = _typed(np.array([row.get(key, np.nan) for row in rows], dtype=object))
    return spread


def _typed(values: np.ndarray) -> pd.Series:
    """An object array as pandas infers its dtype: all floats (or all ints, all booleans) straight to
    NumPy, anything else through pandas' inference."""
    kinds = set(map(type, values))
    try:
        if kinds == {float}:
            return pd.Series(values.astype(np.float64))
        if kinds == {int}:
            return pd.Series(values.astype(np.int64))
        if kinds == {bool}:
            return pd.Series(values.astype(np.bool_))
    except OverflowError:  # an int beyond 64 bits: pandas' own way with it
        pass
    return pd.Series(values.tolist())


def _decode_many(texts: np.ndarray) -> list[Any]:
    """Many JSON documents (an object array of text, None for NULL) in one parse: one array costs far
    less than a call per row."""
    nulls = _nulls(texts)
    if nulls.any():
        texts = np.where(nulls, "null", texts)
    joined = "[" + ",".join(texts.tolist()) + "]"
    try:
        return _loads(joined)
    except ValueError:  # orjson refuses the NaN and Infinity tokens that Python's json writes
        return json.loads(joined)


# --- derived columns -----------------------------------------------------------------------------------


def _with_falls(columns: Columns, rows: int) -> Columns:
    """``falls`` after ``success``, as the trials frame had it while it was a column: ``metric.falls`` as a
    nullable integer (truncated, as the store wrote it), missing where a trial has no numeric count."""
    stored = columns.get("metric.falls")
    if isinstance(stored, np.ndarray) and stored.dtype == np.float64:
        counts = pd.Series(stored)
    else:
        counts = pd.to_numeric(
            pd.Series(stored if stored is not None else [None] * rows, dtype=object), errors="coerce"
        )
    finite = counts.where(np.isfinite(counts.astype(float)))
    falls = pd.array(np.trunc(finite.astype(float)), dtype="Int64")
    ordered: Columns = {}
    for key, values in columns.items():
        ordered[key] = values
        if key == "success":
            ordered["falls"] = falls
    if "falls" not in ordered:
        ordered["falls"] = falls
    return ordered


def _take(individuals: tuple[pd.Index, Columns], individual_ids: Any) -> Columns:
    """Each trial's ``member`` and ``param.*``: its individual's, spread over its repeats."""
    index, found = individuals
    at = index.get_indexer(individual_ids)
    if (at < 0).any():
        raise StoreError("a trial refers to an individual that is not in the store")
    return {key: np.asarray(values).take(at) for key, values in found.items()}


def _lookup(mapping: Mapping[int, Any], ids: np.ndarray) -> Any:
    """``mapping[id]`` for each of ``ids`` (all of them present), vectorised."""
    positions = pd.Index(list(mapping), dtype="int64").get_indexer(ids)
    if (positions < 0).any():  # foreign keys forbid it; a silent wrong value would be worse than failing
        raise StoreError("a row refers to a campaign or generation that is not in the store")
    return pd.Series(list(mapping.values())).take(positions).array


def _shown(columns: Columns, shown: list[str], rows: int) -> Columns:
    """The columns asked for, in their order: ``prefix*`` as every column of that prefix; a JSON key that
    no row has as a column of missing values."""
    picked: Columns = {}
    for name in shown:
        if name.endswith(".*"):
            picked.update({c: v for c, v in columns.items() if c.startswith(name[:-1])})
        elif name in columns:
            picked[name] = columns[name]
        else:
            picked[name] = np.full(rows, np.nan)
    return picked
