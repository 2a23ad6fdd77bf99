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

/* ------------------------------------------------------------------ sweep: figure */

/**
 * The heat map of `metric` over the two axes: `{data, layout}` (or `{empty}`).
 * `sweep`: `{axes: [{path, label, values}] (x then y), rows: Map(index → row)}`; the grid is
 * row-major over [x, y] (index = ix · ny + iy), as the server numbers it.
 */
export function heatmapFigure(sweep, metric, t = {}) {
  if (!sweep || !sweep.axes) return { empty: "Choose two settings and run a sweep." };
  const [ax, ay] = sweep.axes;
  const nx = ax.values.length;
  const ny = ay.values.length;
  const z = Array.from({ length: ny }, () => Array(nx).fill(null));
  const hover = Array.from({ length: ny }, () => Array(nx).fill("pending"));
  const div = Array.from({ length: ny }, () => Array(nx).fill(null));
  const divX = [];
  const divY = [];
  for (const [index, row] of sweep.rows) {
    const ix = Math.floor(index / ny);
    const iy = index % ny;
    const v = metric.value(row);
    const where = `${ax.label} = ${fmt(ax.values[ix])}, ${ay.label} = ${fmt(ay.values[iy])}`;
    if (row.status === "diverged") {
      div[iy][ix] = 1;
      divX.push(ix);
      divY.push(iy);
      hover[iy][ix] = `${where}<br>diverged in episode ${row.diverged_at ?? "?"}` + (num(v) ? `<br>${metric.label} of the best gains ${fmt(v)}` : "");
    } else {
      if (num(v)) z[iy][ix] = metric.log ? (v > 0 ? Math.log10(v) : null) : v;
      hover[iy][ix] = `${where}<br>${metric.label} ${num(v) ? fmt(v) : "—"} (${row.status})`;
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
    },
  };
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

