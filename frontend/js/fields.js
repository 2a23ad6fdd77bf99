/** Form fields: per-channel vector inputs, reading numbers, and field errors shown next to fields. */

import { $$, h, uid } from "./dom.js";
import { fmtInput, parseNumber } from "./format.js";

/**
 * Build a fieldset with one number input per channel.
 *
 * @param {HTMLElement} host   container; its content is replaced
 * @param {object} o
 * @param {string} o.legend    visible group title
 * @param {string} o.prefix    label prefix for each entry, e.g. "W_P"
 * @param {string} o.loc       location in the request body, e.g. "weights.W_P" (entry i: "weights.W_P.i")
 * @param {Array<{name, unit}>} o.channels
 * @param {(ch) => string} [o.unit]  unit shown for a channel's entry ("" for none)
 * @param {Array<number>} [o.values]
 * @param {string} [o.step]
 * @param {string} [o.hint]
 */
export function vectorField(host, o) {
  const inputs = o.channels.map((ch, i) => {
    const id = uid("v");
    const unit = o.unit ? o.unit(ch) : "";
    const input = h("input", {
      id,
      type: "text",
      inputMode: "decimal",
      autocomplete: "off",
      value: o.values && o.values[i] !== undefined && o.values[i] !== null ? fmtInput(o.values[i]) : "",
      dataset: { loc: `${o.loc}.${i}` },
    });
    const label = h("label", { htmlFor: id }, `${o.prefix} ${ch.name}`, unit ? h("span", { class: "unit" }, ` [${unit}]`) : null);
    return { input, wrap: h("div", { class: "field" }, label, input) };
  });
  const fs = h(
    "fieldset",
    { class: "vector", dataset: { loc: o.loc } },
    h("legend", {}, o.legend),
    o.hint ? h("p", { class: "hint" }, o.hint) : null,
    h("div", { class: "vector-inputs" }, inputs.map((x) => x.wrap)),
  );
  host.replaceChildren(fs);
  return {
    el: fs,
    inputs: inputs.map((x) => x.input),
    set(values) {
      inputs.forEach((x, i) => {
        x.input.value = values && values[i] !== undefined && values[i] !== null ? fmtInput(values[i]) : "";
      });
    },
    /** The vector, or undefined when every entry is blank; pushes problems into `errors`. */
    read(errors) {
      const raw = inputs.map((x) => x.input);
      if (raw.every((el) => el.value.trim() === "")) return undefined;
      const out = [];
      for (const el of raw) out.push(readNumber(el, errors, { required: true }));
      return out;
    },
  };
}

/**
 * Read a number field (see `parseNumber`: a decimal comma is read as a decimal point). Blank gives `undefined` (the server then uses
 * the plant default) unless `required`. Problems are pushed into `errors` as `{el, msg}`.
 */
export function readNumber(el, errors, { required = false, integer = false } = {}) {
  const r = parseNumber(el.value, { integer });
  if (r.error) {
    errors.push({ el, msg: r.error });
    return undefined;
  }
  if (r.value === undefined) {
    if (required) errors.push({ el, msg: "Enter a number here." });
    return undefined;
  }
  return r.value;
}

/**
 * When a number field with a decimal comma is left, show the number as it is read ("1,5" →
 * "1.5"), so nobody wonders whether 15 was meant. Not while typing: "0," is half of "0,5".
 */
export function showNumbersAsRead(root = document) {
  root.addEventListener("change", (ev) => {
    const el = ev.target;
    if (!(el instanceof HTMLInputElement) || !["decimal", "numeric"].includes(el.inputMode) || !el.value.includes(",")) return;
    const r = parseNumber(el.value);
    if (!r.error && r.value !== undefined) el.value = String(r.value);
  });
}

/** Remove every field error inside `roots`. */
export function clearErrors(...roots) {
  for (const root of roots) {
    if (!root) continue;
    for (const msg of $$("[data-error-for]", root)) msg.remove();
    for (const el of $$('[aria-invalid="true"]', root)) {
      el.removeAttribute("aria-invalid");
      const ids = (el.getAttribute("aria-describedby") || "").split(/\s+/).filter((s) => s && !s.startsWith("err-"));
      if (ids.length) el.setAttribute("aria-describedby", ids.join(" "));
      else el.removeAttribute("aria-describedby");
    }
  }
}

const CONTROL = "input, select, textarea";

