"""The seed documents' figures for stored campaigns, and the views a researcher reads a campaign by, drawn
headless with matplotlib (Agg, no pyplot). What is computed comes from ``campaign.analysis`` (the same
numbers the dashboard shows); this module only draws.

- ``progress``: per generation, the best fitness found so far (the line: it never falls), with each
  generation's best (open circles) and mean (dashed, with a band of the spread over repeats) as lighter marks,
  as in seed 000's Figs. 2 and 3; for the evolutionary strategies (es, cmaes). Plus selection re-evaluates
  the parents, so a generation's best can fall; the best so far is what the campaign has found.
- ``heatmap``: the fitness over two parameters of a sweep (grid, staged) cell by cell, as in seed 001's
  Figs. 7, 9, 11 and 13. Where the sweep varies other parameters too, a cell shows the best fitness over them.
  Only where the values form a grid (``analysis.layout``): a continuous campaign's values would be cells at
  evenly spaced ticks, mostly empty and misplaced, so it is refused with a pointer to ``scatter``.
- ``scatter``: with ``--x`` and ``--y``, the individuals at their two parameter values coloured by fitness;
  with ``--x`` alone, fitness against that parameter; with neither, fitness against every parameter that
  varies (one small panel each), coloured by generation.
- ``sorted``: every individual's fitness sorted from worst to best ("slowest to fastest" where the fitness
  is a speed), as in seed 001's Figs. 18 and 20.
- ``parallel``: parallel coordinates, one line per individual across its parameters (each scaled to its
  range, the ends labelled) and its fitness, coloured by fitness, the best drawn last and in black.
- ``importance``: ``analysis.parameter_importance`` as bars, with the rank correlation's sign.

Axis labels name what the fitness is and its unit, as the campaign's task declares them
(``analysis.task_fitness``). Several campaigns go on one figure: campaigns of one task share a panel
(progress, sorted, scatter against parameters), campaigns of different tasks get a panel each, so no two
units ever share an axis; heatmaps, 2-D scatters, parallel coordinates and importance are one panel per
campaign (one colour scale per task). A failed repeat scores the task's failure score (-1e6 on the analytic
tasks); a value that far below the rest would flatten every other point into a line, so values far below
the bulk are left below the axis and the panel says how many.
"""

from __future__ import annotations

import io
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
from matplotlib import colormaps
from matplotlib.axes import Axes
from matplotlib.collections import LineCollection
from matplotlib.colors import Normalize
from matplotlib.figure import Figure
from matplotlib.ticker import MaxNLocator

from campaign import analysis
from campaign.analysis import PARAM, Fitness
from campaign.errors import UsageError
from campaign.results import Results
from campaign.store import repository as repo
from campaign.store.engine import Store

KINDS = ("progress", "heatmap", "scatter", "sorted", "parallel", "importance")
SWEEPS = tuple(sorted(analysis.GRID_STRATEGIES))
#: Panels of a ``scatter`` against every parameter, across before a new row starts.
SCATTER_COLUMNS = 4
#: A value further below the bulk than this many times the bulk's size is drawn off the axis (``_floor``).
OUTLIER_SPANS = 10.0
#: Progress lines carry a marker per generation up to this many generations.
MARKED_GENERATIONS = 40
#: Parallel coordinates and scatters draw at most this many individuals, evenly spaced in fitness rank (the
#: best always among them): 200,000 lines are a minute of drawing and one solid blot.
MOST_DRAWN = 3000
#: Heatmap cells get their value written in them up to this many cells.
ANNOTATE_CELLS = 64


@dataclass(frozen=True, eq=False)  # compared by identity: the frames have no truth value
class Campaign:
    """What one campaign's figures need: its name, strategy and fitness, and the frames read for the kind."""

    name: str
    fitness: Fitness
    strategy: str = ""
    #: ``results.generations``: ``generation``, ``best_fitness``
    generations: pd.DataFrame | None = None
    #: ``results.individuals``: ``generation``, ``member``, ``fitness``, ``param.*``
    individuals: pd.DataFrame | None = None
    #: ``results.trials`` (progress, where there are repeats): ``generation``, ``member``, ``status``,
    #: ``fitness``
    trials: pd.DataFrame | None = None


