"""The dashboard's charts as plotly figure documents: plain ``{"data": [...], "layout": {...}}`` dicts.

The browser draws them with plotly.js (``Plotly.react``), served from the installed ``plotly`` package; this
module only decides what is drawn: traces, axes and their labels. Nothing here reads the store: the inputs
are the store's records (``campaign.store.dashboard``) and ``campaign.analysis`` frames, already bounded in
size (a sample of at most a few thousand individuals, one row per generation), so a figure document stays
small however large the campaign.

Numbers go out as JSON floats or null (NaN and infinities become null: ``clean``), never as text to be
evaluated.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

#: The series colours (plotly's default cycle), in order.
COLOURS = (
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
)
FONT = {"family": "system-ui, -apple-system, Segoe UI, sans-serif", "size": 12}


def clean(value: Any) -> Any:
    """``value`` with every non-finite float replaced by None (JSON has no NaN), lists and dicts deeply."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: clean(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [clean(v) for v in value]
    return value


def _layout(**extra: Any) -> dict[str, Any]:
    layout: dict[str, Any] = {
        "font": FONT,
        "margin": {"l": 70, "r": 30, "t": 30, "b": 50},
        "paper_bgcolor": "white",
        "plot_bgcolor": "white",
        "legend": {"orientation": "h", "y": 1.12, "x": 0},
        "hovermode": "closest",
    }
    layout.update(extra)
    return layout


def _axis(title: str, **extra: Any) -> dict[str, Any]:
    axis: dict[str, Any] = {
        "title": {"text": title},
        "gridcolor": "#e5e5e5",
        "zerolinecolor": "#cccccc",
        "linecolor": "#999999",
        "showline": True,
        "automargin": True,
    }
    axis.update(extra)
    return axis


def _rgba(colour: str, alpha: float) -> str:
    r, g, b = (int(colour[i : i + 2], 16) for i in (1, 3, 5))
    return f"rgba({r},{g},{b},{alpha})"


def progress(
    generations: Sequence[int],
    best: Sequence[float | None],
    best_so_far: Sequence[float | None],
    mean: Sequence[float | None],
    spread: Sequence[float | None],
    spread_label: str,
    fitness_label: str,
) -> dict[str, Any]:
    """Per closed generation: the best so far (a step line: it never falls), each generation's best
    (points), the mean of its individuals (a line) with a band of mean +- ``spread`` (labelled
    ``spread_label``: the spread over repeats, or over the individuals where the campaign has one repeat)."""
    x = list(generations)
    upper = [m + s if m is not None and s is not None else None for m, s in zip(mean, spread, strict=True)]
    lower = [m - s if m is not None and s is not None else None for m, s in zip(mean, spread, strict=True)]
    blue, orange = COLOURS[0], COLOURS[1]
    data: list[dict[str, Any]] = []
    if any(v is not None for v in upper):
        data += [
            {
                "type": "scatter",
                "x": x,
                "y": upper,
                "mode": "lines",
                "line": {"width": 0},
                "hoverinfo": "skip",
                "showlegend": False,
                "legendgroup": "spread",
            },
            {
                "type": "scatter",
                "x": x,
                "y": lower,
                "mode": "lines",
                "line": {"width": 0},
                "fill": "tonexty",
                "fillcolor": _rgba(orange, 0.18),
                "name": f"mean ± {spread_label}",
                "hoverinfo": "skip",
                "legendgroup": "spread",
            },
        ]
    data += [
        {
            "type": "scatter",
            "x": x,
            "y": list(mean),
            "mode": "lines",
            "name": "generation mean",
            "line": {"color": orange, "width": 1.5},
        },
        {
            "type": "scatter",
            "x": x,
            "y": list(best),
            "mode": "markers",
            "name": "generation best",
            "marker": {"color": _rgba(blue, 0.45), "size": 6},
        },
        {
            "type": "scatter",
            "x": x,
            "y": list(best_so_far),
            "mode": "lines",
            "name": "best so far",
            "line": {"color": blue, "width": 2.5, "shape": "hv"},
        },
    ]
    layout = _layout(
        xaxis=_axis("generation", **generation_ticks(len(x))),
        yaxis=_axis(fitness_label),
        hovermode="x unified",
    )
    return clean({"data": data, "layout": layout})


def generation_ticks(count: int) -> dict[str, Any]:
    """Ticks on whole generations only (1, 2, 5, 10, 20, ... apart: about ten of them)."""
    steps = (m * 10**k for k in range(12) for m in (1, 2, 5))
    step = next(s for s in steps if count / s <= 10)
    return {"tick0": 0, "dtick": step, "tickformat": "d"}


def robust_range(values: Sequence[float]) -> tuple[float, float] | None:
    """The range to show ``values`` in: all of them, unless a few lie far below the rest (failure scores,
    -1e6 on the analytic tasks, beside fitness values near 0); then from the 2nd percentile. None: no
    finite value."""
    finite = sorted(v for v in values if math.isfinite(v))
    if not finite:
        return None
    low, high = finite[0], finite[-1]
    q = finite[min(len(finite) - 1, int(0.02 * len(finite)))]
    if high > q and q - low > 10 * (high - q):
        low = q
    if high == low:
        return (low - 0.5, high + 0.5) if low == 0 else (low - abs(low) * 0.05, high + abs(high) * 0.05)
    pad = (high - low) * 0.04
    return low - pad, high + pad


