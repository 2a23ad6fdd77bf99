/**
 * Plotly wrappers: figure builders (cost, channels, gains, probe), clean log ticks, PNG export
 * figures, and a registry that re-themes and purges. The builders are pure (no DOM, no Plotly):
 * `build(theme) -> {data, layout}` or `{empty}`.
 */

import { channelLabel, fmt, powerOfTen } from "./format.js";

const P = () => window.Plotly;

/** The time axis's unit, the plant's (set when a plant is chosen). */
let plotTimeUnit = "s";
const timeUnit = () => plotTimeUnit;
export function setTimeUnit(unit) {
  plotTimeUnit = unit || "s";
}

export const PID_COLOR = "#2f7de1";
export const BASE_COLOR = "#e07b39";
const PALETTE = [
  "#2f7de1", "#e07b39", "#2ca58d", "#c74b7a", "#8e6bd6", "#b8a000",
  "#3fa9d6", "#d6553f", "#5c8a3a", "#a05ab5", "#6a7f99", "#d19a2e",
];
export const color = (i) => PALETTE[i % PALETTE.length];

/* The theme's colours, read once per theme: getComputedStyle forces a style recalculation, which
 * cost about 20 ms on a cold load and again on every streamed update. `retheme` forgets them. */
let themeColours = null;

function theme() {
  themeColours ??= readTheme();
  return themeColours;
}

function readTheme() {
  const cs = getComputedStyle(document.documentElement);
  const v = (name, fallback) => (cs.getPropertyValue(name) || "").trim() || fallback;
  return {
    bg: v("--plot-bg", "#ffffff"),
    fg: v("--plot-fg", "#1f2630"),
    grid: v("--plot-grid", "#e5e8ee"),
    zero: v("--plot-zero", "#c3c9d3"),
    muted: v("--muted", "#6b7380"),
    font: v("--font-sans", "system-ui, sans-serif"),
  };
}

function axis(t, extra = {}) {
  return {
    gridcolor: t.grid,
    zerolinecolor: t.zero,
    linecolor: t.grid,
    tickfont: { size: 10 },
    automargin: true,
    ...extra,
    title: extra.title ? { text: extra.title, font: { size: 11 }, standoff: 6 } : undefined,
  };
}

function baseLayout(t, extra = {}) {
  return {
    paper_bgcolor: t.bg,
    plot_bgcolor: t.bg,
    font: { family: t.font, color: t.fg, size: 11 },
    margin: { l: 56, r: 12, t: 8, b: 36 },
    legend: { orientation: "h", x: 0, y: 1.02, yanchor: "bottom", font: { size: 10 }, bgcolor: "rgba(0,0,0,0)" },
    hovermode: "x unified",
    hoverlabel: { font: { size: 11 } },
    autosize: true,
    ...extra,
  };
}

/**
 * A plot with nothing to show yet. It is drawn without Plotly (a line of text from CSS), so an
 * empty page costs no plotting time at load.
 */
function emptyFigure(t, text) {
  return { empty: text };
}

/** No Plotly logo, no "share to cloud" or "edit in Chart Studio": nothing on a plot leaves the lab. */
export const CONFIG = Object.freeze({
  responsive: true,
  displaylogo: false,
  showSendToCloud: false,
  showEditInChartStudio: false,
  showLink: false,
  modeBarButtonsToRemove: ["select2d", "lasso2d", "toggleSpikelines"],
});

/**
 * The mode bar (zoom, pan, reset) is for the mouse: its buttons leave the Tab order, so a
 * keyboard user tabs from one plot's own PNG button to the next instead of through ~10 hidden
 * buttons per plot. Plotly rebuilds the buttons on some redraws, hence after every draw.
 */
function untab(el) {
  for (const btn of el.querySelectorAll(".modebar-btn, .modebar a, .modebar button")) btn.tabIndex = -1;
  const bar = el.querySelector(".modebar-container");
  if (bar) bar.setAttribute("aria-hidden", "true");
}

/** Each plot element keeps the function that builds its figure, so a theme change can rebuild it. */
const live = new Map();
/** Plots asked for before Plotly arrived (it loads async): drawn by `plotlyArrived()`. */
const waiting = new Map();