def default_kind(strategies: Sequence[str], x: str | None = None) -> str:
    """progress for evolutionary campaigns, sorted for sweeps; given --x, a heatmap for sweeps (their values
    are a grid) and a scatter for anything else (continuous values)."""
    sweeps = bool(strategies) and all(s in SWEEPS for s in strategies)
    if x is not None:
        return "heatmap" if sweeps else "scatter"
    return "sorted" if sweeps else "progress"


def plot_campaigns(
    store: Store,
    names: Sequence[str],
    out: str | Path,
    kind: str | None = None,
    x: str | None = None,
    y: str | None = None,
) -> Path:
    """Draw ``kind`` for the named campaigns into ``out`` (its suffix picks the format, .png usually).

    An ``out`` that cannot be written (a folder, a suffix matplotlib does not know, a read-only place) is
    a UsageError, found before anything is drawn where it can be."""
    out = Path(out)
    _check_out(out)
    figure = campaign_figure(store, names, kind, x, y)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        figure.savefig(out, dpi=110)
    except OSError as exc:
        raise UsageError(f"--out: cannot write {out}: {exc.strerror or exc}") from None
    return out


def _check_out(out: Path) -> None:
    if out.is_dir():
        raise UsageError(f"--out: {out} is a folder; name an image file, e.g. {out / 'plot.png'}")
    suffix = out.suffix.lower().lstrip(".")
    supported = Figure().canvas.get_supported_filetypes()
    if suffix not in supported:
        raise UsageError(
            f"--out: {out}: cannot tell the image format from {out.suffix or 'no suffix'!r}; "
            f"use one of {', '.join('.' + s for s in sorted(supported))}"
        )
    for parent in out.parents:
        if parent.exists():
            if not parent.is_dir():
                raise UsageError(f"--out: cannot write {out}: {parent} is not a folder")
            break


def campaign_figure(
    store: Store, names: Sequence[str], kind: str | None = None, x: str | None = None, y: str | None = None
) -> Figure:
    """The figure of ``kind`` for the named campaigns, read from ``store``; bad requests are UsageErrors."""
    if not names:
        raise UsageError("name at least one campaign to plot")
    infos = [repo.require_campaign(store, n) for n in names]
    kind = kind or default_kind([i.strategy for i in infos], x)
    if kind not in KINDS:
        raise UsageError(f"--kind: expected one of {', '.join(KINDS)}, got {kind!r}")
    if kind in ("progress", "sorted", "parallel", "importance") and (x is not None or y is not None):
        raise UsageError(f"--x/--y: only heatmap and scatter take parameters, not --kind {kind}")
    results = Results(store)
    campaigns = [_read(results, info, kind) for info in infos]
    if kind == "progress":
        _require_rows(campaigns, "closed generation", lambda c: c.generations, "best_fitness")
        return progress_figure(campaigns)
    _require_rows(campaigns, "individual with a fitness", lambda c: c.individuals, "fitness")
    if kind == "sorted":
        return sorted_figure(campaigns)
    if kind == "parallel":
        return parallel_figure(campaigns)
    if kind == "importance":
        return importance_figure(campaigns)
    if kind == "heatmap" and (x is None or y is None):
        raise UsageError("--kind heatmap needs --x PARAM and --y PARAM")
    if y is not None and x is None:
        raise UsageError("--y needs --x (--x alone: fitness against one parameter)")
    if x is not None and x == y:
        raise UsageError(f"--x and --y: name two different parameters (both are {x!r})")
    for campaign in campaigns:
        known = analysis.param_names(_frame(campaign.individuals))
        for axis, param in (("--x", x), ("--y", y)):
            if param is not None and param not in known:
                raise UsageError(
                    f"{axis}: campaign {campaign.name!r} has no parameter {param!r}; "
                    f"it has {', '.join(known)}"
                )
    if kind == "heatmap":
        assert x is not None and y is not None
        for campaign in campaigns:
            if analysis.layout(_frame(campaign.individuals), x, y, campaign.strategy) != "grid":
                raise UsageError(
                    f"--kind heatmap: campaign {campaign.name!r} ({campaign.strategy}) has continuous values "
                    f"of {x} and {y}, not a grid: use --kind scatter --x {x} --y {y}"
                )
        return heatmap_figure(campaigns, x, y)
    if y is not None:
        assert x is not None
        return scatter2d_figure(campaigns, x, y)
    return scatter_figure(campaigns, [x] if x is not None else None)


