/**
 * Sweep and Robustness panels.
 *
 * Sweep: the Lab's current session (the base), two axes chosen from the numbers of the body
 * (η, W_P[i], W_I[i], W_D[i]) with lin/log ranges, run on the server's cluster
 * (`POST /api/sweeps`); the heat map of a chosen metric fills in as points arrive over the
 * stream, the points whose session diverged drawn as their own hatched layer; clicking a cell
 * opens that point in the Lab (fills the form and starts it). The cells are mirrored as an ARIA
 * grid for the keyboard (Tab to it, arrows, Enter or Space opens the point as a click does).
 *
 * Robustness: the finished session's learned gains and its baseline controller, held fixed,
 * on perturbed copies of its plant (`POST /api/robustness`): a table per controller and box
 * plots of the chosen metric.
 *
 * The last sweep and study are remembered (their ids, in localStorage): a reload shows them
 * again from the server's documents, and follows them if they are still running.
 *
 * The figure builders and path helpers are pure, in ../gridfigures.js.
 */

import { api, openGridStream } from "../api.js";
import { $, h, fmt, replace, coalesce } from "../dom.js";
import { readNumber, clearErrors, showLocalErrors } from "../fields.js";
import { show } from "../plots.js";
import {
  sweepPaths, getPath, setPath, sweepMetrics, heatmapFigure, robustMetrics, boxFigure, isNumber as num,
  cellLabel, moveCell, specKey,
} from "../gridfigures.js";
import { store } from "../store.js";
import { TERMINAL } from "../status.js";
import { readSessionBody, fillLearning } from "./learning.js";
import { startLearning } from "./session.js";

/* ------------------------------------------------------------------ remembered jobs */

/** localStorage keys of the last sweep and study: `{id, plant}` (plant: the spec's key). */
const LAST_JOB = { sweeps: "pidlab.lastSweep", robustness: "pidlab.lastRobustness" };
const ACTIVE = new Set(["queued", "running"]);
/** Until `restoreGrids()`: the boot's plant loads clear the panels but keep the memory. */
let booting = true;

function rememberJob(kind, id) {
  try {
    if (id) localStorage.setItem(LAST_JOB[kind], JSON.stringify({ id, plant: specKey(store.get("plantSpec")) }));
    else localStorage.removeItem(LAST_JOB[kind]);
  } catch {
    /* storage blocked: a reload starts empty */
  }
}

function rememberedJob(kind) {
  try {
    const job = JSON.parse(localStorage.getItem(LAST_JOB[kind]) || "null");
    return job && typeof job.id === "string" ? job : null;
  } catch {
    return null;
  }
}

/**
 * After a reload: show the last sweep and study again (call once the Lab's plant is settled).
 * One made on another plant, or that the server no longer has (deleted, another server), is
 * forgotten quietly; any other failure leaves the panel empty and the memory as it was.
 */
export async function restoreGrids() {
  const jobs = { sweeps: rememberedJob("sweeps"), robustness: rememberedJob("robustness") };
  booting = false;
  const here = specKey(store.get("plantSpec"));
  await Promise.all(Object.entries(jobs).map(async ([kind, job]) => {
    if (!job) return;
    if (job.plant !== here) {
      rememberJob(kind, null);
      return;
    }
    let doc;
    try {
      doc = await api.grid(kind, job.id);
    } catch (err) {
      if (err.status === 404 || err.status === 403) rememberJob(kind, null);
      return;
    }
    if (specKey(store.get("plantSpec")) !== here) return; // the plant changed meanwhile
    if (kind === "sweeps") {
      if (sweep || !Array.isArray(doc.axes) || doc.axes.length !== 2) return;
      showSweep(doc);
    } else if (!robust) {
      showRobust({ id: doc.id, doc, total: doc.n_units });
    }
  }));
  document.documentElement.dataset.gridsRestored = "true";
}

/* ------------------------------------------------------------------ sweep: state and form */

let plantDoc = null;
let paths = [];
let metrics = [];
let sweep = null; // {id, axes, base, rows: Map, total, stream}
const plotEl = () => $('[data-plot="sweep"]');

