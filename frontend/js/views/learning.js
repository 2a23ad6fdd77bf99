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
  return body;
}

/** Put a saved session's request into the learning form. */
export function fillLearning(req) {
  if (!req) return;
  const w = req.weights || {};
  for (const key of ["W_P", "W_I", "W_D"]) if (w[key]) vectors[key].set(weightVector(w[key]));
  if (req.eta !== undefined) $("#ln-eta").value = req.eta;
  if (req.max_episodes !== undefined) $("#ln-episodes").value = req.max_episodes;
  scheduleConvergence();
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
      return `Converges, slowly: ρ is just below 1, so each correction removes only a small part of the error.${
        etaMax ? ` Any η below ${fmt(etaMax)} is safe; a larger one learns faster.` : ""
      }`;
    }
    return "Converges: ρ < 1, so every correction shrinks the error.";
  }
  if (etaMax === null || etaMax === undefined || etaMax <= 0) {
    return "Will not converge for any η with this Ĵ: J Ĵᵀ has an eigenvalue that is not positive. Check the signs of Ĵ.";
  }
  return `Will not converge: ρ ≥ 1 at this η. Choose η below ${fmt(etaMax)}.`;
}

function renderConvergence(c, note) {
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
