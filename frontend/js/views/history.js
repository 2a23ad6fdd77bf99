/** History tab: the caller's saved sessions; reopen, compare two, export, delete. */

import { api } from "../api.js";
import { $, $$, h, replace, fmt, fmtTime } from "../dom.js";
import { show, purge, costFigure, downloadPng, color } from "../plots.js";
import { store } from "../store.js";
import { weightVector } from "../defaults.js";
import { comparisonTable, gainsBlock, baselineName } from "./results.js";
import { rememberedSession, rememberSession } from "./session.js";
import { costSummary } from "../summaries.js";

let onOpen = () => {};
const errorLine = () => $('[data-action-error="history"]');

export function initHistory({ open }) {
  onOpen = open;
  $("[data-history-refresh]").addEventListener("click", refreshHistory);
  $("[data-compare]").addEventListener("click", compareSelected);
  $("[data-compare-close]").addEventListener("click", closeCompare);
  $('[data-png="compare"]').addEventListener("click", () => downloadPng($('[data-plot="compare"]'), "pidlab-compare", "Episode cost of two sessions"));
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
  if (!items.length) {
    replace(host, h("p", { class: "muted" }, "No saved sessions yet. Start learning in the Lab; every session is saved here."));
    updateCompareButton();
    return;
  }
  const rows = items.map((it) => {
    const created = fmtTime(it.created_at);
    const check = h("input", {
      type: "checkbox",
      value: it.id,
      dataset: { compareId: it.id },
      attrs: { "aria-label": `Compare session of ${created}` },
      on: { change: updateCompareButton },
    });
    return h(
      "tr",
      { dataset: { sessionId: it.id } },
      h("td", {}, check),
      h(
        "td",
        {},
        h(
        "div",
        { class: "row-actions" },
        h("button", { type: "button", class: "btn tiny", on: { click: () => onOpen(it.id) }, attrs: { "aria-label": `Open session of ${created}` } }, "Open"),
        h("a", { class: "btn tiny ghost", href: api.exportUrl(it.id, "json"), download: `pidlab-${it.id}.json` }, "JSON"),
        h("a", { class: "btn tiny ghost", href: api.exportUrl(it.id, "csv"), download: `pidlab-${it.id}.csv` }, "CSV"),
        h("button", { type: "button", class: "btn tiny danger-ghost", on: { click: (ev) => remove(it.id, ev.currentTarget) }, attrs: { "aria-label": `Delete session of ${created}` } }, "Delete"),
        ),
      ),
      h("td", {}, created),
      h("td", {}, it.plant_name || plantName(it.plant)),
      h("td", {}, statusBadge(it.status)),
      h("td", { class: "num" }, it.n_episodes ?? "—"),
      h("td", { class: "num" }, fmt(it.best_cost)),
      h("td", { class: "reason small" }, it.reason || ""),
    );
  });
  replace(
    host,
    h(
      "table",
      { class: "list" },
      h(
        "thead",
        {},
        h(
          "tr",
          {},
          ["Compare", "Actions", "Created", "Plant", "Status", "Episodes", "Best cost while learning", "Reason"].map((t) =>
            h("th", { attrs: { scope: "col" }, class: t === "Episodes" || t.startsWith("Best cost") ? "num" : "" }, t),
          ),
        ),
      ),
      h("tbody", {}, rows),
    ),
  );
  updateCompareButton();
}

async function remove(id, btn) {
  btn.disabled = true;
  try {
    await api.deleteSession(id);
    if (rememberedSession() === id) rememberSession(null);
    const row = btn.closest("tr");
    if (row) row.remove();
    if (store.get("session") && store.get("session").id === id) store.set("session", null);
    await refreshHistory();
  } catch (err) {
    errorLine().textContent = err.message;
    btn.disabled = false;
  }
}

function selected() {
  return $$("[data-compare-id]:checked").map((el) => el.value);
}

function updateCompareButton() {
  const n = selected().length;
  const btn = $("[data-compare]");
  btn.disabled = n !== 2;
  btn.textContent = n === 2 ? "Compare selected" : `Compare selected (${n}/2)`;
}

async function compareSelected() {
  const ids = selected();
  if (ids.length !== 2) return;
  errorLine().textContent = "";
  let docs;
  try {
    docs = await Promise.all(ids.map((id) => api.session(id)));
  } catch (err) {
    errorLine().textContent = err.message;
    return;
  }
  const panel = $("[data-compare-panel]");
  panel.hidden = false;
  const plotEl = $('[data-plot="compare"]');
  purge(plotEl);
  const short = (name) => name.replace(/\s*\([^)]*\)\s*$/, "");
  const names = docs.map((d, i) => `${"AB"[i]}: ${short(plantName(d.plant || (d.request || {}).plant))} · ${d.status}`);
  show(
    plotEl,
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
  $('[data-summary="compare"]').textContent = docs
    .map((d, i) => `${names[i]}: ${costSummary(d.episodes || [])}`).join(" ");
  const body = $("[data-compare-body]");
  const plantDocs = await Promise.all(docs.map((d) => describeFor(d)));
  replace(
    body,
    docs.map((d, i) => summary(d, names[i], plantDocs[i])),
  );
  panel.scrollIntoView({ behavior: "smooth", block: "start" });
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

function closeCompare() {
  purge($('[data-plot="compare"]'));
  $('[data-summary="compare"]').textContent = "";
  replace($("[data-compare-body]"));
  $("[data-compare-panel]").hidden = true;
}