function axisFieldset(k) {
  const fs = $(`[data-sweep-axis="${k}"]`);
  const legend = fs.querySelector("legend");
  const id = (name) => `sw-${k}-${name}`;
  const select = h("select", { id: id("path"), dataset: { sweepPath: String(k) } },
    paths.map((p) => h("option", { value: p.path }, p.label)));
  const scale = h("select", { id: id("scale"), dataset: { sweepScale: String(k) } },
    h("option", { value: "log" }, "log"), h("option", { value: "lin" }, "lin"));
  const field = (name, label, el) => h("div", { class: "field" }, h("label", { attrs: { for: el.id } }, label), el);
  const input = (name) => h("input", { id: id(name), type: "text", inputmode: "decimal", autocomplete: "off", dataset: { sweepField: `${k}.${name}`, loc: `axes.${k}` } });
  const lo = input("lo");
  const hi = input("hi");
  const n = input("n");
  n.inputMode = "numeric";
  fs.replaceChildren(legend,
    field("path", "Setting", select),
    h("div", { class: "field-row" }, field("scale", "Spacing", scale), field("n", "Points", n)),
    h("div", { class: "field-row" }, field("lo", "From", lo), field("hi", "To", hi)));
  select.addEventListener("change", () => prefill(k));
  return { select, scale, lo, hi, n };
}

const axisEls = [];

/** Range defaults around the Lab's current value of the chosen setting. */
function prefill(k) {
  const els = axisEls[k];
  const meta = paths.find((p) => p.path === els.select.value);
  const errors = [];
  const base = readSessionBody(errors);
  const v = Number(getPath(base, els.select.value));
  if (Number.isFinite(v) && v > 0) {
    els.scale.value = "log";
    els.lo.value = fmt(v / 10, 3);
    els.hi.value = fmt(v * (meta.path === "eta" ? 3 : 10), 3);
  } else {
    els.scale.value = "lin";
    els.lo.value = "0";
    els.hi.value = "1";
  }
  if (!els.n.value) els.n.value = "5";
}

function buildSweepForm(doc) {
  plantDoc = doc;
  paths = sweepPaths(doc);
  metrics = sweepMetrics(doc);
  axisEls.length = 0;
  axisEls.push(axisFieldset(0), axisFieldset(1));
  // Default axes: η across, the last output's W_P up (the paper's heave/pitch trade-off).
  axisEls[1].select.value = paths.find((p) => p.path === `weights.W_P.${doc.outputs.length - 1}`)?.path || paths[1].path;
  prefill(0);
  prefill(1);
  const m = $("[data-sweep-metric]");
  replace(m, metrics.map((x) => h("option", { value: x.key }, x.label)));
  if (sweep && sweep.stream) sweep.stream.close();
  if (sweep && !booting) rememberJob("sweeps", null); // another plant: the sweep leaves the screen
  sweep = null;
  setSweepIdle("");
  buildGrid();
  drawSweep();
}

function currentMetric() {
  const key = $("[data-sweep-metric]").value;
  return metrics.find((m) => m.key === key) || metrics[0];
}

function drawSweep() {
  const el = plotEl();
  const metric = currentMetric();
  drawHeatmap(metric);
  labelGrid(metric);
  const summary = $('[data-summary="sweep"]');
  if (!sweep) {
    summary.textContent = "";
    return;
  }
  const rows = [...sweep.rows.values()];
  const diverged = rows.filter((r) => r.status === "diverged").length;
  const ok = rows.filter((r) => r.status !== "diverged" && num(metric.value(r)));
  const best = ok.reduce((a, r) => (a === null || metric.value(r) < metric.value(a) ? r : a), null);
  summary.textContent = `${rows.length} of ${sweep.total} points; ${diverged} diverged.` +
    (best ? ` Lowest ${metric.label}: ${fmt(metric.value(best))} at ${sweep.axes.map((a, k) => `${a.label} = ${fmt(best.coords[k])}`).join(", ")}.` : "");
  hookClick(el);
}