/** Draw every plot that was waiting for Plotly; call once it has loaded. */
export function plotlyArrived() {
  for (const [el, build] of [...waiting]) {
    waiting.delete(el);
    if (el.isConnected) show(el, build);
  }
}

/** Draw (or redraw, diffing with Plotly.react) `build(theme) -> {data, layout}` into `el`. */
export function show(el, build) {
  // Without Plotly only `fig.empty` is used: no width (reading it forces a layout)
  const fig = build({ ...theme(), width: P() ? el.clientWidth : 0 });
  if (fig.empty !== undefined) {
    if (live.has(el)) purge(el);
    waiting.delete(el);
    el.dataset.empty = fig.empty;
    return;
  }
  if (!P()) {
    waiting.set(el, build);
    el.dataset.empty = "Loading the plotting library…";
    return;
  }
  streamed.delete(el);
  react(el, build, fig);
}

/** The full draw: Plotly.react (a diff, but it lays out the whole figure again). */
function react(el, build, fig) {
  delete el.dataset.empty;
  if (!live.has(el)) el.addEventListener("plotly_afterplot", () => untab(el));
  live.set(el, build);
  const done = P().react(el, fig.data, fig.layout, {
    ...CONFIG, toImageButtonOptions: { filename: el.dataset.plot || "plot", scale: 2 },
  });
  untab(el);
  if (done && done.then) done.then(() => untab(el));
}

/* ------------------------------------------------------------------ streaming */

/**
 * A plot redrawn many times a second while a session streams (the Lab's cost, gains, outputs and
 * inputs) is drawn by `stream`, not `show`. A full Plotly.react lays the whole figure out again
 * (defaults, autorange, every axis's ticks and labels, the legend, the drag boxes): 50–250 ms a
 * redraw on a 2-core machine, which was every long task on the page. Here the figure is fully
 * drawn only when its structure changes (traces added or dropped, a style, the layout); new
 * points go through `Plotly.animate` with no transition and no redraw, which re-plots only the
 * traces' paths. So that the axes need not be laid out again either, their ranges are ours and
 * sticky (`stickyRange`): they change only when the data leave them or fill much less of them,
 * and then by a relayout of the ranges alone.
 */
const streamed = new Map();

/** Axis keys ("xaxis", "yaxis2", …) and trace axis ids ("x", "y2", …). */
const AXIS_KEY = /^[xy]axis\d*$/;
const axisKey = (id) => `${id[0]}axis${id.slice(1)}`;
/** What a figure's redraw may change without a full redraw. */
const AXIS_LIVE = ["range", "autorange", "tickvals", "ticktext", "tickmode", "dtick", "tick0"];
/** What the axes pushed the margins to when they could (a last x tick label sticks out 2 px). */
const STREAM_MARGIN = { l: 72, r: 14, b: 38 };
const TRACE_LIVE = ["x", "y", "name", "legendgroup", "hovertemplate", "hovertext"];

/** A round step of about `raw`: 1, 2 or 5 × 10ᵏ. */
function niceStep(raw) {
  const mag = 10 ** Math.floor(Math.log10(raw));
  return [1, 2, 5, 10].map((m) => m * mag).find((x) => x >= raw * (1 - 1e-9));
}

/**
 * The range an axis shows for data over [lo, hi] (log10 units on a log axis), given the range it
 * showed before (`prev`, or null): kept while the data stay inside it and fill at least 40 % of
 * it; otherwise padded (`pad` of the span each side, half the span more on a side the data
 * grew past, so that a growing series moves the axis a few times, not at each point), rounded outward to a round step, from 0 when `tozero`. Null when there are no data.
 */
export function stickyRange(prev, lo, hi, { pad = 0.05, tozero = false } = {}) {
  if (!Number.isFinite(lo) || !Number.isFinite(hi)) return prev || null;
  if (tozero) {
    lo = Math.min(lo, 0);
    hi = Math.max(hi, 0);
  }
  if (prev && lo >= prev[0] && hi <= prev[1] && hi - lo >= 0.4 * (prev[1] - prev[0])) return prev;
  let span = hi - lo;
  if (!(span > 0)) {
    span = Math.abs(hi) * 0.2 || 1;
    lo -= span / 2;
    hi += span / 2;
  }
  let a = lo - pad * span;
  let b = hi + pad * span;
  if (prev && hi > prev[1]) b += 0.5 * span;
  if (prev && lo < prev[0]) a -= 0.5 * span;
  const step = niceStep((b - a) / 10);
  a = Math.floor(a / step + 1e-9) * step;
  b = Math.ceil(b / step - 1e-9) * step;
  if (tozero && lo >= 0) a = 0;
  if (tozero && hi <= 0) b = 0;
  return [Number(a.toPrecision(12)), Number(b.toPrecision(12))];
}

