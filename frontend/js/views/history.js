/**
 * History tab: the caller's sessions, told apart by name, W, η, Ĵ source, status and best cost;
 * rename, reopen, export; compare two (every setting that differs, the cost curves, the outputs
 * and inputs on one plot); delete with a confirmation and an Undo.
 *
 * Undo is a deferred delete: the row disappears at once and the DELETE is sent when the Undo
 * toast expires (UNDO_MS), or at once when the page goes away (a keepalive request), so the
 * server keeps no trash.
 */

import { api, ApiError } from "../api.js";
import { $, $$, h, replace, fmt, fmtTime } from "../dom.js";
import { show, purge, costFigure, channelsFigure, downloadPng, color } from "../plots.js";
import { store } from "../store.js";
import { weightVector } from "../defaults.js";
import { clearErrors, showFieldError } from "../fields.js";
import { settingDiffs, valueWords, parseTrajectoryCsv, weightsWords } from "../compare.js";
import { comparisonTable, gainsBlock, baselineName } from "./results.js";
import { rememberedSession, rememberSession } from "./session.js";
import { costSummary, channelsSummary } from "../summaries.js";

/** How long a deleted session can be brought back. */
export const UNDO_MS = 8000;

let onOpen = () => {};
const errorLine = () => $('[data-action-error="history"]');
/** Sessions deleted on screen whose DELETE has not been sent yet: id → timer. */
const pending = new Map();
/** The ids in the open comparison (empty when none is open). */
let comparing = [];
/** The listing on screen: its items as JSON and the element showing them. */
let listed = null;

export function initHistory({ open }) {
  onOpen = open;
  $("[data-history-refresh]").addEventListener("click", refreshHistory);
  $("[data-compare]").addEventListener("click", compareSelected);
  $("[data-compare-close]").addEventListener("click", closeCompare);
  $('[data-png="compare"]').addEventListener("click", () => downloadPng($('[data-plot="compare"]'), "pidlab-compare", "Episode cost of two sessions"));
  // Leaving the page sends the deletes still waiting for their Undo to expire.
  window.addEventListener("pagehide", flushDeletes);
}

/** A plant spec in words. */
export function plantName(spec) {
  const plants = store.get("plants") || [];
  const nameOf = (id) => (plants.find((p) => p.id === id) || {}).name || id;
  if (!spec) return "—";
  if (typeof spec === "string") return nameOf(spec);
  if (spec.type === "state-space") return "custom state-space";
  // Parameters in the words the plant publishes for them ("P+ (non-minimum phase)").
  const published = (plants.find((p) => p.id === spec.id) || {}).parameters || [];
  const words = Object.entries(spec.params || {}).map(([name, value]) => {
    const param = published.find((p) => p.name === name);
    const choice = param && (param.choices || []).find((c) => c.value === value);
    return choice ? choice.label : `${name} ${value}`;
  });
  return words.length ? `${nameOf(spec.id)} · ${words.join(", ")}` : nameOf(spec.id);
}

export function statusBadge(status) {
  return h("span", { class: "badge", dataset: { word: status } }, status);
}

/** Ĵ source of a listing item in words. */
export function jacobianWords(source) {
  if (source === "probe") return "probed by the server";
  if (source === "given") return "given (typed, pasted or preset)";
  return "—";
}

/** What a session is called on the page: its name, else when it was created. */
export const sessionLabel = (it) => it.name || `session of ${fmtTime(it.created_at)}`;

export async function refreshHistory() {
  errorLine().textContent = "";
  const host = $("[data-history-list]");
  let items;
  try {
    items = await api.sessions();
  } catch (err) {
    errorLine().textContent = err.message;
    return;
  }
  items = items.filter((it) => !pending.has(it.id));
  // The same list as on screen is left as it is, not rebuilt under the pointer: in one CI run a
  // click on Open made while the History tab's refresh was on its way did nothing.
  const key = JSON.stringify(items);
  if (listed && key === listed.key && host.contains(listed.el)) {
    updateCompareButton();
    return;
  }
  if (!items.length) {
    const empty = h("p", { class: "muted" }, "No saved sessions yet. Start learning in the Lab; every session is saved here.");
    replace(host, empty);
    listed = { key, el: empty };
    updateCompareButton();
    return;
  }
  const table = h(
    "table",
    { class: "list history-list" },
    h(
      "thead",
      {},
      h(
        "tr",
        {},
        ["Compare", "Actions", "Name", "Created", "Plant", "W", "η", "Ĵ", "Status", "Episodes", "Best cost while learning"].map((t) =>
          h("th", { attrs: { scope: "col" }, class: ["Episodes", "η"].includes(t) || t.startsWith("Best cost") ? "num" : "" }, t),
        ),
      ),
    ),
    h("tbody", {}, items.map(row)),
  );
  replace(host, table);
  listed = { key, el: table };
  updateCompareButton();
}

