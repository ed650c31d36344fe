"""``campaign export``: one campaign's four tables as CSV or Parquet files, plus a manifest.

Each file is the results frame of its table (``campaign.results``: ``param.*``, ``metric.*``, names rather
than ids where that helps), with every stored column present and each JSON column also kept as its stored
JSON text (``params``, ``metrics``, ``ask_state``, ...). ``manifest.json`` names, per file, which columns are
the table's own (and their names in the store) and which were derived for reading, so that an import can
rebuild the rows exactly: floats are written at full precision, timestamps as ISO 8601 in UTC, nullable
integers and booleans without turning into floats, and all four files come from one read transaction.
"""

from __future__ import annotations

import json
import re
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import pandas as pd
from sqlalchemy import Boolean, DateTime, Float, Integer, String
from sqlalchemy.types import TypeEngine

from campaign.errors import UsageError
from campaign.results import JSON_COLUMNS, TABLE_COLUMNS, Results
from campaign.store.engine import Store, open_store

FORMATS = ("csv", "parquet")
#: Column kinds named in the manifest (Boolean before Integer: neither is a subclass of the other, but the
#: order reads as "most specific first").
KINDS: tuple[tuple[type[TypeEngine[Any]], str], ...] = (
    (Boolean, "boolean"),
    (Integer, "integer"),
    (Float, "float"),
    (DateTime, "timestamp"),
    (String, "string"),
)
EXPORT_FORMAT = "gait-campaign export"
EXPORT_VERSION = 1


def export_campaign(store_or_url: Store | str | None, name: str, fmt: str, out_dir: str | Path) -> list[Path]:
    """Write ``out_dir/<name>/{campaigns,generations,individuals,trials}.<fmt>`` and ``manifest.json``.

    Returns the paths written, manifest last. A store passed in stays open; a URL is opened read-only.
    """
    if fmt not in FORMATS:
        raise UsageError(f"export format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    store = store_or_url if isinstance(store_or_url, Store) else open_store(store_or_url, create=False)
    try:
        frames = Results(store).frames(tuple(TABLE_COLUMNS), name, json_text=True)
        revision = _revision(store)
    finally:
        if store is not store_or_url:
            store.dispose()
    folder = Path(out_dir) / _file_name(name)
    folder.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    tables: dict[str, Any] = {}
    for table, frame in frames.items():
        path = folder / f"{table}.{fmt}"
        if fmt == "csv":
            frame.to_csv(path, index=False)
        else:
            frame.to_parquet(path, index=False, engine="pyarrow")
        written.append(path)
        tables[table] = {"file": path.name, "rows": len(frame), **_columns(table, frame)}
    manifest = {
        "format": EXPORT_FORMAT,
        "version": EXPORT_VERSION,
        "campaign": name,
        "file_format": fmt,
        "schema_revision": revision,
        "exported_at": datetime.now(UTC).isoformat(),
        "tables": tables,
    }
    path = folder / "manifest.json"
    path.write_text(json.dumps(manifest, indent=2) + "\n")
    written.append(path)
    return written


def _columns(table: str, frame: pd.DataFrame) -> dict[str, Any]:
    """Which frame columns are the table's (frame name -> store name) and of what kind, which derived.

    The kinds let a reader of the CSV files parse each column as what it is rather than guess (a hash of
    zeros is text, not the number 0).
    """
    stored = {key: column.key for key, column in TABLE_COLUMNS[table].items()}
    kinds = {key: _kind(column.type) for key, column in TABLE_COLUMNS[table].items()}
    stored.update({key: key for key in JSON_COLUMNS[table]})
    kinds.update({key: "json" for key in JSON_COLUMNS[table]})
    return {
        "stored": stored,
        "kinds": kinds,
        "json": list(JSON_COLUMNS[table]),
        "derived": [c for c in frame.columns if c not in stored],
    }


def _kind(type_: TypeEngine[Any]) -> str:
    for sql_type, kind in KINDS:
        if isinstance(type_, sql_type):
            return kind
    raise TypeError(f"no export kind for column type {type_!r}")


def _revision(store: Store) -> str | None:
    from alembic.migration import MigrationContext

    with store.read() as session:
        heads = MigrationContext.configure(session.connection()).get_current_heads()
    return heads[0] if heads else None


def _file_name(name: str) -> str:
    """The campaign name as a folder name: anything but letters, digits, ``.``, ``-``, ``_`` becomes ``_``."""
    cleaned = re.sub(r"[^A-Za-z0-9._-]", "_", name).strip(".")
    return cleaned or "campaign"