def parallel_coordinates(
    generation: Sequence[int],
    columns: Mapping[str, Sequence[float | None]],
    fitness: Sequence[float],
    fitness_label: str,
) -> dict[str, Any]:
    """One line per individual across the generation, each parameter and the fitness, coloured by fitness
    (the colour scale over the fitness' robust range, so failure scores do not wash it out)."""
    shown = robust_range(fitness)
    dimensions = [{"label": "generation", "values": list(generation)}]
    for name, values in columns.items():
        dimensions.append({"label": name, "values": list(values)})
    dimensions.append({"label": "fitness", "values": list(fitness)})
    line: dict[str, Any] = {
        "color": list(fitness),
        "colorscale": "Viridis",
        "showscale": True,
        "colorbar": {"title": {"text": fitness_label, "side": "right"}, "thickness": 14},
    }
    if shown is not None:
        line["cmin"], line["cmax"] = shown
    data = [{"type": "parcoords", "dimensions": dimensions, "line": line, "labelangle": -20}]
    return clean({"data": data, "layout": _layout(margin={"l": 60, "r": 60, "t": 70, "b": 30})})


def importance(
    parameters: Sequence[str],
    values: Sequence[float | None],
    spearman: Sequence[float | None],
    eta2: Sequence[float | None],
    n: int,
) -> dict[str, Any]:
    """Horizontal bars, the most important parameter on top; blue where larger values score better
    (positive rank correlation), red where smaller do."""
    order = list(range(len(parameters)))[::-1]  # plotly draws the first bar at the bottom
    colours = [COLOURS[0] if (spearman[i] or 0.0) >= 0 else COLOURS[3] for i in order]
    hover = [
        f"{parameters[i]}<br>importance {_fmt(values[i])}<br>eta² {_fmt(eta2[i])}"
        f"<br>rank correlation {_fmt(spearman[i])}"
        for i in order
    ]
    data = [
        {
            "type": "bar",
            "orientation": "h",
            "y": [parameters[i] for i in order],
            "x": [values[i] for i in order],
            "marker": {"color": colours},
            "hovertext": hover,
            "hoverinfo": "text",
            "name": "importance",
        }
    ]
    layout = _layout(
        xaxis=_axis(f"importance (ε² of fitness ranks over bins, {n} individuals)", range=[0, 1]),
        yaxis=_axis("", automargin=True),
        showlegend=False,
        margin={"l": 110, "r": 30, "t": 20, "b": 50},
        height=max(220, 26 * len(parameters) + 90),
    )
    return clean({"data": data, "layout": layout})


def _fmt(value: float | None) -> str:
    return "-" if value is None or not math.isfinite(value) else f"{value:.3g}"


def scatter_grid(
    columns: Mapping[str, Sequence[float | None]],
    fitness: Sequence[float],
    generation: Sequence[int],
    fitness_label: str,
    per_row: int = 4,
) -> dict[str, Any]:
    """Fitness against each parameter, one small panel per parameter (the fitness axis shared in range),
    points coloured by generation: where a search went, and what it found there."""
    names = list(columns)
    if not names:
        return {"data": [], "layout": _layout()}
    per_row = max(1, min(per_row, len(names)))
    rows = math.ceil(len(names) / per_row)
    gap_x, gap_y = 0.06, 0.2 / rows * 2 if rows > 1 else 0.0  # room for each row's axis titles
    width = (1 - gap_x * (per_row - 1)) / per_row
    height = (1 - gap_y * (rows - 1)) / rows
    shown = robust_range(fitness)
    last = max(generation) if generation else 0
    data: list[dict[str, Any]] = []
    layout = _layout(
        showlegend=False, height=max(260, 230 * rows), margin={"l": 70, "r": 20, "t": 20, "b": 50}
    )
    for k, name in enumerate(names):
        row, col = divmod(k, per_row)
        suffix = "" if k == 0 else str(k + 1)
        x0 = col * (width + gap_x)
        y1 = 1 - row * (height + gap_y)
        data.append(
            {
                "type": "scattergl",
                "x": list(columns[name]),
                "y": list(fitness),
                "mode": "markers",
                "xaxis": f"x{suffix}",
                "yaxis": f"y{suffix}",
                "name": name,
                "marker": {
                    "size": 4,
                    "color": list(generation),
                    "colorscale": "Viridis",
                    "cmin": 0,
                    "cmax": max(last, 1),
                    "showscale": k == 0,
                    "colorbar": {"title": {"text": "generation"}, "thickness": 12, "len": 0.5, "y": 0.75},
                    "opacity": 0.7,
                },
                "hovertemplate": f"{name} %{{x:.4g}}<br>fitness %{{y:.4g}}<extra></extra>",
            }
        )
        y_title = fitness_label if col == 0 else ""
        layout[f"xaxis{suffix}"] = _axis(name, domain=[x0, x0 + width], anchor=f"y{suffix}")
        y_axis = _axis(y_title, domain=[y1 - height, y1], anchor=f"x{suffix}")
        if shown is not None:
            y_axis["range"] = list(shown)
        layout[f"yaxis{suffix}"] = y_axis
    return clean({"data": data, "layout": layout})