function row(it) {
  const label = sessionLabel(it);
  const check = h("input", {
    type: "checkbox",
    value: it.id,
    dataset: { compareId: it.id },
    attrs: { "aria-label": `Compare ${label}` },
    on: { change: updateCompareButton },
  });
  const tr = h("tr", { dataset: { sessionId: it.id } });
  const actions = h("div", { class: "row-actions" });
  const fillActions = () =>
    replace(
      actions,
      h("button", { type: "button", class: "btn tiny", on: { click: () => onOpen(it.id) }, attrs: { "aria-label": `Open ${label}` } }, "Open"),
      h("a", { class: "btn tiny ghost", href: api.exportUrl(it.id, "json"), download: `pidlab-${it.id}.json` }, "JSON"),
      h("a", { class: "btn tiny ghost", href: api.exportUrl(it.id, "csv"), download: `pidlab-${it.id}.csv` }, "CSV"),
      h("button", {
        type: "button",
        class: "btn tiny danger-ghost",
        attrs: { "aria-label": `Delete ${label}` },
        on: { click: () => confirmDelete(it, tr, actions, fillActions) },
      }, "Delete"),
    );
  fillActions();
  tr.append(
    h("td", {}, check),
    h("td", {}, actions),
    h("td", { class: "name-cell" }, nameCell(it)),
    h("td", {}, fmtTime(it.created_at)),
    h("td", {}, it.plant_name || plantName(it.plant)),
    h("td", { class: "small" }, weightsWords(it.weights)),
    h("td", { class: "num" }, fmt(it.eta)),
    h("td", { class: "small", dataset: { jhatSource: it.jacobian_source || "" } }, jacobianWords(it.jacobian_source),
      it.gradient ? h("span", { class: "muted", dataset: { gradient: it.gradient } }, ` · ${it.gradient}`) : null),
    h("td", {}, statusBadge(it.status), it.reason ? h("span", { class: "reason small muted", title: it.reason }, ` ${it.reason}`) : null),
    h("td", { class: "num" }, it.n_episodes ?? "—"),
    h("td", { class: "num" }, fmt(it.best_cost)),
  );
  return tr;
}

/* ------------------------------------------------------------------ names */

function nameCell(it) {
  const wrap = h("div", { class: "name-view" });
  const render = () =>
    replace(
      wrap,
      it.name ? h("span", { class: "session-name", dataset: { sessionName: "" } }, it.name)
        : h("span", { class: "muted small", dataset: { sessionName: "" } }, "untitled"),
      h("button", {
        type: "button",
        class: "btn tiny ghost",
        attrs: { "aria-label": `Rename ${sessionLabel(it)}` },
        on: { click: edit },
      }, "Rename"),
    );
  function edit() {
    const input = h("input", {
      type: "text", value: it.name || "", maxLength: 80, autocomplete: "off",
      attrs: { "aria-label": "Session name", placeholder: "e.g. η = 0.5, no W_I" },
      dataset: { loc: "name" },
    });
    const form = h(
      "form",
      { class: "rename-form", attrs: { novalidate: true } },
      h("div", { class: "field" }, input),
      h("button", { type: "submit", class: "btn tiny primary" }, "Save"),
      h("button", { type: "button", class: "btn tiny ghost", on: { click: render } }, "Cancel"),
    );
    form.addEventListener("keydown", (ev) => {
      if (ev.key === "Escape") {
        ev.preventDefault();
        render();
        wrap.querySelector("button").focus();
      }
    });
    form.addEventListener("submit", async (ev) => {
      ev.preventDefault();
      clearErrors(form);
      try {
        const doc = await api.renameSession(it.id, input.value.trim() || null);
        it.name = doc.name;
        render();
        wrap.querySelector("button").focus();
      } catch (err) {
        const fe = err instanceof ApiError ? err.fieldErrors : [];
        showFieldError(input, fe.length ? fe.map((e) => e.msg).join(" ") : err.message);
        input.focus();
      }
    });
    replace(wrap, form);
    input.focus();
    input.select();
  }
  render();
  return wrap;
}