/** Each axis's data extent [lo, hi] (log10 on a log axis), from the traces drawn on it. */
function extents(fig) {
  const out = {};
  const grow = (key, values, log) => {
    let lo = Infinity;
    let hi = -Infinity;
    for (const v of values || []) {
      if (typeof v !== "number" || !Number.isFinite(v) || (log && !(v > 0))) continue;
      const w = log ? Math.log10(v) : v;
      if (w < lo) lo = w;
      if (w > hi) hi = w;
    }
    const e = out[key] || (out[key] = { lo: Infinity, hi: -Infinity, lines: true });
    e.lo = Math.min(e.lo, lo);
    e.hi = Math.max(e.hi, hi);
  };
  for (const tr of fig.data) {
    if (tr.visible === false) continue;
    const xk = axisKey(tr.xaxis || "x");
    const yk = axisKey(tr.yaxis || "y");
    grow(xk, tr.x, (fig.layout[xk] || {}).type === "log");
    grow(yk, tr.y, (fig.layout[yk] || {}).type === "log");
    if ((tr.mode || "lines") !== "lines") out[xk].lines = false;
  }
  return out;
}

/** Set every axis's range from the data (sticky against `prev`); the builder's ticks stay (inside the data). */
function fixRanges(fig, prev) {
  const ext = extents(fig);
  const ranges = {};
  for (const key of Object.keys(fig.layout)) {
    if (!AXIS_KEY.test(key) || !ext[key]) continue;
    const ax = fig.layout[key];
    const e = ext[key];
    // a time or episode axis of lines is drawn edge to edge, as Plotly's autorange does
    const pad = key[0] === "x" && e.lines ? 0 : 0.05;
    // a range the builder chose (an episode axis up to the session's last episode) while the data fit it
    const given = Array.isArray(ax.range) && ax.type !== "log" && e.lo >= ax.range[0] && e.hi <= ax.range[1] ? ax.range : null;
    const r = given || stickyRange(prev && prev[key], e.lo, e.hi, { pad, tozero: ax.rangemode === "tozero" });
    if (!r) continue;
    ranges[key] = r;
    ax.range = r;
    ax.autorange = false;
  }
  return ranges;
}

/**
 * A streamed plot's margins are fixed, with room for tick labels of about six characters, and its
 * axes do not push them (no `automargin`). An axis that may push the margin makes every change of
 * its range a relayout of the whole figure (the margins are measured again, the figure drawn
 * again): 40–80 ms for the gains plot's three subplots against about 10 ms for the range alone.
 */
function fixMargins(fig) {
  for (const key of Object.keys(fig.layout)) {
    if (!AXIS_KEY.test(key)) continue;
    fig.layout[key].automargin = false;
    // ticks sit inside our ranges: no label to measure and hide (on every axis, ranged or not yet,
    // so that a plot's first data do not change its structure)
    fig.layout[key].ticklabeloverflow = "allow";
  }
  const m = fig.layout.margin;
  if (m) fig.layout.margin = { ...m, l: Math.max(m.l || 0, STREAM_MARGIN.l), r: Math.max(m.r || 0, STREAM_MARGIN.r), b: Math.max(m.b || 0, STREAM_MARGIN.b) };
}

const pick = (obj, keys) => {
  const out = {};
  for (const k of keys) out[k] = obj[k];
  return out;
};
const omit = (obj, keys) => {
  const out = {};
  for (const k of Object.keys(obj)) if (!keys.includes(k)) out[k] = obj[k];
  return out;
};

/**
 * What must match for a redraw to skip the full one: the layout but for the axes' ranges and
 * ticks, every trace but for its data, name and hover text, and the length of each name (the
 * legend is laid out for it).
 */