def _read(results: Results, info: repo.CampaignInfo, kind: str) -> Campaign:
    fitness = analysis.task_fitness(info.task, calibration=bool(info.spec_json.get("calibrate")))
    base = Campaign(info.name, fitness, info.strategy)
    if kind != "progress":
        return Campaign(base.name, fitness, base.strategy, individuals=results.individuals(info.name))
    generations = results.generations(info.name, columns=["generation", "best_fitness"])
    individuals = results.individuals(info.name, columns=["generation", "member", "fitness", "repeats"])
    trials = None
    if len(individuals) and int(individuals["repeats"].max()) > 1:
        # The spread over repeats needs the trials; a campaign of single runs has none to read.
        trials = results.trials(info.name, columns=["generation", "member", "status", "fitness"])
    return Campaign(base.name, fitness, base.strategy, generations, individuals, trials)


def _frame(frame: pd.DataFrame | None) -> pd.DataFrame:
    if frame is None:
        raise ValueError("this figure needs a frame that was not read")
    return frame


def _require_rows(
    campaigns: Sequence[Campaign],
    what: str,
    frame_of: Callable[[Campaign], pd.DataFrame | None],
    column: str,
) -> None:
    for campaign in campaigns:
        frame = frame_of(campaign)
        if frame is None or frame.empty or not frame[column].notna().any():
            raise UsageError(f"campaign {campaign.name!r} has no {what} yet: nothing to plot")


def _groups(campaigns: Sequence[Campaign]) -> list[tuple[Fitness, list[Campaign]]]:
    """The campaigns by what their fitness is (one task, one unit), in order of first appearance."""
    groups: dict[Fitness, list[Campaign]] = {}
    for campaign in campaigns:
        groups.setdefault(campaign.fitness, []).append(campaign)
    return list(groups.items())


def _panel_title(fitness: Fitness) -> str:
    return fitness.task or fitness.name


# --- axis limits that survive failure scores ------------------------------------------------------------


def _floor(core: np.ndarray) -> float:
    """The lowest value worth an axis: ``OUTLIER_SPANS`` times the bulk's size below the bulk (``core``:
    the values that must show). The analytic tasks score a failed repeat -1e6: a -1e6 (or -2e5, a mean with
    one failure in it) beside fitness values of -5 to 0 is far below; a generation-0 mean of -26 is not."""
    finite = core[np.isfinite(core)]
    if finite.size == 0:
        return -math.inf
    low, high = float(finite.min()), float(finite.max())
    size = max(high - low, abs(high), abs(low) * 0.1, 1e-12)
    return low - OUTLIER_SPANS * size


def _clip_low(axes: Axes, values: np.ndarray, floor: float, failure: float | None) -> None:
    """Put the axis bottom above ``floor`` where some values lie below it, and say how many."""
    finite = values[np.isfinite(values)]
    below = finite < floor
    if not below.any():
        return
    shown = finite[~below]
    if shown.size == 0:
        return
    low, high = float(shown.min()), float(shown.max())
    pad = max(high - low, abs(high) * 0.05, 1e-9) * 0.08
    axes.set_ylim(low - pad, high + pad)
    why = f" (a failure scores {failure:g})" if failure is not None and failure < floor else ""
    axes.text(
        0.01,
        0.01,
        f"{int(below.sum())} below the axis{why}",
        transform=axes.transAxes,
        fontsize="x-small",
        color="0.35",
        va="bottom",
    )


def thinned(frame: pd.DataFrame, most: int = MOST_DRAWN) -> pd.DataFrame:
    """The scored rows of ``frame`` in rising fitness order (the best last, so drawn on top); at most
    ``most`` of them, evenly spaced in fitness rank from the worst to the best, so the sample keeps the
    shape of the fitness distribution and always holds the best. Deterministic (stable sort, no random)."""
    scored = frame[frame["fitness"].notna()]
    scored = scored.iloc[np.argsort(scored["fitness"].to_numpy(float), kind="stable")]
    if len(scored) <= most:
        return scored
    picks = np.unique(np.round(np.linspace(0, len(scored) - 1, most)).astype(np.int64))
    return scored.iloc[picks]


def _of_all(shown: int, total: int) -> str:
    return f"{shown:,}" if shown == total else f"{shown:,} of {total:,} (evenly spaced in fitness rank)"


