"""``campaign report``: one self-contained HTML page about a campaign, read from the store alone.

The page holds the campaign's settings (its stored campaign file), its lineage (the chain of parent
campaigns), the per-generation table, the plots of ``campaign.plots``, the best parameters and a replay GIF
of the best individual, checked against the store like ``campaign replay`` (analytic tasks have no rollout,
and the page says so). Images are embedded as data: URIs, so the one file can be mailed or archived. Every
number in a table carries its exact stored value in ``data-value`` (Python's repr), next to a short form.
"""

from __future__ import annotations

import base64
import html
import math
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from campaign import analysis, plots
from campaign import replay as replay_module
from campaign.identity import describe
from campaign.results import Results
from campaign.store import repository as repo
from campaign.store.engine import Store
from workers.tasks import get_task

GIF_FPS = 10.0
PAGE = "index.html"


@dataclass(frozen=True)
class Report:
    path: Path
    seconds: float
    video: str  # what became of the replay GIF, in words


def write_report(store: Store, name: str, out_dir: str | Path, video: bool = True) -> Report:
    """Write ``out_dir/index.html`` for campaign ``name``."""
    start = time.perf_counter()
    info = repo.require_campaign(store, name)
    sections = [
        _settings(store, info),
        _lineage(store, info),
        _generations(store, info),
        _plots(store, info),
    ]
    best = repo.best_individual(store, info.id)
    sections.append(_best(info, best))
    replay_html, video_note = _replay(store, info, best, video)
    sections.append(replay_html)
    page = _page(f"campaign {info.name}", sections)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = out / PAGE
    path.write_text(page, encoding="utf-8")
    return Report(path, time.perf_counter() - start, video_note)


# --- sections ---------------------------------------------------------------------------------------------


def _settings(store: Store, info: repo.CampaignInfo) -> str:
    campaign = Results(store).frame("campaigns", info.name).iloc[0]
    rows = [
        ("name", info.name),
        ("description", info.description or "-"),
        ("task", info.task),
        ("strategy", info.strategy),
        ("seed", str(info.seed)),
        ("status", info.status),
        ("stop reason", info.stop_reason or "-"),
        ("model", info.model_digest or describe(None, info.task)),
        ("created", f"{info.created_at:%Y-%m-%d %H:%M:%S} UTC"),
        ("finished", f"{info.finished_at:%Y-%m-%d %H:%M:%S} UTC" if info.finished_at else "-"),
    ]
    rows += [(key, campaign[key]) for key in campaign.index if key.startswith("version.")]
    table = _table("settings", ["setting", "value"], [[k, v] for k, v in rows])
    return (
        "<section><h2>Settings</h2>"
        + table
        + "<details open><summary>campaign file</summary>"
        + f"<pre id='spec'>{_esc(info.spec_text)}</pre></details>"
        + "</section>"
    )


def _lineage(store: Store, info: repo.CampaignInfo) -> str:
    chain = repo.lineage(store, info)
    rows = []
    for depth, c in enumerate(chain):
        seeded = f"individual {c.seeded_from_individual_id}" if c.seeded_from_individual_id else "-"
        rows.append([depth, c.name, c.task, c.strategy, c.status, c.best_fitness, seeded])
    note = "" if len(chain) > 1 else "<p>No parent campaign: this campaign started on its own.</p>"
    table = _table(
        "lineage", ["depth", "campaign", "task", "strategy", "status", "best", "seeded from"], rows
    )
    return f"<section><h2>Lineage</h2>{note}{table}</section>"


def _generations(store: Store, info: repo.CampaignInfo) -> str:
    """One row per generation: its stored summary and the best so far (the running maximum of the bests,
    what the progress plot's line shows; ``-`` until a generation has closed)."""
    rows = []
    so_far: float | None = None
    for g in repo.generations(store, info.id):
        if g.best_fitness is not None:
            so_far = g.best_fitness if so_far is None else max(so_far, g.best_fitness)
        row = [g.number, g.status, g.population, g.best_fitness, so_far, g.mean_fitness]
        rows.append([*row, g.trials_done, g.successes, g.failures])
    columns = ["generation", "status", "population", "best", "best so far", "mean"]
    columns += ["trials", "successes", "failed"]
    return f"<section><h2>Generations</h2>{_table('generations', columns, rows)}</section>"