function structure(fig) {
  const layout = {};
  for (const [k, v] of Object.entries(fig.layout)) layout[k] = AXIS_KEY.test(k) ? omit(v, AXIS_LIVE) : v;
  const data = fig.data.map((tr) => ({ ...omit(tr, TRACE_LIVE), nameLength: String(tr.name || "").length }));
  return JSON.stringify({ layout, data });
}

const sameArray = (a, b) => a === b || (Array.isArray(a) && Array.isArray(b) && a.length === b.length && a.every((v, i) => v === b[i]));

/** The legend's entries say the traces' current names (the names changed, not their lengths). */
function relabelLegend(el) {
  for (const g of el.querySelectorAll(".legend .traces")) {
    const d = g.__data__;
    const tr = d && d[0] && d[0].trace;
    const full = tr && el._fullData ? el._fullData[tr.index] : null;
    const text = g.querySelector(".legendtext");
    if (!full || !text || text.textContent === full.name) continue;
    text.textContent = full.name;
    text.setAttribute("data-unformatted", full.name);
  }
}

/**
 * Draw `build` into `el` as a streaming plot (see above): a full draw the first time and when the
 * structure changes; otherwise the changed ranges relaid out and the changed traces re-plotted.
 * `fresh`: the ranges fit the data again, as if drawn for the first time (once a session ended).
 * One call at a time per plot: a call made while the previous update is still applying waits
 * for it, and only the latest such call is drawn.
 */
export function stream(el, build, { fresh = false } = {}) {
  const st = streamed.get(el);
  if (st && st.busy) {
    st.next = build;
    st.fresh = st.fresh || fresh;
    return;
  }
  const fig = build({ ...theme(), width: el.clientWidth });
  if (fig.empty !== undefined || !P()) {
    streamed.delete(el);
    show(el, build);
    return;
  }
  const ranges = fixRanges(fig, st && !fresh ? st.ranges : null);
  fixMargins(fig);
  const key = structure(fig);
  if (!st || st.key !== key || !live.has(el) || !el.data || el.data.length !== fig.data.length) {
    react(el, build, fig);
    streamed.set(el, { key, ranges, fig, busy: false, next: null, fresh: false, ticks: null, tickTimer: 0 });
    return;
  }
  const relayout = {};
  const ticks = {};
  for (const [name, ax] of Object.entries(fig.layout)) {
    if (!AXIS_KEY.test(name)) continue;
    const was = st.fig.layout[name] || {};
    for (const k of AXIS_LIVE) {
      if (k === "autorange" || sameArray(ax[k], was[k])) continue;
      (k === "range" ? relayout : ticks)[`${name}.${k}`] = ax[k] === undefined ? null : ax[k];
    }
  }
  if (Object.keys(ticks).length) retick(el, st, ticks);
  const traces = [];
  const data = [];
  let renamed = false;
  fig.data.forEach((tr, i) => {
    const was = st.fig.data[i];
    if (TRACE_LIVE.every((k) => sameArray(tr[k], was[k]))) return;
    if (tr.name !== was.name) renamed = true;
    traces.push(i);
    data.push(pick(tr, TRACE_LIVE.filter((k) => tr[k] !== undefined)));
  });
  live.set(el, build);
  st.ranges = ranges;
  st.fig = fig;
  if (Object.keys(relayout).length) P().relayout(el, relayout);
  if (!traces.length) return;
  st.busy = true;
  const settle = () => {
    st.busy = false;
    if (streamed.get(el) !== st) return;
    if (renamed) relabelLegend(el);
    const next = st.next;
    const again = st.fresh;
    st.next = null;
    st.fresh = false;
    if (next && el.isConnected) stream(el, next, { fresh: again });
  };
  let settled = false;
  const once = () => {
    if (!settled) {
      settled = true;
      settle();
    }
  };
  P().animate(el, { data, traces, layout: {} }, {
    mode: "immediate", transition: { duration: 0 }, frame: { duration: 0, redraw: false },
  }).then(once, once);
  setTimeout(once, 1000); // never wait for ever on an update Plotly dropped
}

/**
 * New ticks for a streamed plot, applied in a task of their own (the latest ones only). A range
 * alone is relaid out on Plotly's fast path (about 10 ms); ticks go through its defaults and take
 * about 30 ms, which with the range and the traces' update in one task made a long one. The
 * ticks lag the range by a task: they are the builder's values inside the data, still valid.
 */
