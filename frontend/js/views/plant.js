/**
 * Plant card: choose a catalog plant, paste a state-space model or a transfer-function matrix
 * with dead times (parsed by ../tfmatrix.js); show channels, model and J.
 */

import { api, ApiError } from "../api.js";
import { $, $$, h, replace, fmt, channelLabel } from "../dom.js";
import { clearErrors, showApiErrors, showFieldError, readNumber } from "../fields.js";
import { matrixTable, parseMatrix, matrixToText } from "../matrix.js";
import { store } from "../store.js";
import { paramControls, plantSpec } from "../params.js";
import { parseTfMatrix, tfMatrixToText } from "../tfmatrix.js";

const CUSTOM = "__custom__";
const CUSTOM_TF = "__tf__";
const card = () => $('[data-scope="plant"]');
const select = () => $("[data-plant-select]");
const paramsHost = () => $("[data-plant-params]");
const customForm = () => $("[data-custom-plant]");
const tfForm = () => $("[data-custom-tf]");
const isCustom = (id) => id === CUSTOM || id === CUSTOM_TF;

/** The parameters a catalog plant publishes (none for a custom model or an older server). */
const parametersOf = (id) => ((store.get("plants") || []).find((p) => p.id === id) || {}).parameters || [];

/** The controls of the selected plant's parameters. */
let params = null;

/** Show the selected plant's parameters (with `values`, e.g. from a saved session). */
function buildParams(id, values = {}) {
  params = paramControls(paramsHost(), isCustom(id) ? [] : parametersOf(id), { values, onChange: () => onSelect(false) });
  for (const el of params.controls) el.disabled = Boolean(store.get("running"));
}

export async function initPlant() {
  const plants = await api.plants();
  store.set("plants", plants);
  const sel = select();
  replace(
    sel,
    plants.map((p) => h("option", { value: p.id }, p.name || p.id)),
    h("option", { value: CUSTOM }, "Custom state-space model…"),
    h("option", { value: CUSTOM_TF }, "Custom transfer-function matrix (with dead times)…"),
  );
  sel.addEventListener("change", () => onSelect(true));
  buildParams(sel.value);
  customForm().addEventListener("submit", (ev) => {
    ev.preventDefault();
    useCustom();
  });
  tfForm().addEventListener("submit", (ev) => {
    ev.preventDefault();
    useTf();
  });
  store.on("running", (running) => {
    sel.disabled = running;
    for (const el of $$("input, select, textarea, button", paramsHost())) el.disabled = running;
    for (const el of $$("input, select, textarea, button", customForm())) el.disabled = running;
    for (const el of $$("input, select, textarea, button", tfForm())) el.disabled = running;
  });
}

/** The plant spec the controls describe: the id, or `{id, params}` when the plant has parameters. */
export function currentSpec() {
  const id = select().value;
  if (isCustom(id)) return null;
  return plantSpec(id, parametersOf(id), params ? params.read() : {});
}

async function onSelect(newPlant) {
  const id = select().value;
  if (newPlant) buildParams(id);
  customForm().hidden = id !== CUSTOM;
  tfForm().hidden = id !== CUSTOM_TF;
  clearErrors(card());
  if (id === CUSTOM_TF) {
    if (!$('[data-tf="G"]').value.trim()) prefillTf();
    replace($("[data-plant-info]"), h("p", { class: "hint" }, "Paste a transfer-function matrix and press “Use this model”."));
    return;
  }
  if (id === CUSTOM) {
    const ta = $('[data-cp="A"]');
    if (!ta.value.trim()) prefillCustom();
    replace($("[data-plant-info]"), h("p", { class: "hint" }, "Paste a model and press “Use this model”."));
    return;
  }
  await loadPlant(currentSpec());
}

/**
 * Load a plant by spec (id, {id, params}, a state-space or transfer-function dict), put it in
 * the store. `remap(loc)` may move an error's location to the field that shows it.
 */
export async function loadPlant(spec, remap = (loc) => loc) {
  const info = $("[data-plant-info]");
  info.classList.add("loading");
  try {
    const doc = typeof spec === "string" ? await api.plant(spec) : await api.describePlant(spec);
    store.set("plantSpec", spec);
    store.set("plant", doc);
    renderInfo(doc);
    return doc;
  } catch (err) {
    if (err instanceof ApiError && err.fieldErrors.length) {
      const rest = showApiErrors(err.fieldErrors.map((e) => ({ ...e, loc: remap(e.loc) })), [card()]);
      if (rest.length) setActionError(rest.join(" "));
    } else {
      setActionError(err.message);
    }
    throw err;
  } finally {
    info.classList.remove("loading");
  }
}

