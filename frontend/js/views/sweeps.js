/**
 * Sweep and Robustness panels.
 *
 * Sweep: the Lab's current session (the base), two axes chosen from the numbers of the body
 * (η, W_P[i], W_I[i], W_D[i]) with lin/log ranges, run on the server's cluster
 * (`POST /api/sweeps`); the heat map of a chosen metric fills in as points arrive over the
 * stream, the points whose session diverged drawn as their own hatched layer; clicking a cell
 * opens that point in the Lab (fills the form and starts it).
 *
 * Robustness: the finished session's learned gains and its baseline controller, held fixed,
 * on perturbed copies of its plant (`POST /api/robustness`): a table per controller and box
 * plots of the chosen metric.
 *
 * The figure builders and path helpers are pure, in ../gridfigures.js.
 */

import { api, openGridStream } from "../api.js";
import { $, h, fmt, replace, coalesce } from "../dom.js";
import { readNumber, clearErrors, showLocalErrors } from "../fields.js";
import { show } from "../plots.js";
import {
  sweepPaths, getPath, setPath, sweepMetrics, heatmapFigure, robustMetrics, boxFigure, isNumber as num,
} from "../gridfigures.js";
import { store } from "../store.js";
import { TERMINAL } from "../status.js";
import { readSessionBody, fillLearning } from "./learning.js";
import { startLearning } from "./session.js";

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
  sweep = null;
  setSweepIdle("");
  drawSweep();
}

function currentMetric() {
  const key = $("[data-sweep-metric]").value;
  return metrics.find((m) => m.key === key) || metrics[0];
}

function drawSweep() {
  const el = plotEl();
  const metric = currentMetric();
  show(el, (t) => heatmapFigure(sweep, metric, t));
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
  if (el.on && !el.dataset.sweepClick) {
    el.dataset.sweepClick = "1";
    el.on("plotly_click", (ev) => {
      const pt = ev && ev.points && ev.points[0];
      if (pt && sweep) openPoint(Math.round(pt.x), Math.round(pt.y));
    });
  }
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
  const doc = await api.grid("sweeps", created.id);
  const label = (path) => (paths.find((p) => p.path === path) || { label: path }).label;
  sweep = {
    id: created.id, base, total: doc.n_points, rows: new Map(),
    axes: doc.axes.map((a, k) => ({ path: axes[k].path, label: label(axes[k].path), values: a.values })),
  };
  for (const r of doc.rows || []) sweep.rows.set(r.index, r);
  $("[data-sweep-cancel]").disabled = false;
  for (const fmtName of ["csv", "parquet"]) {
    const a = $(`[data-sweep-export="${fmtName}"]`);
    a.href = api.gridExportUrl("sweeps", created.id, fmtName);
    a.hidden = true;
  }
  progress();
  drawSweep();
  const mine = sweep;
  mine.stream = openGridStream("sweeps", created.id, {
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
  const mine = { id: created.id, doc: { status: "running", rows: [] }, total: created.n_units };
  robust = mine;
  $("[data-robust-cancel]").disabled = false;
  $("[data-robust-status]").textContent = `0 / ${mine.total} samples`;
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
  mine.stream = openGridStream("robustness", created.id, {
    onPoint: (row) => {
      if (robust !== mine) return;
      seen.add(row.sample);
      $("[data-robust-status]").textContent = `${seen.size} / ${mine.total} samples`;
      throttled();
    },
    onEnd: async (frame) => {
      if (robust !== mine) return;
      await refresh();
      $("[data-robust-cancel]").disabled = true;
      $("[data-robust-status]").textContent = `${frame.status}: ${frame.done} / ${frame.n_units} samples${frame.reason ? ` — ${frame.reason}` : ""}`;
      $("[data-robust-form]").dataset.robustDone = frame.status;
      offerRobust(store.get("session"));
    },
  });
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
