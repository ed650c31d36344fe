"""What a campaign's frames say, computed once for the static plots, the report and the dashboard.

Pure functions of the frames ``campaign.results`` returns (``generations``, ``individuals``, ``trials``):
no SQL, no drawing, no store. Each takes a frame with the columns it names and returns a new frame (or a
plain value); nothing is changed in place, and the same input gives the same output bit for bit (no random
numbers, stable sorts, ties broken by position).

Higher fitness is better for every task (``workers.tasks.base.Evaluation``), so "best" is always the largest.

- ``best_so_far``: per generation, the stored best of the generation and its running maximum. With plus
  selection the generation best can fall when a lucky parent is re-evaluated; the running maximum is what
  the campaign has found so far and never falls.
- ``generation_stats``: per generation, the mean of the individuals' fitness with two spreads, kept apart
  because they answer different questions: ``std`` (how different the individuals of the generation are)
  and ``repeat_std`` (how much the repeats of one individual disagree: the noise of one evaluation).
- ``parameter_importance``: how much of the fitness each parameter explains on its own (the correlation
  ratio of the fitness ranks over bins of the parameter), with the rank correlation for its direction.
- ``layout``: whether two parameters of a campaign form a grid (draw a heatmap) or are continuous (draw a
  scatter).
- ``normalised``: the parameters scaled to [0, 1] over their range, for parallel coordinates.
- ``task_fitness``: what a campaign's fitness is (name, unit, failure score) as its task declares it, for
  axis labels and for grouping campaigns by what they measure. The one helper that reads no frame: it looks
  the task up in the registry (``workers.tasks``), which loads no model.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd

__all__ = [
    "CALIBRATION_FITNESS",
    "GRID_STRATEGIES",
    "SEARCH_STRATEGIES",
    "Fitness",
    "best_so_far",
    "fitness_label",
    "generation_stats",
    "layout",
    "normalised",
    "param_names",
    "parameter_importance",
    "task_fitness",
]

PARAM = "param."
#: Strategies that evaluate a grid of parameter values (a heatmap shows them cell by cell).
GRID_STRATEGIES = frozenset({"grid", "staged"})
#: Strategies that sample continuous parameters (every individual has its own values: a scatter).
SEARCH_STRATEGIES = frozenset({"es", "cmaes"})
#: ``layout`` calls two parameters of an unknown strategy a grid when each has at most this many values ...
GRID_MAX_VALUES = 50
#: ... and the individuals cover at least this share of the cells of their value combinations.
GRID_MIN_COVER = 0.5

Layout = Literal["grid", "continuous"]


def param_names(frame: pd.DataFrame) -> list[str]:
    """The parameter names of a frame's ``param.*`` columns, in column order (without the prefix)."""
    return [str(c)[len(PARAM) :] for c in frame.columns if str(c).startswith(PARAM)]


def fitness_label(name: str = "fitness", unit: str = "") -> str:
    """An axis label for the fitness from a task's ``fitness_name`` / ``fitness_unit``: ``forward speed
    (m/s)``, ``Eq. 20 score`` (dimensionless: no unit, and none invented), ``fitness`` for an empty name."""
    words = name or "fitness"
    return f"{words} ({unit})" if unit else words


@dataclass(frozen=True)
class Fitness:
    """What a campaign's fitness is: ``name`` and ``unit`` as its task declares them (``Task.fitness_name``,
    ``fitness_unit``; unit empty for a dimensionless score), the task's ``failure_score`` (what a failed
    repeat scores) and its default table ``thresholds``. Campaigns with equal ``Fitness`` measure the same
    thing on the same scale: one panel, one y axis."""

    name: str = "fitness"
    unit: str = ""
    failure_score: float | None = None
    thresholds: tuple[float, ...] = ()
    #: the task's name, kept so that two tasks with the same words still get a panel each
    task: str = ""

    @property
    def label(self) -> str:
        """The axis label (``fitness_label``)."""
        return fitness_label(self.name, self.unit)

    @property
    def is_speed(self) -> bool:
        """A speed (its unit is a length per second): sorted plots read "slowest to fastest"."""
        return self.unit.replace(" ", "").endswith("/s") and "speed" in self.name


#: A calibration campaign's fitness (``campaign.calibration``): its agreement with the reference, in no
#: unit, with no default thresholds (the task's would be read in the task's unit).
CALIBRATION_FITNESS = Fitness("agreement (calibration)", "", None, ())