function retick(el, st, ticks) {
  st.ticks = { ...st.ticks, ...ticks };
  if (st.tickTimer) return;
  st.tickTimer = setTimeout(() => {
    st.tickTimer = 0;
    const pending = st.ticks;
    st.ticks = null;
    if (streamed.get(el) === st && el.isConnected && pending) P().relayout(el, pending);
  }, 0);
}

/** Free a plot's Plotly state and listeners (call before dropping or reusing its element). */
export function purge(el) {
  if (!el) return;
  waiting.delete(el);
  streamed.delete(el);
  const had = live.delete(el);
  if (P() && (had || el.classList.contains("js-plotly-plot"))) P().purge(el);
}

/** Rebuild every plot on the page with the current theme colours. */
export function retheme() {
  themeColours = null;
  for (const [el, build] of live) {
    if (!el.isConnected) {
      purge(el);
      continue;
    }
    if (streamed.has(el)) {
      streamed.delete(el);
      stream(el, build);
    } else show(el, build);
  }
}

/** Number of plots currently alive (for tests and leak checks). */
export const livePlots = () => live.size;

/**
 * The figure a PNG export draws: the plot as on screen plus a title (the PNG travels without the
 * page around it) and its legend.
 */
export function exportFigure(fig, title) {
  const layout = fig.layout || {};
  const margin = layout.margin || {};
  return {
    data: fig.data,
    layout: {
      ...layout,
      title: { text: title, x: 0.01, xanchor: "left", y: 0.985, yanchor: "top", yref: "container", font: { size: 15 } },
      margin: { ...margin, t: Math.max(margin.t || 0, 64) },
      showlegend: fig.data.length > 1 || Boolean(layout.showlegend),
    },
  };
}

/** Download a live plot as a titled PNG, its size at least 900×450 CSS pixels, scale 2. */
export async function downloadPng(el, filename, title) {
  if (!P() || !live.has(el)) return;
  const rect = el.getBoundingClientRect();
  const width = Math.max(900, Math.round(rect.width));
  const fig = exportFigure(live.get(el)({ ...theme(), width }), title || filename);
  const url = await P().toImage(fig, {
    format: "png",
    width,
    height: Math.max(450, Math.round(rect.height) + 80),
    scale: 2,
  });
  const a = document.createElement("a");
  a.href = url;
  a.download = `${filename}.png`;
  document.body.append(a);
  a.click();
  a.remove();
}

/* ------------------------------------------------------------------ figures */

/** Episode cost (log y). `series`: [{name, x, y, color?, dash?}]. */
/**
 * `xMax`: the last episode there can be (a session still learning): the episode axis spans it
 * from the start, so it need not move while episodes arrive.
 */
export function costFigure(series, { empty = "No episodes yet", xMax = null } = {}) {
  return (t) => {
    // A session still learning (`xMax`) gets its axes before its first episode: the first
    // episode then only adds points, instead of a full draw while the session streams.
    if (!series.some((s) => s.x.length) && !(xMax > 0)) return emptyFigure(t, empty);
    const positive = series.flatMap((s) => s.y).filter((v) => v > 0);
    const data = series.map((s, i) => ({
      type: "scatter",
      mode: s.mode || (s.x.length > 60 ? "lines" : "lines+markers"),
      name: s.name,
      // a series with no episode yet is one gap: Plotly gives an empty trace no legend entry,
      // and the points that follow do not redraw the legend
      x: s.x.length ? s.x : [null],
      y: s.x.length ? s.y : [null],
      line: { color: s.color || color(i), width: 2, dash: s.dash || "solid" },
      marker: { size: s.markerSize || 4, symbol: s.symbol || "circle", color: s.color || color(i) },
      ...(s.hovertext ? { hovertext: s.x.map(() => s.hovertext) } : {}),
      hovertemplate: (s.hovertext ? "%{hovertext}" : "%{y:.4g}") + "<extra>" + s.name + "</extra>",
    }));
    return {
      data,
      layout: baseLayout(t, {
        showlegend: series.length > 1,
        hovermode: "closest",
        xaxis: axis(t, { title: "episode", rangemode: "tozero", ...episodeAxis(series.flatMap((s) => s.x), xMax) }),
        yaxis: axis(t, {
          title: "episode cost (weighted, a.u.)", type: "log",
          ...logTicks(Math.min(...positive), Math.max(...positive)),
        }),
      }),
    };
  };
}

