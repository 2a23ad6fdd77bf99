/**
 * Pure pieces of the Sweep and Robustness panels (views/sweeps.js): the settings a sweep may
 * vary, dotted paths into a session body, the metrics, and the Plotly figures (heat map with
 * its diverged layer, box plots). No DOM, no Plotly.
 */

import { channelLabel, fmt } from "./format.js";
import { color } from "./plots.js";

const DIVERGED_COLOR = "rgba(214, 85, 63, 0.9)";

/** A finite number. */
export const isNumber = (v) => typeof v === "number" && Number.isFinite(v);
const num = isNumber;

/**
 * A plant spec as one string, the same for equal specs whatever the order of their keys (a
 * reload's spec comes back from the server, a run's from the form).
 */
export function specKey(spec) {
  const canon = (v) => (Array.isArray(v) ? v.map(canon)
    : v && typeof v === "object" ? Object.fromEntries(Object.keys(v).sort().map((k) => [k, canon(v[k])])) : v);
  return JSON.stringify(canon(spec ?? null));
}

/** The numbers of a session body a sweep may vary on this plant: `[{path, label, log}]`. */
export function sweepPaths(plant) {
  const out = [{ path: "eta", label: "η (learning rate)", log: true }];
  for (const w of ["W_P", "W_I", "W_D"]) {
    (plant.outputs || []).forEach((ch, i) => out.push({ path: `weights.${w}.${i}`, label: `${w}[${ch.name}]`, log: w === "W_P" }));
  }
  return out;
}

/** The value at a dotted path of a body (numeric segments index lists). */
export function getPath(body, path) {
  let node = body;
  for (const part of path.split(".")) {
    if (node === null || node === undefined) return undefined;
    node = node[/^\d+$/.test(part) ? Number(part) : part];
  }
  return node;
}

/** A copy of `body` with the number at `path` set to `value`. */
export function setPath(body, path, value) {
  const out = structuredClone(body);
  const parts = path.split(".").map((p) => (/^\d+$/.test(p) ? Number(p) : p));
  let node = out;
  parts.slice(0, -1).forEach((part, i) => {
    if (node[part] === undefined || node[part] === null) node[part] = typeof parts[i + 1] === "number" ? [] : {};
    node = node[part];
  });
  node[parts[parts.length - 1]] = value;
  return out;
}

/** Sweep metrics of a plant: `[{key, label, value(row)}]`. */
export function sweepMetrics(plant) {
  const out = [{ key: "best_cost", label: "Best episode cost", value: (r) => r.best_cost, log: true }];
  (plant.outputs || []).forEach((ch, i) => out.push({ key: `iae.${i}`, label: `IAE ${channelLabel(ch)}`, value: (r) => (r.iae || [])[i], log: true }));
  out.push({ key: "episodes", label: "Episodes", value: (r) => r.episodes, log: false });
  (plant.inputs || []).forEach((ch, j) => out.push({ key: `max_abs_u.${j}`, label: `max |u| ${channelLabel(ch)}`, value: (r) => (r.max_abs_u || [])[j], log: true }));
  return out;
}

/* ------------------------------------------------------------------ sweep: cells */

/**
 * Where cell (ix, iy) of a sweep is and what it holds, in plain words: `{where, what}` with
 * `what` a list of phrases ("pending", the metric and the session's status, or the episode it
 * diverged in). The heat map's hover text and the keyboard grid's labels both come from here.
 */
export function cellInfo(sweep, metric, ix, iy) {
  const [ax, ay] = sweep.axes;
  const ny = ay.values.length;
  const where = `${ax.label} = ${fmt(ax.values[ix])}, ${ay.label} = ${fmt(ay.values[iy])}`;
  const row = sweep.rows.get(ix * ny + iy);
  if (!row) return { where, what: ["pending"] };
  const v = metric.value(row);
  if (row.status === "diverged") {
    return { where, what: [`diverged in episode ${row.diverged_at ?? "?"}`, ...(num(v) ? [`${metric.label} of the best gains ${fmt(v)}`] : [])] };
  }
  return { where, what: [`${metric.label} ${num(v) ? fmt(v) : "—"} (${row.status})`] };
}

