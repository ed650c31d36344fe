// campaign dashboard: the pages' behaviour. Plain browser JavaScript, no build step.
//
// Every page polls the server's JSON (which reads the store in short read-only transactions) every
// data-poll milliseconds and redraws what changed; charts are plotly.js figures built by the server
// (campaign/dashboard/figures.py) and drawn with Plotly.react. Text from the store is only ever set as
// textContent, never parsed as HTML. <body data-ready="1"> once the page has drawn its data, and
// data-updates counts the redraws since (what the browser tests wait on).
"use strict";

const body = document.body;
const POLL = Math.max(200, Number(body.dataset.poll) || 2000);
const DATA = JSON.parse(document.getElementById("page-data").textContent);
// plotly.js comes with `defer` (campaign and compare pages): it runs after this script has sent the page's
// first reads, so the browser compiles it (about a second on a cold load) while the server answers them.
// What fetches a figure waits for it only before drawing (``await plotlyReady``).
const plotlyTag = document.querySelector("script[data-plotly]");
const plotlyReady = !plotlyTag || window.Plotly ? Promise.resolve() : new Promise((resolve) => {
  plotlyTag.addEventListener("load", resolve, { once: true });
  plotlyTag.addEventListener("error", resolve, { once: true });
});
const PLOT_CONFIG = { responsive: true, displaylogo: false, modeBarButtonsToRemove: ["lasso2d", "select2d"] };

