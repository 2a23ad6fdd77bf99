/** Scenario card: duration, control start, disturbance, noise, seed; filled with the plant default. */

import { $, $$ } from "../dom.js";
import { vectorField, readNumber, clearErrors } from "../fields.js";
import { scenarioDefaults, stateChannels } from "../defaults.js";
import { store } from "../store.js";

const form = () => $("[data-scenario-form]");
const vectors = {};
let plantDoc = null;

export function initScenario() {
  $("[data-dist-type]").addEventListener("change", showDisturbance);
  $("[data-scenario-reset]").addEventListener("click", () => {
    if (plantDoc) fillScenario(scenarioDefaults(plantDoc));
  });
  store.on("plant", (doc) => build(doc));
  store.on("running", (running) => {
    for (const el of $$("input, select, textarea, button", form())) el.disabled = running;
  });
}

function build(doc) {
  plantDoc = doc;
  const inUnit = (ch) => ch.unit || "";
  vectors.waveAmp = vectorField($('[data-vector="wave-amplitude"]'), {
    legend: "Wave amplitude, per input", prefix: "Amplitude", loc: "scenario.disturbance.amplitude",
    channels: doc.inputs, unit: inUnit,
  });
  vectors.wavePhase = vectorField($('[data-vector="wave-phase"]'), {
    legend: "Wave phase, per input", prefix: "Phase", loc: "scenario.disturbance.phase",
    channels: doc.inputs, unit: () => "rad",
  });
  vectors.stepAmp = vectorField($('[data-vector="step-amplitude"]'), {
    legend: "Step amplitude, per input", prefix: "Step", loc: "scenario.disturbance.amplitude",
    channels: doc.inputs, unit: inUnit,
  });
  vectors.noise = vectorField($('[data-vector="noise"]'), {
    legend: "Measurement noise σ, per output", prefix: "Noise σ", loc: "scenario.noise_std",
    channels: doc.outputs, unit: (ch) => ch.unit || "", min: 0,
    hint: "Gaussian noise added to each measured output (0 for none).",
  });
  vectors.x0 = vectorField($('[data-vector="x0"]'), {
    legend: "Initial state x0", prefix: "x0", loc: "scenario.x0", channels: stateChannels(doc), unit: (ch) => ch.unit || "",
  });
  vectors.u0 = vectorField($('[data-vector="u0"]'), {
    legend: "Operating-point input u0", prefix: "u0", loc: "scenario.u0", channels: doc.inputs, unit: inUnit,
  });
  vectors.reference = vectorField($('[data-vector="reference"]'), {
    legend: "Reference d (per output)", prefix: "Reference", loc: "scenario.reference", channels: doc.outputs,
    unit: (ch) => ch.unit || "",
  });
  const name = scenarioDefaults(doc).name;
  $("[data-scenario-name]").textContent = name ? `default: ${name}` : "";
  fillScenario(scenarioDefaults(doc));
}

function setNum(sel, v) {
  $(sel).value = v === undefined || v === null ? "" : String(v);
}

/** Put a scenario document into the form (missing fields become blank = plant default). */
export function fillScenario(sc) {
  clearErrors(form());
  setNum("#sc-duration", sc.duration);
  setNum("#sc-control-start", sc.control_start);
  setNum("#sc-seed", sc.seed);
  const d = sc.disturbance || { type: "none" };
  $("[data-dist-type]").value = ["none", "wave", "step"].includes(d.type) ? d.type : "none";
  setNum("#sc-freq", d.type === "wave" ? d.frequency : "");
  setNum("#sc-step-time", d.type === "step" ? d.time : "");
  vectors.waveAmp.set(d.type === "wave" ? d.amplitude : null);
  vectors.wavePhase.set(d.type === "wave" ? d.phase : null);
  vectors.stepAmp.set(d.type === "step" ? d.amplitude : null);
  vectors.noise.set(sc.noise_std);
  vectors.x0.set(sc.x0);
  vectors.u0.set(sc.u0);
  vectors.reference.set(sc.reference);
  showDisturbance();
}

function showDisturbance() {
  const type = $("[data-dist-type]").value;
  for (const el of $$("[data-dist]")) el.hidden = el.dataset.dist !== type;
}

/** Read the form into a scenario body; blank fields are left out (the plant default applies). */
export function readScenario(errors) {
  const sc = {};
  const num = (sel, key, opts) => {
    const v = readNumber($(sel), errors, opts);
    if (v !== undefined) sc[key] = v;
  };
  num("#sc-duration", "duration");
  num("#sc-control-start", "control_start");
  num("#sc-seed", "seed", { integer: true });
  const type = $("[data-dist-type]").value;
  if (type === "none") sc.disturbance = { type: "none" };
  else if (type === "wave") {
    const d = { type: "wave" };
    const a = vectors.waveAmp.read(errors);
    const p = vectors.wavePhase.read(errors);
    const f = readNumber($("#sc-freq"), errors);
    if (a) d.amplitude = a;
    if (p) d.phase = p;
    if (f !== undefined) d.frequency = f;
    sc.disturbance = d;
  } else {
    const d = { type: "step" };
    const a = vectors.stepAmp.read(errors);
    const t = readNumber($("#sc-step-time"), errors);
    if (a) d.amplitude = a;
    if (t !== undefined) d.time = t;
    sc.disturbance = d;
  }
  for (const key of ["noise", "x0", "u0", "reference"]) {
    const v = vectors[key].read(errors);
    if (v) sc[key === "noise" ? "noise_std" : key] = v;
  }
  return sc;
}

export const scenarioScope = () => $('[data-scope="scenario"]');