def _upper_half(values: np.ndarray) -> np.ndarray:
    finite = values[np.isfinite(values)]
    return finite[finite >= np.median(finite)] if finite.size else finite


# --- progress ---------------------------------------------------------------------------------------------


def progress_figure(campaigns: Sequence[Campaign]) -> Figure:
    """Best so far (solid steps), generation best (circles) and generation mean with its spread (dashed,
    band), one colour per campaign, one panel per task (seed 000, Fig. 2)."""
    groups = _groups(campaigns)
    figure, panels = _panels(len(groups), width=5.8, height=4.0)
    index = 0
    for axes, (fitness, members) in zip(panels, groups, strict=True):
        drawn: list[np.ndarray] = []
        core: list[np.ndarray] = []
        for campaign in members:
            color = f"C{index % 10}"
            index += 1
            core_values, all_values = _progress_lines(axes, campaign, color, several=len(campaigns) > 1)
            core.append(core_values)
            drawn.append(all_values)
        _clip_low(axes, np.concatenate(drawn), _floor(np.concatenate(core)), fitness.failure_score)
        axes.set_xlabel("generation")
        axes.xaxis.set_major_locator(MaxNLocator(integer=True))
        low, high = axes.get_xlim()
        if high - low < 2.0:  # one generation: a unit-wide axis, not one of a few hundredths
            middle = (low + high) / 2
            axes.set_xlim(middle - 0.5, middle + 0.5)
            axes.set_xticks([round(middle)])
        axes.set_ylabel(fitness.label)
        axes.set_title(f"{_panel_title(fitness)}: best so far per generation", fontsize="medium")
        axes.grid(alpha=0.3)
        axes.legend(fontsize="x-small", loc="best")
    return figure


def _progress_lines(
    axes: Axes, campaign: Campaign, color: str, several: bool
) -> tuple[np.ndarray, np.ndarray]:
    """Draw one campaign's progress; returns (the values that must show, every value drawn)."""
    best = analysis.best_so_far(_frame(campaign.generations))
    stats = analysis.generation_stats(_frame(campaign.individuals), campaign.trials)
    prefix = f"{campaign.name}: " if several else ""
    generation = best["generation"].to_numpy()
    # Markers show where the generations are while there are few; on hundreds they only blot the line.
    few = len(generation) <= MARKED_GENERATIONS
    axes.step(
        generation,
        best["best_so_far"].to_numpy(),
        where="post",
        color=color,
        lw=2.0,
        marker="." if few else None,
        ms=5,
        label=f"{prefix}best so far",
        zorder=3,
    )
    axes.plot(
        generation,
        best["best_fitness"].to_numpy(),
        "o",
        ms=4 if few else 2.5,
        mfc="none",
        mew=0.9,
        color=color,
        alpha=0.7,
        label=f"{prefix}generation best",
        zorder=2,
    )
    mean = stats["mean"].to_numpy(dtype=float)
    axes.plot(
        stats["generation"],
        mean,
        "--x" if few else "--",
        ms=3.5,
        lw=1.0,
        color=color,
        alpha=0.6,
        label=f"{prefix}generation mean",
    )
    spread, what = _spread(stats)
    if spread is not None:
        what += f", median {float(np.median(spread)):.2g}"
    if spread is not None:
        axes.fill_between(
            stats["generation"].to_numpy(dtype=float),
            mean - spread,
            mean + spread,
            color=color,
            alpha=0.13,
            lw=0,
            label=f"{prefix}mean ± {what}",
        )
    core = np.concatenate([best["best_so_far"].to_numpy(float), best["best_fitness"].to_numpy(float)])
    return core, np.concatenate([core, mean])


def _spread(stats: pd.DataFrame) -> tuple[np.ndarray | None, str]:
    """The band around the mean: the spread over repeats where the campaign ran repeats, else none.

    The members' own spread (``std``) is not drawn: the generation best and the mean already bracket it,
    and a band of it would read as noise."""
    if "repeat_std" in stats.columns and stats["repeat_std"].notna().any():
        return stats["repeat_std"].fillna(0.0).to_numpy(dtype=float), "std over repeats"
    return None, ""


# --- sorted -----------------------------------------------------------------------------------------------


