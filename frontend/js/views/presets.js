/**
 * "Start here": the repository's examples (GET /api/presets) as cards; one click fills the Lab's
 * steps (plant, scenario, Ĵ, weights, η, episodes, initial gains) with a preset's body, and a
 * reset on each card puts the plant's defaults back. A simulation or probe preset also runs
 * as what it is (one simulation, one probe) from its card.
 */

import { api } from "../api.js";
import { $, $$, h, replace, fmt, channelLabel } from "../dom.js";
import { scenarioDefaults, sessionDefaults, paperGains, paperJacobian } from "../defaults.js";
import { store } from "../store.js";
import { selectSpec } from "./plant.js";
import { fillScenario } from "./scenario.js";
import { setJacobian } from "./probe.js";
import { fillLearning } from "./learning.js";

let presets = [];
let beforeFill = () => {};
const host = () => $("[data-presets]");
const note = () => $("[data-preset-note]");

/** `clear()` empties the Lab's session area before a preset fills the form. */
export async function initPresets({ clear } = {}) {
  beforeFill = clear || beforeFill;
  $("[data-learning-reset]").addEventListener("click", resetLearning);
  store.on("running", (running) => {
    for (const el of $$("button", host())) el.disabled = running;
    $("[data-learning-reset]").disabled = running;
  });
  try {
    presets = await api.presets();
  } catch (err) {
    replace(host(), h("p", { class: "muted small" }, `The ready-made examples could not be loaded: ${err.message}`));
    return;
  }
  replace(host(), presets.map(card));
}

const KIND_WORDS = {
  session: "learning session",
  simulation: "one simulation, no learning",
  probe: "Jacobian experiment",
};

function card(p) {
  const descId = `preset-desc-${p.id}`;
  return h(
    "article",
    { class: "preset-card", dataset: { presetId: p.id, kind: p.kind }, attrs: { role: "listitem" } },
    h(
      "button",
      {
        type: "button",
        class: "preset-use",
        attrs: { "aria-describedby": descId, "aria-pressed": "false" },
        on: { click: () => applyPreset(p) },
      },
      h("span", { class: "preset-title", id: `preset-title-${p.id}` }, p.title),
      h("span", { class: "preset-kind" }, KIND_WORDS[p.kind] || p.kind),
    ),
    h("p", { class: "preset-desc", id: descId }, p.description),
    h(
      "div",
      { class: "preset-actions" },
      h(
        "button",
        {
          type: "button",
          class: "btn tiny ghost",
          title: "Back to the defaults of this preset's plant",
          attrs: { "aria-describedby": `preset-title-${p.id}` },
          on: { click: () => resetTo(p) },
        },
        "Reset",
      ),
    ),
  );
}

/** Mark the card whose values the form holds (none after a reset). */
function markActive(id) {
  for (const el of $$(".preset-card", host())) {
    const on = el.dataset.presetId === id;
    el.dataset.active = String(on);
    el.querySelector(".preset-use").setAttribute("aria-pressed", String(on));
  }
}

/** The preset's scenario over the plant's default one (the server fills missing fields the same way). */
export function mergeScenario(defaults, given) {
  const out = { ...(defaults || {}), ...(given || {}) };
  if (given && given.disturbance) out.disturbance = { ...given.disturbance };
  return out;
}

const close = (a, b) =>
  Array.isArray(a) && Array.isArray(b) && a.length === b.length &&
  a.every((row, i) => (Array.isArray(row) ? close(row, b[i]) : Math.abs(row - b[i]) <= 1e-9 * Math.max(1, Math.abs(row))));

/** Does `controller` (a preset's PID) carry the paper's eq. 40 gains of `doc`? */
function isEq40(controller, doc) {
  const g = paperGains(doc);
  if (!g || !controller || controller.type !== "pid") return false;
  return ["Kp", "Kd"].every((k) => !controller[k] || close(controller[k], g[k]));
}

/** Fill every step with the preset's body; say what to press next. */
export async function applyPreset(p) {
  const body = p.body || {};
  beforeFill();
  const doc = await selectSpec(body.plant);
  if (!doc) return;
  const scenario = p.kind === "probe" ? null : mergeScenario(scenarioDefaults(doc), body.scenario);
  if (scenario) fillScenario(scenario);
  const learning = { ...sessionDefaults(doc) };
  for (const key of ["weights", "eta", "max_episodes"]) if (body[key] !== undefined) learning[key] = body[key];
  fillLearning(learning);
  if (Array.isArray(body.jacobian)) {
    const eq33 = paperJacobian(doc);
    setJacobian(body.jacobian, eq33 && close(body.jacobian, eq33) ? `paper eq. 33 (preset “${p.title}”)` : `from the preset “${p.title}”`);
  } else {
    setJacobian(null); // "probe" or none: the server runs the Jacobian experiment when learning starts
  }
  const init = $("[data-init-gains]");
  init.value = p.kind === "simulation" && isEq40(body.controller, doc) ? "eq40" : "zero";
  if (p.kind === "probe") fillProbe(body);
  markActive(p.id);
  say(p, doc);
}

