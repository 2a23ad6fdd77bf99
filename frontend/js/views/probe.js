/**
 * Jacobian card and panel: run the probe (one-step, horizon h / auto, or impulse response with
 * L Markov parameters), plot it, show Ĵ beside the true J (and M_1…M_L); edit the Ĵ used for
 * learning. The gradient the learner will use follows the probe (readGradient).
 */

import { api, ApiError } from "../api.js";
import { $, $$, h, replace, fmt } from "../dom.js";
import { vectorField, readNumber, clearErrors, showApiErrors, showLocalErrors } from "../fields.js";
import { matrixEditor, matrixTable } from "../matrix.js";
import { probeDefaults, paperJacobian } from "../defaults.js";
import { show, probeFigure, markovFigure, purge, downloadPng } from "../plots.js";
import { store } from "../store.js";
import { normaliseTrace } from "./trajectory.js";

const vectors = {};
let editor = null;
let plantDoc = null;
/** The gradient beside Ĵ: null (one-step), {kind: "horizon", horizon}, {kind: "impulse", markov}. */
let gradient = null;
const plotEl = () => $('[data-plot="probe"]');
const errorLine = () => $('[data-action-error="probe"]');
const scopes = () => [$('[data-scope="plant"]'), $("[data-probe-form]")];

export function initProbe() {
  $("[data-probe-run]").addEventListener("click", runProbe);
  $("#pr-read").addEventListener("change", showReadFields);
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
  $("#pr-read").value = "one-step";
  $("#pr-horizon").value = "auto";
  $("#pr-L").value = "";
  showReadFields();

  editor = matrixEditor($("[data-jhat-editor]"), {
    rows: doc.outputs, cols: doc.inputs, name: "Ĵ", loc: "jacobian", labelledBy: "jhat-label",
    onInput: () => {
      if (gradient && gradient.kind === "impulse") gradient = null; // a typed Ĵ is a Jacobian
      $("[data-jhat-source]").textContent = editor.isEmpty() ? sourceNote(null) : "typed by hand";
      renderGradientNote();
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

/** Put `M` (or nothing) in the Ĵ editor and say where it came from; `grad` is the gradient
 * that goes with it (a probe's horizon or Markov parameters), null for the one-step Ĵ. */
export function setJacobian(M, source, grad = null) {
  if (!editor) return;
  gradient = M ? grad : null;
  editor.set(M);
  clearErrors($('[data-scope="jacobian"]'));
  $("[data-jhat-source]").textContent = sourceNote(M ? source : null);
  renderGradientNote();
  store.set("jacobian", M ? M : null);
}

/** The Jacobian for a request: the typed matrix, or "probe" when the editor is empty (or the
 * impulse gradient, which uses the Markov parameters instead). */
export function readJacobian(errors) {
  if (!editor || editor.isEmpty() || (gradient && gradient.kind === "impulse")) return "probe";
  return editor.read(errors);
}

/** Session/convergence body fields for the gradient in use: {}, {horizon} or {gradient}. */
export function readGradient() {
  if (!gradient || !editor || editor.isEmpty()) return {};
  if (gradient.kind === "impulse") return { gradient: { type: "impulse", markov: gradient.markov } };
  return { horizon: gradient.horizon };
}

/** The learning card's line saying which gradient the learner will use. */
function renderGradientNote() {
  const el = $("[data-gradient-note]");
  if (!el) return;
  let text = "Gradient: one-step Ĵ (the paper's eqs. 27/29/31), regressor one sample back.";
  if (gradient && gradient.kind === "impulse") {
    text = `Gradient: impulse response M_1…M_${gradient.markov.length} from the probe, ` +
      `ΔK = η Σ_j M_jᵀ W e ξᵀ(t−j) (about ${gradient.markov.length}× the one-step work per sample).`;
  } else if (gradient && gradient.kind === "horizon") {
    const hs = [...new Set(gradient.horizon.flat())].sort((a, b) => a - b);
    const which = hs.length === 1 ? `h = ${hs[0]}` : `h per pair ${hs[0]}…${hs[hs.length - 1]}`;
    text = `Gradient: horizon Ĵ_h (${which}), each pair's regressor delayed by its h.`;
  }
  el.textContent = text;
  el.dataset.gradient = gradient ? gradient.kind : "one-step";
}

function showReadFields() {
  const kind = $("#pr-read").value;
  for (const el of $$("[data-read-field]")) el.hidden = el.dataset.readField !== kind;
  $("#pr-method").disabled = kind === "impulse" || store.get("running");
}

/** The probe's horizon field: "auto" or a whole number of samples. */
function readHorizon(errors) {
  const input = $("#pr-horizon");
  const raw = input.value.trim().toLowerCase();
  if (raw === "" || raw === "auto") return "auto";
  return readNumber(input, errors, { integer: true });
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
  const read = $("#pr-read").value;
  if (read === "horizon") {
    const hor = readHorizon(errors);
    if (hor !== undefined) body.horizon = hor;
  } else if (read === "impulse") {
    body.method = "impulse";
    num("#pr-L", "L", { integer: true });
  }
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
    const multi = Array.isArray(result.horizon) && result.horizon.flat().some((hh) => hh !== 1);
    const grad = result.markov ? { kind: "impulse", markov: result.markov }
      : multi ? { kind: "horizon", horizon: result.horizon } : null;
    const what = result.markov ? "M̂_1 of the impulse probe" : multi ? "the horizon probe" : "the probe";
    setJacobian(
      result.jacobian,
      result.relative_error !== null && result.relative_error !== undefined
        ? `from ${what} (relative error ${fmt(100 * result.relative_error, 3)} %)`
        : `from ${what}`,
      grad,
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
  purge($('[data-plot="markov"]'));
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
  const multi = Array.isArray(result.horizon) && result.horizon.flat().some((hh) => hh !== 1);
  if (summary && result.markov) {
    summary.textContent = `From t = ${fmt(pulses[0])} s every input steps ±Δu at random each sample (seeded); ` +
      `M_1…M_${result.L} are fitted by least squares to the outputs (plot and tables beside).`;
  } else if (summary) {
    summary.textContent = `Each input pulsed for one sample (at t = ${pulses.map((x) => fmt(x)).join(", ")} s) from a settled ` +
      `operating point; Ĵ is the change of each output ${multi ? "h samples later (h per pair in the table)" : "at the next sample"} ` +
      "per unit of input (see the table).";
  }

  const caption = result.markov ? "M̂_1 (first Markov parameter)" : multi ? "Ĵ_h (estimated)" : "Ĵ (estimated)";
  const parts = [
    matrixTable(result.jacobian, { caption, rows: doc.outputs, cols: doc.inputs, className: "jhat-table" }),
  ];
  if (result.true_jacobian) {
    const exact = result.markov ? "M_1 (exact, HΓ)" : multi ? "J_h (exact, HΦ^(h−1)Γ)" : "J (exact, HΓ)";
    parts.push(matrixTable(result.true_jacobian, { caption: exact, rows: doc.outputs, cols: doc.inputs }));
  }
  if (multi) {
    parts.push(matrixTable(result.horizon, { caption: "horizon h per pair [samples]", rows: doc.outputs, cols: doc.inputs }));
  }
  if (result.markov) {
    const plot = h("div", { class: "plot", dataset: { plot: "markov" }, attrs: { role: "img", "aria-label": "Markov parameters" } });
    parts.push(h("figure", { class: "plot-card markov-card" },
      h("figcaption", {}, h("span", {}, `Markov parameters M_1…M_${result.L} (dotted: the model's)`)), plot));
    queueMicrotask(() => show(plot, markovFigure(result.markov, result.true_markov, doc.inputs, doc.outputs)));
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
