/** Learning card: weights W_P/W_I/W_D, η with its live convergence verdict, initial gains, episodes. */

import { api } from "../api.js";
import { $, $$, fmt, debounce } from "../dom.js";
import { vectorField, readNumber, clearErrors } from "../fields.js";
import { sessionDefaults, paperGains, plantKey, weightVector } from "../defaults.js";
import { zeros } from "../matrix.js";
import { store } from "../store.js";
import { TERMINAL } from "../status.js";
import { readJacobian, readGradient } from "./probe.js";
import { readScenario } from "./scenario.js";
import { boundaryWords, settingsKey } from "../boundary.js";
import { setTimeUnit } from "../plots.js";

const vectors = {};
let plantDoc = null;
let inflight = null;
const form = () => $("[data-learning-form]");

export function initLearning({ onStart, onStop }) {
  form().addEventListener("submit", (ev) => {
    ev.preventDefault();
    onStart();
  });
  $("[data-stop]").addEventListener("click", () => onStop());
  $("#ln-eta").addEventListener("input", scheduleConvergence);
  $("[data-boundary-run]").addEventListener("click", measureBoundary);
  form().addEventListener("input", showBoundary);
  form().addEventListener("change", showBoundary);
  $("[data-jhat-editor]").addEventListener("input", scheduleConvergence);
  store.on("jacobian", scheduleConvergence);
  store.on("plant", build);
  store.on("lastGains", offerLastGains);
  store.on("running", (running) => {
    for (const el of $$("input, select", form())) el.disabled = running;
    $("[data-start]").disabled = running;
  });
}

function build(doc) {
  plantDoc = doc;
  const d = sessionDefaults(doc);
  const w = d.weights || {};
  const mk = (key, legend) =>
    vectorField($(`[data-vector="${key}"]`), {
      legend, prefix: key, loc: `weights.${key}`, channels: doc.outputs, min: 0,
      values: weightVector(w[key]) || doc.outputs.map(() => 0),
    });
  vectors.W_P = mk("W_P", "W_P — proportional weight, per output");
  vectors.W_I = mk("W_I", "W_I — integral weight, per output");
  vectors.W_D = mk("W_D", "W_D — derivative weight, per output");
  $("#ln-eta").value = d.eta ?? 1;
  $("#ln-episodes").value = d.max_episodes ?? 52;
  const eq40 = $("[data-eq40]");
  eq40.hidden = eq40.disabled = !paperGains(doc);
  $("[data-init-gains]").value = "zero";
  $("[data-integral-start]").value = "control_start";
  $("[data-derivative]").value = "error";
  for (const el of $$("[data-time-unit]")) el.textContent = doc.time_unit || "s";
  setTimeUnit(doc.time_unit);
  measured = null;
  showBoundary();
  offerLastGains(store.get("lastGains"));
  primeLastGains(doc);
  clearErrors(form());
  $('[data-action-error="session"]').textContent = "";
  scheduleConvergence();
}

/** After a reload, "last learned" comes from the newest finished session on this plant. */
async function primeLastGains(doc) {
  const spec = store.get("plantSpec");
  const last = store.get("lastGains");
  if (last && last.key === plantKey(spec)) return;
  try {
    const items = await api.sessions();
    const hit = items.find((it) => it.plant === doc.id && it.n_episodes > 0 && TERMINAL.has(it.status));
    if (!hit) return;
    const saved = await api.session(hit.id);
    if (store.get("plantSpec") !== spec || !saved.gains) return;
    if (plantKey(saved.plant || (saved.request || {}).plant) !== plantKey(spec)) return;
    if (store.get("lastGains") && store.get("lastGains").key === plantKey(spec)) return;
    store.set("lastGains", { key: plantKey(spec), gains: saved.gains, label: `${saved.status}, ${(saved.episodes || []).length} episodes` });
  } catch {
    /* no history: "last learned" stays unavailable */
  }
}

function offerLastGains(last) {
  const opt = $('[data-init-gains] option[value="last"]');
  const ok = last && last.key === plantKey(store.get("plantSpec"));
  opt.disabled = !ok;
  opt.textContent = ok ? `last learned (${last.label})` : "last learned (none yet for this plant)";
  if (!ok && $("[data-init-gains]").value === "last") $("[data-init-gains]").value = "zero";
}

