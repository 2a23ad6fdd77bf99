// Number formatting and parsing for people (frontend/js/format.js).
import { test } from "node:test";
import assert from "node:assert/strict";
import { fmt, fmtInput, parseNumber, powerOfTen, ordinal, channelLabel } from "../../frontend/js/format.js";

test("fmt: four significant digits, exponents outside [1e-3, 1e6), a dash for nothing", () => {
  assert.equal(fmt(3.14159265), "3.142");
  assert.equal(fmt(-128.875), "-128.9");
  assert.equal(fmt(0.000083), "8.300e-5");
  assert.equal(fmt(2.5e7), "2.500e7");
  assert.equal(fmt(0), "0");
  assert.equal(fmt(null), "—");
  assert.equal(fmt(undefined), "—");
  assert.equal(fmt(NaN), "—");
  assert.equal(fmt(1234.5678, 6), "1234.57");
});

test("fmtInput round-trips six significant digits", () => {
  for (const x of [0.000083, -0.00029, 94.47, 1e-9, 123456]) {
    assert.ok(Math.abs(Number(fmtInput(x)) - x) <= 1e-6 * Math.abs(x));
  }
  assert.equal(fmtInput(null), "");
});

test("parseNumber: a decimal comma is a decimal point", () => {
  assert.deepEqual(parseNumber("1,5"), { value: 1.5 });
  assert.deepEqual(parseNumber(" -0,25 "), { value: -0.25 });
  assert.deepEqual(parseNumber("2,5e-3"), { value: 0.0025 });
  assert.deepEqual(parseNumber("1.5"), { value: 1.5 });
  assert.deepEqual(parseNumber("\u22123"), { value: -3 }); // a typographic minus
  assert.deepEqual(parseNumber(".5"), { value: 0.5 });
  assert.deepEqual(parseNumber("1e4"), { value: 10000 });
});

test("parseNumber refuses what it would have to guess, with a sentence", () => {
  for (const text of ["1,000.5", "1.000,5", "1,2,3", "abc", "1 5", "0x10", "Infinity", "1e999", "--1", "5%"]) {
    const r = parseNumber(text);
    assert.ok(r.error && r.error.length > 10, `${text} → ${JSON.stringify(r)}`);
    assert.equal(r.value, undefined);
  }
  assert.match(parseNumber("1,000.5").error, /decimal mark/);
});

test("parseNumber: blank is undefined, integers when asked", () => {
  assert.deepEqual(parseNumber("  "), { value: undefined });
  assert.deepEqual(parseNumber("52", { integer: true }), { value: 52 });
  assert.match(parseNumber("2.5", { integer: true }).error, /whole number/);
});

test("powerOfTen and ordinal", () => {
  assert.equal(powerOfTen(0), "1");
  assert.equal(powerOfTen(1), "10");
  assert.equal(powerOfTen(4), "10⁴");
  assert.equal(powerOfTen(-12), "10⁻¹²");
  assert.deepEqual([1, 2, 3, 4, 11, 12, 13, 21, 22, 101, 111].map(ordinal),
    ["1st", "2nd", "3rd", "4th", "11th", "12th", "13th", "21st", "22nd", "101st", "111th"]);
  assert.equal(channelLabel({ name: "heave", unit: "m" }), "heave [m]");
  assert.equal(channelLabel({ name: "x1", unit: "" }), "x1");
});