/* ------------------------------------------------------------------ delete, undo */

function confirmDelete(it, tr, actions, restore) {
  const keep = h("button", { type: "button", class: "btn tiny", on: { click: () => { restore(); actions.querySelector("button").focus(); } } }, "Keep");
  const yes = h("button", {
    type: "button",
    class: "btn tiny danger",
    attrs: { "aria-label": `Yes, delete ${sessionLabel(it)}` },
    on: { click: () => deleteWithUndo(it, tr, restore) },
  }, "Yes, delete");
  replace(actions, h("span", { class: "small", attrs: { role: "alert" } }, "Delete this session?"), yes, keep);
  actions.addEventListener("keydown", function onKey(ev) {
    if (ev.key === "Escape") {
      actions.removeEventListener("keydown", onKey);
      restore();
    }
  });
  keep.focus();
}

function deleteWithUndo(it, tr, restore) {
  const check = tr.querySelector("[data-compare-id]");
  if (check) check.checked = false;
  tr.hidden = true;
  updateCompareButton();
  const left = leaveComparison(it.id);
  const timer = setTimeout(() => commitDelete(it.id, toast), UNDO_MS);
  pending.set(it.id, timer);
  const toast = showToast(`Deleted “${sessionLabel(it)}”${left ? "; it left the comparison" : ""}.`, () => {
    clearTimeout(timer);
    pending.delete(it.id);
    tr.hidden = false;
    restore();
    const btn = tr.querySelector("button");
    if (btn) btn.focus();
  });
}

async function commitDelete(id, toast) {
  pending.delete(id);
  if (toast) toast.remove();
  try {
    await api.deleteSession(id);
  } catch (err) {
    if (!(err instanceof ApiError && err.status === 404)) {
      errorLine().textContent = `The session could not be deleted: ${err.message}`;
      refreshHistory();
      return;
    }
  }
  if (rememberedSession() === id) rememberSession(null);
  const shown = store.get("session");
  if (shown && shown.id === id) store.set("session", null);
  const tr = document.querySelector(`[data-history-list] tr[data-session-id="${CSS.escape(id)}"]`);
  if (tr) tr.remove();
  if (!$$("[data-history-list] tbody tr:not([hidden])").length && !pending.size) refreshHistory();
}

/** Send every waiting delete now (the page is going away). */
function flushDeletes() {
  for (const [id, timer] of pending) {
    clearTimeout(timer);
    fetch(`/api/sessions/${encodeURIComponent(id)}`, { method: "DELETE", credentials: "same-origin", keepalive: true }).catch(() => {});
  }
  pending.clear();
}

/** A toast with an Undo button for UNDO_MS; returns its element. */
export function showToast(text, onUndo) {
  const host = $("[data-toasts]");
  const undo = h("button", { type: "button", class: "btn tiny", dataset: { undo: "" } }, "Undo");
  const el = h("div", { class: "toast", attrs: { role: "status" } }, h("span", {}, text), undo);
  undo.addEventListener("click", () => {
    el.remove();
    onUndo();
  });
  host.append(el);
  setTimeout(() => el.remove(), UNDO_MS);
  return el;
}

/* ------------------------------------------------------------------ compare */

function selected() {
  return $$("[data-compare-id]:checked").map((el) => el.value);
}

function updateCompareButton() {
  const n = selected().length;
  const btn = $("[data-compare]");
  btn.disabled = n !== 2;
  btn.textContent = n === 2 ? "Compare selected" : `Compare selected (${n}/2)`;
}

const PLOTS = ["compare", "compare-outputs", "compare-inputs"];

