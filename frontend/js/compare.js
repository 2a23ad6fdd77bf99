/** Comparing two sessions (pure: no DOM): which settings differ, in words; a trajectory CSV read back. */

import { labelFor } from "./fields.js";
import { fmt } from "./format.js";

/** The order settings are listed in: the Lab's steps, top to bottom. */
const ORDER = ["plant", "scenario", "jacobian", "probe", "weights", "eta", "max_episodes", "tolerance", "patience", "initial_gains", "baseline"];

const isNumberArray = (v) => Array.isArray(v) && v.every((x) => typeof x === "number" || (Array.isArray(x) && x.every((y) => typeof y === "number")));

/** `{a: {b: 1, c: [1, 2]}}` → [{loc: ["a", "b"], value: 1}, {loc: ["a", "c"], value: [1, 2]}]; vectors and matrices are leaves. */
export function flatten(obj, loc = []) {
  if (obj === null || typeof obj !== "object" || isNumberArray(obj) || (Array.isArray(obj) && !obj.length)) {
    return [{ loc, value: obj }];
  }
  if (Array.isArray(obj)) return [{ loc, value: obj }]; // a list of names or the like: one leaf
  const out = [];
  for (const key of Object.keys(obj)) out.push(...flatten(obj[key], [...loc, key]));
  return out;
}

/** A plant as an object, so a catalog id and {"id": <that id>} compare equal. */
const plantObject = (p) => (typeof p === "string" ? { id: p } : p);

/** The request a session ran with (every default filled in), the plant as an object. */
export function settingsOf(doc) {
  const req = { ...((doc && doc.request) || {}) };
  req.plant = plantObject(req.plant || (doc && doc.plant));
  return req;
}

const same = (a, b) => JSON.stringify(a) === JSON.stringify(b);

/** `["scenario", "disturbance", "amplitude"]` in the page's words ("Amplitude"); unknown names as words. */
export function settingLabel(loc) {
  const parts = loc.map(String);
  if (parts[0] === "plant" && parts[1] === "params") return `Plant: ${parts.slice(2).join(" ").replace(/_/g, " ")}`;
  if (parts[0] === "plant" && parts[1] === "id") return "Plant";
  if (parts[0] === "baseline") return `Baseline ${parts.slice(1).join(" ").replace(/_/g, " ")}`.trim();
  if (parts[0] === "probe") return `Probe: ${(labelFor(parts.slice(1)) || parts.slice(1).join(" ")).replace(/_/g, " ")}`;
  return labelFor(parts) || parts.join(" ").replace(/_/g, " ");
}

/**
 * Every setting in which two sessions differ, in the Lab's order:
 * `[{loc, label, a, b}]` with `a`/`b` the raw values (`undefined` where a session has none).
 */
export function settingDiffs(docA, docB) {
  const a = settingsOf(docA);
  const b = settingsOf(docB);
  const leaves = new Map();
  for (const [which, req] of [["a", a], ["b", b]]) {
    for (const { loc, value } of flatten(req)) {
      const key = JSON.stringify(loc);
      const entry = leaves.get(key) || { loc, a: undefined, b: undefined };
      entry[which] = value;
      leaves.set(key, entry);
    }
  }
  const rank = (loc) => {
    const i = ORDER.indexOf(loc[0]);
    return i < 0 ? ORDER.length : i;
  };
  return [...leaves.values()]
    .filter((e) => !same(e.a, e.b))
    .map((e) => ({ ...e, label: settingLabel(e.loc) }))
    .sort((x, y) => rank(x.loc) - rank(y.loc));
}

/** A setting's value to read: numbers with `fmt`, vectors "(1, 2)", matrices "[1 2; 3 4]", none "—". */
export function valueWords(v) {
  if (v === undefined || v === null) return "—";
  if (typeof v === "number") return fmt(v);
  if (typeof v === "string") return v;
  if (typeof v === "boolean") return v ? "yes" : "no";
  if (Array.isArray(v)) {
    if (v.length && Array.isArray(v[0])) return `[${v.map((row) => row.map((x) => valueWords(x)).join(" ")).join("; ")}]`;
    return `(${v.map((x) => valueWords(x)).join(", ")})`;
  }
  return JSON.stringify(v);
}

/**
 * A trajectory CSV of `GET /api/sessions/{id}/export?format=csv&what=trajectory` read back:
 * `t`, then `y_<output>` and `u_<input>` columns → `{t, y: [[...]], u: [[...]], outputs, inputs}`.
 */
export function parseTrajectoryCsv(text) {
  const lines = String(text || "").trim().split(/\r?\n/);
  if (!lines.length || !lines[0]) return null;
  const head = lines[0].split(",");
  if (head[0] !== "t") return null;
  const ys = [];
  const us = [];
  head.forEach((name, i) => {
    if (name.startsWith("y_")) ys.push(i);
    else if (name.startsWith("u_")) us.push(i);
  });
  const t = [];
  const y = [];
  const u = [];
  for (const line of lines.slice(1)) {
    if (!line) continue;
    const cells = line.split(",").map(Number);
    t.push(cells[0]);
    y.push(ys.map((i) => cells[i]));
    u.push(us.map((i) => cells[i]));
  }
  return { t, y, u, outputs: ys.map((i) => head[i].slice(2)), inputs: us.map((i) => head[i].slice(2)) };
}

/** The weights of a listing item in one short line: "P (100, 5000) · I (0, 0) · D (100, 1)". */
export function weightsWords(w) {
  if (!w || typeof w !== "object") return "—";
  const diag = (v) => (Array.isArray(v) && v.length && Array.isArray(v[0]) ? v.map((row, i) => row[i]) : v);
  return ["W_P", "W_I", "W_D"]
    .filter((k) => w[k] !== undefined)
    .map((k) => `${k.slice(2)} ${valueWords(diag(w[k]))}`)
    .join(" · ") || "—";
}