/**
 * Ticks for a log axis over [lo, hi] that read cleanly: one per decade ("10², 10³, 10⁴"; every
 * other decade beyond six) when the range holds two or more; otherwise 1-2-5 (or 1…9) values;
 * for a very narrow range, evenly spaced round values. Labels are ours, never Plotly's mix of
 * "2, 10⁴, 5".
 */
export function logTicks(lo, hi) {
  if (!(lo > 0) || !(hi > 0) || !Number.isFinite(lo) || !Number.isFinite(hi)) return {};
  if (lo > hi) [lo, hi] = [hi, lo];
  const inRange = (v) => v >= lo * (1 - 1e-9) && v <= hi * (1 + 1e-9);
  const k0 = Math.floor(Math.log10(lo));
  const k1 = Math.ceil(Math.log10(hi));
  const decades = [];
  for (let k = k0; k <= k1; k++) if (inRange(10 ** k)) decades.push(k);
  if (decades.length >= 2) {
    const every = Math.ceil(decades.length / 6);
    const ks = decades.filter((k) => (k - decades[0]) % every === 0);
    return { tickmode: "array", tickvals: ks.map((k) => 10 ** k), ticktext: ks.map(powerOfTen) };
  }
  for (const mantissas of [[1, 2, 5], [1, 2, 3, 5], [1, 1.5, 2, 3, 4, 5, 6, 7, 8, 9]]) {
    const vals = [];
    for (let k = k0; k <= k1; k++) for (const m of mantissas) if (inRange(m * 10 ** k)) vals.push(Number((m * 10 ** k).toPrecision(12)));
    if (vals.length >= 3) return { tickmode: "array", tickvals: vals, ticktext: vals.map((v) => fmt(v, 3)) };
  }
  // Less than a factor of about 1.5: round values at a 1-2-5 step, as on a linear axis.
  const raw = (hi - lo) / 4 || Math.abs(lo) / 10;
  const mag = 10 ** Math.floor(Math.log10(raw));
  const step = [1, 2, 5, 10].map((m) => m * mag).find((x) => x >= raw);
  const vals = [];
  for (let v = Math.ceil(lo / step) * step; v <= hi * (1 + 1e-9); v += step) vals.push(Number(v.toPrecision(12)));
  if (!vals.length) vals.push(Number(lo.toPrecision(4)));
  return { tickmode: "array", tickvals: vals, ticktext: vals.map((v) => fmt(v, 4)) };
}

/** Whole-number episode ticks when there are only a few episodes. */
function episodeTicks(xs) {
  const max = xs.length ? Math.max(...xs) : 0;
  return max <= 10 ? { dtick: 1, tick0: 0 } : {};
}

/** An episode axis: up to `xMax` (when given and no episode is past it), else as episodeTicks. */
function episodeAxis(xs, xMax) {
  const max = xs.length ? Math.max(...xs) : 0;
  if (!(xMax > 0) || max > xMax) return episodeTicks(xs);
  return { ...episodeTicks([xMax]), range: [0, xMax] };
}

/** Stack `n` subplots vertically; returns layout axis entries and each row's y-axis id. */
function rows(t, n, titles, xTitle) {
  const gap = n > 1 ? Math.min(0.08, 0.3 / n) : 0;
  const h = (1 - gap * (n - 1)) / n;
  const layout = {};
  const ids = [];
  for (let k = 0; k < n; k++) {
    const top = 1 - k * (h + gap);
    const key = k === 0 ? "yaxis" : `yaxis${k + 1}`;
    layout[key] = axis(t, { title: titles[k], domain: [Math.max(0, top - h), top], anchor: "x" });
    ids.push(k === 0 ? "y" : `y${k + 1}`);
  }
  layout.xaxis = axis(t, { title: xTitle, anchor: ids[n - 1] });
  return { layout, ids };
}

/** Column `j` of per-time rows `M[k][j]` (the API's trajectory layout). */
export function column(M, j) {
  if (!M) return [];
  const out = new Array(M.length);
  for (let k = 0; k < M.length; k++) out[k] = Array.isArray(M[k]) ? M[k][j] : M[k];
  return out;
}

/**
 * One subplot per channel, with several series overlaid.
 * `series`: [{name, t, rows (per-time vectors), color, dash, shape}].
 */
