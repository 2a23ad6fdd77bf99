/** Jacobian card and panel: run the probe, plot it, show Ĵ beside the true J; edit the Ĵ used for learning. */

import { api, ApiError } from "../api.js";
import { $, $$, h, replace, fmt } from "../dom.js";
import { vectorField, readNumber, clearErrors, showApiErrors, showLocalErrors } from "../fields.js";
import { matrixEditor, matrixTable } from "../matrix.js";
import { probeDefaults, paperJacobian } from "../defaults.js";
import { show, probeFigure, purge, downloadPng } from "../plots.js";
import { store } from "../store.js";
import { normaliseTrace } from "./trajectory.js";

const vectors = {};
let editor = null;
let plantDoc = null;
const plotEl = () => $('[data-plot="probe"]');
const errorLine = () => $('[data-action-error="probe"]');
const scopes = () => [$('[data-scope="plant"]'), $("[data-probe-form]")];

export function initProbe() {
  $("[data-probe-run]").addEventListener("click", runProbe);
  $("[data-jhat-exact]").addEventListener("click", () => plantDoc && setJacobian(
    plantDoc.jacobian, plantDoc.linear ? "exact J = HΓ of the model" : "J = HΓ of the linearization"));
  $("[data-jhat-eq33]").addEventListener("click", () => setJacobian(paperJacobian(plantDoc), "paper eq. 33"));
  $("[data-jhat-clear]").addEventListener("click", () => setJacobian(null));
  $('[data-png="probe"]').addEventListener("click", () => downloadPng(plotEl(), "pidlab-probe", "Jacobian experiment: probe pulses and responses"));
  store.on("plant", build);
  store.on("running", (running) => {
    for (const el of $$("input, select, button", $('[data-scope="probe"]'))) {
      if (!el.matches("[data-png]")) el.disabled = running;
    }
  });
}

function build(doc) {
  plantDoc = doc;
  const d = probeDefaults(doc);
  const inUnit = (ch) => ch.unit || "";
  vectors.u0 = vectorField($('[data-vector="probe-u0"]'), {
    legend: "Operating point u0", prefix: "u0", loc: "u0", channels: doc.inputs, unit: inUnit, values: d.u0,
  });
  vectors.delta = vectorField($('[data-vector="probe-delta"]'), {
    legend: "Pulse size Δu", prefix: "Δu", loc: "delta_u", channels: doc.inputs, unit: inUnit, values: d.delta_u,
  });
  vectors.noise = vectorField($('[data-vector="probe-noise"]'), {
    legend: "Measurement noise σ during the probe", prefix: "Probe noise σ", loc: "noise_std", channels: doc.outputs,
    unit: (ch) => ch.unit || "", values: d.noise_std, min: 0,
  });
  const set = (sel, v) => ($(sel).value = v === undefined || v === null ? "" : String(v));
  set("#pr-settle", d.settle_time);
  set("#pr-spacing", d.spacing);
  set("#pr-repeats", d.repeats ?? 1);
  set("#pr-seed", d.seed ?? 0);
  $("#pr-method").value = d.method || "one-step";

  editor = matrixEditor($("[data-jhat-editor]"), {
    rows: doc.outputs, cols: doc.inputs, name: "Ĵ", loc: "jacobian", labelledBy: "jhat-label",
    onInput: () => {
      $("[data-jhat-source]").textContent = editor.isEmpty() ? sourceNote(null) : "typed by hand";
      store.set("jacobian", editor.isEmpty() ? null : "typed");
    },
  });
  $("[data-jhat-exact]").hidden = !doc.jacobian;
  $("[data-jhat-exact]").textContent = doc.linear ? "Use exact J" : "Use J of the linearization";
  $("[data-jhat-eq33]").hidden = !paperJacobian(doc);
  clearErrors($('[data-scope="probe"]'));
  errorLine().textContent = "";
  setJacobian(null);
  store.set("probe", null);
  renderProbe(null);
}

const sourceNote = (source) => source || "empty: the server runs the default probe when learning starts";

/** Put `M` (or nothing) in the Ĵ editor and say where it came from. */
export function setJacobian(M, source) {
  if (!editor) return;
  editor.set(M);
  clearErrors($('[data-scope="jacobian"]'));
  $("[data-jhat-source]").textContent = sourceNote(M ? source : null);
  store.set("jacobian", M ? M : null);
}