function initialGains() {
  const p = plantDoc.inputs.length;
  const q = plantDoc.outputs.length;
  const choice = $("[data-init-gains]").value;
  if (choice === "eq40" && paperGains(plantDoc)) return structuredClone(paperGains(plantDoc));
  const last = store.get("lastGains");
  if (choice === "last" && last) return structuredClone(last.gains);
  return { Kp: zeros(p, q), Ki: zeros(p, q), Kd: zeros(p, q) };
}

/** The POST /api/sessions body from the whole setup; problems go into `errors`. */
export function readSessionBody(errors) {
  const body = { plant: store.get("plantSpec") };
  body.scenario = readScenario(errors);
  const weights = {};
  for (const key of ["W_P", "W_I", "W_D"]) {
    const v = vectors[key].read(errors);
    if (v) weights[key] = v;
  }
  body.weights = weights;
  const eta = readNumber($("#ln-eta"), errors);
  if (eta !== undefined) body.eta = eta;
  const n = readNumber($("#ln-episodes"), errors, { integer: true });
  if (n !== undefined) body.max_episodes = n;
  body.jacobian = readJacobian(errors);
  Object.assign(body, readGradient()); // the probe's horizon or Markov parameters, if any
  body.initial_gains = initialGains();
  body.integral_start = $("[data-integral-start]").value;
  body.derivative = $("[data-derivative]").value;
  return body;
}

/** Put a saved session's request into the learning form. */
export function fillLearning(req) {
  if (!req) return;
  const w = req.weights || {};
  for (const key of ["W_P", "W_I", "W_D"]) if (w[key]) vectors[key].set(weightVector(w[key]));
  if (req.eta !== undefined) $("#ln-eta").value = req.eta;
  if (req.max_episodes !== undefined) $("#ln-episodes").value = req.max_episodes;
  $("[data-integral-start]").value = req.integral_start || "control_start";
  $("[data-derivative]").value = req.derivative || "error";
  scheduleConvergence();
  showBoundary();
}

/* --------------------------------------------------------- measured η boundary */

/** The last measurement: {result, key} (key: the session body without η it was measured for). */
let measured = null;
let boundaryCtrl = null;

async function measureBoundary() {
  const errors = [];
  const body = readSessionBody(errors);
  const busy = $("[data-boundary-busy]");
  if (errors.length) {
    busy.textContent = "Fix the highlighted fields first.";
    return;
  }
  if (boundaryCtrl) boundaryCtrl.abort();
  const ctrl = new AbortController();
  boundaryCtrl = ctrl;
  $("[data-boundary-run]").disabled = true;
  busy.textContent = "measuring… (runs the learning at a ladder of η)";
  try {
    const res = await api.boundary(body, ctrl.signal);
    if (ctrl.signal.aborted) return;
    measured = { result: res.measured, key: settingsKey(body) };
    busy.textContent = `measured in ${fmt(res.measured.seconds, 2)} s`;
  } catch (err) {
    if (err.name === "AbortError") return;
    const msg = err.fieldErrors && err.fieldErrors.length ? err.fieldErrors.map((e) => e.msg).join(" ") : err.message;
    busy.textContent = `could not measure: ${msg}`;
  } finally {
    if (boundaryCtrl === ctrl) boundaryCtrl = null;
    $("[data-boundary-run]").disabled = false;
    showBoundary();
  }
}

/** The boundary next to η: inside or outside, the episode where the next η up diverges. */
function showBoundary() {
  const box = $("[data-boundary]");
  const value = $("[data-boundary-value]");
  const verdictEl = $("[data-boundary-verdict]");
  if (!measured) {
    box.dataset.state = "unknown";
    value.textContent = "—";
    verdictEl.textContent = "Not measured yet: “Measure boundary” runs these settings' learning at a ladder of η and finds where it starts to diverge.";
    return;
  }
  const errors = [];
  const body = readSessionBody(errors);
  if (settingsKey(body) !== measured.key) {
    box.dataset.state = "stale";
    value.textContent = boundaryWords(measured.result).value;
    verdictEl.textContent = "The settings changed since the measurement (other than η): measure again.";
    return;
  }
  const words = boundaryWords(measured.result, body.eta);
  box.dataset.state = { inside: "ok", outside: "bad", between: "slow" }[words.state] || "unknown";
  box.dataset.where = words.state;
  value.textContent = words.value;
  verdictEl.textContent = words.text;
}