export function channelsFigure(channels, series, { empty = "No trajectory yet", shapes = [] } = {}) {
  return (t) => {
    if (!series.some((s) => s.t && s.t.length)) return emptyFigure(t, empty);
    const n = Math.max(1, channels.length);
    const { layout, ids } = rows(t, n, channels.map(channelLabel), `t [${timeUnit()}]`);
    const data = [];
    series.forEach((s, si) => {
      channels.forEach((ch, j) => {
        data.push({
          type: "scatter",
          mode: "lines",
          name: s.name,
          legendgroup: s.name,
          showlegend: j === 0,
          x: s.t,
          y: column(s.rows, j),
          xaxis: "x",
          yaxis: ids[j],
          line: { color: s.color || color(si), width: s.width || 1.6, dash: s.dash || "solid", shape: s.shape || "linear" },
          hovertemplate: `%{y:.4g} ${ch.unit || ""}<extra>${s.name} · ${ch.name}</extra>`,
        });
      });
    });
    return {
      data,
      layout: baseLayout(t, { ...layout, showlegend: series.length > 0, shapes }),
    };
  };
}

function gainUnit(kind, input, output) {
  const u = input.unit || "";
  const y = output.unit || "";
  const s = timeUnit();
  if (!u && !y) return kind === "Ki" ? `1/${s}` : kind === "Kd" ? s : "";
  const over = (a, b) => (b ? `${a || "1"}/${b}` : a);
  if (kind === "Kp") return over(u, y);
  if (kind === "Ki") return over(u, y ? `(${y}·${s})` : s);
  return over(u ? `${u}·${s}` : s, y);
}

const GAIN_KINDS = [["Kp", "K_P"], ["Ki", "K_I"], ["Kd", "K_D"]];
const GAIN_DASH = { Kp: "solid", Ki: "dot", Kd: "dash" };

/** "K_P[bow←heave]": the gain from the error of output `output` to input `input`. */
export const gainName = (label, input, output) => `${label}[${input.name}←${output.name}]`;

/**
 * One trace per gain entry (K_P, K_I, K_D of p×q each) over episodes, in three stacked subplots,
 * each named after the signals it connects (input ← output error) and shown in the legend.
 * `xMax` as for costFigure; `points` ([{x, gains}]): the gains at fractional episodes
 * (x = k − 1 + t/T within episode k) instead of one point per episode.
 */
export function gainsFigure(episodes, inputs, outputs, { xMax = null, points = null } = {}) {
  return (t) => {
    // `points` ([{x, gains}], the gains as they were learned), else one point per episode
    const pts = points && points.length ? points : episodes.map((e) => ({ x: e.index, gains: e.gains }));
    if (!pts.length && !(xMax > 0)) return emptyFigure(t, "No episodes yet"); // axes first, as costFigure
    const { layout, ids } = rows(t, 3, GAIN_KINDS.map(([, label]) => label), "episode");
    // before the first episode, one gap per trace: an empty trace would get no legend entry
    const x = pts.length ? pts.map((e) => e.x) : [null];
    Object.assign(layout.xaxis, episodeAxis(x, xMax));
    const data = [];
    GAIN_KINDS.forEach(([kind, label], r) => {
      let c = 0;
      inputs.forEach((inp, i) => {
        outputs.forEach((out, j) => {
          const unit = gainUnit(kind, inp, out);
          const name = gainName(label, inp, out);
          data.push({
            type: "scatter",
            mode: "lines",
            name,
            legendgroup: kind,
            x,
            y: pts.length ? pts.map((e) => (e.gains && e.gains[kind] && e.gains[kind][i] ? e.gains[kind][i][j] : 0)) : [null],
            xaxis: "x",
            yaxis: ids[r],
            line: { color: color(c++), width: 1.5, dash: GAIN_DASH[kind] },
            hovertemplate: `%{y:.4g} ${unit}<extra>${name}</extra>`,
          });
        });
      });
    });
    return {
      data,
      layout: baseLayout(t, {
        ...layout,
        showlegend: true,
        // Beside the plot when there is room, below it on a phone.
        legend: (t.width || 1000) >= 400
          ? { orientation: "v", x: 1.02, xanchor: "left", y: 1, yanchor: "top", font: { size: 10 }, bgcolor: "rgba(0,0,0,0)", traceorder: "grouped", tracegroupgap: 6 }
          : {
            orientation: "h", x: 0, y: -0.3, yanchor: "top", font: { size: 10 }, bgcolor: "rgba(0,0,0,0)",
            traceorder: "grouped",
          },
        hovermode: "closest",
      }),
    };
  };
}