/** The heat map, the keyboard grid's cell outlined while the grid has focus. */
function drawHeatmap(metric = currentMetric()) {
  const el = plotEl();
  show(el, (t) => {
    // Plotly sets up the element's events as it draws (also when it arrives late, or after a
    // purge dropped them): hook the click once that is done.
    queueMicrotask(() => hookClick(el));
    return heatmapFigure(sweep, metric, t, gridFocused ? cursor : null);
  });
}

function onCellClick(ev) {
  const pt = ev && ev.points && ev.points[0];
  if (!pt || !sweep) return;
  const ix = Math.round(pt.x);
  const iy = Math.round(pt.y);
  moveCursor({ ix, iy }, false);
  openPoint(ix, iy);
}

function hookClick(el) {
  if (!el.on || !el.removeListener) return;
  el.removeListener("plotly_click", onCellClick);
  el.on("plotly_click", onCellClick);
}

const redraw = coalesce(drawSweep, 250);

function setSweepIdle(text) {
  $("[data-sweep-run]").disabled = false;
  $("[data-sweep-cancel]").disabled = true;
  $("[data-sweep-status]").textContent = text;
}

function progress() {
  const bar = $("[data-sweep-progress]");
  bar.hidden = !sweep;
  if (!sweep) return;
  bar.max = sweep.total;
  bar.value = sweep.rows.size;
  $("[data-sweep-status]").textContent = `${sweep.rows.size} / ${sweep.total} points`;
}

function readAxis(k, errors) {
  const els = axisEls[k];
  const lo = readNumber(els.lo, errors, { required: true });
  const hi = readNumber(els.hi, errors, { required: true });
  const n = readNumber(els.n, errors, { required: true, integer: true });
  if (lo === undefined || hi === undefined || n === undefined) return null;
  return { path: els.select.value, [els.scale.value === "log" ? "logspace" : "linspace"]: [lo, hi, n] };
}

async function runSweep() {
  const form = $("[data-sweep-form]");
  clearErrors(form);
  const err = $('[data-action-error="sweep"]');
  err.textContent = "";
  const errors = [];
  const base = readSessionBody(errors);
  const axes = [readAxis(0, errors), readAxis(1, errors)];
  if (errors.length) {
    showLocalErrors(errors);
    return;
  }
  if (axes[0].path === axes[1].path) {
    err.textContent = "Choose two different settings.";
    return;
  }
  if (sweep && sweep.stream) sweep.stream.close();
  $("[data-sweep-run]").disabled = true;
  let created;
  try {
    created = await api.createGrid("sweeps", { base, axes });
  } catch (e) {
    const where = e.fieldErrors && e.fieldErrors.length ? e.fieldErrors.map((f) => `${f.loc.join(".")}: ${f.msg}`).join(" ") : e.message;
    err.textContent = where;
    setSweepIdle("");
    return;
  }
  rememberJob("sweeps", created.id);
  try {
    showSweep(await api.grid("sweeps", created.id));
  } catch (e) {
    err.textContent = e.message;
    setSweepIdle("");
  }
}

/** Put a sweep document on screen (a new one, or the last one after a reload); follow it while it runs. */
function showSweep(doc) {
  if (sweep && sweep.stream) sweep.stream.close();
  const label = (path) => (paths.find((p) => p.path === path) || { label: path }).label;
  sweep = {
    id: doc.id, base: doc.request.base, total: doc.n_points, rows: new Map(),
    axes: doc.axes.map((a) => ({ path: a.path, label: label(a.path), values: a.values })),
  };
  for (const r of doc.rows || []) sweep.rows.set(r.index, r);
  for (const fmtName of ["csv", "parquet"]) {
    const a = $(`[data-sweep-export="${fmtName}"]`);
    a.href = api.gridExportUrl("sweeps", doc.id, fmtName);
    a.hidden = true;
  }
  buildGrid();
  const mine = sweep;
  if (!ACTIVE.has(doc.status)) {
    finishSweep(mine, doc.status, doc.reason);
    return;
  }
  $("[data-sweep-run]").disabled = true;
  $("[data-sweep-cancel]").disabled = false;
  delete $("[data-sweep-form]").dataset.sweepDone;
  progress();
  drawSweep();
  mine.stream = openGridStream("sweeps", doc.id, {
    onPoint: (row) => {
      if (sweep !== mine) return;
      mine.rows.set(row.index, row);
      progress();
      redraw();
    },
    onEnd: (frame) => {
      if (sweep !== mine) return;
      finishSweep(mine, frame.status, frame.reason);
    },
    onClose: ({ ended }) => {
      if (sweep !== mine || ended) return;
      // The stream dropped: read what the server has.
      api.grid("sweeps", mine.id).then((d) => {
        for (const r of d.rows || []) mine.rows.set(r.index, r);
        finishSweep(mine, d.status, d.reason);
      }).catch(() => finishSweep(mine, "unknown", "the stream closed"));
    },
  });
}

