/** Plant defaults read from the plant document, with the paper's catamaran values as a fallback. */

/** Lim & Chung's published numbers for the catamaran (docs/paper.md §5, §7). */
export const PAPER = {
  eq33: [[0.000083, 0.000063], [-0.00029, 0.000369]],
  eq40: {
    Kp: [[94.47, -128.88], [73.48, 164.43]],
    Ki: [[0, 0], [0, 0]],
    Kd: [[9.01, -11.94], [7.01, 15.23]],
  },
  session: { weights: { W_P: [100, 5000], W_I: [0, 0], W_D: [100, 1] }, eta: 1, max_episodes: 52 },
  probe: { u0: [10, 10], delta_u: [20, 30], settle_time: 4, spacing: 3, method: "one-step", repeats: 1, seed: 0 },
};

const isCatamaran = (doc) => doc && doc.id === "catamaran";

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
  return pick(doc, "default_probe", "defaults.probe", "probe_defaults") || (isCatamaran(doc) ? PAPER.probe : {});
}

export function sessionDefaults(doc) {
  return pick(doc, "default_session", "defaults.session", "session_defaults") || (isCatamaran(doc) ? PAPER.session : {});
}

/** The paper's eq. 33 Jacobian and eq. 40 gains exist for the catamaran only. */
export const paperJacobian = (doc) =>
  (doc && doc.paper && doc.paper.jacobian_eq33) || (isCatamaran(doc) ? PAPER.eq33 : null);
export const paperGains = (doc) => (doc && doc.paper && doc.paper.gains_eq40) || (isCatamaran(doc) ? PAPER.eq40 : null);

/** The plant's reference baseline controller (the catamaran's eq. 36 LQR), or null. */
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