def heatmap(
    x_name: str,
    y_name: str,
    x_values: Sequence[float],
    y_values: Sequence[float],
    best: Sequence[Sequence[float | None]],
    mean: Sequence[Sequence[float | None]],
    counts: Sequence[Sequence[int]],
    fitness_label: str,
) -> dict[str, Any]:
    """A sweep's cells: one per grid value pair (the axes are the grid's values, as categories: no cell
    between them), coloured by the best fitness over the other parameters; hover shows mean and count."""
    x_labels = [f"{v:g}" for v in x_values]
    y_labels = [f"{v:g}" for v in y_values]
    text = [
        [
            f"{x_name} {x_labels[i]}, {y_name} {y_labels[j]}<br>best {_fmt(best[j][i])}<br>mean "
            f"{_fmt(mean[j][i])}<br>{counts[j][i]} configurations"
            if counts[j][i]
            else f"{x_name} {x_labels[i]}, {y_name} {y_labels[j]}<br>not evaluated"
            for i in range(len(x_values))
        ]
        for j in range(len(y_values))
    ]
    data = [
        {
            "type": "heatmap",
            "x": x_labels,
            "y": y_labels,
            "z": [list(r) for r in best],
            "text": text,
            "hoverinfo": "text",
            "colorscale": "Viridis",
            "colorbar": {"title": {"text": f"best {fitness_label}", "side": "right"}, "thickness": 14},
            "xgap": 1,
            "ygap": 1,
        }
    ]
    layout = _layout(
        xaxis=_axis(x_name, type="category", showgrid=False),
        yaxis=_axis(y_name, type="category", showgrid=False),
        margin={"l": 70, "r": 30, "t": 20, "b": 50},
    )
    return clean({"data": data, "layout": layout})


def compare(
    series: Sequence[dict[str, Any]],
    axes: Sequence[str],
) -> dict[str, Any]:
    """Several campaigns' best-so-far curves (and generation means, dotted, shown from the legend) in one
    figure with one panel, and so one y axis, per kind of fitness (``axes``: their labels;
    ``series[k]["axis"]`` the panel of campaign k): the Nao's Eq. 20 score and a sphere's -f(x) each keep
    their own scale, in their own unit. The panels are stacked and share the generation axis."""
    panels = max(1, len(axes))
    gap = 0.08 if panels > 1 else 0.0
    height = (1 - gap * (panels - 1)) / panels
    longest = max((len(s["generations"]) for s in series), default=0)
    layout = _layout(
        hovermode="x unified",
        height=140 + 230 * panels,
        margin={"l": 90, "r": 30, "t": 30, "b": 50},
        legend={"orientation": "h", "y": 1.0, "yanchor": "bottom", "x": 0},
    )
    for k in range(panels):
        suffix = "" if k == 0 else str(k + 1)
        top = 1 - k * (height + gap)
        last = k == panels - 1
        x_axis = _axis("generation" if last else "", anchor=f"y{suffix}", **generation_ticks(longest))
        if k:
            x_axis["matches"] = "x"
        x_axis["showticklabels"] = last
        layout[f"xaxis{suffix}"] = x_axis
        label = axes[k] if k < len(axes) else ""
        layout[f"yaxis{suffix}"] = _axis(label, domain=[top - height, top], anchor=f"x{suffix}")
    data: list[dict[str, Any]] = []
    for k, s in enumerate(series):
        colour = COLOURS[k % len(COLOURS)]
        suffix = "" if s["axis"] == 0 else str(s["axis"] + 1)
        data.append(
            {
                "type": "scatter",
                "x": list(s["generations"]),
                "y": list(s["best_so_far"]),
                "mode": "lines+markers" if len(s["generations"]) <= 30 else "lines",
                "marker": {"size": 5},
                "name": f"{s['name']}: best so far",
                "line": {"color": colour, "width": 2.5, "shape": "hv"},
                "xaxis": f"x{suffix}",
                "yaxis": f"y{suffix}",
                "legendgroup": s["name"],
            }
        )
        data.append(
            {
                "type": "scatter",
                "x": list(s["generations"]),
                "y": list(s["mean"]),
                "mode": "lines",
                "name": f"{s['name']}: generation mean",
                "line": {"color": colour, "width": 1.2, "dash": "dot"},
                # hidden until clicked in the legend: a mean far below the best would squash the curves
                "visible": "legendonly",
                "xaxis": f"x{suffix}",
                "yaxis": f"y{suffix}",
                "legendgroup": s["name"],
            }
        )
    return clean({"data": data, "layout": layout})
