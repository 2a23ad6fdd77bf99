// Server messages in the page's words (frontend/js/fields.js: inPageWords, labelFor).
// The inputs are messages a real server sends (pidlab.contract.messages / the core), copied
// from its 422 bodies; the expected texts use the labels index.html shows for those fields.
import { test } from "node:test";
import assert from "node:assert/strict";
import { inPageWords, labelFor, FIELD_LABELS } from "../../frontend/js/fields.js";

test("a leading field path becomes the field's label on the page", () => {
  assert.equal(inPageWords(["eta"], "eta: must be positive"), "η (learning rate) must be positive.");
  assert.equal(inPageWords(["max_episodes"], "max_episodes: must be at least 1"), "Max episodes must be at least 1.");
  assert.equal(inPageWords(["max_episodes"], "max_episodes: must be at most 1000"), "Max episodes must be at most 1000.");
  assert.equal(inPageWords(["settle_time"], "settle_time: must not be negative"), "Settle time must not be negative.");
  assert.equal(
    inPageWords(["scenario", "disturbance", "frequency"], "scenario.disturbance.frequency: must not be negative"),
    "Frequency must not be negative.",
  );
});

test("a message that names its field again reads once, in the page's words", () => {
  assert.equal(
    inPageWords(["scenario", "control_start"], "scenario.control_start: control_start must be between 0 and the duration (5 s)"),
    "Control start must be between 0 and the duration (5 s).",
  );
  assert.equal(
    inPageWords(["scenario", "x0"], "scenario.x0: x0 must have 4 entries (one per state), got 1"),
    "Initial state x0 must have 4 entries (one per state), got 1.",
  );
  assert.equal(inPageWords(["initial_gains", "Kp"], "initial_gains.Kp: Kp must be 2×2, got 1 rows"), "Initial K_P must be 2×2, got 1 rows.");
  assert.equal(
    inPageWords(["jacobian"], "jacobian is all zeros: learning needs to know which way each input moves each output"),
    "Ĵ is all zeros: learning needs to know which way each input moves each output.",
  );
});

test("matrix and vector entries are counted from 1, as a student counts them", () => {
  assert.equal(inPageWords(["jacobian", 1, 0], "jacobian[1][0]: must be a finite number"), "Ĵ (row 2, column 1) must be a finite number.");
  assert.equal(
    inPageWords(["scenario", "noise_std", 0], "scenario.noise_std[0]: must not be negative"),
    "Measurement noise σ (entry 1) must not be negative.",
  );
  assert.equal(inPageWords(["weights", "W_P", 1], "weights.W_P[1]: must not be negative"), "W_P (entry 2) must not be negative.");
  assert.equal(labelFor(["scenario", "disturbance", "amplitude", 0]), "Amplitude (entry 1)");
});

test("a clause with its own subject keeps it; the path prefix goes", () => {
  assert.equal(inPageWords(["weights"], "weights: all weights are zero: nothing to learn"), "All weights are zero: nothing to learn.");
});

test("snake_case names inside a sentence become words; pydantic's prefix goes", () => {
  assert.equal(
    inPageWords([], "this session's work passes the limit; lower max_episodes or the duration"),
    "This session's work passes the limit; lower max episodes or the duration.",
  );
  assert.equal(inPageWords(["name"], "Value error, name: 'Staff' is reserved"), "Name: 'Staff' is reserved.");
  assert.equal(inPageWords([], "that is not the access code"), "That is not the access code.");
});

test("unknown fields keep the server's text; Greek letters are not capitalised", () => {
  assert.equal(inPageWords(["something_new"], "something_new: must be positive"), "Something new must be positive.");
  assert.equal(inPageWords(["eta"], "eta must be positive"), "η (learning rate) must be positive.");
  assert.equal(labelFor(["nope"]), null);
  assert.ok(Object.isFrozen(FIELD_LABELS));
});