/** Show `msg` next to `target` (a control, or a group containing controls). */
export function showFieldError(target, msg) {
  const id = uid("err");
  const controls = target.matches(CONTROL) ? [target] : $$(CONTROL, target);
  const note = h("p", { class: "field-error", id, dataset: { errorFor: target.dataset.loc || "" } }, msg);
  if (target.matches(CONTROL)) {
    const field = target.closest(".field") || target.parentElement;
    field.append(note);
  } else {
    target.append(note);
  }
  for (const c of controls) {
    c.setAttribute("aria-invalid", "true");
    const ids = (c.getAttribute("aria-describedby") || "").split(/\s+/).filter(Boolean);
    ids.push(id);
    c.setAttribute("aria-describedby", ids.join(" "));
  }
  // A message inside a closed <details> would be invisible: open it.
  for (let d = target.closest("details"); d; d = d.parentElement && d.parentElement.closest("details")) d.open = true;
  // Hidden groups (e.g. the custom-plant form) are revealed by their owner; nothing to do here.
  return note;
}

/** Find the element for a body location within `scopes`: the longest matching prefix wins. */
export function findField(loc, scopes) {
  const parts = loc.map(String);
  for (let k = parts.length; k > 0; k--) {
    const key = parts.slice(0, k).join(".");
    for (const scope of scopes) {
      if (!scope) continue;
      const hit = Array.from(scope.querySelectorAll("[data-loc]")).find(
        (el) => el.dataset.loc === key && !el.closest("[hidden]"),
      );
      if (hit) return hit;
    }
  }
  return null;
}

/**
 * Show API field errors (`[{loc, msg}]`) next to their fields. Returns the messages that matched
 * no field, as sentences naming the location, for a general message.
 */
export function showApiErrors(fieldErrors, scopes) {
  const unmatched = [];
  let first = null;
  let firstNote = null;
  for (const { loc, msg } of fieldErrors) {
    const target = loc.length ? findField(loc, scopes) : null;
    if (target) {
      const note = showFieldError(target, msg);
      first = first || target;
      firstNote = firstNote || note;
    } else {
      unmatched.push(msg); // the message names its field in the page's words (inPageWords)
    }
  }
  if (first) {
    const focusable = first.matches(CONTROL) ? first : first.querySelector(CONTROL);
    if (focusable) focusable.focus({ preventScroll: false });
    // The message may sit below its group's first control (e.g. "all weights are zero"): show it.
    firstNote.scrollIntoView({ block: "nearest" });
  }
  return unmatched;
}

/** Show client-side problems (`[{el, msg}]`) next to their fields; true when there were any. */
export function showLocalErrors(errors) {
  const notes = errors.map(({ el, msg }) => showFieldError(el, msg));
  if (errors.length) {
    errors[0].el.focus();
    notes[0].scrollIntoView({ block: "nearest" });
  }
  return errors.length > 0;
}

/* ------------------------------------------------------------ server messages in the page's words */

/**
 * The page's label for each request field the server may name (the visible label of its
 * control): the one table that turns "scenario.control_start: control_start must be …" into
 * "Control start must be …". Keys are body paths without indices; the longest prefix wins.
 */
export const FIELD_LABELS = Object.freeze({
  plant: "Plant",
  "plant.A": "A",
  "plant.B": "B",
  "plant.C": "C",
  "plant.D": "D",
  "plant.dt": "Sample time Δt",
  "plant.domain": "Model domain",
  "plant.input_names": "Input names",
  "plant.output_names": "Output names",
  "plant.params": "Plant parameters",
  scenario: "Scenario",
  "scenario.duration": "Duration",
  "scenario.control_start": "Control start",
  "scenario.seed": "Seed",
  "scenario.disturbance": "Disturbance",
  "scenario.disturbance.type": "Disturbance",
  "scenario.disturbance.frequency": "Frequency",
  "scenario.disturbance.amplitude": "Amplitude",
  "scenario.disturbance.phase": "Phase",
  "scenario.disturbance.time": "Step time",
  "scenario.noise_std": "Measurement noise σ",
  "scenario.x0": "Initial state x0",
  "scenario.u0": "Operating-point input u0",
  "scenario.reference": "Reference d",
  weights: "The weights W_P, W_I, W_D",
  "weights.W_P": "W_P",
  "weights.W_I": "W_I",
  "weights.W_D": "W_D",
  eta: "η (learning rate)",
  max_episodes: "Max episodes",
  tolerance: "Tolerance",
  patience: "Patience",
  jacobian: "Ĵ",
  initial_gains: "Initial gains",
  "initial_gains.Kp": "Initial K_P",
  "initial_gains.Ki": "Initial K_I",
  "initial_gains.Kd": "Initial K_D",
  u0: "Operating point u0",
  delta_u: "Pulse size Δu",
  settle_time: "Settle time",
  spacing: "Spacing",
  method: "Method",
  repeats: "Repeats",
  seed: "Probe seed",
  noise_std: "Probe noise σ",
  probe: "Probe settings",
  code: "Access code",
  name: "Name",
});