def _plots(store: Store, info: repo.CampaignInfo) -> str:
    """The figures of ``campaign plot`` for this campaign: how it progressed (an evolutionary campaign) or
    its heatmap and sorted fitness (a sweep), then for every campaign the fitness against each parameter,
    parallel coordinates and parameter importance."""
    if repo.last_generation(store, info.id) is None:
        return "<section><h2>Plots</h2><p>No generation yet: nothing to plot.</p></section>"
    fitness = analysis.task_fitness(info.task, calibration=bool(info.spec_json.get("calibrate")))
    individuals = Results(store).individuals(info.name)
    varying = [
        c[len(plots.PARAM) :]
        for c in individuals.columns
        if c.startswith(plots.PARAM) and individuals[c].nunique() > 1
    ]
    # (id, caption, kind, x, y): the id names the image for a reader of the page and for its tests.
    wanted: list[tuple[str, str, str, str | None, str | None]] = []
    if info.strategy in plots.SWEEPS:
        if (
            len(varying) >= 2
            and analysis.layout(individuals, varying[0], varying[1], info.strategy) == "grid"
        ):
            wanted.append(
                ("plot-heatmap", f"fitness over {varying[0]} and {varying[1]}", "heatmap", *varying[:2])
            )
        words = plots.sorted_words(fitness)
        wanted.append(("plot-sorted", f"fitness sorted from {words}", "sorted", None, None))
    else:
        caption = "best so far per generation, with each generation's best and mean"
        wanted.append(("plot-progress", caption, "progress", None, None))
    wanted += [
        ("plot-scatter", "fitness against each parameter", "scatter", None, None),
        (
            "plot-parallel",
            "parallel coordinates of the individuals, coloured by fitness",
            "parallel",
            None,
            None,
        ),
        ("plot-importance", "parameter importance (each parameter alone)", "importance", None, None),
    ]
    body = "".join(
        f"<figure><img class='plot' id='{image_id}' alt='{_esc(caption)}' "
        f"src='{_figure(store, info, kind, x, y)}'><figcaption>{_esc(caption)}</figcaption></figure>"
        for image_id, caption, kind, x, y in wanted
    )
    unit = "" if fitness.unit else " (dimensionless)"
    note = f"<p id='fitness-note'>Fitness: {_esc(fitness.label)}{unit}; higher is better.</p>"
    return f"<section><h2>Plots</h2>{note}{body}</section>"


def _figure(
    store: Store, info: repo.CampaignInfo, kind: str, x: str | None = None, y: str | None = None
) -> str:
    try:
        figure = plots.campaign_figure(store, [info.name], kind, x, y)
    except Exception as exc:  # noqa: BLE001 - a plot that cannot be drawn must not lose the whole page
        return _data_uri("image/svg+xml", _placeholder(str(exc)).encode())
    return _data_uri("image/png", plots.png_bytes(figure))


def _best(info: repo.CampaignInfo, best: repo.IndividualInfo | None) -> str:
    if best is None:
        return "<section><h2>Best individual</h2><p>No finished generation yet.</p></section>"
    bounds = {b.name: (b.low, b.high) for b in replay_module.campaign_spec(info).space.bounds}
    rows = [[k, v, *bounds.get(k, ("fixed", "fixed"))] for k, v in best.params.items()]
    head = (
        f"<p id='best-summary' data-value='{best.fitness!r}'>Fitness {_short(best.fitness)} (individual "
        f"{best.id}, generation {best.generation}, member {best.member}, {best.successes}/{best.repeats} "
        "successful repeats).</p>"
    )
    table = _table("best-params", ["parameter", "value", "low", "high"], rows)
    return f"<section><h2>Best individual</h2>{head}{table}</section>"