def task_fitness(task: str, calibration: bool = False) -> Fitness:
    """The ``Fitness`` of campaigns of ``task`` (``calibration``: a calibration campaign of it, whose fitness
    is an agreement, not the task's). A task the registry no longer has gets the generic ``fitness``."""
    from workers.tasks import UnknownTaskError, get_task

    if calibration:
        return Fitness(CALIBRATION_FITNESS.name, "", None, (), task)
    try:
        declared = get_task(task)
    except UnknownTaskError:
        return Fitness(task=task)
    return Fitness(
        declared.fitness_name,
        declared.fitness_unit,
        float(declared.failure_score),
        tuple(float(t) for t in declared.table_thresholds),
        task,
    )


def _per_campaign(frame: pd.DataFrame) -> list[tuple[str | None, pd.DataFrame]]:
    """The frame split by ``campaign`` (in order of first appearance), or whole where it has none."""
    if "campaign" not in frame.columns:
        return [(None, frame)]
    names = pd.unique(frame["campaign"])
    return [(str(n), frame[frame["campaign"] == n]) for n in names]


def best_so_far(generations: pd.DataFrame) -> pd.DataFrame:
    """Per generation: ``best_fitness`` (stored, the generation's best) and ``best_so_far`` (its running max).

    Takes ``generation`` and ``best_fitness`` (a ``results.generations`` frame; ``campaign`` too, where the
    frame holds several campaigns: each gets its own running maximum). Generations still open (no stored
    best) are left out, so the line ends at the last closed generation. Returns ``[campaign,] generation,
    best_fitness, best_so_far`` sorted by campaign (first appearance) and generation, with a fresh index.
    """
    parts = []
    for name, frame in _per_campaign(generations):
        closed = frame.loc[frame["best_fitness"].notna(), ["generation", "best_fitness"]]
        closed = closed.sort_values("generation", kind="stable").astype({"best_fitness": float})
        closed["best_so_far"] = closed["best_fitness"].cummax()
        if name is not None:
            closed.insert(0, "campaign", name)
        parts.append(closed)
    out = pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()
    return out.reset_index(drop=True)


def generation_stats(individuals: pd.DataFrame, trials: pd.DataFrame | None = None) -> pd.DataFrame:
    """Per generation, the individuals' fitness summarised, with its spread over members and over repeats.

    ``individuals`` needs ``generation`` and ``fitness`` (``campaign`` too for several campaigns; ``member``
    where ``trials`` is given). Individuals without a fitness (not yet scored) are left out. Columns:

    - ``n``: scored individuals; ``best``, ``mean``, ``worst``: the max, mean and min of their fitness;
    - ``std``: the population standard deviation (ddof 0) of the individuals' fitness in the generation:
      how far apart the members are, not measurement noise;
    - ``q25``, ``q75``: the quartiles of the individuals' fitness (linear interpolation);
    - ``best_so_far``: the running maximum of ``best`` over the generations;
    - with ``trials`` (columns ``generation``, ``member``, ``status``, ``fitness``; ``campaign`` for
      several): ``repeat_std``, the spread over repeats: the pooled within-individual standard deviation,
      sqrt(mean over individuals of the sample variance (ddof 1) of their repeats' fitness), over the
      individuals with at least two completed repeats; NaN where none has two. Only ``ok`` trials with a
      finite fitness count: a failed repeat scores the task's failure score (``campaign.scoring``, -1e6 on
      the analytic tasks), which would swamp the noise of a real rollout; ``failed_repeats`` counts the
      repeats left out.

    The mean here is recomputed from the individuals and equals the stored ``mean_fitness`` of a closed
    generation. Rows are sorted by campaign (first appearance) and generation.
    """
    noise = _repeat_noise(trials) if trials is not None else None
    parts = []
    for name, frame in _per_campaign(individuals):
        scored = frame[frame["fitness"].notna()]
        fitness = scored["fitness"].astype(float)
        grouped = fitness.groupby(scored["generation"].to_numpy(), sort=True)
        stats = pd.DataFrame(
            {
                "n": grouped.size(),
                "best": grouped.max(),
                "mean": grouped.mean(),
                "worst": grouped.min(),
                "std": grouped.std(ddof=0),
                "q25": grouped.quantile(0.25),
                "q75": grouped.quantile(0.75),
            }
        )
        stats.index.name = "generation"
        stats = stats.reset_index()
        stats["best_so_far"] = stats["best"].cummax()
        if noise is not None:
            mine = noise[noise["campaign"] == name] if name is not None else noise
            stats = stats.merge(mine.drop(columns="campaign"), on="generation", how="left")
            stats["failed_repeats"] = stats["failed_repeats"].fillna(0).astype(int)
        if name is not None:
            stats.insert(0, "campaign", name)
        parts.append(stats)
    return pd.concat(parts, ignore_index=True) if parts else pd.DataFrame()