/** The Jacobian for a request: the typed matrix, or "probe" when the editor is empty. */
export function readJacobian(errors) {
  if (!editor || editor.isEmpty()) return "probe";
  return editor.read(errors);
}

function readProbe(errors) {
  const body = { plant: store.get("plantSpec") };
  const u0 = vectors.u0.read(errors);
  const du = vectors.delta.read(errors);
  const noise = vectors.noise.read(errors);
  if (u0) body.u0 = u0;
  if (du) body.delta_u = du;
  if (noise) body.noise_std = noise;
  const num = (sel, key, opts) => {
    const v = readNumber($(sel), errors, opts);
    if (v !== undefined) body[key] = v;
  };
  num("#pr-settle", "settle_time");
  num("#pr-spacing", "spacing");
  num("#pr-repeats", "repeats", { integer: true });
  num("#pr-seed", "seed", { integer: true });
  body.method = $("#pr-method").value;
  return body;
}

async function runProbe() {
  const btn = $("[data-probe-run]");
  clearErrors(...scopes());
  errorLine().textContent = "";
  const errors = [];
  const body = readProbe(errors);
  if (showLocalErrors(errors)) return;
  btn.disabled = true;
  btn.classList.add("busy");
  try {
    const result = await api.probe(body);
    store.set("probe", result);
    renderProbe(result, body);
    setJacobian(
      result.jacobian,
      result.relative_error !== null && result.relative_error !== undefined
        ? `from the probe (relative error ${fmt(100 * result.relative_error, 3)} %)`
        : "from the probe",
    );
  } catch (err) {
    if (err instanceof ApiError) {
      const rest = showApiErrors(err.fieldErrors, scopes());
      if (rest.length || !err.fieldErrors.length) errorLine().textContent = rest.length ? rest.join(" ") : err.message;
    } else {
      errorLine().textContent = String(err.message || err);
    }
  } finally {
    btn.disabled = store.get("running");
    btn.classList.remove("busy");
  }
}

function renderProbe(result, body) {
  const el = plotEl();
  const doc = plantDoc;
  if (!doc) return;
  if (!result) {
    const summary = $('[data-summary="probe"]');
    if (summary) summary.textContent = "";
    purge(el);
    show(el, probeFigure(null, doc.inputs, doc.outputs));
    replace($("[data-probe-matrices]"), h("p", { class: "muted small" }, "Ĵ, the exact J and their relative error appear here."));
    return;
  }
  const trace = normaliseTrace(result.trace);
  const settle = body && body.settle_time !== undefined ? body.settle_time : probeDefaults(doc).settle_time;
  const spacing = body && body.spacing !== undefined ? body.spacing : probeDefaults(doc).spacing;
  const pulses = Array.isArray(result.pulse_times)
    ? result.pulse_times
    : settle !== undefined && spacing !== undefined ? doc.inputs.map((_, j) => settle + j * spacing) : [];
  show(el, probeFigure(trace, doc.inputs, doc.outputs, pulses));
  const summary = $('[data-summary="probe"]');
  if (summary) {
    summary.textContent = `Each input pulsed for one sample (at t = ${pulses.map((x) => fmt(x)).join(", ")} s) from a settled ` +
      `operating point; Ĵ is the next-sample change of each output per unit of input (see the table).`;
  }

  const parts = [
    matrixTable(result.jacobian, { caption: "Ĵ (estimated)", rows: doc.outputs, cols: doc.inputs, className: "jhat-table" }),
  ];
  if (result.true_jacobian) {
    parts.push(matrixTable(result.true_jacobian, { caption: "J (exact, HΓ)", rows: doc.outputs, cols: doc.inputs }));
  }
  const err = result.relative_error;
  parts.push(
    h(
      "p",
      { class: "rel-error" },
      h("span", { class: "muted" }, "relative error ‖Ĵ − J‖ / ‖J‖ "),
      h("strong", { dataset: { relError: "" } }, err === null || err === undefined ? "— (no exact J for this plant)" : `${fmt(100 * err, 3)} %`),
    ),
  );
  if (result.y0) {
    parts.push(h("p", { class: "small muted" }, `settled y = (${result.y0.map((v) => fmt(v)).join(", ")})`));
  }
  replace($("[data-probe-matrices]"), parts);
}
