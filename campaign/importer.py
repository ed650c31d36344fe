"""``campaign import``: an export folder (``campaign export``, CSV or Parquet) read back into any store.

The import is lossless for every stored column except the surrogate ids: ``manifest.json`` says which frame
columns are the table's own, under which store names and of which kind, so each value is parsed as what it
is (a hash of zeros stays text, a missing integer stays NULL, JSON text is decoded to the same document and
SQL NULL stays SQL NULL, distinct from JSON ``null``). Ids are assigned by the target store and every foreign
key is remapped through the natural keys (generation number, member, repeat):

- ``generations.campaign_id``, ``individuals.*_id``, ``trials.*_id``: the new rows' ids;
- ``generations.best_individual_id`` and ``campaigns.best_individual_id``: the new id of the same individual;
- ``campaigns.parent_id``: the campaign of the same name (the export's derived ``parent`` column) in the
  target store, which must hold it: an import never drops lineage silently;
- ``campaigns.world_from_individual_id`` (the calibration individual a world came from) is left NULL: what it
  gave is in ``campaigns.world_from`` (its campaign's name, generation, member and constants), exported
  with the campaign;
- ``campaigns.seeded_from_individual_id``: an individual of the parent. Where the export names it by natural
  key (derived ``seeded_from_generation`` / ``seeded_from_member`` columns) that is used; otherwise it is
  the parent's best individual as it stood when the child was created (``prepare_campaign`` seeds from
  exactly that): the best of the parent's generations closed before the child's ``created_at``, earliest on
  ties, as ``close_generation`` keeps it.

Everything is written in one transaction, so a failed import leaves the store as it was. A name that exists
is refused before anything is written.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import pandas as pd
from sqlalchemy import JSON

from campaign.errors import UsageError
from campaign.export import EXPORT_FORMAT, EXPORT_VERSION
from campaign.names import check_name
from campaign.store.engine import Store, open_store
from campaign.store.imports import SQL_NULL, TABLES, Imported, utc_timestamp, write_import
from campaign.store.models import Base, Campaign, Generation, Individual, Trial

MODELS: dict[str, type[Base]] = {
    "campaigns": Campaign,
    "generations": Generation,
    "individuals": Individual,
    "trials": Trial,
}
#: Store columns added after the first export format, by the schema revision that added them: an export
#: made before may lack them, and its rows get NULL (a campaign with no model digest recorded, which
#: ``prepare_campaign`` checks on resume like any campaign made before digests were recorded).
ADDED_COLUMNS: dict[str, dict[str, str]] = {
    "campaigns": {"model_digest": "0002", "world_from": "0005", "world_from_individual_id": "0005"},
    "generations": {"panel": "0005"},
    "trials": {"backend": "0006", "device": "0006"},
}
#: Store columns a later revision folded into a JSON column, by that revision: an export made before has
#: them, and each value goes where the revision moved it (``trials.falls`` -> ``metrics["falls"]``, unless
#: the metrics hold that key already; NULL metrics become ``{"falls": n}``), as the migration does.
FOLDED_COLUMNS: dict[str, dict[str, tuple[str, str]]] = {"trials": {"falls": ("metrics", "0003")}}


@dataclass
class _Table:
    """One exported table: its frame, and for each store column the frame column and its kind."""

    frame: pd.DataFrame
    columns: dict[str, tuple[str, str]]  # store column -> (frame column, kind)

    def values(self, store_column: str) -> list[Any]:
        frame_column, kind = self.columns[store_column]
        return [_CONVERT[kind](v) for v in self.frame[frame_column].tolist()]

    def rows(self, skip: set[str]) -> list[dict[str, Any]]:
        keys = [c for c in self.columns if c not in skip]
        columns = [self.values(c) for c in keys]
        return [dict(zip(keys, row, strict=True)) for row in zip(*columns, strict=True)] if keys else []


def import_campaign(
    store_or_url: Store | str | None, folder: str | Path, name: str | None = None
) -> Imported:
    """Read the export in ``folder`` into the store, as ``name`` (default: the exported campaign's name)."""
    folder = Path(folder)
    manifest = _manifest(folder)
    tables = {t: _read(folder, manifest, t) for t in TABLES}
    source = tables["campaigns"]
    if len(source.frame) != 1:
        raise UsageError(
            f"{folder}: campaigns.{manifest['file_format']} holds {len(source.frame)} rows, expected 1"
        )
    new_name = (
        check_name(name, "--name")
        if name is not None
        else check_name(
            source.values("name")[0],
            f"{folder}: the exported campaign's name",
            "a campaign name (import it with --name NEW)",
        )
    )
    store = store_or_url if isinstance(store_or_url, Store) else open_store(store_or_url, create=True)
    try:
        return write_import(store, folder, tables, new_name)
    finally:
        if store is not store_or_url:
            store.dispose()


#: A manifest is a few kilobytes; a larger file is not one.
MAX_MANIFEST_BYTES = 1 << 20


def _manifest(folder: Path) -> dict[str, Any]:
    path = folder / "manifest.json"
    try:
        if path.is_file() and path.stat().st_size > MAX_MANIFEST_BYTES:
            raise UsageError(f"{path}: larger than {MAX_MANIFEST_BYTES >> 20} MiB, not an export's manifest")
        manifest = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise UsageError(f"{path}: cannot read the export's manifest: {exc.strerror or exc}") from None
    except (ValueError, RecursionError) as exc:
        raise UsageError(f"{path}: not JSON: {str(exc)[:200]}") from None
    if not isinstance(manifest, dict):
        raise UsageError(f"{path}: not an export's manifest (a JSON object is expected)")
    if manifest.get("format") != EXPORT_FORMAT or manifest.get("version") != EXPORT_VERSION:
        raise UsageError(
            f"{path}: not a {EXPORT_FORMAT} version {EXPORT_VERSION} manifest "
            f"(format {manifest.get('format')!r}, version {manifest.get('version')!r})"
        )
    tables = manifest.get("tables")
    if not isinstance(tables, dict):
        raise UsageError(f"{path}: tables: expected an object naming each table's file")
    missing = [t for t in TABLES if t not in tables]
    if missing:
        raise UsageError(f"{path}: the manifest names no {', '.join(missing)} table")
    if manifest.get("file_format") not in ("csv", "parquet"):
        raise UsageError(
            f"{path}: file_format: expected csv or parquet, got {str(manifest.get('file_format'))[:40]!r}"
        )
    for table in TABLES:
        _check_entry(path, folder, table, tables[table])
    return manifest


def _check_entry(path: Path, folder: Path, table: str, entry: Any) -> None:
    """One table's manifest entry: its shape, and a file that lies in the export folder itself."""
    where = f"{path}: tables.{table}"
    if not isinstance(entry, dict):
        raise UsageError(f"{where}: expected an object")
    name = entry.get("file")
    if not isinstance(name, str) or not name or name != Path(name).name or name in (".", ".."):
        raise UsageError(
            f"{where}.file: must name a file in the export folder itself, got {str(name)[:80]!r}"
        )
    target = folder / name
    if target.is_symlink() or not target.resolve().is_relative_to(folder.resolve()):
        raise UsageError(f"{where}.file: {name!r} leads outside the export folder")
    rows = entry.get("rows")
    if isinstance(rows, bool) or not isinstance(rows, int) or not 0 <= rows < 2**63:
        raise UsageError(f"{where}.rows: expected a row count, got {str(rows)[:40]!r}")
    for key in ("stored", "kinds"):
        value = entry.get(key)
        if not isinstance(value, dict) or not all(
            isinstance(k, str) and isinstance(v, str) for k, v in value.items()
        ):
            raise UsageError(f"{where}.{key}: expected an object of names")
    unknown = sorted(set(entry["stored"]) - set(entry["kinds"]))
    if unknown:
        raise UsageError(f"{where}.kinds: no kind for {', '.join(unknown)[:200]}")


def _read(folder: Path, manifest: Mapping[str, Any], table: str) -> _Table:
    entry = manifest["tables"][table]
    path = folder / entry["file"]
    try:
        if manifest["file_format"] == "csv":
            # Every field as text: the manifest's kinds decide what it is, pandas never guesses.
            frame = pd.read_csv(path, dtype=str, keep_default_na=False, na_values=[])
        elif manifest["file_format"] == "parquet":
            frame = pd.read_parquet(path, engine="pyarrow")
        else:
            raise UsageError(f"{folder}: unknown file format {manifest['file_format']!r}")
    except (OSError, ValueError) as exc:
        raise UsageError(f"{path}: cannot read: {exc}") from None
    if len(frame) != entry["rows"]:
        raise UsageError(f"{path}: {len(frame)} rows, the manifest says {entry['rows']}")
    columns = {store: (key, entry["kinds"][key]) for key, store in entry["stored"].items()}
    folded = {c: columns.pop(c) for c in FOLDED_COLUMNS.get(table, {}) if c in columns}
    expected = {c.key for c in MODELS[table].__table__.columns}
    expected -= set(ADDED_COLUMNS.get(table, {})) - set(columns)  # absent from an older export: NULL
    if set(columns) != expected:
        lacking, unknown = sorted(expected - set(columns)), sorted(set(columns) - expected)
        raise UsageError(
            f"{path}: the export's columns differ from this store's schema (missing: "
            f"{', '.join(lacking) or '-'};"
            f" unknown: {', '.join(unknown) or '-'}); import it with the version that exported it"
        )
    absent = [key for key, _ in columns.values() if key not in frame.columns]
    if absent:
        raise UsageError(f"{path}: columns named in the manifest are missing: {', '.join(absent)}")
    for kind in {k for _, k in columns.values()}:
        if kind not in _CONVERT:
            raise UsageError(f"{path}: unknown column kind {kind!r} in the manifest")
    if manifest["file_format"] == "csv":
        for store_column, (key, kind) in columns.items():
            if kind == "string" and not MODELS[table].__table__.columns[store_column].nullable:
                continue  # an empty field of a NOT NULL text column is the empty string
            frame[key] = frame[key].where(frame[key] != "", None)
    for store_column, (key, kind) in folded.items():
        if key not in frame.columns or kind not in _CONVERT:
            raise UsageError(f"{path}: column {key!r} named in the manifest is missing or of unknown kind")
        target = FOLDED_COLUMNS[table][store_column][0]
        frame[columns[target][0]] = _fold(
            store_column, frame[key].tolist(), frame[columns[target][0]].tolist(), kind
        )
    table_ = _Table(frame, columns)
    _check_cells(path, table_)
    return table_


#: The longest text a cell of an export may hold (a campaign file is kilobytes, a strategy state megabytes).
MAX_CELL_CHARS = 16 << 20


def _check_cells(path: Path, table: _Table) -> None:
    """Every cell converts to its column's kind and fits the store (64-bit integers, bounded texts), so
    that a malformed export is refused whole, with one line naming the cell, before anything is written."""
    for key, kind in table.columns.values():
        convert = _CONVERT[kind]
        for row, value in enumerate(table.frame[key].tolist()):
            where = f"{path}: row {row + 2 if path.suffix == '.csv' else row}, column {key!r} ({kind})"
            if isinstance(value, str) and len(value) > MAX_CELL_CHARS:
                raise UsageError(
                    f"{where}: {len(value)} characters, more than a store takes ({MAX_CELL_CHARS})"
                )
            try:
                converted = convert(value)
            except UsageError as exc:
                raise UsageError(f"{where}: {exc}") from None
            except (ValueError, TypeError, OverflowError, ArithmeticError) as exc:
                raise UsageError(f"{where}: not a {kind}: {str(value)[:60]!r} ({str(exc)[:120]})") from None
            if (
                isinstance(converted, int)
                and not isinstance(converted, bool)
                and not -(2**63) <= converted < 2**63
            ):
                raise UsageError(f"{where}: {str(value)[:60]} does not fit a 64-bit integer")


def _fold(key: str, values: list[Any], documents: list[Any], kind: str) -> list[Any]:
    """JSON texts with ``key`` set to each value where the document lacks it (see ``FOLDED_COLUMNS``)."""
    folded = []
    for value, text in zip(values, documents, strict=True):
        value = _CONVERT[kind](value)
        if value is not None:
            document = None if _missing(text) else json.loads(text)
            if document is None:
                text = json.dumps({key: value})
            elif isinstance(document, dict) and key not in document:
                text = json.dumps({**document, key: value})
        folded.append(text)
    return folded


def _missing(value: Any) -> bool:
    if value is None or value is pd.NA or value is pd.NaT:
        return True
    return isinstance(value, float) and math.isnan(value)


def _integer(value: Any) -> int | None:
    return None if _missing(value) else int(value)


def _float(value: Any) -> float | None:
    # A float NULL is NaN in the frame; a NaN float cannot be told from it (and SQLite stores NaN as NULL).
    if _missing(value):
        return None
    return float(value)


def _boolean(value: Any) -> bool | None:
    if _missing(value):
        return None
    if isinstance(value, str):
        if value not in ("True", "False"):
            raise UsageError(f"not a boolean in the export: {value!r}")
        return value == "True"
    return bool(value)


def _timestamp(value: Any) -> datetime | None:
    if _missing(value):
        return None
    if isinstance(value, pd.Timestamp):
        value = value.to_pydatetime()
    elif isinstance(value, str):
        value = datetime.fromisoformat(value)
    return utc_timestamp(value)


def _string(value: Any) -> str | None:
    return None if _missing(value) else str(value)


def _json(value: Any) -> Any:
    """Stored JSON text -> the document; a missing value was SQL NULL (the text ``null`` is JSON null)."""
    if _missing(value):
        return SQL_NULL
    document = json.loads(value)
    return JSON.NULL if document is None else document


_CONVERT: dict[str, Callable[[Any], Any]] = {
    "integer": _integer,
    "float": _float,
    "boolean": _boolean,
    "timestamp": _timestamp,
    "string": _string,
    "json": _json,
}