def _repeat_noise(trials: pd.DataFrame) -> pd.DataFrame:
    """``campaign, generation, repeat_std, failed_repeats`` from the trials (see ``generation_stats``)."""
    frame = trials.copy()
    if "campaign" not in frame.columns:
        frame["campaign"] = None
    fitness = pd.to_numeric(frame["fitness"], errors="coerce").astype(float)
    ok = (frame["status"] == "ok").to_numpy() & np.isfinite(fitness.to_numpy())
    frame = frame.assign(_fitness=fitness, _ok=ok)
    keys = ["campaign", "generation"]
    failed = (~frame["_ok"]).groupby([frame[k] for k in keys], dropna=False, sort=True).sum()
    good = frame[frame["_ok"]]
    per_individual = good.groupby([*keys, "member"], dropna=False, sort=True)["_fitness"].var(ddof=1)
    pooled = np.sqrt(per_individual.dropna().groupby(level=[0, 1], dropna=False, sort=True).mean())
    out = pd.DataFrame({"failed_repeats": failed.astype(int)})
    out["repeat_std"] = pooled
    out = out.reset_index()[["campaign", "generation", "repeat_std", "failed_repeats"]]
    return out


def parameter_importance(
    individuals: pd.DataFrame, params: Sequence[str] | None = None, bins: int = 10
) -> pd.DataFrame:
    """How much of the fitness each parameter explains on its own, most important first.

    ``individuals`` needs ``fitness`` and the ``param.*`` columns (``params``: names without the prefix,
    default every one). Individuals without a finite fitness are left out. Method, per parameter:

    1. The fitness is replaced by its ranks (average ranks for ties), so a few failures at the failure
       score (-1e6) or one outlier do not decide the answer, and the scale of the fitness does not matter.
    2. The parameter's values are put in at most ``bins`` bins: each unique value its own bin where there
       are at most ``bins`` of them (a grid axis), else equal-count bins of its ranks (ties stay together).
    3. ``eta2`` is the correlation ratio: the share of the variance of the fitness ranks that lies between
       the bins' means (1: the bin decides the fitness; 0: every bin has the same mean).
    4. ``importance`` is eta2 corrected for the share that chance alone gives k bins of n points, epsilon
       squared = (SS_between - (k-1) MS_within) / (SS_total + MS_within), clipped to [0, 1]; an irrelevant
       parameter scores about 0 rather than about (k-1)/(n-1).
    5. ``spearman`` is the rank correlation of parameter and fitness, for the direction (+: larger is
       better); it sees only monotone effects, eta2 sees any shape.

    Limits: each parameter is judged alone (marginal), so the shares do not add up to 1 and say nothing of
    interactions; two parameters that move together (correlated samples, e.g. late ES generations around one
    point) share the credit; a campaign that fixed a parameter has nothing to say about it (``n_values`` 1,
    importance 0). Fewer than 3 scored individuals: every importance is NaN.

    Returns ``parameter, importance, eta2, spearman, n_values, n`` with a fresh index, sorted by importance
    (descending; ties in parameter order).
    """
    names = list(params) if params is not None else param_names(individuals)
    if bins < 2:
        raise ValueError(f"bins: at least 2, got {bins}")
    fitness = pd.to_numeric(individuals["fitness"], errors="coerce").to_numpy(dtype=float)
    finite = np.isfinite(fitness)
    rows = []
    for name in names:
        values = pd.to_numeric(individuals[PARAM + name], errors="coerce").to_numpy(dtype=float)
        keep = finite & np.isfinite(values)
        x, y = values[keep], fitness[keep]
        n = int(x.size)
        n_values = int(np.unique(x).size)
        if n < 3:
            rows.append((name, np.nan, np.nan, np.nan, n_values, n))
            continue
        ranks = pd.Series(y).rank(method="average").to_numpy()
        if n_values < 2:
            rows.append((name, 0.0, 0.0, np.nan, n_values, n))
            continue
        groups = _bins(x, bins)
        eta2, epsilon2 = _correlation_ratio(ranks, groups)
        x_ranks = pd.Series(x).rank(method="average").to_numpy()
        rows.append((name, epsilon2, eta2, _pearson(x_ranks, ranks), n_values, n))
    out = pd.DataFrame(rows, columns=["parameter", "importance", "eta2", "spearman", "n_values", "n"])
    order = np.argsort(-out["importance"].fillna(-1.0).to_numpy(), kind="stable")
    return out.iloc[order].reset_index(drop=True)