function finishSweep(s, status, reason) {
  progress();
  drawSweep();
  setSweepIdle(`${status}: ${s.rows.size} / ${s.total} points${reason ? ` — ${reason}` : ""}`);
  $("[data-sweep-form]").dataset.sweepDone = status;
  for (const a of document.querySelectorAll("[data-sweep-export]")) a.hidden = false;
}

async function cancelSweep() {
  if (!sweep) return;
  $("[data-sweep-cancel]").disabled = true;
  try {
    await api.stopGrid("sweeps", sweep.id);
  } catch (e) {
    $('[data-action-error="sweep"]').textContent = e.message;
  }
}

/** Open grid point (ix, iy) in the Lab: its settings in the form, then start it. */
async function openPoint(ix, iy) {
  if (!sweep) return;
  const [ax, ay] = sweep.axes;
  if (!(ix >= 0 && ix < ax.values.length && iy >= 0 && iy < ay.values.length)) return;
  let body = setPath(sweep.base, ax.path, ax.values[ix]);
  body = setPath(body, ay.path, ay.values[iy]);
  fillLearning(body);
  $("[data-sweep-status]").textContent = `Opened ${ax.label} = ${fmt(ax.values[ix])}, ${ay.label} = ${fmt(ay.values[iy])} in the Lab.`;
  $("#h-learning").scrollIntoView({ block: "nearest" });
  await startLearning();
}

/* ------------------------------------------------------------------ sweep: keyboard grid */

// The heat map's cells mirrored as an ARIA grid: a table for screen readers (visually hidden;
// the heat map is its picture) whose one cell in the Tab order is the cursor (a roving
// tabindex). The arrows move it as the cells are drawn (up is the y axis upwards), Enter or
// Space opens that point exactly as a click on the cell does. While the grid has focus the
// heat map outlines the cursor's cell and the line under the figure names it.
const gridEl = () => $("[data-sweep-grid]");
let cursor = { ix: 0, iy: 0 };
let gridFocused = false;

const cellAt = ({ ix, iy }) => gridEl().querySelector(`td[data-ix="${ix}"][data-iy="${iy}"]`);

/** A row per y value, top row the highest (as drawn), a cell per x value. */
function buildGrid() {
  const host = gridEl();
  gridFocused = false;
  if (!sweep) {
    replace(host);
    host.hidden = true;
    cursorLine();
    return;
  }
  const [ax, ay] = sweep.axes;
  cursor = { ix: 0, iy: ay.values.length - 1 };
  const rows = [];
  for (let iy = ay.values.length - 1; iy >= 0; iy--) {
    rows.push(h("tr", {},
      h("th", { attrs: { scope: "row" } }, `${ay.label} = ${fmt(ay.values[iy])}`),
      ax.values.map((_, ix) => h("td", { tabIndex: -1, attrs: { role: "gridcell" }, dataset: { ix: String(ix), iy: String(iy) } }))));
  }
  replace(host, h("table", { attrs: { role: "grid", "aria-label": "Sweep points", "aria-describedby": "sw-grid-hint" } },
    h("thead", {}, h("tr", {}, h("td", {}), ax.values.map((v) => h("th", { attrs: { scope: "col" } }, `${ax.label} = ${fmt(v)}`)))),
    h("tbody", {}, rows)));
  host.hidden = false;
}