def sorted_words(fitness: Fitness) -> str:
    """How a sorted plot's order reads: ``slowest to fastest`` for a speed, else ``worst to best``."""
    return "slowest to fastest" if fitness.is_speed else "worst to best"


def sorted_figure(campaigns: Sequence[Campaign]) -> Figure:
    """Every individual's fitness, sorted from worst to best, one series per campaign, one panel per task
    (seed 001, Fig. 20)."""
    groups = _groups(campaigns)
    figure, panels = _panels(len(groups), width=6.4, height=4.0)
    index = 0
    for axes, (fitness, members) in zip(panels, groups, strict=True):
        values = []
        for campaign in members:
            fit = np.sort(_frame(campaign.individuals)["fitness"].dropna().to_numpy(dtype=float))
            values.append(fit)
            axes.plot(
                np.arange(1, fit.size + 1),
                fit,
                ".-",
                color=f"C{index % 10}",
                ms=4,
                lw=0.8,
                label=campaign.name,
            )
            index += 1
        everything = np.concatenate(values)
        _clip_low(axes, everything, _floor(_upper_half(everything)), fitness.failure_score)
        axes.set_xlabel(f"individuals, sorted from {sorted_words(fitness)}")
        axes.xaxis.set_major_locator(MaxNLocator(integer=True))
        axes.set_ylabel(fitness.label)
        axes.set_title(f"{_panel_title(fitness)}: fitness sorted", fontsize="medium")
        axes.grid(alpha=0.3)
        axes.legend(fontsize="small", loc="upper left")
    return figure


# --- heatmap ----------------------------------------------------------------------------------------------


def heatmap_figure(campaigns: Sequence[Campaign], x: str, y: str) -> Figure:
    """Fitness over two swept parameters, one panel per campaign, one colour scale per task (seed 001,
    Fig. 7). Cells sit at the swept values in order; the ticks name them."""
    tables = [(c, _grid(_frame(c.individuals), x, y)) for c in campaigns]
    figure = Figure(figsize=(0.8 + 4.8 * len(tables), 4.4), layout="constrained")
    panels = list(figure.subplots(1, len(tables), squeeze=False)[0])
    for fitness, members in _groups(campaigns):
        mine = [(axes, c, t) for axes, (c, t) in zip(panels, tables, strict=True) if c.fitness == fitness]
        values = np.concatenate([t.to_numpy().ravel() for _, _, t in mine])
        values = values[np.isfinite(values)]
        floor = _floor(_upper_half(values))
        shown = values[values >= floor]
        low, high = float(shown.min()), float(shown.max())
        norm = Normalize(vmin=low, vmax=high if high > low else low + 1e-12)
        image = None
        for axes, campaign, table in mine:
            cells = table.to_numpy()
            image = axes.imshow(
                np.ma.masked_invalid(cells),
                origin="lower",
                aspect="auto",
                cmap=colormaps["viridis"].with_extremes(under="0.15"),  # failures: dark grey
                norm=norm,
                interpolation="nearest",
            )
            _ticks(axes.set_xticks, axes.set_xticklabels, table.columns)
            _ticks(axes.set_yticks, axes.set_yticklabels, table.index)
            if cells.size <= ANNOTATE_CELLS:
                _annotate(axes, cells, norm)
            axes.set_xlabel(x)
            axes.set_ylabel(y)
            axes.set_title(
                f"{campaign.name} ({campaign.fitness.task or campaign.strategy})", fontsize="medium"
            )
        reduced = any(_varies_besides(_frame(c.individuals), x, y) for c in members)
        label = fitness.label + (", best over the other parameters" if reduced else "")
        if image is not None:
            figure.colorbar(
                image,
                ax=[axes for axes, _, _ in mine],
                label=label,
                extend="min" if values.min() < floor else "neither",
            )
    return figure


def _grid(frame: pd.DataFrame, x: str, y: str) -> pd.DataFrame:
    """y values down the rows, x values across the columns, the best fitness in each cell."""
    scored = frame[frame["fitness"].notna()]
    return scored.pivot_table(
        index=PARAM + y, columns=PARAM + x, values="fitness", aggfunc="max"
    ).sort_index()


def _varies_besides(frame: pd.DataFrame, x: str, y: str) -> bool:
    others = [c for c in frame.columns if c.startswith(PARAM) and c not in (PARAM + x, PARAM + y)]
    return any(frame[c].nunique() > 1 for c in others)