function el(tag, props, ...children) {
  const node = document.createElement(tag);
  for (const [key, value] of Object.entries(props || {})) {
    if (value === null || value === undefined || value === false) continue;
    if (key === "class") node.className = value;
    else if (key === "text") node.textContent = value;
    else if (key.startsWith("data-")) node.setAttribute(key, value);
    else node[key] = value;
  }
  for (const child of children) {
    if (child === null || child === undefined) continue;
    node.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return node;
}

function fmt(value, digits = 4) {
  if (value === null || value === undefined) return "–";
  if (typeof value === "number") {
    if (Number.isInteger(value) && Math.abs(value) < 1e15) return String(value);
    const abs = Math.abs(value);
    if (abs !== 0 && (abs < 1e-3 || abs >= 1e6)) return value.toExponential(digits - 1);
    return String(Number(value.toPrecision(digits)));
  }
  if (typeof value === "boolean") return value ? "yes" : "no";
  return String(value);
}

function when(iso) {
  if (!iso) return "–";
  const d = new Date(iso);
  if (Number.isNaN(d.getTime())) return iso;
  const seconds = (Date.now() - d.getTime()) / 1000;
  if (seconds < 60) return `${Math.max(0, Math.round(seconds))} s ago`;
  if (seconds < 3600) return `${Math.round(seconds / 60)} min ago`;
  if (seconds < 86400) return `${Math.round(seconds / 3600)} h ago`;
  return d.toISOString().slice(0, 16).replace("T", " ");
}

async function getJSON(url, headers = {}) {
  const response = await fetch(url, { headers: { Accept: "application/json", ...headers }, cache: "no-store" });
  let doc = null;
  try { doc = await response.json(); } catch (e) { doc = null; }
  if (!response.ok) {
    const error = new Error((doc && doc.error) || `${response.status} ${response.statusText}`);
    error.status = response.status;
    throw error;
  }
  return doc;
}

function banner(message) {
  const node = document.getElementById("banner");
  if (!node) return;
  node.hidden = !message;
  node.textContent = message || "";
}

function draw(id, figure, emptyText) {
  if (!window.Plotly) {
    plotlyReady.then(() => draw(id, figure, emptyText));
    return;
  }
  const node = document.getElementById(id);
  if (!node) return;
  if (!figure || !figure.data || figure.data.length === 0) {
    if (node.dataset.plotted) Plotly.purge(node);
    node.dataset.plotted = "";
    node.dataset.traces = "0";
    node.replaceChildren(el("p", { class: "muted", text: emptyText || "Nothing to draw yet." }));
    return;
  }
  if (!node.dataset.plotted) node.replaceChildren();
  Plotly.react(node, figure.data, figure.layout, PLOT_CONFIG);
  node.dataset.plotted = "1";
  node.dataset.traces = String(figure.data.length);
}

// The WebGL charts (parallel coordinates, the scatters) cost the browser most: they are drawn when they
// first come near the screen, and after that whenever their data changes.
const seen = new IntersectionObserver((entries) => {
  for (const entry of entries) {
    if (!entry.isIntersecting) continue;
    const node = entry.target;
    seen.unobserve(node);
    node.dataset.seen = "1";
    if (node.pending) draw(node.id, ...node.pending);
    node.pending = null;
  }
}, { rootMargin: "100px" });

// Watched only once the page's top has been drawn: before, an empty trial table would leave them on screen.
const waiting = new Set();
let watching = false;

function drawWhenSeen(id, figure, emptyText) {
  const node = document.getElementById(id);
  if (!node) return;
  if (node.dataset.seen === "1") {
    draw(id, figure, emptyText);
    return;
  }
  node.pending = [figure, emptyText];
  if (watching) seen.observe(node);
  else waiting.add(node);
}

function watchCharts() {
  watching = true;
  for (const node of waiting) seen.observe(node);
  waiting.clear();
}

function statusBadge(status) {
  return el("span", { class: `status status-${status}`, text: status });
}

function every(step) {
  // poll: run step now, then POLL ms after each run ends; errors show in the banner and polling goes on
  const run = async () => {
    try {
      await step();
      banner("");
    } catch (error) {
      banner(`Could not read the store: ${error.message}. Retrying every ${POLL / 1000} s.`);
    }
    setTimeout(run, POLL);
  };
  run();
}

function markUpdated() {
  // the marks (dashboard:*) are what bench/dashboard_speed.py reads to say where a page's time went
  performance.mark("dashboard:ready");
  body.dataset.ready = "1";
  if (!watching) requestAnimationFrame(watchCharts);
  body.dataset.updates = String(Number(body.dataset.updates || 0) + 1);
}

// --- the campaign list ---------------------------------------------------------------------------------

function indexPage() {
  const selected = new Set();
  const tbody = document.querySelector("#campaigns tbody");
  const compare = document.getElementById("compare");
  const syncCompare = () => {
    compare.disabled = selected.size < 2;
    compare.textContent = selected.size >= 2 ? `compare ${selected.size} selected` : "compare selected";
  };
  compare.addEventListener("click", () => {
    const query = [...selected].map((n) => `c=${encodeURIComponent(n)}`).join("&");
    window.location.href = `/compare?${query}`;
  });
  every(async () => {
    const doc = await getJSON("/api/campaigns");
    const rows = doc.campaigns.map((c) => {
      const box = el("input", { type: "checkbox", checked: selected.has(c.name), title: "compare" });
      box.addEventListener("change", () => {
        if (box.checked) selected.add(c.name); else selected.delete(c.name);
        syncCompare();
      });
      const bar = c.progress === null ? "" : el("progress", { max: 1, value: c.progress });
      return el(
        "tr",
        { "data-name": c.name, "data-status": c.status, "data-generations": c.generations_closed },
        el("td", {}, box),
        el("td", {}, el("a", { href: `/campaign/${encodeURIComponent(c.name)}`, text: c.name })),
        el("td", {}, statusBadge(c.status)),
        el("td", { text: c.task }),
        el("td", { text: c.strategy }),
        el("td", { class: "progress-cell" }, bar, " ", el("span", { class: "muted", text: c.progress_text })),
        el("td", { class: "num best", title: c.fitness_label, text: fmt(c.best_fitness, 6) }),
        el("td", {}, c.parent ? el("a", { href: `/campaign/${encodeURIComponent(c.parent)}`, text: c.parent }) : "–"),
        el("td", {}, ...c.tags.map((t) => el("span", { class: "tag", text: t }))),
        el("td", { class: "muted", title: c.updated_at, text: when(c.updated_at) }),
      );
    });
    tbody.replaceChildren(...rows);
    for (const name of [...selected]) if (!doc.campaigns.some((c) => c.name === name)) selected.delete(name);
    syncCompare();
    document.getElementById("empty").hidden = doc.campaigns.length > 0;
    document.getElementById("count").textContent = `${doc.campaigns.length} campaigns`;
    markUpdated();
  });
}

// --- one campaign --------------------------------------------------------------------------------------

function campaignPage() {
  const name = DATA.name;
  const base = `/api/campaigns/${encodeURIComponent(name)}`;
  const query = { sort: "id", desc: "0", page: 0, size: "25", status: "", generation: "", member: "", fitness_min: "", fitness_max: "" };
  let token = null;
  let thresholds = DATA.thresholds_query || "";
  let lastPage = { pages: 1 };
  let selectedTrial = null;

  function header(live) {
    const c = live.campaign;
    const status = document.getElementById("status");
    status.className = `status status-${c.status}`;
    status.textContent = c.status;
    const bar = document.getElementById("progress");
    if (c.progress === null) bar.removeAttribute("value"); else bar.value = c.progress;
    bar.hidden = c.progress === null;
    document.getElementById("progress-text").textContent = c.progress_text;
    const best = document.getElementById("best");
    best.textContent = fmt(c.best_fitness, 6);
    best.title = c.fitness_label;
  }

  function generationTable(rows) {
    const tbody = document.querySelector("#generations tbody");
    tbody.replaceChildren(...rows.map((g) => el(
      "tr",
      { "data-generation": g.generation, "data-status": g.status },
      el("td", { class: "num", text: g.generation }),
      el("td", { text: g.status }),
      el("td", { class: "num", text: fmt(g.best, 6) }),
      el("td", { class: "num", text: fmt(g.best_so_far, 6) }),
      el("td", { class: "num", text: fmt(g.mean, 6) }),
      el("td", { class: "num", text: fmt(g.std) }),
      el("td", { class: "num", text: fmt(g.repeat_std) }),
      el("td", { class: "num", text: `${g.trials_done}/${g.trials_total}` }),
      el("td", { class: "num", text: g.failures }),
    )));
  }

  function thresholdTable(t) {
    const table = document.getElementById("thresholds");
    if (!table || !t) return;
    const heads = ["configurations", "max", "mean", ...t.above.map((a) => `> ${fmt(a.threshold)}`)];
    table.tHead.replaceChildren(el("tr", {}, ...heads.map((h) => el("th", { class: "num", text: h }))));
    const tested = t.pending ? `${t.tested}+${t.pending}?` : String(t.tested);
    table.tBodies[0].replaceChildren(el(
      "tr", {},
      el("td", { class: "num", text: tested }),
      el("td", { class: "num", text: fmt(t.max, 6) }),
      el("td", { class: "num", text: fmt(t.mean, 6) }),
      ...t.above.map((a) => el("td", { class: "num", text: a.count })),
    ));
    const note = document.getElementById("threshold-note");
    let words = `Configurations (individuals with a fitness) scoring above each threshold; ${t.fitness_label}.`;
    if (t.pending) words += ` ${t.pending} configurations have no fitness yet (counted as ?).`;
    if (!t.above.length) words += " The task declares no default thresholds: give some above.";
    else if (t.from_task) words += " Thresholds: the task's defaults.";
    note.textContent = words;
  }

  async function figures() {
    const suffix = thresholds ? `thresholds=${encodeURIComponent(thresholds)}` : "";
    // quick: without the spread over repeats not computed before (the one read of every trial); when it
    // is missing, the whole document is asked for next and the progress chart drawn again with it
    const doc = await getJSON(`${base}/figures?quick=1&${suffix}`);
    await plotlyReady;
    performance.mark("dashboard:figures-fetched");
    draw("progress-plot", doc.progress, "No generation has closed yet.");
    performance.mark("dashboard:progress-drawn");
    generationTable(doc.generations);
    if (!doc.spread_complete) {
      getJSON(`${base}/figures?${suffix}`).then((whole) => {
        draw("progress-plot", whole.progress, "No generation has closed yet.");
        generationTable(whole.generations);
        body.dataset.spread = "1";
      }).catch((error) => banner(error.message));
    } else {
      body.dataset.spread = "1";
    }
    const s = doc.sample;
    let note = s.sampled
      ? `Drawn: ${s.shown} of the ${s.total} individuals with a fitness (the best 200 and an even sample of ` +
        `the rest); the importance ranks ${s.ranked} of them.`
      : `Drawn: all ${s.total} individuals with a fitness.`;
    if (doc.fixed && doc.fixed.length) note += ` Not drawn: ${doc.fixed.join(", ")} (one value only).`;
    document.getElementById("sample-note").textContent = note;
    drawWhenSeen("parcoords-plot", doc.parcoords, "Needs at least two individuals with a fitness.");
    draw("importance-plot", doc.importance, "Needs at least two individuals with a fitness.");
    performance.mark("dashboard:importance-drawn");
    drawWhenSeen("scatter-plot", doc.scatter, "Needs at least two individuals with a fitness.");
    if (doc.thresholds) thresholdTable(doc.thresholds);
    await heatmap();
  }

  async function heatmap() {
    const form = document.getElementById("heatmap-form");
    if (!form) return;
    const x = form.elements.x.value;
    const y = form.elements.y.value;
    if (x === y) {
      draw("heatmap-plot", null, "Choose two different parameters.");
      return;
    }
    const doc = await getJSON(`${base}/heatmap?x=${encodeURIComponent(x)}&y=${encodeURIComponent(y)}`);
    await plotlyReady;
    draw("heatmap-plot", doc.cells ? doc.figure : null, "No configuration has a fitness yet.");
  }

  function trialHeader(doc) {
    const columns = [
      ["id", "trial", true], ["generation", "gen", false], ["member", "member", false], ["repeat", "rep", true],
      ["status", "status", true], ["fitness", "fitness", true], ["score", "score", true],
      ["sim_seconds", "sim s", true], ["wall_seconds", "wall s", true],
      ...doc.metrics.map((m) => [`metric.${m}`, m, true]),
      ["finished_at", "finished", true],
    ];
    const cells = columns.map(([key, label, sortable]) => {
      const th = el("th", { text: label, "data-sort": sortable ? key : null, title: sortable ? `sort by ${label}` : null });
      if (sortable) th.classList.add("sortable");
      if (key !== "status" && key !== "finished_at") th.classList.add("num");
      if (key === doc.sort) { th.classList.add("sorted"); if (doc.descending) th.classList.add("desc"); }
      if (sortable) th.addEventListener("click", () => {
        if (query.sort === key) query.desc = query.desc === "1" ? "0" : "1";
        else { query.sort = key; query.desc = key === "fitness" || key === "score" || key.startsWith("metric.") ? "1" : "0"; }
        query.page = 0;
        trials().catch(showTrialError);
      });
      return th;
    });
    document.querySelector("#trials thead").replaceChildren(el("tr", {}, ...cells));
    return columns;
  }

  function showTrialError(error) {
    const node = document.getElementById("trial-error");
    node.hidden = false;
    node.textContent = error.message;
  }

  async function trials() {
    const params = new URLSearchParams();
    for (const [key, value] of Object.entries(query)) if (value !== "" && value !== null) params.set(key, value);
    const doc = await getJSON(`${base}/trials?${params}`);
    document.getElementById("trial-error").hidden = true;
    lastPage = doc;
    const columns = trialHeader(doc);
    const rows = doc.rows.map((t) => {
      const tr = el("tr", { "data-trial": t.id, "data-status": t.status });
      if (selectedTrial && selectedTrial.id === t.id) tr.classList.add("selected");
      for (const [key] of columns) {
        let value;
        if (key.startsWith("metric.")) value = t.metrics[key.slice(7)];
        else if (key === "finished_at") value = t.finished_at ? t.finished_at.slice(5, 19).replace("T", " ") : null;
        else value = t[key];
        const numeric = typeof value === "number";
        tr.append(el("td", { class: numeric ? "num" : null, text: key === "status" ? value : fmt(value, 6) }));
      }
      tr.addEventListener("click", () => showTrial(t, tr));
      return tr;
    });
    document.querySelector("#trials tbody").replaceChildren(...rows);
    performance.mark("dashboard:trials-drawn");
    const first = doc.total ? doc.page * doc.size + 1 : 0;
    const last = Math.min(doc.total, (doc.page + 1) * doc.size);
    document.getElementById("page-text").textContent =
      `page ${doc.page + 1} of ${doc.pages} · trials ${first}–${last} of ${doc.total}`;
  }

  function showTrial(t, tr) {
    selectedTrial = t;
    for (const row of document.querySelectorAll("#trials tbody tr.selected")) row.classList.remove("selected");
    tr.classList.add("selected");
    const detail = document.getElementById("trial-detail");
    detail.hidden = false;
    document.getElementById("trial-title").textContent =
      `Trial ${t.id}: generation ${t.generation}, member ${t.member}, repeat ${t.repeat}, seed ${t.seed}`;
    const values = [
      ["status", t.status], ["fitness", t.fitness], ["score", t.score], ["success", t.success],
      ["attempt", t.attempt], ["simulated s", t.sim_seconds], ["wall s", t.wall_seconds],
      ...Object.entries(t.params).map(([k, v]) => [`param ${k}`, v]),
      ...Object.entries(t.metrics).map(([k, v]) => [`metric ${k}`, v]),
    ];
    if (t.error) values.push(["error", t.error]);
    document.querySelector("#trial-values tbody").replaceChildren(
      ...values.map(([k, v]) => el("tr", {}, el("th", { text: k }), el("td", { text: fmt(v, 8) }))),
    );
    const button = document.getElementById("replay-button");
    if (button) {
      button.disabled = !t.replay;
      button.dataset.trial = t.id;
      document.getElementById("replay-status").textContent = t.replay ? "" : "This trial has no outcome to replay yet.";
    }
  }

  async function replay(trialId) {
    const status = document.getElementById("replay-status");
    const figure = document.getElementById("replay-figure");
    const img = document.getElementById("replay");
    status.textContent = `Rendering the replay of trial ${trialId} (about the trial's simulated time)…`;
    document.getElementById("replay-verdict").textContent = "";
    try {
      // the header says the request comes from this page (the server renders replays for no other)
      const doc = await getJSON(`${base}/replay/${trialId}`, { "X-Dashboard": "1" });
      img.dataset.loaded = "";
      img.onload = () => { img.dataset.loaded = "1"; };
      img.onerror = () => { status.textContent = "The GIF did not load."; };
      img.src = doc.url;
      img.alt = `replay of trial ${doc.trial}`;
      figure.hidden = false;
      document.getElementById("replay-caption").textContent =
        `trial ${doc.trial} (${doc.where}), ${doc.frames} frames${doc.cached ? ", from the cache" : ""}`;
      const verdict = document.getElementById("replay-verdict");
      verdict.textContent = doc.message;
      verdict.className = doc.verdict === "exact" ? "muted" : "error-text";
      status.textContent = "";
    } catch (error) {
      status.textContent = `No replay: ${error.message}`;
    }
  }

  const filter = document.getElementById("trial-filter");
  filter.addEventListener("submit", (event) => {
    event.preventDefault();
    for (const key of ["status", "generation", "member", "fitness_min", "fitness_max", "size"]) {
      query[key] = filter.elements[key].value.trim();
    }
    query.page = 0;
    trials().catch(showTrialError);
  });
  for (const button of document.querySelectorAll(".pager button")) {
    button.addEventListener("click", () => {
      const go = button.dataset.go;
      const pages = lastPage.pages || 1;
      if (go === "first") query.page = 0;
      else if (go === "prev") query.page = Math.max(0, query.page - 1);
      else if (go === "next") query.page = Math.min(pages - 1, query.page + 1);
      else query.page = pages - 1;
      trials().catch(showTrialError);
    });
  }
  const replayButton = document.getElementById("replay-button");
  if (replayButton) replayButton.addEventListener("click", () => replay(Number(replayButton.dataset.trial)));
  const heatForm = document.getElementById("heatmap-form");
  if (heatForm) heatForm.addEventListener("change", () => heatmap().catch((e) => banner(e.message)));
  const thresholdForm = document.getElementById("threshold-form");
  if (thresholdForm) thresholdForm.addEventListener("submit", (event) => {
    event.preventDefault();
    thresholds = thresholdForm.elements.thresholds.value.trim();
    figures().catch((e) => banner(e.message));
  });

  every(async () => {
    const live = await getJSON(`${base}/live`);
    header(live);
    if (live.token !== token) {
      await Promise.all([figures(), trials().catch(showTrialError)]);
      token = live.token;
      markUpdated();
    }
  });
}

// --- comparing campaigns -------------------------------------------------------------------------------

function comparePage() {
  const names = DATA.names;
  const query = names.map((n) => `c=${encodeURIComponent(n)}`).join("&");
  const only = document.getElementById("only-differences");
  let last = null;

  function table(id, rows) {
    const node = document.getElementById(id);
    node.tHead.replaceChildren(el("tr", {}, el("th", {}), el("th", { text: id === "summary" ? "" : "setting" }),
      ...last.campaigns.map((n) => el("th", {}, el("a", { href: `/campaign/${encodeURIComponent(n)}`, text: n })))));
    node.tBodies[0].replaceChildren(...rows.filter((r) => !only.checked || r.differs).map((r) => el(
      "tr", { class: r.differs ? "differs" : null, "data-key": r.key },
      el("td", { class: "mark", text: r.differs ? "≠" : "" }),
      el("th", { text: r.key }),
      ...r.values.map((v) => el("td", { text: v })),
    )));
  }

  function render() {
    table("summary", last.summary);
    table("settings", last.settings);
  }

  only.addEventListener("change", () => last && render());
  every(async () => {
    last = await getJSON(`/api/compare?${query}`);
    await plotlyReady;
    draw("compare-plot", last.figure, "No generation has closed yet.");
    render();
    markUpdated();
  });
}

if (DATA.page === "index") indexPage();
else if (DATA.page === "campaign") campaignPage();
else if (DATA.page === "compare") comparePage();
else body.dataset.ready = "1";
