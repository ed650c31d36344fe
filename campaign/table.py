"""The Table-3 summary of seed report 001 (section 8.6): per campaign, the configurations tested, the maximum
and mean speed and how many configurations ran faster than each of a few speeds.

Read from the store only. A configuration is one individual with a stored fitness (its repeats already
aggregated); for ``cheetah.run`` the fitness is the forward speed in m/s, so the counts are those of the
report's Table 3 (thresholds 0.09, 0.12, 0.15 and 0.18 m/s by default). Individuals of a generation that has
not finished, and individuals without a fitness, are not counted; ``pending`` says how many there are, so a
running campaign's row reads as partial.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from rich.table import Table

from campaign.results import Results
from campaign.store import repository as repo
from campaign.store.engine import Store

#: Table 3's speeds, m/s.
DEFAULT_THRESHOLDS: tuple[float, ...] = (0.09, 0.12, 0.15, 0.18)


@dataclass(frozen=True)
class TableRow:
    """One column of the report's Table 3 (printed here as a row)."""

    campaign: str
    status: str
    tested: int
    pending: int
    max_fitness: float | None
    #: mean over the configurations tested (the report gives the pace's, 0.11 m/s, in section 8.3)
    mean_fitness: float | None
    #: (threshold, number of configurations with a fitness strictly above it), in threshold order
    above: tuple[tuple[float, int], ...]


def parse_thresholds(text: str) -> tuple[float, ...]:
    """``"0.09,0.12"`` -> (0.09, 0.12); raises ValueError on an empty or non-numeric entry."""
    values = tuple(float(part) for part in text.split(",") if part.strip())
    if not values or not all(math.isfinite(v) for v in values):
        raise ValueError(f"expected comma-separated numbers, got {text!r}")
    return values


def table_rows(
    store: Store, names: Sequence[str], thresholds: Sequence[float] = DEFAULT_THRESHOLDS
) -> list[TableRow]:
    """One ``TableRow`` per campaign name, in the order given (an unknown name raises UsageError)."""
    infos = [repo.require_campaign(store, name) for name in names]
    results = Results(store)
    rows = []
    for info in infos:
        frame = results.individuals(info.name)
        fitness = frame["fitness"].astype(float) if len(frame) else frame.get("fitness")
        finite = fitness[fitness.notna()] if fitness is not None else []
        tested = len(finite)
        rows.append(
            TableRow(
                campaign=info.name,
                status=str(info.status),
                tested=tested,
                pending=len(frame) - tested,
                max_fitness=float(finite.max()) if tested else None,
                mean_fitness=float(finite.mean()) if tested else None,
                above=tuple((float(t), int((finite > t).sum()) if tested else 0) for t in thresholds),
            )
        )
    return rows


def render_table(rows: Sequence[TableRow], unit: str = "m/s") -> Table:
    """The rows as a rich table, one line per campaign; ``configs`` reads ``N+P?`` while P are pending.

    Every column is as wide as its widest cell, so the table is never squeezed into ellipses (a console of a
    pipe or file is 80 columns wide; the CLI prints it at the width it needs)."""
    thresholds = [t for t, _ in rows[0].above] if rows else []
    header = ["campaign", "configs", "max", "mean", *(f"> {t:g}" for t in thresholds)]
    cells = [
        [
            row.campaign,
            f"{row.tested}" + (f"+{row.pending}?" if row.pending else ""),
            f"{row.max_fitness:.3f}" if row.max_fitness is not None else "-",
            f"{row.mean_fitness:.3f}" if row.mean_fitness is not None else "-",
            *(str(n) for _, n in row.above),
        ]
        for row in rows
    ]
    table = Table(title=f"seed 001 Table 3: fitness (forward speed, {unit}) per configuration")
    for k, name in enumerate(header):
        width = max(len(name), *(len(line[k]) for line in cells)) if cells else len(name)
        table.add_column(name, justify="left" if k == 0 else "right", no_wrap=True, min_width=width)
    for line in cells:
        table.add_row(*line)
    return table