def _ticks(set_ticks: Any, set_labels: Any, values: pd.Index, most: int = 12) -> None:
    step = max(1, int(np.ceil(len(values) / most)))
    at = list(range(0, len(values), step))
    set_ticks(at)
    set_labels([f"{values[i]:.3g}" for i in at])


def _annotate(axes: Axes, cells: np.ndarray, norm: Normalize) -> None:
    """Each cell's value in it, dark on light cells and light on dark ones."""
    for (row, column), value in np.ndenumerate(cells):
        if not np.isfinite(value):
            continue
        shade = float(np.clip(norm(value), 0.0, 1.0))
        axes.text(
            column,
            row,
            f"{value:.3g}",
            ha="center",
            va="center",
            fontsize="x-small",
            color="black" if shade > 0.6 else "white",
        )


# --- scatter ----------------------------------------------------------------------------------------------


def _varying(frame: pd.DataFrame) -> list[str]:
    return [n for n in analysis.param_names(frame) if frame[PARAM + n].nunique() > 1]


def scatter_figure(campaigns: Sequence[Campaign], params: Sequence[str] | None = None) -> Figure:
    """Fitness against each parameter (``params``, default every one that varies), one small panel each.

    One campaign: points coloured by generation (an ES campaign's later generations gather where it went).
    Several of one task: a colour per campaign, on shared panels. Each task gets its own rows of panels."""
    rows: list[tuple[Fitness, list[Campaign], list[str]]] = []
    for fitness, members in _groups(campaigns):
        if params is not None:
            names = list(params)
        else:
            names = list(dict.fromkeys(n for c in members for n in _varying(_frame(c.individuals))))
            if not names:
                names = analysis.param_names(_frame(members[0].individuals))[:1]
        for start in range(0, len(names), SCATTER_COLUMNS):
            rows.append((fitness, members, names[start : start + SCATTER_COLUMNS]))
    rows_first: dict[Fitness, list[str]] = {}
    for fitness, _, names in rows:
        rows_first.setdefault(fitness, names)
    columns = max(len(r[2]) for r in rows)
    single = len(campaigns) == 1
    figure = Figure(figsize=(0.9 + 3.1 * columns + (0.6 if single else 0), 0.5 + 2.7 * len(rows)))
    figure.set_layout_engine("constrained")
    grid = figure.subplots(len(rows), columns, squeeze=False)
    colour_scale = None
    drawn = {id(c): thinned(_frame(c.individuals)) for c in campaigns}
    for line, (fitness, members, names) in zip(grid, rows, strict=True):
        core = np.concatenate(
            [_upper_half(_frame(c.individuals)["fitness"].to_numpy(float)) for c in members]
        )
        floor = _floor(core)
        for k, axes in enumerate(line):
            if k >= len(names):
                axes.set_visible(False)
                continue
            name = names[k]
            everything = []
            for campaign in members:
                frame = drawn[id(campaign)]
                if PARAM + name not in frame.columns:
                    continue
                fit = frame["fitness"].to_numpy(float)
                everything.append(fit)
                if single:
                    colour_scale = axes.scatter(
                        frame[PARAM + name],
                        fit,
                        c=frame["generation"].to_numpy(float),
                        cmap="plasma",
                        s=12,
                        alpha=0.8,
                        lw=0,
                    )
                else:
                    axes.scatter(
                        frame[PARAM + name],
                        fit,
                        color=f"C{campaigns.index(campaign) % 10}",
                        s=12,
                        alpha=0.7,
                        lw=0,
                        label=campaign.name if k == 0 else None,
                    )
            if everything:
                _clip_low(axes, np.concatenate(everything), floor, fitness.failure_score)
            axes.set_xlabel(name)
            axes.grid(alpha=0.3)
            if k == 0:
                axes.set_ylabel(fitness.label)
                if not single and names is rows_first[fitness]:
                    axes.legend(fontsize="x-small")
        if names is rows_first[fitness]:
            line[0].set_title(_panel_title(fitness), fontsize="small", loc="left")
    if single and colour_scale is not None:
        bar = figure.colorbar(colour_scale, ax=list(np.ravel(grid)), label="generation", aspect=30)
        bar.locator = MaxNLocator(integer=True)
        bar.update_ticks()
    counts = [(len(drawn[id(c)]), int(_frame(c.individuals)["fitness"].notna().sum())) for c in campaigns]
    thin = any(shown < total for shown, total in counts)
    of = f", {_of_all(*counts[0])} individuals" if single and thin else ""
    of = of or (f" (at most {MOST_DRAWN:,} individuals each, evenly spaced in fitness rank)" if thin else "")
    figure.suptitle(
        (f"{campaigns[0].name}: " if single else "") + f"fitness against each parameter{of}",
        fontsize="medium",
    )
    return figure