/** Each cell's name (its coordinates and what it holds under the current metric); the cursor tabbable. */
function labelGrid(metric = currentMetric()) {
  if (!sweep) return;
  for (const td of gridEl().querySelectorAll("td[data-ix]")) {
    const ix = Number(td.dataset.ix);
    const iy = Number(td.dataset.iy);
    // The cell's text is its accessible name (a screen reader says it as the cell gets focus);
    // no aria-label, so that a field's label ("η (learning rate)") names only the field.
    const label = cellLabel(sweep, metric, ix, iy);
    if (td.textContent !== label) td.textContent = label;
    td.tabIndex = ix === cursor.ix && iy === cursor.iy ? 0 : -1;
  }
  cursorLine();
}

function cursorLine() {
  const line = $("[data-sweep-cursor]");
  line.textContent = gridFocused && sweep
    ? `${cellLabel(sweep, currentMetric(), cursor.ix, cursor.iy)}. Enter opens it in the Lab.` : "";
}

function moveCursor(next, focus) {
  const cell = sweep && cellAt(next);
  if (!cell) return;
  const old = cellAt(cursor);
  if (old) old.tabIndex = -1;
  cursor = { ix: next.ix, iy: next.iy };
  cell.tabIndex = 0;
  if (focus) cell.focus();
  drawHeatmap();
  cursorLine();
}

function onGridKey(ev) {
  const td = ev.target.closest("td[data-ix]");
  if (!td || !sweep) return;
  const at = { ix: Number(td.dataset.ix), iy: Number(td.dataset.iy) };
  if (ev.key === "Enter" || ev.key === " ") {
    ev.preventDefault();
    if (!ev.repeat) openPoint(at.ix, at.iy);
    return;
  }
  const [ax, ay] = sweep.axes;
  const next = moveCell(at, ev.key, ax.values.length, ay.values.length, ev.ctrlKey || ev.metaKey);
  if (!next) return;
  ev.preventDefault();
  moveCursor(next, true);
}

function initGrid() {
  const host = gridEl();
  host.addEventListener("keydown", onGridKey);
  host.addEventListener("focusin", (ev) => {
    const td = ev.target.closest("td[data-ix]");
    if (!td) return;
    const at = { ix: Number(td.dataset.ix), iy: Number(td.dataset.iy) };
    const was = gridFocused;
    gridFocused = true;
    // A key's move has already drawn its cell; Tab (or a click) into the grid draws here.
    if (!was || at.ix !== cursor.ix || at.iy !== cursor.iy) moveCursor(at, false);
  });
  host.addEventListener("focusout", (ev) => {
    if (ev.relatedTarget && host.contains(ev.relatedTarget)) return;
    gridFocused = false;
    drawHeatmap();
    cursorLine();
  });
}

/* ------------------------------------------------------------------ robustness */

let robust = null; // {id, doc, stream}
let robustPlant = null;
const robustFields = {};

function buildRobustForm(doc) {
  robustPlant = doc;
  const host = $("[data-robust-fields]");
  const input = (key, label, value, loc) => {
    const el = h("input", { id: `rb-${key}`, type: "text", inputmode: "decimal", autocomplete: "off", value: String(value), dataset: { loc } });
    robustFields[key] = el;
    return h("div", { class: "field" }, h("label", { attrs: { for: el.id } }, label), el);
  };
  for (const k of Object.keys(robustFields)) delete robustFields[k];
  const parts = [];
  if (doc.linear) {
    parts.push(input("A", "σ of A (relative)", 0.1, "uncertainty.A"), input("B", "σ of B (relative)", 0.1, "uncertainty.B"),
      input("delay", "± delay (samples)", 0, "uncertainty.delay"));
  }
  for (const name of Object.keys(doc.uncertain_parameters || {})) {
    parts.push(input(`param-${name}`, `σ of ${name} (relative)`, 0.05, `uncertainty.params.${name}`));
  }
  parts.push(input("samples", "Samples", 100, "samples"));
  replace(host, parts);
  if (robust && robust.stream) robust.stream.close();
  if (robust && !booting) rememberJob("robustness", null); // another plant: the study leaves the screen
  robust = null;
  drawRobust();
  offerRobust(store.get("session"));
}