/** Probe trace: the pulsed inputs (one subplot per unit) above the outputs, pulse instants marked. */
export function probeFigure(trace, inputs, outputs, pulseTimes = []) {
  return (t) => {
    if (!trace || !trace.t || !trace.t.length) return emptyFigure(t, "Run “Probe Jacobian” to see the experiment");
    // Inputs that share a unit share a subplot; each output gets its own.
    const groups = [];
    inputs.forEach((ch, j) => {
      let g = groups.find((x) => x.kind === "u" && x.unit === (ch.unit || ""));
      if (!g) groups.push((g = { kind: "u", unit: ch.unit || "", items: [] }));
      g.items.push(j);
    });
    outputs.forEach((ch, i) => groups.push({ kind: "y", unit: ch.unit || "", items: [i] }));
    const titles = groups.map((g) => {
      const chans = g.kind === "u" ? inputs : outputs;
      const name = g.kind === "u" && g.items.length > 1 ? "inputs u" : chans[g.items[0]].name;
      return g.unit ? `${name} [${g.unit}]` : name;
    });
    const { layout, ids } = rows(t, groups.length, titles, `t [${timeUnit()}]`);
    const data = [];
    groups.forEach((g, r) => {
      const chans = g.kind === "u" ? inputs : outputs;
      const M = g.kind === "u" ? trace.u : trace.y;
      g.items.forEach((j, n) => {
        data.push({
          type: "scatter", mode: "lines", name: `${g.kind} ${chans[j].name}`, showlegend: g.kind === "u",
          x: trace.t, y: column(M, j), xaxis: "x", yaxis: ids[r],
          line: { color: g.kind === "u" ? color(n) : PID_COLOR, width: 1.6, shape: "hv" },
          hovertemplate: `%{y:.5g} ${chans[j].unit || ""}<extra>${chans[j].name}</extra>`,
        });
      });
    });
    const shapes = pulseTimes.map((tj) => ({
      type: "line", xref: "x", yref: "paper", x0: tj, x1: tj, y0: 0, y1: 1,
      line: { width: 1, dash: "dot", color: t.muted },
    }));
    return {
      data,
      layout: baseLayout(t, { ...layout, shapes, showlegend: inputs.length > 1, hovermode: "closest" }),
    };
  };
}

/**
 * The impulse probe's Markov parameters: M_j[i][k] against the lag j for every output–input
 * pair (solid, estimated) beside the model's (dotted, when known).
 */
export function markovFigure(markov, trueMarkov, inputs, outputs) {
  return (t) => {
    if (!markov || !markov.length) return emptyFigure(t, "Run the impulse probe to see M_1…M_L");
    const lags = markov.map((_, j) => j + 1);
    const data = [];
    let n = 0;
    outputs.forEach((out, i) => {
      inputs.forEach((inp, k) => {
        const name = `${out.name}←${inp.name}`;
        data.push({
          type: "scatter", mode: "lines+markers", name, x: lags, y: markov.map((M) => M[i][k]),
          line: { color: color(n), width: 1.5 }, marker: { size: 3 },
          hovertemplate: `M_%{x} = %{y:.4g}<extra>${name}</extra>`,
        });
        if (trueMarkov && trueMarkov.length === markov.length) {
          data.push({
            type: "scatter", mode: "lines", name: `${name} (model)`, showlegend: false,
            x: lags, y: trueMarkov.map((M) => M[i][k]), line: { color: color(n), width: 1, dash: "dot" },
            hovertemplate: `model M_%{x} = %{y:.4g}<extra>${name}</extra>`,
          });
        }
        n += 1;
      });
    });
    return {
      data,
      layout: baseLayout(t, {
        xaxis: axis(t, { title: "lag j [samples]" }), yaxis: axis(t, { title: "M_j" }),
        hovermode: "closest", margin: { l: 56, r: 12, t: 28, b: 36 },
      }),
    };
  };
}