/** The accessible name of cell (ix, iy): its coordinates, then what it holds. */
export function cellLabel(sweep, metric, ix, iy) {
  const { where, what } = cellInfo(sweep, metric, ix, iy);
  return `${where}: ${what.join("; ")}`;
}

/**
 * The cell a key moves to on an `nx` × `ny` heat map, as it is drawn (x to the right, y
 * upwards): arrows one cell (stopping at the edges), Home / End the ends of the row (with
 * Ctrl the top-left / bottom-right cell), PageUp / PageDown the top / bottom row. `null` for
 * any other key.
 */
export function moveCell({ ix, iy }, key, nx, ny, ctrl = false) {
  const clamp = (v, n) => Math.min(n - 1, Math.max(0, v));
  switch (key) {
    case "ArrowRight": return { ix: clamp(ix + 1, nx), iy };
    case "ArrowLeft": return { ix: clamp(ix - 1, nx), iy };
    case "ArrowUp": return { ix, iy: clamp(iy + 1, ny) };
    case "ArrowDown": return { ix, iy: clamp(iy - 1, ny) };
    case "Home": return ctrl ? { ix: 0, iy: ny - 1 } : { ix: 0, iy };
    case "End": return ctrl ? { ix: nx - 1, iy: 0 } : { ix: nx - 1, iy };
    case "PageUp": return { ix, iy: ny - 1 };
    case "PageDown": return { ix, iy: 0 };
    default: return null;
  }
}

/* ------------------------------------------------------------------ sweep: figure */

/**
 * The heat map of `metric` over the two axes: `{data, layout}` (or `{empty}`).
 * `sweep`: `{axes: [{path, label, values}] (x then y), rows: Map(index → row)}`; the grid is
 * row-major over [x, y] (index = ix · ny + iy), as the server numbers it. `cursor` `{ix, iy}`,
 * if given, is outlined (the keyboard grid's current cell).
 */
export function heatmapFigure(sweep, metric, t = {}, cursor = null) {
  if (!sweep || !sweep.axes) return { empty: "Choose two settings and run a sweep." };
  const [ax, ay] = sweep.axes;
  const nx = ax.values.length;
  const ny = ay.values.length;
  const z = Array.from({ length: ny }, () => Array(nx).fill(null));
  const div = Array.from({ length: ny }, () => Array(nx).fill(null));
  const hover = Array.from({ length: ny }, (_, iy) => Array.from({ length: nx }, (__, ix) => {
    const { where, what } = cellInfo(sweep, metric, ix, iy);
    return [where, ...what].join("<br>");
  }));
  const divX = [];
  const divY = [];
  for (const [index, row] of sweep.rows) {
    const ix = Math.floor(index / ny);
    const iy = index % ny;
    const v = metric.value(row);
    if (row.status === "diverged") {
      div[iy][ix] = 1;
      divX.push(ix);
      divY.push(iy);
    } else if (num(v)) {
      z[iy][ix] = metric.log ? (v > 0 ? Math.log10(v) : null) : v;
    }
  }
  const ticks = (values) => ({
    tickmode: "array",
    tickvals: values.map((_, i) => i),
    ticktext: values.map((v) => fmt(v, 3)),
  });
  const axisStyle = (a, values) => ({
    ...ticks(values),
    title: { text: a.label, font: { size: 11 } },
    gridcolor: t.grid,
    linecolor: t.grid,
    tickfont: { size: 10 },
    automargin: true,
    range: [-0.5, values.length - 0.5],
    zeroline: false,
  });
  const data = [
    {
      type: "heatmap", name: metric.label, z, text: hover, hoverinfo: "text",
      colorscale: "Viridis", reversescale: true, zsmooth: false, xgap: 1, ygap: 1,
      colorbar: { title: { text: metric.log ? `log₁₀ ${metric.label}` : metric.label, side: "right", font: { size: 10 } }, thickness: 12, tickfont: { size: 10 } },
    },
    {
      type: "heatmap", name: "diverged", z: div, text: hover, hoverinfo: "text", showscale: false,
      colorscale: [[0, DIVERGED_COLOR], [1, DIVERGED_COLOR]], zmin: 0, zmax: 1, zsmooth: false, xgap: 1, ygap: 1,
    },
    {
      type: "scatter", mode: "markers", name: "diverged (its best gains kept)", x: divX, y: divY, hoverinfo: "skip",
      marker: { symbol: "x-thin-open", size: 14, color: "#ffffff", line: { width: 2, color: "#ffffff" } },
      showlegend: true,
    },
  ];
  return {
    data,
    layout: {
      paper_bgcolor: t.bg, plot_bgcolor: t.bg,
      font: { family: t.font, color: t.fg, size: 11 },
      margin: { l: 64, r: 12, t: 28, b: 48 },
      xaxis: axisStyle(ax, ax.values),
      yaxis: axisStyle(ay, ay.values),
      legend: { orientation: "h", x: 0, y: 1.02, yanchor: "bottom", font: { size: 10 }, bgcolor: "rgba(0,0,0,0)" },
      showlegend: true,
      hovermode: "closest",
      autosize: true,
      shapes: cursor ? cursorShapes(cursor, t) : [],
    },
  };
}

