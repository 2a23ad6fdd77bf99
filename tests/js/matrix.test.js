// Matrices typed or pasted by people (frontend/js/matrix.js) and trajectories from the API.
import { test } from "node:test";
import assert from "node:assert/strict";
import { parseMatrix, matrixToText, zeros } from "../../frontend/js/matrix.js";
import { normaliseTrace } from "../../frontend/js/views/trajectory.js";

test("parseMatrix reads JSON, MATLAB-like and one row per line", () => {
  const M = [[0, 1], [-2, -3]];
  assert.deepEqual(parseMatrix("[[0,1],[-2,-3]]"), M);
  assert.deepEqual(parseMatrix("[ [0, 1], [-2, -3] ]"), M);
  assert.deepEqual(parseMatrix("[0 1; -2 -3]"), M);
  assert.deepEqual(parseMatrix("0 1; -2 -3"), M);
  assert.deepEqual(parseMatrix("0, 1\n-2, -3\n"), M);
  assert.deepEqual(parseMatrix("8.3e-5 6.3e-5; -2.9e-4 3.69e-4"), [[8.3e-5, 6.3e-5], [-2.9e-4, 3.69e-4]]);
});

test("parseMatrix says what is wrong", () => {
  assert.throws(() => parseMatrix(""), /Enter the matrix/);
  assert.throws(() => parseMatrix("1 2; 3"), /Row 2 has 1 entries, row 1 has 2/);
  assert.throws(() => parseMatrix("1 x; 3 4"), /Row 1: “x” is not a number/);
  assert.throws(() => parseMatrix("[[1, 2], [3, 4]"), /does not parse/);
  assert.throws(() => parseMatrix("[[1, \"a\"]]"), /not a number/);
});

test("matrixToText round-trips through parseMatrix", () => {
  const M = [[94.47, -128.88], [73.48, 164.43], [1e-7, 0]];
  assert.deepEqual(parseMatrix(matrixToText(M)), M);
  assert.deepEqual(zeros(2, 3), [[0, 0, 0], [0, 0, 0]]);
});

test("normaliseTrace gives per-time rows whatever the layout", () => {
  const t = [0, 0.01, 0.02];
  const rows = [[1, 10], [2, 20], [3, 30]];
  const channelMajor = [[1, 2, 3], [10, 20, 30]];
  assert.deepEqual(normaliseTrace({ t, y: rows, u: channelMajor }), { t, y: rows, u: rows });
  assert.deepEqual(normaliseTrace({ t, y: [1, 2, 3], u: [] }).y, [[1], [2], [3]]);
  assert.equal(normaliseTrace(null), null);
  assert.equal(normaliseTrace({ y: rows }), null);
});
