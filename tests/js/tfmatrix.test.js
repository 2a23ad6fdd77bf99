// Transfer-function matrices pasted by engineers (frontend/js/tfmatrix.js).
import { test } from "node:test";
import assert from "node:assert/strict";
import { parseTfMatrix, tfMatrixToText } from "../../frontend/js/tfmatrix.js";

// Wood & Berry (1973), as every text prints it.
const WOOD_BERRY = {
  num: [[[12.8], [-18.9]], [[6.6], [-19.4]]],
  den: [[[16.7, 1], [21, 1]], [[10.9, 1], [14.4, 1]]],
  delay: [[1, 3], [7, 3]],
};

test("MATLAB tf matrices with InputDelay / IODelay / OutputDelay", () => {
  const pasted = `G = [tf(12.8,[16.7 1],'InputDelay',1) tf(-18.9,[21 1],'InputDelay',3);
       tf(6.6,[10.9 1],'IODelay',7)   tf(-19.4,[14.4 1],'OutputDelay',3)];`;
  assert.deepEqual(parseTfMatrix(pasted), WOOD_BERRY);
  const commas = "[tf(12.8, [16.7, 1], 'InputDelay', 1), tf(-18.9, [21, 1], 'InputDelay', 3); "
    + "tf(6.6, [10.9, 1], 'InputDelay', 7), -tf(19.4, [14.4, 1], 'InputDelay', 3)]";
  assert.deepEqual(parseTfMatrix(commas), WOOD_BERRY);
  const continued = "[tf(12.8,[16.7 1],'InputDelay',1) ...\n tf(-18.9,[21 1],'InputDelay',3)]";
  assert.deepEqual(parseTfMatrix(continued), {
    num: [[[12.8], [-18.9]]], den: [[[16.7, 1], [21, 1]]], delay: [[1, 3]],
  });
  // no delay, polynomial numerator, a constant zero element
  assert.deepEqual(parseTfMatrix("[tf([2 1],[1 3 2]) 0]"), {
    num: [[[2, 1], [0]]], den: [[[1, 3, 2], [1]]], delay: [[0, 0]],
  });
});

test("textbook notation", () => {
  const pasted = "12.8 exp(-1s)/(16.7s+1), -18.9 exp(-3s)/(21s+1);\n"
    + "6.6 e^{-7s}/(10.9 s + 1), -19.4*exp(-3*s)/(14.4*s+1)";
  assert.deepEqual(parseTfMatrix(pasted), WOOD_BERRY);
  // one row per line without ';', brackets, products and powers
  assert.deepEqual(parseTfMatrix("[(2s+1) e^(-0.5s)/((s+1)(s+2)), 3/(s^2+3s+2)\n -s/(4s+1), 1.5/(s**2 + 1)]"), {
    num: [[[2, 1], [3]], [[-1, 0], [1.5]]],
    den: [[[1, 3, 2], [1, 3, 2]], [[4, 1], [1, 0, 1]]],
    delay: [[0.5, 0], [0, 0]],
  });
  assert.deepEqual(parseTfMatrix("exp(-s)/(5s+1)"), { num: [[[1]]], den: [[[5, 1]]], delay: [[1]] });
});

test("round trip through the textbook notation", () => {
  assert.deepEqual(parseTfMatrix(tfMatrixToText(WOOD_BERRY)), WOOD_BERRY);
  const odd = { num: [[[2, 1], [-1, 0]]], den: [[[1, 3, 2], [4, 1]]], delay: [[0.5, 0]] };
  assert.deepEqual(parseTfMatrix(tfMatrixToText(odd)), odd);
});

test("it says where and what is wrong", () => {
  assert.throws(() => parseTfMatrix(""), /Enter the transfer-function matrix/);
  assert.throws(() => parseTfMatrix("1/(s+1), 2/(s+1); 3/(s+1)"), /Row 2 has 1 elements, row 1 has 2/);
  assert.throws(() => parseTfMatrix("1/(s+1), 2 exp(+3s)/(s+1)"), /Row 1, element 2: .*exp\(-τs\)/);
  assert.throws(() => parseTfMatrix("1/(s+1, 2/(s+1)"), /does not parse|unclosed/);
  assert.throws(() => parseTfMatrix("1/(x+1)"), /Row 1, element 1: .*polynomial in s/);
  assert.throws(() => parseTfMatrix("[tf(1,[2 1],'Ts',0.1)]"), /only 'InputDelay'/);
  assert.throws(() => parseTfMatrix("[tf(1,[2 1],0.1)]"), /sample time/);
  assert.throws(() => parseTfMatrix("[tf(1,[2 1],'InputDelay',-2)]"), /dead time must be a number ≥ 0/);
  assert.throws(() => parseTfMatrix("[tf(1)]"), /numerator and a denominator/);
});