function setActionError(msg) {
  const el = $(tfForm().hidden ? '[data-action-error="plant"]' : '[data-action-error="plant-tf"]');
  el.textContent = msg || "";
  if (msg && customForm().hidden && tfForm().hidden) {
    // The error concerns the plant choice itself: show it at the select.
    showFieldError(select(), msg);
    el.textContent = "";
  }
}

/** Show a spec in the controls (used when reopening a saved session). */
export async function selectSpec(spec) {
  clearErrors(card());
  if (typeof spec === "string") {
    select().value = spec;
  } else if (spec && spec.type === "state-space") {
    select().value = CUSTOM;
    fillCustom(spec);
  } else if (spec && spec.type === "transfer-function") {
    select().value = CUSTOM_TF;
    fillTf(spec);
  } else if (spec && spec.id) {
    select().value = spec.id;
  }
  buildParams(select().value, (spec && spec.params) || {});
  customForm().hidden = select().value !== CUSTOM;
  tfForm().hidden = select().value !== CUSTOM_TF;
  return loadPlant(spec, spec && spec.type === "transfer-function" ? tfLoc : undefined);
}

function prefillCustom() {
  // A mass-spring-damper as a starting point: x = (position, velocity), one force input.
  fillCustom({
    A: [[0, 1], [-2, -0.5]], B: [[0], [1]], C: [[1, 0]], dt: 0.01, domain: "continuous",
    input_names: ["force"], output_names: ["position"],
  });
}

function fillCustom(spec) {
  $('[data-cp="A"]').value = matrixToText(spec.A);
  $('[data-cp="B"]').value = matrixToText(spec.B);
  $('[data-cp="C"]').value = matrixToText(spec.C);
  $('[data-cp="D"]').value = spec.D ? matrixToText(spec.D) : "";
  $('[data-cp="dt"]').value = spec.dt ?? 0.01;
  $('[data-cp="domain"]').value = spec.domain || "continuous";
  $('[data-cp="input_names"]').value = (spec.input_names || []).join(", ");
  $('[data-cp="output_names"]').value = (spec.output_names || []).join(", ");
}

function readCustom() {
  const errors = [];
  const spec = { type: "state-space" };
  for (const key of ["A", "B", "C", "D"]) {
    const el = $(`[data-cp="${key}"]`);
    if (key === "D" && !el.value.trim()) continue;
    try {
      spec[key] = parseMatrix(el.value);
    } catch (e) {
      errors.push({ el, msg: e.message });
    }
  }
  const dt = readNumber($('[data-cp="dt"]'), errors, { required: true });
  if (dt !== undefined) spec.dt = dt;
  spec.domain = $('[data-cp="domain"]').value;
  for (const key of ["input_names", "output_names"]) {
    const names = $(`[data-cp="${key}"]`).value.split(",").map((s) => s.trim()).filter(Boolean);
    if (names.length) spec[key] = names;
  }
  return { spec, errors };
}

async function useCustom() {
  clearErrors(card());
  $('[data-action-error="plant"]').textContent = "";
  const { spec, errors } = readCustom();
  if (errors.length) {
    for (const e of errors) showFieldError(e.el, e.msg);
    errors[0].el.focus();
    return;
  }
  try {
    await loadPlant(spec);
  } catch {
    /* shown at the fields */
  }
}

function prefillTf() {
  // The Wood–Berry column (Wood & Berry 1973) in MATLAB's notation, minutes.
  $('[data-tf="G"]').value = "[tf(12.8,[16.7 1],'InputDelay',1) tf(-18.9,[21 1],'InputDelay',3);\n"
    + " tf(6.6,[10.9 1],'InputDelay',7) tf(-19.4,[14.4 1],'InputDelay',3)]";
  $('[data-tf="dt"]').value = 1;
  $('[data-tf="time_unit"]').value = "min";
  $('[data-tf="input_names"]').value = "reflux, steam";
  $('[data-tf="output_names"]').value = "distillate, bottoms";
}

