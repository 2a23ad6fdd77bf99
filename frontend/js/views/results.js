/** The end of a session: PID-vs-baseline metrics table with the better value marked, and K_P, K_I, K_D. */

import { h, fmt } from "../dom.js";
import { matrixTable } from "../matrix.js";

/** The metric rows; `unit(signalUnit, timeUnit)` is the unit shown beside the name. */
const METRICS = [
  { key: "iae", label: "IAE", per: "outputs", unit: (u, t) => (u ? `${u}·${t}` : t) },
  { key: "ise", label: "ISE", per: "outputs", unit: (u, t) => (u ? `${u}²·${t}` : t) },
  { key: "itae", label: "ITAE", per: "outputs", unit: (u, t) => (u ? `${u}·${t}²` : `${t}²`) },
  { key: "settling_time", label: "Settling time", per: "outputs", unit: (u, t) => t },
  { key: "max_abs_u", label: "max |u|", per: "inputs", unit: (u) => u || "" },
  { key: "control_energy", label: "Control energy ∫u² dt", per: "inputs", unit: (u, t) => (u ? `${u}²·${t}` : t) },
];

/** The plant's time unit ("s" unless it says "min"). */
export const timeUnit = (plant) => (plant && plant.time_unit) || "s";

/** Name of the baseline controller in tables and legends. */
export function baselineName(controller) {
  const type = controller && controller.type;
  if (!type || type === "lqr") return "LQR";
  if (type === "none") return "Open loop";
  if (type === "pid") return "Baseline PID";
  return "Baseline";
}

/** Which of two metric values is better (lower; null = not settled = worst): "a", "b" or null (tie). */
export function better(a, b) {
  const va = a === null || a === undefined ? Infinity : a;
  const vb = b === null || b === undefined ? Infinity : b;
  if (va === vb) return null;
  const scale = Math.max(Math.abs(va), Math.abs(vb));
  if (Number.isFinite(scale) && Math.abs(va - vb) <= 1e-12 * scale) return null;
  return va < vb ? "a" : "b";
}

function cell(value, key, isBetter) {
  const text = value === null || value === undefined ? (key === "settling_time" ? "not settled" : "—") : fmt(value, 4);
  const td = h("td", { class: `num${isBetter ? " better" : ""}`, dataset: { value: value ?? "" } }, text);
  if (isBetter) {
    td.append(h("span", { class: "mark", attrs: { "aria-hidden": "true" } }, " ✓"), h("span", { class: "sr-only" }, " (better)"));
  }
  return td;
}

/**
 * Column titles: the comparison's own labels (which gains, which information) when it has
 * them, else `names`. A diverged session's PID column is never called "Learned PID".
 */
export function comparisonNames(comparison, names = ["Learned PID", "LQR"]) {
  const labels = (comparison && comparison.labels) || {};
  const learning = (comparison && comparison.learning) || {};
  let pid = labels.pid || names[0];
  if (learning.diverged && /learned/i.test(pid)) pid = "PID kept after divergence";
  return [pid, labels.baseline || names[1]];
}

/** Whether ✓ marks may be given: not when learning diverged (the kept gains are not a result). */
export const marksAllowed = (comparison) => !(comparison && comparison.learning && comparison.learning.marks === false);

/** The sentences under the table: what blew up (the episode guard) and what is unstable (eigenvalues). */
export function warnings(comparison, names) {
  const out = [];
  const title = (k) => (k === "pid" ? names[0] : names[1]);
  const blew = ["pid", "baseline"].filter((k) => comparison[k] && comparison[k].blew_up === true);
  if (blew.length) {
    const why = blew.map((k) => `${title(k)}${comparison[k].blew_up_reason ? ` (${comparison[k].blew_up_reason})` : ""}`).join(" and ");
    out.push(`Blew up: ${why}; metrics cover the run until it was cut.`);
  }
  const unstable = ["pid", "baseline"].filter((k) => comparison[k] && comparison[k].stable === false);
  if (unstable.length) {
    out.push(`Unstable closed loop (an eigenvalue with |z| ≥ 1): ${unstable.map(title).join(" and ")}.`);
  }
  return out;
}

/**
 * The comparison table. `comparison`: {pid, baseline} metrics and the words of the session
 * (labels, evaluated, cost_definition, information, learning, notes); `plant`: the plant document.
 * `names`: column titles when the comparison has no labels, default ["Learned PID", baseline name];
 * `gradient`: the session document's gradient ({label}), said beside the information rows.
 */
