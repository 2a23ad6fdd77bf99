/** Words for the measured learning-rate boundary (POST /api/convergence/boundary) beside the chosen η. Pure. */

import { fmt } from "./format.js";

/**
 * Where the chosen η stands against a measurement `m` (the `measured` object).
 * `eta`: the η in the form now (it may have changed since the measurement; the bracket still
 * answers when η is below the last η that did not diverge or at/above the first that did).
 * Returns {state: "inside" | "outside" | "between" | "unknown", value, text}.
 */
export function boundaryWords(m, eta) {
  if (!m) return { state: "unknown", value: "—", text: "" };
  const budget = m.episode_budget;
  const lo = m.eta_boundary;
  const hi = m.diverges_at;
  const value = lo !== null && lo !== undefined ? `η ≤ ${fmt(lo)}` : "none found";
  const parts = [];
  let state = "unknown";
  const same = typeof eta === "number" && Math.abs(eta - m.eta) <= 1e-12 * Math.max(Math.abs(eta), Math.abs(m.eta));
  const first = Array.isArray(m.trials) && m.trials.length ? m.trials[0] : null;
  if (same || eta === undefined) {
    state = m.inside ? "inside" : "outside";
    parts.push(m.inside
      ? `η = ${fmt(m.eta)} is inside the measured boundary: learning did not diverge within ${budget} episodes.`
      : `η = ${fmt(m.eta)} is outside the measured boundary: learning diverged in episode ${first && first.episode ? first.episode : "?"}.`);
  } else if (lo !== null && lo !== undefined && eta <= lo) {
    state = "inside";
    parts.push(`η = ${fmt(eta)} is inside the measured boundary (below η = ${fmt(lo)}, which did not diverge within ${budget} episodes).`);
  } else if (hi && eta >= hi.eta) {
    state = "outside";
    parts.push(`η = ${fmt(eta)} is outside the measured boundary (at η = ${fmt(hi.eta)} learning already diverged, in episode ${hi.episode}).`);
  } else {
    state = "between";
    parts.push(`η = ${fmt(eta)} lies between the last η that did not diverge and the first that did: measure again.`);
  }
  if (lo !== null && lo !== undefined) parts.push(`Largest η that did not diverge: ${fmt(lo)}.`);
  if (hi) parts.push(`The next η up, ${fmt(hi.eta)}, diverges in episode ${hi.episode}.`);
  else if (m.capped) parts.push(`No η tried diverged, up to the ladder's cap ${fmt(lo)}: the boundary is above it.`);
  if (m.floored && hi) parts.push(`Even the lowest η tried diverged: no η tried is safe for these settings.`);
  if (m.time_limited) parts.push("The search stopped at its time limit: this is the bracket reached so far.");
  return { state, value, text: parts.join(" ") };
}

/** A key of a session body without η: a measurement holds while everything else is unchanged. */
export function settingsKey(body) {
  if (!body) return "";
  const rest = { ...body };
  delete rest.eta;
  return JSON.stringify(rest);
}