def scatter2d_figure(campaigns: Sequence[Campaign], x: str, y: str) -> Figure:
    """The individuals at their values of ``x`` and ``y``, coloured by fitness (the best drawn on top and
    ringed), one panel per campaign, one colour scale per task: what a heatmap shows, for values that are
    not a grid."""
    figure = Figure(figsize=(0.8 + 4.8 * len(campaigns), 4.4), layout="constrained")
    panels = list(figure.subplots(1, len(campaigns), squeeze=False)[0])
    for fitness, members in _groups(campaigns):
        mine = [(axes, c) for axes, c in zip(panels, campaigns, strict=True) if c in members]
        values = np.concatenate([_frame(c.individuals)["fitness"].dropna().to_numpy(float) for c in members])
        floor = _floor(_upper_half(values))
        shown = values[values >= floor]
        norm = Normalize(vmin=float(shown.min()), vmax=float(shown.max()))
        points = None
        for axes, campaign in mine:
            frame = thinned(_frame(campaign.individuals), 4 * MOST_DRAWN)
            points = axes.scatter(
                frame[PARAM + x], frame[PARAM + y], c=frame["fitness"], cmap="viridis", norm=norm, s=18, lw=0
            )
            top = frame.iloc[-1]
            axes.scatter(
                [top[PARAM + x]], [top[PARAM + y]], s=90, facecolors="none", edgecolors="red", lw=1.4
            )
            axes.set_xlabel(x)
            axes.set_ylabel(y)
            total = int(_frame(campaign.individuals)["fitness"].notna().sum())
            shown_of = "" if len(frame) == total else f"\n{_of_all(len(frame), total)} individuals"
            axes.set_title(campaign.name + shown_of, fontsize="medium")
            axes.grid(alpha=0.3)
        if points is not None:
            figure.colorbar(
                points,
                ax=[axes for axes, _ in mine],
                label=f"{fitness.label} (best ringed)",
                extend="min" if values.min() < floor else "neither",
            )
    return figure


# --- parallel coordinates ---------------------------------------------------------------------------------


def parallel_figure(campaigns: Sequence[Campaign], params: Sequence[str] | None = None) -> Figure:
    """Parallel coordinates: one line per individual through its parameters (each axis its own range, the
    ends labelled) to its fitness on the last axis; coloured by fitness, the best in black on top. One panel
    per campaign."""
    shapes = [
        list(params)
        if params is not None
        else _varying(_frame(c.individuals)) or analysis.param_names(_frame(c.individuals))
        for c in campaigns
    ]
    width = 1.6 + 0.75 * (max(len(s) for s in shapes) + 1)
    figure = Figure(figsize=(max(width, 6.0), 3.9 * len(campaigns)), layout="constrained")
    panels = list(figure.subplots(len(campaigns), 1, squeeze=False)[:, 0])
    for axes, campaign, names in zip(panels, campaigns, shapes, strict=True):
        total = int(_frame(campaign.individuals)["fitness"].notna().sum())
        frame = thinned(_frame(campaign.individuals))
        scaled = analysis.normalised(frame, names)
        fit = frame["fitness"].to_numpy(float)
        floor = _floor(_upper_half(fit))
        shown = fit[fit >= floor]
        low, high = float(shown.min()), float(shown.max())
        norm = Normalize(vmin=low, vmax=high if high > low else low + 1e-12)
        fit_axis = np.clip((fit - low) / ((high - low) or 1.0), -0.04, 1.0)
        ys = np.column_stack([scaled[PARAM + n].to_numpy(float) for n in names] + [fit_axis])
        xs = np.arange(ys.shape[1], dtype=float)
        segments = [np.column_stack([xs, row]) for row in ys]
        alpha = float(np.clip(12.0 / math.sqrt(max(len(segments), 1)), 0.08, 0.8))
        lines = LineCollection(segments, cmap="viridis", norm=norm, linewidths=0.9, alpha=alpha)
        lines.set_array(fit)
        axes.add_collection(lines)
        if len(segments):
            axes.plot(xs, ys[-1], color="black", lw=2.0)
        for k in xs:
            axes.axvline(k, color="0.55", lw=0.7, zorder=0)
        ranges = scaled.attrs["ranges"]
        ends = [ranges[n] for n in names] + [(low, high)]
        for k, (bottom, top) in enumerate(ends):
            axes.text(k, -0.07, f"{bottom:.3g}", ha="center", va="top", fontsize="x-small", color="0.3")
            axes.text(k, 1.03, f"{top:.3g}", ha="center", va="bottom", fontsize="x-small", color="0.3")
        axes.set_xticks(xs)
        axes.set_xticklabels([*names, "fitness"], rotation=30, ha="right", fontsize="small")
        axes.set_xlim(-0.3, xs[-1] + 0.3)
        axes.set_ylim(-0.16, 1.1)
        axes.set_yticks([])
        below = int((fit < floor).sum())
        note = f"; {below} below the fitness axis" if below else ""
        best = f", the best (black) {fit[-1]:.4g}" if len(fit) else ""
        axes.set_title(
            f"{campaign.name}: parallel coordinates\n{_of_all(len(fit), total)} individuals{best}{note}",
            fontsize="medium",
        )
        bar = figure.colorbar(lines, ax=axes, label=campaign.fitness.label, pad=0.01)
        if bar.solids is not None:  # the lines are faint, so that a crowd shows its density; the key is not
            bar.solids.set_alpha(1.0)
    return figure


