// The comparison's honest labels and the measured η boundary's words: pure helpers of the page.
import { test } from "node:test";
import assert from "node:assert/strict";
import { comparisonNames, marksAllowed, warnings, timeUnit } from "../../frontend/js/views/results.js";
import { boundaryWords, settingsKey } from "../../frontend/js/boundary.js";

test("a diverged session's PID column is never 'Learned PID' and gets no marks", () => {
  const diverged = { labels: { pid: "Initial gains (learning diverged)", baseline: "LQR, true state" },
    learning: { diverged: true, marks: false } };
  assert.deepEqual(comparisonNames(diverged), ["Initial gains (learning diverged)", "LQR, true state"]);
  assert.equal(marksAllowed(diverged), false);
  // an old document without labels still loses the word "Learned" once it says it diverged
  assert.equal(comparisonNames({ learning: { diverged: true } })[0], "PID kept after divergence");
  assert.deepEqual(comparisonNames({}, ["Learned PID", "LQR"]), ["Learned PID", "LQR"]);
  assert.equal(marksAllowed({}), true);
});

test("'blew up' comes from blew_up, 'unstable' from the eigenvalues: two different sentences", () => {
  const names = ["PID", "LQR"];
  const unstableOnly = { pid: { stable: false, blew_up: false }, baseline: { stable: true, blew_up: false } };
  const w = warnings(unstableOnly, names);
  assert.equal(w.length, 1);
  assert.match(w[0], /Unstable closed loop/);
  assert.doesNotMatch(w[0], /cut/);
  const cut = { pid: { stable: false, blew_up: true, blew_up_reason: "an output exceeded 1e+06 at t = 3.00 min" },
    baseline: { stable: true, blew_up: false } };
  const w2 = warnings(cut, names);
  assert.match(w2[0], /^Blew up: PID \(an output exceeded 1e\+06 at t = 3\.00 min\); metrics cover the run until it was cut\.$/);
  assert.equal(timeUnit({ time_unit: "min" }), "min");
  assert.equal(timeUnit({}), "s");
});

const MEASURED = {
  eta: 1, inside: true, eta_boundary: 4.2, diverges_at: { eta: 4.6, episode: 31 }, capped: false,
  floored: false, time_limited: false, episode_budget: 52, trials: [{ eta: 1, diverged: false, episode: null }],
};

test("boundary words: inside, outside by the bracket, between, and the episode where it diverges", () => {
  const same = boundaryWords(MEASURED, 1);
  assert.equal(same.state, "inside");
  assert.match(same.text, /η = 1 is inside the measured boundary/);
  assert.match(same.text, /4\.6, diverges in episode 31/);
  assert.equal(same.value, "η ≤ 4.2");
  assert.equal(boundaryWords(MEASURED, 3).state, "inside");
  assert.equal(boundaryWords(MEASURED, 10).state, "outside");
  assert.equal(boundaryWords(MEASURED, 4.4).state, "between");
  const out = boundaryWords({ ...MEASURED, eta: 10, inside: false,
    trials: [{ eta: 10, diverged: true, episode: 3 }] }, 10);
  assert.equal(out.state, "outside");
  assert.match(out.text, /diverged in episode 3/);
  const capped = boundaryWords({ ...MEASURED, diverges_at: null, capped: true, eta_boundary: 1e6 }, 1);
  assert.match(capped.text, /above it/);
  assert.equal(boundaryWords(null, 1).state, "unknown");
  assert.equal(settingsKey({ eta: 1, a: 2 }), settingsKey({ eta: 5, a: 2 }));
  assert.notEqual(settingsKey({ eta: 1, a: 2 }), settingsKey({ eta: 1, a: 3 }));
});