export function comparisonTable(comparison, plant, names = ["Learned PID", "LQR"], gradient = null) {
  names = comparisonNames(comparison, names);
  const marks = marksAllowed(comparison);
  const tu = timeUnit(plant);
  const table = h("table", { class: "comparison", dataset: { comparison: "", marks: String(marks) } });
  table.append(
    h("caption", {}, marks ? "Over the control-on window; lower is better (✓ marks the better value)." : "Over the control-on window; lower is better. No ✓ marks: learning diverged, so the PID column shows the gains kept, not a learned result."),
    h(
      "thead",
      {},
      h(
        "tr",
        {},
        h("th", { attrs: { scope: "col" } }, "Metric"),
        h("th", { attrs: { scope: "col" } }, "Channel"),
        h("th", { attrs: { scope: "col" }, class: "num", dataset: { column: "pid" } }, names[0]),
        h("th", { attrs: { scope: "col" }, class: "num", dataset: { column: "baseline" } }, names[1]),
      ),
    ),
  );
  const body = h("tbody");
  for (const m of METRICS) {
    const channels = plant[m.per];
    const a = comparison.pid && comparison.pid[m.key];
    const b = comparison.baseline && comparison.baseline[m.key];
    if (!Array.isArray(a) && !Array.isArray(b)) continue;
    channels.forEach((ch, i) => {
      const va = Array.isArray(a) ? a[i] : null;
      const vb = Array.isArray(b) ? b[i] : null;
      const win = marks ? better(va, vb) : null;
      const unit = m.unit(ch.unit, tu);
      body.append(
        h(
          "tr",
          { dataset: { metric: m.key, channel: String(i) }, class: i === 0 ? "group-start" : "" },
          h("th", { attrs: { scope: "row" } }, m.label, unit ? h("span", { class: "unit" }, ` [${unit}]`) : null),
          h("td", {}, ch.name),
          cell(va, m.key, win === "a"),
          cell(vb, m.key, win === "b"),
        ),
      );
    });
  }
  const ca = comparison.pid && comparison.pid.cost;
  const cb = comparison.baseline && comparison.baseline.cost;
  if (typeof ca === "number" || typeof cb === "number") {
    const win = marks ? better(ca, cb) : null;
    body.append(
      h(
        "tr",
        { dataset: { metric: "cost", channel: "all" }, class: "group-start" },
        h("th", { attrs: { scope: "row" } }, "Episode cost, gains frozen", h("span", { class: "unit" }, " [weighted]")),
        h("td", {}, "all outputs"),
        cell(ca ?? null, "cost", win === "a"),
        cell(cb ?? null, "cost", win === "b"),
      ),
    );
  }
  table.append(body);
  const words = comparisonWords(comparison, names, gradient);
  const warn = warnings(comparison, names);
  return h(
    "div",
    { dataset: { comparisonBlock: "" } },
    h("div", { class: "table-wrap" }, table), // scrolls sideways on a phone, not the page
    warn.map((text) => h("p", { class: "field-error", dataset: { comparisonWarning: "" } }, text)),
    words,
  );
}

/** What the table evaluates, which cost, which information each side used, the conventions. */
function comparisonWords(comparison, names, gradient) {
  const rows = [];
  if (gradient && gradient.label) rows.push(["Gradient", gradient.label, "gradient"]);
  const ev = comparison.evaluated || {};
  const info = comparison.information || {};
  if (ev.pid) rows.push([`${names[0]}`, ev.pid, "evaluated-pid"]);
  if (info.pid || info.baseline) {
    if (info.pid) rows.push([`${names[0]} sees`, info.pid, "information-pid"]);
    if (info.baseline) rows.push([`${names[1]} sees`, info.baseline, "information-baseline"]);
  }
  if (comparison.cost_definition) rows.push(["Episode cost", comparison.cost_definition, "cost-definition"]);
  const conv = comparison.conventions;
  if (conv) rows.push(["Conventions", `${conv.integral_meaning}; ${conv.derivative_meaning}.`, "conventions"]);
  if (!rows.length && !(comparison.notes || []).length) return null;
  const dl = h("dl", { class: "comparison-words" });
  for (const [term, text, key] of rows) dl.append(h("dt", {}, term), h("dd", { dataset: { words: key } }, text));
  const notes = (comparison.notes || []).map((n) => h("p", { class: "hint", dataset: { comparisonNote: "" } }, n));
  return h("div", {}, dl, notes);
}

/** K_P, K_I, K_D as matrices (rows: inputs, columns: outputs). */
export function gainsBlock(gains, plant, title = "Final gains (best episode)") {
  const wrap = h("div", { class: "gains-block", dataset: { finalGains: "" } }, h("h3", {}, title));
  const grid = h("div", { class: "gains-grid" });
  for (const [key, label] of [["Kp", "K_P"], ["Ki", "K_I"], ["Kd", "K_D"]]) {
    grid.append(matrixTable(gains[key], { caption: label, rows: plant.inputs, cols: plant.outputs, digits: 4 }));
  }
  wrap.append(grid, h("p", { class: "hint" }, "Rows: inputs u; columns: output errors e. u = K_P e + K_I ∫e dt + K_D ė."));
  return wrap;
}