/** The probe form's fields from a probe body (matched by their `data-loc`). */
function fillProbe(body) {
  const form = $("[data-probe-form]");
  for (const [key, value] of Object.entries(body)) {
    if (key === "plant") continue;
    if (Array.isArray(value)) {
      value.forEach((v, i) => {
        const el = form.querySelector(`[data-loc="${key}.${i}"]`);
        if (el) el.value = String(v);
      });
    } else {
      const el = form.querySelector(`[data-loc="${key}"]`);
      if (el) el.value = String(value);
    }
  }
  const details = $("[data-probe-settings]");
  if (details) details.open = true;
}

/** Session fields the Lab's form holds; a preset setting others cannot be run from the form as it is. */
const FORM_FIELDS = new Set(["plant", "scenario", "weights", "eta", "jacobian", "max_episodes", "initial_gains"]);

function say(p, doc) {
  const el = note();
  const desc = h("span", { class: "preset-desc-full" }, p.description);
  if (p.kind === "session") {
    const extra = Object.keys(p.body || {}).filter((k) => !FORM_FIELDS.has(k));
    const caveat = extra.length
      ? h("span", { class: "muted", dataset: { presetCaveat: "" } }, ` It also sets ${extra.join(", ")}, which the form does not hold: Start runs it without them; \`pidlab run examples/${p.file}\` runs it exactly.`)
      : null;
    replace(el, desc, `Filled from “${p.title}”. Press `, h("strong", {}, "Start learning"), " (step 4) to run it.", caveat);
    return;
  }
  const run = h(
    "button",
    { type: "button", class: "btn small primary", dataset: { presetRun: p.id }, on: { click: () => runPreset(p, doc, run) } },
    p.kind === "probe" ? "Run this probe" : "Run this simulation",
  );
  const what = p.kind === "probe"
    ? "The probe settings (step 3) hold its pulses; it measures Ĵ."
    : isEq40(p.body.controller, doc)
      ? "This is one simulation with fixed gains. The form now starts learning from these gains (initial gains: eq. 40)."
      : "This is one simulation with a fixed controller; the form holds its plant and scenario.";
  replace(el, desc, h("span", {}, `Filled from “${p.title}”. ${what} `), run, h("div", { class: "preset-result", dataset: { presetResult: "" }, attrs: { "aria-live": "polite" } }));
}

/** Run a simulation or probe preset exactly as its body says and show what came out. */
async function runPreset(p, doc, btn) {
  const out = note().querySelector("[data-preset-result]");
  btn.disabled = true;
  btn.classList.add("busy");
  try {
    const result = p.kind === "probe" ? await api.probe(p.body) : await api.simulate(p.body);
    replace(out, p.kind === "probe" ? probeWords(result, doc) : simulationWords(result, doc));
    if (p.kind === "probe" && Array.isArray(result.jacobian)) setJacobian(result.jacobian, `from the probe of “${p.title}”`);
  } catch (err) {
    replace(out, h("span", { class: "field-error" }, err.message));
  } finally {
    btn.disabled = Boolean(store.get("running"));
    btn.classList.remove("busy");
  }
}

function simulationWords(sim, doc) {
  const m = sim.metrics || {};
  const iae = Array.isArray(m.iae)
    ? doc.outputs.map((ch, i) => `${channelLabel(ch)} ${fmt(m.iae[i])}`).join(", ")
    : "—";
  const stable = sim.status === "diverged" ? `diverged${sim.reason ? `: ${sim.reason}` : ""}` : "stable (no blow-up)";
  return h("p", { class: "small", dataset: { simStatus: sim.status } }, `Result: ${stable}. IAE over the control window: ${iae}.`);
}

function probeWords(result, doc) {
  const err = result.relative_error;
  return h(
    "p",
    { class: "small" },
    `Ĵ measured (now in step 3)${typeof err === "number" ? `, ${fmt(100 * err, 3)} % from the exact J` : ""}; ` +
      `${doc.outputs.length}×${doc.inputs.length}, rows outputs, columns inputs.`,
  );
}

/** A card's reset: its plant with every step back at that plant's defaults. */
export async function resetTo(p) {
  beforeFill();
  await selectSpec(p.body.plant);
  markActive(null);
  replace(note(), `Every step shows the defaults of this plant again.`);
}

/** The Learning card's reset: weights, η, episodes and initial gains of the plant's defaults. */
function resetLearning() {
  const doc = store.get("plant");
  if (!doc) return;
  fillLearning(sessionDefaults(doc));
  $("[data-init-gains]").value = "zero";
}
