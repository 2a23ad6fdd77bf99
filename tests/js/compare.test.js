// Comparing two sessions (frontend/js/compare.js): the settings that differ, named as the page
// names them; a trajectory CSV (the server's export format) read back.
import { test } from "node:test";
import assert from "node:assert/strict";
import { settingDiffs, valueWords, parseTrajectoryCsv, weightsWords, flatten } from "../../frontend/js/compare.js";

// A session request as GET /api/sessions/{id} returns it (every default filled in).
const request = () => ({
  plant: "catamaran",
  scenario: {
    duration: 15.0, control_start: 5.0, x0: [0, 0, 0, 0], u0: [0, 0], reference: [0, 0],
    disturbance: { type: "wave", amplitude: [5, 5], frequency: 0.8, phase: [0, 1] }, noise_std: [0, 0], seed: 0,
  },
  weights: { W_P: [100, 5000], W_I: [0, 0], W_D: [100, 1] },
  eta: 1.0,
  jacobian: "probe",
  max_episodes: 52,
  tolerance: 0.001,
  patience: 3,
  initial_gains: { Kp: [[0, 0], [0, 0]], Ki: [[0, 0], [0, 0]], Kd: [[0, 0], [0, 0]] },
  baseline: { type: "lqr", K: [[3.06, 4.76, -3.16, -1.68], [4.39, 3.59, 3.66, 2.42]] },
  probe: {},
});

test("the same settings differ in nothing", () => {
  assert.deepEqual(settingDiffs({ request: request() }, { request: request() }), []);
  // a plant given by id or as {id} is the same plant
  const b = request();
  b.plant = { id: "catamaran" };
  assert.deepEqual(settingDiffs({ request: request() }, { request: b }), []);
});

test("every differing setting is listed once, in the Lab's order, with the page's label", () => {
  const a = request();
  const b = request();
  b.eta = 50;
  b.scenario.disturbance.amplitude = [10, 10];
  b.jacobian = [[0.000083, 0.000063], [-0.00029, 0.000369]];
  b.weights.W_I = [1, 0];
  const diffs = settingDiffs({ request: a }, { request: b });
  assert.deepEqual(diffs.map((d) => d.label), ["Amplitude", "Ĵ", "W_I", "η (learning rate)"]);
  assert.deepEqual(diffs[0].loc, ["scenario", "disturbance", "amplitude"]);
  assert.deepEqual([diffs[0].a, diffs[0].b], [[5, 5], [10, 10]]);
  assert.deepEqual([diffs[3].a, diffs[3].b], [1, 50]);
});

test("a setting only one session has is a difference, shown as a dash on the other side", () => {
  const a = request();
  const b = request();
  b.plant = { id: "quadruple-tank", params: { operating_point: "P+" } };
  delete b.scenario.seed;
  const diffs = settingDiffs({ request: a }, { request: b });
  const labels = diffs.map((d) => d.label);
  assert.deepEqual(labels.slice(0, 2), ["Plant", "Plant: operating point"]);
  const seed = diffs.find((d) => d.label === "Seed");
  assert.equal(seed.b, undefined);
  assert.equal(valueWords(seed.b), "—");
});

test("values read as the page writes them", () => {
  assert.equal(valueWords(0.000083), "8.300e-5");
  assert.equal(valueWords([5, 5]), "(5, 5)");
  assert.equal(valueWords([[1, 2], [3, 4]]), "[1 2; 3 4]");
  assert.equal(valueWords("probe"), "probe");
  assert.equal(weightsWords({ W_P: [100, 5000], W_I: [0, 0], W_D: [[100, 0], [0, 1]] }), "P (100, 5000) · I (0, 0) · D (100, 1)");
  assert.equal(weightsWords(null), "—");
  assert.deepEqual(flatten({ a: { b: [1, 2] } }), [{ loc: ["a", "b"], value: [1, 2] }]);
});

test("a trajectory CSV in the export's format is read back by column name", () => {
  const text = "t,y_heave,y_pitch,u_bow,u_stern\n0.0,0.5,-1.25,3.0,4.0\n0.01,0.25,-1.0,2.5,3.5\n";
  const tr = parseTrajectoryCsv(text);
  assert.deepEqual(tr.t, [0, 0.01]);
  assert.deepEqual(tr.y, [[0.5, -1.25], [0.25, -1]]);
  assert.deepEqual(tr.u, [[3, 4], [2.5, 3.5]]);
  assert.deepEqual(tr.outputs, ["heave", "pitch"]);
  assert.deepEqual(tr.inputs, ["bow", "stern"]);
  assert.equal(parseTrajectoryCsv(""), null);
  assert.equal(parseTrajectoryCsv("index,cost\n1,2\n"), null);
});