async function compareSelected() {
  const ids = selected();
  if (ids.length !== 2) return;
  errorLine().textContent = "";
  let docs;
  let trajectories;
  try {
    [docs, trajectories] = await Promise.all([
      Promise.all(ids.map((id) => api.session(id))),
      Promise.all(ids.map((id) => api.trajectoryCsv(id).catch(() => null))),
    ]);
  } catch (err) {
    errorLine().textContent = err.message;
    return;
  }
  // A is the older session, B the newer (the list shows the newest first)
  if (String(docs[0].created_at) > String(docs[1].created_at)) {
    docs.reverse();
    trajectories.reverse();
  }
  comparing = ids;
  const panel = $("[data-compare-panel]");
  panel.hidden = false;
  for (const key of PLOTS) purge($(`[data-plot="${key}"]`));
  const short = (name) => name.replace(/\s*\([^)]*\)\s*$/, "");
  const names = docs.map((d, i) => `${"AB"[i]}: ${d.name || short(plantName(d.plant || (d.request || {}).plant))} · ${d.status}`);
  show(
    $('[data-plot="compare"]'),
    costFigure(
      docs.map((d, i) => ({
        name: names[i],
        x: (d.episodes || []).map((e) => e.index),
        y: (d.episodes || []).map((e) => e.cost),
        color: color(i),
        dash: i ? "dash" : "solid",
      })),
    ),
  );
  $('[data-summary="compare"]').textContent = docs.map((d, i) => `${names[i]}: ${costSummary(d.episodes || [])}`).join(" ");
  const plantDocs = await Promise.all(docs.map((d) => describeFor(d)));
  if (comparing !== ids) return; // closed or replaced meanwhile
  renderDiffs(docs, names);
  renderTrajectories(docs, names, plantDocs, trajectories.map(parseTrajectoryCsv));
  replace($("[data-compare-body]"), docs.map((d, i) => summary(d, names[i], plantDocs[i])));
  panel.scrollIntoView({ behavior: "smooth", block: "start" });
}

/** Every setting that differs between the two sessions, in the Lab's words. */
function renderDiffs(docs, names) {
  const diffs = settingDiffs(docs[0], docs[1]);
  const host = $("[data-compare-diffs]");
  if (!diffs.length) {
    replace(host, h("p", { class: "small", dataset: { noDiffs: "" } }, "Both sessions ran with the same settings."));
    return;
  }
  replace(
    host,
    h(
      "table",
      { class: "list diffs", dataset: { diffs: "" } },
      h("caption", {}, diffs.length === 1 ? "1 setting differs" : `${diffs.length} settings differ`),
      h("thead", {}, h("tr", {}, h("th", { attrs: { scope: "col" } }, "Setting"), ...names.map((n) => h("th", { attrs: { scope: "col" } }, n)))),
      h(
        "tbody",
        {},
        diffs.map((d) => h("tr", { dataset: { setting: d.loc.join(".") } }, h("th", { attrs: { scope: "row" } }, d.label), h("td", {}, valueWords(d.a)), h("td", {}, valueWords(d.b)))),
      ),
    ),
  );
}

/** Both sessions' best trajectories, outputs on one plot and inputs on another. */
function renderTrajectories(docs, names, plantDocs, trs) {
  const note = $("[data-compare-traj-note]");
  const [pa, pb] = plantDocs;
  const sameSignals = pa && pb && JSON.stringify(pa.outputs.map((c) => c.name)) === JSON.stringify(pb.outputs.map((c) => c.name)) &&
    JSON.stringify(pa.inputs.map((c) => c.name)) === JSON.stringify(pb.inputs.map((c) => c.name));
  const series = (key) => trs.map((tr, i) => (tr ? { name: names[i], t: tr.t, rows: tr[key], color: color(i), dash: i ? "dash" : "solid", shape: key === "u" ? "hv" : "linear" } : null)).filter(Boolean);
  if (!sameSignals) {
    note.textContent = "The two sessions control plants with different signals, so their outputs and inputs are not drawn together.";
    for (const key of ["compare-outputs", "compare-inputs"]) show($(`[data-plot="${key}"]`), channelsFigure([], [], { empty: "Different plants" }));
    return;
  }
  const missing = trs.map((tr, i) => (tr ? null : names[i])).filter(Boolean);
  note.textContent = "Each session's best episode (solid A, dashed B) on the same scenario axes." +
    (missing.length ? ` No saved trajectory for ${missing.join(" and ")} (it ran no episode, or is still running).` : "");
  const ys = series("y");
  const us = series("u");
  show($('[data-plot="compare-outputs"]'), channelsFigure(pa.outputs, ys, { empty: "No trajectory to compare" }));
  show($('[data-plot="compare-inputs"]'), channelsFigure(pa.inputs, us, { empty: "No trajectory to compare" }));
  $('[data-summary="compare-outputs"]').textContent = channelsSummary(pa.outputs, ys);
  $('[data-summary="compare-inputs"]').textContent = channelsSummary(pa.inputs, us);
}