function fillTf(spec) {
  $('[data-tf="G"]').value = tfMatrixToText(spec);
  $('[data-tf="dt"]').value = spec.dt ?? 1;
  $('[data-tf="time_unit"]').value = spec.time_unit || "s";
  $('[data-tf="input_names"]').value = (spec.input_names || []).join(", ");
  $('[data-tf="output_names"]').value = (spec.output_names || []).join(", ");
}

/** The API names the matrix cell (plant.num.i.j, plant.den…, plant.delay…): show it at G(s). */
function tfLoc(loc) {
  return loc[0] === "plant" && ["num", "den", "delay"].includes(loc[1]) ? ["plant", "tf"] : loc;
}

function readTf() {
  const errors = [];
  const spec = { type: "transfer-function" };
  const g = $('[data-tf="G"]');
  try {
    Object.assign(spec, parseTfMatrix(g.value));
  } catch (e) {
    errors.push({ el: g, msg: e.message });
  }
  const dt = readNumber($('[data-tf="dt"]'), errors, { required: true });
  if (dt !== undefined) spec.dt = dt;
  spec.time_unit = $('[data-tf="time_unit"]').value;
  for (const key of ["input_names", "output_names"]) {
    const names = $(`[data-tf="${key}"]`).value.split(",").map((s) => s.trim()).filter(Boolean);
    if (names.length) spec[key] = names;
  }
  return { spec, errors };
}

async function useTf() {
  clearErrors(card());
  $('[data-action-error="plant-tf"]').textContent = "";
  const { spec, errors } = readTf();
  if (errors.length) {
    for (const e of errors) showFieldError(e.el, e.msg);
    errors[0].el.focus();
    return;
  }
  try {
    await loadPlant(spec, tfLoc);
  } catch {
    /* shown at the fields */
  }
}

function channelTable(title, channels) {
  return h(
    "table",
    { class: "channels" },
    h("caption", {}, title),
    h("thead", {}, h("tr", {}, h("th", { attrs: { scope: "col" } }, "name"), h("th", { attrs: { scope: "col" } }, "unit"))),
    h("tbody", {}, channels.map((c) => h("tr", {}, h("td", {}, c.name), h("td", {}, c.unit || "—")))),
  );
}

function renderInfo(doc) {
  const info = $("[data-plant-info]");
  const facts = h(
    "p",
    { class: "facts small" },
    `${doc.linear ? "Linear" : "Nonlinear"} · ${doc.n_states} states · ${doc.inputs.length} inputs · ${doc.outputs.length} outputs · Δt = ${fmt(doc.dt)} ${doc.time_unit || "s"}`
      + (doc.delay_samples ? ` · dead times ${doc.delay_samples.map((r) => r.join(" ")).join("; ")} samples` : ""),
  );
  const parts = [
    doc.description ? h("p", { class: "small muted" }, doc.description) : null,
    facts,
    h("div", { class: "channel-tables" }, channelTable("Inputs u", doc.inputs), channelTable("Outputs y", doc.outputs)),
  ];
  const model = doc.model || doc.linearization;
  if (model) {
    const states = Array.isArray(doc.states) && doc.states.length
      ? doc.states
      : Array.from({ length: doc.n_states }, (_, i) => ({ name: `x${i + 1}` }));
    parts.push(
      h(
        "details",
        { class: "advanced" },
        h("summary", {}, doc.model ? "Model A, B, C, D (continuous)" : "Linearization A, B, C, D at the operating point"),
        h(
          "div",
          { class: "model-grid" },
          matrixTable(model.A, { caption: "A", rows: states, cols: states, digits: 3 }),
          matrixTable(model.B, { caption: "B", rows: states, cols: doc.inputs, digits: 3 }),
          matrixTable(model.C, { caption: "C", rows: doc.outputs, cols: states, digits: 3 }),
          model.D ? matrixTable(model.D, { caption: "D", rows: doc.outputs, cols: doc.inputs, digits: 3 }) : null,
        ),
      ),
    );
  }
  if (doc.jacobian) {
    parts.push(
      h(
        "div",
        { class: "exact-j" },
        h("span", { class: "label-like" }, doc.linear ? "Exact one-step Jacobian J = HΓ" : "One-step Jacobian J = HΓ of the linearization"),
        matrixTable(doc.jacobian, { rows: doc.outputs, cols: doc.inputs }),
        h("p", { class: "hint" }, `Rows: outputs (${doc.outputs.map(channelLabel).join(", ")}); columns: inputs (${doc.inputs.map(channelLabel).join(", ")}).`),
      ),
    );
  }
  replace(info, parts);
}