/* --------------------------------------------------------- convergence indicator */

const scheduleConvergence = debounce(updateConvergence, 120);

function convergenceBody() {
  const errors = [];
  const eta = readNumber($("#ln-eta"), errors);
  const jacobian = readJacobian(errors);
  if (errors.length || eta === undefined || !store.get("plantSpec")) return null;
  if (!(eta > 0)) return { invalid: "η must be positive: it scales every correction." };
  return { plant: store.get("plantSpec"), jacobian, eta, ...readGradient() };
}

async function updateConvergence() {
  const body = convergenceBody();
  if (inflight) inflight.abort();
  if (!body || body.invalid) {
    renderConvergence(null, body ? body.invalid : "Enter η (and a complete Ĵ) to see whether learning converges.");
    return;
  }
  const ctrl = new AbortController();
  inflight = ctrl;
  try {
    const c = await api.convergence(body, ctrl.signal);
    if (ctrl.signal.aborted) return;
    renderConvergence(c);
  } catch (err) {
    if (err.name === "AbortError") return;
    const msg = err.fieldErrors && err.fieldErrors.length ? err.fieldErrors.map((e) => e.msg).join(" ") : err.message;
    renderConvergence(null, msg);
  } finally {
    if (inflight === ctrl) inflight = null;
  }
}

/** ρ to read by eye: "1 − 2.1e-7" when it is within 1e-3 of 1. */
function fmtRho(rho) {
  const gap = 1 - rho;
  if (Math.abs(gap) < 1e-3 && gap !== 0) return `1 ${gap > 0 ? "−" : "+"} ${fmt(Math.abs(gap), 3)}`;
  return fmt(rho, 4);
}

/** A plain-words verdict from ρ and the η bound. */
export function verdict(c) {
  const rho = c.spectral_radius;
  const etaMax = c.eta_max;
  if (rho < 1) {
    if (1 - rho < 1e-3) {
      return `Eq. 21 holds, barely: ρ is just below 1, so each output correction removes only a small part of the error.${
        etaMax ? ` Eq. 21 allows any η below ${fmt(etaMax)}.` : ""
      } It does not promise the gain learning converges: see the measured boundary.`;
    }
    return "Eq. 21 holds: ρ < 1 for the output correction. It does not promise the gain learning converges: see the measured boundary.";
  }
  if (etaMax === null || etaMax === undefined || etaMax <= 0) {
    return "Will not converge for any η with this Ĵ: J Ĵᵀ has an eigenvalue that is not positive. Check the signs of Ĵ.";
  }
  return `Eq. 21 fails: ρ ≥ 1 at this η (its range is η < ${fmt(etaMax)}). This alone does not mean the gain learning diverges: see the measured boundary.`;
}

function renderConvergence(c, note) {
  if (c && typeof c.label === "string" && c.label) {
    $("[data-conv-label]").textContent = `A heuristic: ${c.label}`;
  }
  const rhoEl = $("[data-conv-rho]");
  const rangeEl = $("[data-conv-range]");
  const verdictEl = $("[data-conv-verdict]");
  const box = $("[data-convergence]");
  const safe = $("[data-conv-safe]");
  const mark = $("[data-conv-mark]");
  if (!c) {
    rhoEl.textContent = "—";
    rangeEl.textContent = "—";
    verdictEl.textContent = note || "";
    box.dataset.state = "unknown";
    safe.style.width = "0";
    mark.style.left = "0";
    return;
  }
  const rho = c.spectral_radius;
  rhoEl.textContent = fmtRho(rho);
  const etaMax = c.eta_max;
  rangeEl.textContent = etaMax ? `0 < η < ${fmt(etaMax)}` : "none";
  // The server words its verdict from the eigenvalues (wrong signs, singular J Ĵᵀ, ...).
  verdictEl.textContent = typeof c.verdict === "string" && c.verdict.includes(" ") ? c.verdict : verdict(c);
  box.dataset.state = rho < 1 ? (1 - rho < 1e-3 ? "slow" : "ok") : "bad";
  const eta = c.eta ?? Number($("#ln-eta").value);
  const scale = Math.max(etaMax ? 2 * etaMax : 0, 1.25 * eta, 1e-12);
  safe.style.width = `${etaMax ? Math.min(100, (100 * etaMax) / scale) : 0}%`;
  mark.style.left = `${Math.min(100, (100 * eta) / scale)}%`;
}
