/** Plant defaults read from the plant document: the page knows no plant of its own. */

function pick(doc, ...names) {
  for (const n of names) {
    const parts = n.split(".");
    let v = doc;
    for (const p of parts) v = v && typeof v === "object" ? v[p] : undefined;
    if (v && typeof v === "object") return v;
  }
  return null;
}

export function scenarioDefaults(doc) {
  return pick(doc, "default_scenario", "defaults.scenario") || {};
}

export function probeDefaults(doc) {
  return pick(doc, "default_probe", "defaults.probe", "probe_defaults") || {};
}

export function sessionDefaults(doc) {
  return pick(doc, "default_session", "defaults.session", "session_defaults") || {};
}

/** The paper's eq. 33 Jacobian and eq. 40 gains, for a plant whose document carries them. */
export const paperJacobian = (doc) => (doc && doc.paper && doc.paper.jacobian_eq33) || null;
export const paperGains = (doc) => (doc && doc.paper && doc.paper.gains_eq40) || null;

/** The plant's reference baseline controller (e.g. the paper's eq. 36 LQR), or null. */
export const baselineDefault = (doc) => pick(doc, "defaults.baseline", "default_baseline");

/** A stable key for "the same plant" (used to offer the last learned gains). */
export const plantKey = (spec) => JSON.stringify(spec);

/** The weights vector for W_x from session defaults (a diagonal matrix is read as its diagonal). */
export function weightVector(w) {
  if (!Array.isArray(w)) return null;
  if (w.length && Array.isArray(w[0])) return w.map((row, i) => row[i]);
  return w;
}

/** Names for the states of a plant document (x1..xn when it gives none). */
export function stateChannels(doc) {
  if (Array.isArray(doc.states) && doc.states.length) {
    return doc.states.map((s) => (typeof s === "string" ? { name: s, unit: "" } : s));
  }
  return Array.from({ length: doc.n_states || 0 }, (_, i) => ({ name: `x${i + 1}`, unit: "" }));
}