def _replay(
    store: Store, info: repo.CampaignInfo, best: repo.IndividualInfo | None, video: bool
) -> tuple[str, str]:
    title = "<h2>Replay of the best individual</h2>"
    if best is None:
        return f"<section>{title}<p>No best individual yet.</p></section>", "no best individual yet"
    if not get_task(info.task).observable:
        note = f"{info.task} is an analytic task: it has no simulated rollout, so there is no replay video."
        return f"<section>{title}<p id='replay-note'>{_esc(note)}</p></section>", note
    if not video:
        note = "replay video skipped (--no-video)"
        return f"<section>{title}<p id='replay-note'>{note}.</p></section>", note
    trial = replay_module.showcase(replay_module.trials_of(store, info, individual=best.id))
    spec = replay_module.campaign_spec(info)
    check = replay_module.model_check(info, spec)
    with tempfile.TemporaryDirectory() as tmp:
        result, clip = replay_module.record(spec, trial, Path(tmp) / "best.gif", fps=GIF_FPS)
        gif = _data_uri("image/gif", clip.path.read_bytes())
    if check.changed:
        verdict = _esc(
            f"Not compared: {check.message()}. The GIF shows the same parameters under the current model."
        )
        verdict_class = "model-changed"
    elif result.exact:
        verdict, verdict_class = "The replay reproduces the stored outcome bit for bit.", "exact"
    else:
        verdict = "The replay DIFFERS from the stored outcome: " + "; ".join(
            _esc(d.describe()) for d in result.differences
        )
        verdict_class = "differs"
    caption = (
        f"trial {trial.id} ({trial.where}), stored fitness {_short(trial.fitness)}, "
        f"{clip.frames} frames at {GIF_FPS:g} fps"
    )
    body = (
        f"<figure><img id='replay' alt='replay of trial {trial.id}' src='{gif}'>"
        f"<figcaption>{_esc(caption)}</figcaption></figure>"
        f"<p id='replay-note' class='{verdict_class}'>{verdict}</p>"
    )
    return f"<section>{title}{body}</section>", f"GIF of trial {trial.id}, {clip.frames} frames"


# --- HTML pieces ------------------------------------------------------------------------------------------

STYLE = """
body { font-family: system-ui, sans-serif; margin: 2em auto; max-width: 72em; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0 1em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.6em; text-align: right; }
th { background: #f0f0f0; }
td.text { text-align: left; }
pre { background: #f7f7f7; padding: 0.8em; overflow-x: auto; }
figure { display: inline-block; margin: 0.5em 1em 1em 0; }
figure { max-width: 100%; }
img.plot { max-width: 100%; height: auto; }
.differs { color: #b00; font-weight: bold; }
"""


def _page(title: str, sections: list[str]) -> str:
    return (
        "<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>"
        f"<title>{_esc(title)}</title><style>{STYLE}</style></head>"
        f"<body><h1>{_esc(title)}</h1>{''.join(sections)}</body></html>\n"
    )


def _table(table_id: str, columns: list[str], rows: list[list[Any]]) -> str:
    head = "".join(f"<th>{_esc(c)}</th>" for c in columns)
    body = "".join("<tr>" + "".join(_cell(v) for v in row) + "</tr>" for row in rows)
    return f"<table id='{table_id}'><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table>"


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return f"<td data-value='{value!r}'>{_short(value)}</td>"
    if value is None:
        return "<td data-value='None'>-</td>"
    if isinstance(value, int) and not isinstance(value, bool):
        return f"<td data-value='{value}'>{value}</td>"
    return f"<td class='text'>{_esc(str(value))}</td>"


def _short(value: float | None) -> str:
    if value is None or not math.isfinite(value):
        return "-"
    return f"{value:.6g}"


def _esc(text: str) -> str:
    return html.escape(text, quote=True)


def _data_uri(mime: str, data: bytes) -> str:
    return f"data:{mime};base64,{base64.b64encode(data).decode('ascii')}"


def _placeholder(message: str) -> str:
    return (
        "<svg xmlns='http://www.w3.org/2000/svg' width='480' height='60'><text x='8' y='32' font-size='13'>"
        f"plot unavailable: {_esc(message)[:120]}</text></svg>"
    )
