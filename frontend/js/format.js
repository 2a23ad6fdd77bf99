/** Numbers for people and from people: formatting, parsing typed numbers, words. No DOM. */

/**
 * A number for people: 4 significant digits, exponent notation for very small or large values,
 * "—" for null/undefined.
 */
export function fmt(x, digits = 4) {
  if (x === null || x === undefined || Number.isNaN(x)) return "—";
  if (typeof x !== "number") return String(x);
  if (x === 0) return "0";
  const a = Math.abs(x);
  if (a < 1e-3 || a >= 1e6) return x.toExponential(digits - 1).replace("e+", "e");
  return String(Number(x.toPrecision(digits)));
}

/** A number for an editable field: short but exact enough to round-trip what the user sees. */
export function fmtInput(x) {
  if (x === null || x === undefined) return "";
  if (typeof x !== "number") return String(x);
  return String(Number(x.toPrecision(6)));
}

/** "heave z [m]" from a channel `{name, unit}`. */
export function channelLabel(ch) {
  if (!ch) return "";
  return ch.unit ? `${ch.name} [${ch.unit}]` : ch.name;
}

const NUMBER = /^[+-]?(\d+\.?\d*|\.\d+)(e[+-]?\d+)?$/i;

/**
 * Read a number typed by a person. A decimal comma is accepted ("1,5" is 1.5, as a student
 * with a German or French keyboard means it); a comma next to a point, two commas, or a
 * thousands separator is refused with a sentence, never guessed.
 *
 * Returns `{value}` (value is `undefined` for blank text) or `{error}`.
 */
export function parseNumber(text, { integer = false } = {}) {
  const s = String(text ?? "").trim().replace(/\u2212/g, "-"); // a typographic minus counts
  if (s === "") return { value: undefined };
  let t = s;
  if (s.includes(",")) {
    if (s.includes(".") || s.indexOf(",") !== s.lastIndexOf(",")) {
      return { error: "Use one decimal mark (1.5 or 1,5) and no thousands separators." };
    }
    t = s.replace(",", ".");
  }
  if (!NUMBER.test(t)) return { error: `“${s}” is not a number.` };
  const x = Number(t);
  if (!Number.isFinite(x)) return { error: "Enter a finite number." };
  if (integer && !Number.isInteger(x)) return { error: "Enter a whole number." };
  return { value: x };
}

const SUPERSCRIPT = { "-": "⁻", 0: "⁰", 1: "¹", 2: "²", 3: "³", 4: "⁴", 5: "⁵", 6: "⁶", 7: "⁷", 8: "⁸", 9: "⁹" };

/** 10 to an integer power as text: "10⁴", "10⁻²"; 1 and 10 stay plain. */
export function powerOfTen(k) {
  if (k === 0) return "1";
  if (k === 1) return "10";
  return `10${String(k).split("").map((c) => SUPERSCRIPT[c]).join("")}`;
}

/** "1st", "2nd", "3rd", "4th", "11th", "22nd". */
export function ordinal(n) {
  const mod100 = n % 100;
  const suffix = mod100 >= 11 && mod100 <= 13 ? "th" : ({ 1: "st", 2: "nd", 3: "rd" })[n % 10] || "th";
  return `${n}${suffix}`;
}