# --- importance -------------------------------------------------------------------------------------------


def importance_figure(campaigns: Sequence[Campaign], bins: int = 10) -> Figure:
    """``analysis.parameter_importance`` of each campaign as horizontal bars, most important on top; the
    rank correlation is written beside each bar (+: larger values score better)."""
    tables = [analysis.parameter_importance(_frame(c.individuals), bins=bins) for c in campaigns]
    tallest = max(len(t) for t in tables)
    figure = Figure(figsize=(6.4 * len(campaigns), 1.4 + 0.34 * max(tallest, 3)), layout="constrained")
    panels = list(figure.subplots(1, len(campaigns), squeeze=False)[0])
    for axes, campaign, table in zip(panels, campaigns, tables, strict=True):
        rows = table.iloc[::-1]
        importances = rows["importance"].to_numpy(float)
        values = np.nan_to_num(importances, nan=0.0)
        at = np.arange(len(rows))
        axes.barh(at, values, color="C0", alpha=0.8)
        axes.set_yticks(at)
        axes.set_yticklabels(rows["parameter"])
        for k, (value, rho, count) in enumerate(
            zip(values, rows["spearman"].to_numpy(float), rows["n_values"], strict=True)
        ):
            if count < 2:
                words = "fixed: not varied"
            elif not np.isfinite(importances[k]):
                words = "too few individuals to tell"
            else:
                words = f"{value:.2f}" + (f"  ρ {rho:+.2f}" if np.isfinite(rho) else "")
            axes.text(value + 0.01, k, words, va="center", fontsize="x-small")
        axes.set_xlim(0.0, 1.12)
        n = int(table["n"].max()) if len(table) else 0
        axes.set_xlabel("share of the fitness-rank variance explained alone (ε², bias-corrected)")
        axes.set_title(f"{campaign.name}: parameter importance ({n} individuals)", fontsize="medium")
        axes.grid(alpha=0.3, axis="x")
    return figure


# --- figure helpers ---------------------------------------------------------------------------------------


def _panels(count: int, width: float, height: float) -> tuple[Figure, list[Axes]]:
    """A figure of ``count`` panels side by side (at most three across), each with its own y axis."""
    across = min(count, 3)
    down = math.ceil(count / across)
    figure = Figure(figsize=(width * across, height * down), layout="constrained")
    grid = figure.subplots(down, across, squeeze=False)
    panels = list(np.ravel(grid))
    for extra in panels[count:]:
        extra.set_visible(False)
    return figure, panels[:count]


def png_bytes(figure: Figure, dpi: int = 110) -> bytes:
    """The figure as PNG bytes (for embedding in a report)."""
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()