/**
 * A two-tone outline of cell (ix, iy), visible on light and dark cells alike; drawn a little
 * inside the cell, so that the plot's edge does not clip half of it.
 */
function cursorShapes({ ix, iy }, t) {
  const r = 0.46;
  const rect = (stroke, width) => ({
    type: "rect", xref: "x", yref: "y", x0: ix - r, x1: ix + r, y0: iy - r, y1: iy + r,
    line: { color: stroke, width }, fillcolor: "rgba(0,0,0,0)", layer: "above",
  });
  return [rect(t.bg || "#ffffff", 6), rect(t.fg || "#1f2630", 3)];
}

/* ------------------------------------------------------------------ robustness */

/** Box-plot metrics of a robustness document: `[{key, label, value(row)}]`. */
export function robustMetrics(doc) {
  const out = [
    { key: "disk_margin_input", label: "Disk margin at the plant input", value: (r) => r.disk_margin_input },
    { key: "disk_margin_output", label: "Disk margin at the plant output", value: (r) => r.disk_margin_output },
    { key: "spectral_radius", label: "Closed-loop spectral radius ρ", value: (r) => r.spectral_radius },
  ];
  (doc.outputs || []).forEach((name, i) => out.push({ key: `iae.${i}`, label: `IAE ${name}`, value: (r) => (r.iae || [])[i] }));
  (doc.inputs || []).forEach((name, j) => out.push({ key: `max_abs_u.${j}`, label: `max |u| ${name}`, value: (r) => (r.max_abs_u || [])[j] }));
  return out;
}

/** Box plots of `metric` per controller over the rows: `{data, layout}` or `{empty}`. */
export function boxFigure(doc, metric, t = {}) {
  if (!doc || !doc.rows || !doc.rows.length) return { empty: "No robustness study yet." };
  const names = (doc.request && doc.request.controllers ? doc.request.controllers.map((c) => c.name) : [...new Set(doc.rows.map((r) => r.controller))]);
  const data = names.map((name, i) => ({
    type: "box", name, boxpoints: "outliers", marker: { color: color(i) }, line: { color: color(i) },
    y: doc.rows.filter((r) => r.controller === name).map(metric.value).filter(num),
  }));
  if (data.every((d) => !d.y.length)) return { empty: `No ${metric.label} (e.g. no stable sample).` };
  return {
    data,
    layout: {
      paper_bgcolor: t.bg, plot_bgcolor: t.bg,
      font: { family: t.font, color: t.fg, size: 11 },
      margin: { l: 56, r: 12, t: 8, b: 36 },
      yaxis: { title: { text: metric.label, font: { size: 11 } }, gridcolor: t.grid, zerolinecolor: t.zero, automargin: true },
      xaxis: { gridcolor: t.grid, automargin: true },
      showlegend: false,
      autosize: true,
    },
  };
}