/** Enable the one-click study when the Lab shows a finished session with learned gains. */
function offerRobust(doc) {
  const ok = !!(doc && TERMINAL.has(doc.status) && doc.gains && doc.comparison && doc.comparison.baseline_controller);
  const running = robust && robust.doc && ["queued", "running"].includes(robust.doc.status);
  $("[data-robust-run]").disabled = !ok || running;
  if (!running) $("[data-robust-status]").textContent = ok ? `Session ${doc.id.slice(0, 8)}: its learned gains against its baseline.` : "Finish a session first.";
}

function robustBody(doc, errors) {
  const unc = {};
  const number = (key, opts) => (robustFields[key] ? readNumber(robustFields[key], errors, opts) : undefined);
  const a = number("A");
  const b = number("B");
  const d = number("delay", { integer: true });
  if (a) unc.A = a;
  if (b) unc.B = b;
  if (d) unc.delay = d;
  const params = {};
  for (const name of Object.keys(robustPlant.uncertain_parameters || {})) {
    const v = number(`param-${name}`);
    if (v !== undefined) params[name] = v;
  }
  if (Object.keys(params).length) unc.params = params;
  const samples = number("samples", { required: true, integer: true });
  const req = doc.request || {};
  const baseline = doc.comparison.baseline_controller;
  return {
    plant: doc.plant || req.plant,
    controllers: [
      { name: "learned PID", type: "pid", Kp: doc.gains.Kp, Ki: doc.gains.Ki, Kd: doc.gains.Kd },
      { name: `baseline (${baseline.type})`, ...baseline },
    ],
    scenarios: [req.scenario || null],
    uncertainty: unc,
    samples,
  };
}

async function runRobust() {
  const doc = store.get("session");
  const err = $('[data-action-error="robust"]');
  err.textContent = "";
  clearErrors($("[data-robust-form]"));
  if (!doc) return;
  const errors = [];
  const body = robustBody(doc, errors);
  if (errors.length) {
    showLocalErrors(errors);
    return;
  }
  if (robust && robust.stream) robust.stream.close();
  $("[data-robust-run]").disabled = true;
  let created;
  try {
    created = await api.createGrid("robustness", body);
  } catch (e) {
    err.textContent = e.fieldErrors && e.fieldErrors.length ? e.fieldErrors.map((f) => `${f.loc.join(".")}: ${f.msg}`).join(" ") : e.message;
    offerRobust(doc);
    return;
  }
  rememberJob("robustness", created.id);
  showRobust({ id: created.id, doc: { status: "running", rows: [] }, total: created.n_units });
}

/**
 * Put a study on screen (`mine`: `{id, doc, total}`; a new one, or the last one after a
 * reload) and follow it over its stream while it runs.
 */
function showRobust(mine) {
  if (robust && robust.stream) robust.stream.close();
  robust = mine;
  const form = $("[data-robust-form]");
  if (!ACTIVE.has(mine.doc.status)) {
    drawRobust();
    finishRobust(mine.doc.status, mine.doc.done_units ?? mine.doc.rows.length, mine.total, mine.doc.reason);
    return;
  }
  delete form.dataset.robustDone;
  $("[data-robust-run]").disabled = true;
  $("[data-robust-cancel]").disabled = false;
  drawRobust();
  const refresh = async () => {
    try {
      const d = await api.grid("robustness", mine.id);
      if (robust !== mine) return;
      mine.doc = d;
      drawRobust();
    } catch {
      /* the next frame or the end refreshes */
    }
  };
  const throttled = coalesce(refresh, 1000);
  const seen = new Set();
  const count = () => {
    $("[data-robust-status]").textContent = `${seen.size} / ${mine.total} samples`;
  };
  for (const row of mine.doc.rows || []) seen.add(row.sample);
  count();
  mine.stream = openGridStream("robustness", mine.id, {
    onPoint: (row) => {
      if (robust !== mine) return;
      seen.add(row.sample);
      count();
      throttled();
    },
    onEnd: async (frame) => {
      if (robust !== mine) return;
      await refresh();
      finishRobust(frame.status, frame.done, frame.n_units, frame.reason);
    },
  });
}