async function describeFor(doc) {
  const spec = doc.plant || (doc.request || {}).plant;
  try {
    return typeof spec === "string" ? await api.plant(spec) : await api.describePlant(spec);
  } catch {
    return null;
  }
}

function summary(doc, name, plant) {
  const req = doc.request || {};
  const w = req.weights || {};
  const vec = (v) => {
    const d = weightVector(v);
    return d ? `(${d.map((x) => fmt(x)).join(", ")})` : "—";
  };
  const best = (doc.episodes || []).reduce((b, e) => (b === null || e.cost < b ? e.cost : b), null);
  return h(
    "article",
    { class: "compare-col" },
    h("h3", {}, name),
    h(
      "dl",
      { class: "facts-list" },
      h("dt", {}, "Status"), h("dd", {}, statusBadge(doc.status), " ", doc.reason || ""),
      h("dt", {}, "Episodes"), h("dd", {}, String((doc.episodes || []).length)),
      h("dt", {}, "Best cost"), h("dd", {}, fmt(best)),
      h("dt", {}, "Scenario"), h("dd", {}, scenarioWords(req.scenario, plant)),
      h("dt", {}, "η"), h("dd", {}, fmt(req.eta)),
      h("dt", {}, "W_P, W_I, W_D"), h("dd", {}, `${vec(w.W_P)} ${vec(w.W_I)} ${vec(w.W_D)}`),
      h("dt", {}, "Created"), h("dd", {}, fmtTime(doc.created_at)),
    ),
    plant && doc.comparison ? comparisonTable(doc.comparison, plant, ["Learned PID", baselineName(req.baseline)]) : null,
    plant && doc.gains ? gainsBlock(doc.gains, plant) : null,
  );
}

/** "15 s, control from 5 s; wave (5, 5) deg at 0.8 Hz" */
function scenarioWords(sc, plant) {
  if (!sc) return "—";
  const unit = plant && plant.inputs[0] ? ` ${plant.inputs[0].unit || ""}` : "";
  const vec = (v) => (Array.isArray(v) ? `(${v.map((x) => fmt(x)).join(", ")})` : "");
  const d = sc.disturbance || { type: "none" };
  let dist = "no disturbance";
  if (d.type === "wave") dist = `wave ${vec(d.amplitude)}${unit} at ${fmt(d.frequency)} Hz`;
  const tu = (plant && plant.time_unit) || "s";
  if (d.type === "step") dist = `step ${vec(d.amplitude)}${unit} at ${fmt(d.time)} ${tu}`;
  const noise = Array.isArray(sc.noise_std) && sc.noise_std.some((x) => x > 0) ? `; noise σ ${vec(sc.noise_std)}` : "";
  return `${fmt(sc.duration)} ${tu}, control from ${fmt(sc.control_start)} ${tu}; ${dist}${noise}`;
}

/** A deleted session leaves the comparison: it closes. True when it was in it. */
export function leaveComparison(id) {
  if (!comparing.includes(id)) return false;
  closeCompare();
  return true;
}

function closeCompare() {
  comparing = [];
  for (const key of PLOTS) purge($(`[data-plot="${key}"]`));
  for (const key of PLOTS) {
    const s = $(`[data-summary="${key}"]`);
    if (s) s.textContent = "";
  }
  replace($("[data-compare-body]"));
  replace($("[data-compare-diffs]"));
  $("[data-compare-traj-note]").textContent = "";
  $("[data-compare-panel]").hidden = true;
}