def _bins(x: np.ndarray, bins: int) -> np.ndarray:
    """A bin number per value: the unique values themselves where few, else equal-count bins of the ranks."""
    unique, inverse = np.unique(x, return_inverse=True)
    if unique.size <= bins:
        return inverse
    # Dense ranks of unique values, cut into ``bins`` equal-count slices by the share of points below: equal
    # values always land in one bin.
    counts = np.bincount(inverse)
    below = np.concatenate([[0], np.cumsum(counts)[:-1]]) / x.size
    return np.minimum((below * bins).astype(int), bins - 1)[inverse]


def _correlation_ratio(y: np.ndarray, groups: np.ndarray) -> tuple[float, float]:
    """(eta squared, epsilon squared clipped to [0, 1]) of ``y`` over ``groups``."""
    labels, inverse = np.unique(groups, return_inverse=True)
    k, n = labels.size, y.size
    total = float(np.sum((y - y.mean()) ** 2))
    if total == 0.0 or k < 2:
        return 0.0, 0.0
    sums = np.bincount(inverse, weights=y)
    counts = np.bincount(inverse)
    between = float(np.sum(sums**2 / counts) - y.sum() ** 2 / n)
    between = min(max(between, 0.0), total)
    within = total - between
    ms_within = within / (n - k) if n > k else 0.0
    epsilon2 = (between - (k - 1) * ms_within) / (total + ms_within)
    return between / total, float(min(max(epsilon2, 0.0), 1.0))


def _pearson(a: np.ndarray, b: np.ndarray) -> float:
    da, db = a - a.mean(), b - b.mean()
    scale = float(np.sqrt(np.sum(da**2) * np.sum(db**2)))
    return float(np.sum(da * db) / scale) if scale > 0 else float("nan")


def layout(individuals: pd.DataFrame, x: str, y: str, strategy: str | None = None) -> Layout:
    """``grid`` where parameters ``x`` and ``y`` were swept on a grid (draw a heatmap), else ``continuous``
    (draw a scatter of the individuals).

    ``strategy`` decides where it is known: ``grid`` and ``staged`` sweep grids, ``es`` and ``cmaes`` sample
    continuous values (even a short ES campaign whose few values would fit a table is a scatter: its values
    are not a grid, and cells at evenly spaced ticks would misplace them). Otherwise (None, or a strategy
    this module does not know) the values decide: a grid when each of ``x`` and ``y`` (``param.*`` columns
    of ``individuals``, names without the prefix) has at most ``GRID_MAX_VALUES`` unique values and the
    individuals fill at least ``GRID_MIN_COVER`` of the cells of those values.
    """
    if strategy in GRID_STRATEGIES:
        return "grid"
    if strategy in SEARCH_STRATEGIES:
        return "continuous"
    pairs = individuals[[PARAM + x, PARAM + y]].dropna()
    nx, ny = pairs[PARAM + x].nunique(), pairs[PARAM + y].nunique()
    if nx == 0 or nx > GRID_MAX_VALUES or ny > GRID_MAX_VALUES:
        return "continuous"
    cells = len(pairs.drop_duplicates())
    return "grid" if cells >= GRID_MIN_COVER * nx * ny else "continuous"


def normalised(individuals: pd.DataFrame, params: Sequence[str] | None = None) -> pd.DataFrame:
    """The ``param.*`` columns scaled to [0, 1] over their own range (a constant column is 0.5), for
    parallel coordinates; the columns keep their names, the index is the input's. The ranges are in
    ``.attrs["ranges"]`` (``{name: (low, high)}``) for labelling each axis's ends."""
    names = list(params) if params is not None else param_names(individuals)
    out = pd.DataFrame(index=individuals.index)
    ranges: dict[str, tuple[float, float]] = {}
    for name in names:
        values = pd.to_numeric(individuals[PARAM + name], errors="coerce").astype(float)
        low, high = float(values.min()), float(values.max())
        ranges[name] = (low, high)
        span = high - low
        out[PARAM + name] = (values - low) / span if span > 0 else values * 0.0 + 0.5
    out.attrs["ranges"] = ranges
    return out