function finishRobust(status, done, total, reason) {
  $("[data-robust-cancel]").disabled = true;
  $("[data-robust-status]").textContent = `${status}: ${done} / ${total} samples${reason ? ` — ${reason}` : ""}`;
  $("[data-robust-form]").dataset.robustDone = status;
  offerRobust(store.get("session"));
}

function pct(v) {
  return v === null || v === undefined ? "—" : `${fmt(100 * v, 3)} %`;
}

function spread(s) {
  if (!s || s.p50 === null || s.p50 === undefined) return "—";
  return `${fmt(s.p50, 3)} [${fmt(s.p5, 3)}, ${fmt(s.p95, 3)}]`;
}

function drawRobust() {
  const doc = robust && robust.doc;
  const table = $("[data-robust-table]");
  const select = $("[data-robust-metric]");
  if (!doc || !doc.summary) {
    replace(table);
    show($('[data-plot="robust"]'), () => ({ empty: "No robustness study yet." }));
    $('[data-summary="robust"]').textContent = "";
    return;
  }
  const ms = robustMetrics(doc);
  if (select.options.length !== ms.length) {
    const was = select.value;
    replace(select, ms.map((m) => h("option", { value: m.key }, m.label)));
    if (ms.some((m) => m.key === was)) select.value = was;
  }
  const metric = ms.find((m) => m.key === select.value) || ms[0];
  const head = ["Controller", "Samples", "Stable", "ρ median [p5, p95]", "Disk margin in", "Disk margin out",
    ...doc.outputs.map((o) => `IAE ${o}`), ...doc.inputs.map((u) => `max |u| ${u}`)];
  replace(table, h("table", { class: "metrics robust-table" },
    h("caption", { class: "sr-only" }, "Robustness per controller: median and 5–95 % range"),
    h("thead", {}, h("tr", {}, head.map((t) => h("th", { attrs: { scope: "col" } }, t)))),
    h("tbody", {}, doc.summary.map((s) => h("tr", { dataset: { controller: s.controller } },
      h("th", { attrs: { scope: "row" } }, s.controller),
      h("td", { class: "num" }, String(s.samples)),
      h("td", { class: "num", dataset: { fractionStable: String(s.fraction_stable ?? "") } }, pct(s.fraction_stable)),
      h("td", { class: "num" }, spread(s.spectral_radius)),
      h("td", { class: "num", dataset: { diskMedian: String(s.disk_margin_input?.p50 ?? "") } }, spread(s.disk_margin_input)),
      h("td", { class: "num" }, spread(s.disk_margin_output)),
      doc.outputs.map((o) => h("td", { class: "num" }, spread(s.iae[o]))),
      doc.inputs.map((u) => h("td", { class: "num" }, spread(s.max_abs_u[u]))),
    )))));
  show($('[data-plot="robust"]'), (t) => boxFigure(doc, metric, t));
  $('[data-summary="robust"]').textContent = `${metric.label} per controller over ${doc.summary[0]?.samples ?? 0} samples.`;
}

async function cancelRobust() {
  if (!robust) return;
  $("[data-robust-cancel]").disabled = true;
  try {
    await api.stopGrid("robustness", robust.id);
  } catch (e) {
    $('[data-action-error="robust"]').textContent = e.message;
  }
}

/* ------------------------------------------------------------------ wiring */

export function initSweeps() {
  $("[data-sweep-form]").addEventListener("submit", (ev) => {
    ev.preventDefault();
    runSweep();
  });
  $("[data-sweep-cancel]").addEventListener("click", cancelSweep);
  $("[data-sweep-metric]").addEventListener("change", drawSweep);
  initGrid();
  $("[data-robust-form]").addEventListener("submit", (ev) => {
    ev.preventDefault();
    runRobust();
  });
  $("[data-robust-cancel]").addEventListener("click", cancelRobust);
  $("[data-robust-metric]").addEventListener("change", drawRobust);
  store.on("plant", (doc) => {
    if (doc === plantDoc) return;
    buildSweepForm(doc);
    buildRobustForm(doc);
  });
  store.on("session", offerRobust);
}

/** For browser tests: the sweep on screen (no behaviour depends on it). */
export const sweepState = () => (sweep ? { id: sweep.id, total: sweep.total, done: sweep.rows.size, axes: sweep.axes } : null);
