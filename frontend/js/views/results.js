/** The end of a session: PID-vs-baseline metrics table with the better value marked, and K_P, K_I, K_D. */

import { h, fmt } from "../dom.js";
import { matrixTable } from "../matrix.js";

const METRICS = [
  { key: "iae", label: "IAE", per: "outputs", unit: (u) => (u ? `${u}·s` : "s") },
  { key: "ise", label: "ISE", per: "outputs", unit: (u) => (u ? `${u}²·s` : "s") },
  { key: "itae", label: "ITAE", per: "outputs", unit: (u) => (u ? `${u}·s²` : "s²") },
  { key: "settling_time", label: "Settling time", per: "outputs", unit: () => "s" },
  { key: "max_abs_u", label: "max |u|", per: "inputs", unit: (u) => u || "" },
  { key: "control_energy", label: "Control energy ∫u² dt", per: "inputs", unit: (u) => (u ? `${u}²·s` : "s") },
];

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
 * The comparison table. `comparison`: {pid, baseline} metrics; `plant`: the plant document.
 * `names`: column titles, default ["Learned PID", baseline name].
 */
export function comparisonTable(comparison, plant, names = ["Learned PID", "LQR"]) {
  const table = h("table", { class: "comparison", dataset: { comparison: "" } });
  table.append(
    h("caption", {}, "Over the control-on window; lower is better (✓ marks the better value)."),
    h(
      "thead",
      {},
      h(
        "tr",
        {},
        h("th", { attrs: { scope: "col" } }, "Metric"),
        h("th", { attrs: { scope: "col" } }, "Channel"),
        h("th", { attrs: { scope: "col" }, class: "num" }, names[0]),
        h("th", { attrs: { scope: "col" }, class: "num" }, names[1]),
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
      const win = better(va, vb);
      const unit = m.unit(ch.unit);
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
    const win = better(ca, cb);
    body.append(
      h(
        "tr",
        { dataset: { metric: "cost", channel: "all" }, class: "group-start" },
        h("th", { attrs: { scope: "row" } }, "Episode cost", h("span", { class: "unit" }, " [weighted]")),
        h("td", {}, "all outputs"),
        cell(ca ?? null, "cost", win === "a"),
        cell(cb ?? null, "cost", win === "b"),
      ),
    );
  }
  table.append(body);
  const unstable = ["pid", "baseline"].filter((k) => comparison[k] && comparison[k].stable === false);
  if (!unstable.length) return table;
  return h(
    "div",
    {},
    table,
    h("p", { class: "field-error" }, `Unstable closed loop: ${unstable.map((k) => (k === "pid" ? names[0] : names[1])).join(" and ")}; metrics cover the run until it was cut.`),
  );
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