/** Bare field names that a message may use inside its sentence ("… lower max_episodes"). */
const BARE = Object.freeze({
  control_start: "control start",
  max_episodes: "max episodes",
  noise_std: "noise σ",
  settle_time: "settle time",
  delta_u: "Δu",
  initial_gains: "initial gains",
});

/** `["scenario", "x0", 2]` → "Initial state x0 (entry 3)"; `["jacobian", 1, 0]` → "Ĵ (row 2, column 1)". */
export function labelFor(loc) {
  const parts = (loc || []).filter((p) => typeof p === "string");
  const indices = (loc || []).filter((p) => typeof p === "number");
  let label = null;
  for (let k = parts.length; k > 0 && !label; k--) label = FIELD_LABELS[parts.slice(0, k).join(".")] || null;
  if (!label) return null;
  if (indices.length === 1) label += ` (entry ${indices[0] + 1})`;
  else if (indices.length === 2) label += ` (row ${indices[0] + 1}, column ${indices[1] + 1})`;
  return label;
}

/** The server's path for `loc`: `scenario.x0[2]` (as `pidlab.contract.messages.path` writes it). */
function serverPath(loc) {
  let out = "";
  for (const p of loc || []) out += typeof p === "number" ? `[${p}]` : (out ? "." : "") + p;
  return out;
}

/** A sentence: first letter capital (Latin only: "η" stays "η"), a full stop at the end. */
const sentence = (s) => {
  const t = s.trim();
  if (!t) return t;
  return (/^[a-z]/.test(t) ? t.charAt(0).toUpperCase() + t.slice(1) : t) + (/[.!?]\)?$/.test(t) ? "" : ".");
};

const VERB = /^(must|is|are|may|has|have|needs?|cannot|should|was|were)\b/;
const escape = (s) => s.replace(/[.*+?^${}()|[\]\\]/g, "\\$&");

/**
 * A server message in the page's words: the leading field path ("scenario.control_start: ")
 * and a repeated bare field name become the label the page shows for that field, snake_case
 * names inside the sentence become words, and it reads as a sentence.
 *   inPageWords(["scenario", "control_start"], "scenario.control_start: control_start must be between 0 and the duration (5 s)")
 *     → "Control start must be between 0 and the duration (5 s)."
 *   inPageWords(["eta"], "eta: must be positive") → "η (learning rate) must be positive."
 */
export function inPageWords(loc, msg) {
  let text = String(msg ?? "").replace(/^Value error, /, "").trim();
  const at = Array.isArray(loc) ? loc : [];
  const last = at.filter((p) => typeof p === "string").pop();
  // a field the page has no label for is named in words ("something_new" → "something new")
  const label = labelFor(at) || (last ? last.replace(/_/g, " ") : null);
  const path = serverPath(at);
  let named = false;
  if (path && text.startsWith(`${path}:`)) {
    text = text.slice(path.length + 1).trim();
    named = true;
  }
  if (label) {
    if (last && new RegExp(`^${escape(last)}(?![\\w\\[])`).test(text)) text = label + text.slice(last.length);
    else if (named && VERB.test(text)) text = `${label} ${text}`;
    // "all weights are zero: …" has a subject of its own; "'Staff' is reserved" needs the field
    else if (named && !/^[a-z]/.test(text)) text = `${label}: ${text}`;
  }
  return sentence(words(text));
}

/** snake_case field names inside a sentence as words ("max_episodes" → "max episodes"). */
function words(text) {
  return text.replace(/\b[a-z]+(?:_[a-z0-9]+)+\b/g, (w) => BARE[w] || w.replace(/_/g, " "));
}
