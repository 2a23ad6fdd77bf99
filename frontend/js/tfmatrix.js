/**
 * Transfer-function matrices with dead times, as engineers paste them (pure: no DOM).
 *
 * Two notations are read; rows are separated by `;` or a new line, the whole may sit in
 * `[ ]` and may start with `G =`:
 *
 * 1. MATLAB's: elements `tf(num, den)` with an optional `'InputDelay'`, `'OutputDelay'`
 *    or `'IODelay'` value (of a SISO element all mean the same dead time), separated by
 *    spaces or commas, e.g.
 *      [tf(12.8,[16.7 1],'InputDelay',1) tf(-18.9,[21 1],'InputDelay',3);
 *       tf(6.6,[10.9 1],'InputDelay',7) tf(-19.4,[14.4 1],'InputDelay',3)]
 *    (`num` and `den` a number or a row vector, highest power first; `-tf(...)` negates).
 *
 * 2. The textbook one, elements separated by commas:
 *      12.8 exp(-1s)/(16.7s+1), -18.9 exp(-3s)/(21s+1); 6.6 exp(-7s)/(10.9s+1), -19.4 exp(-3s)/(14.4s+1)
 *    An element is a gain and/or a numerator polynomial in `( )`, an optional dead time
 *    `exp(-τs)` (also `exp(-τ*s)`, `e^(-τs)`, `e^{-τs}`), then `/` and the denominator: a
 *    polynomial or a product of them, e.g. `(2s+1) exp(-0.5s)/((s+1)(s+2))` or
 *    `3/(s^2+3s+2)`. Polynomials use `s`, `s^k` (or `s**k`), `*` optional.
 *
 * Both give `{num, den, delay}`: q×p lists of coefficient lists (highest power first) and a
 * q×p list of dead times, the body of a `{"type": "transfer-function"}` plant.
 */

/** A parse problem, located: "Row 2, element 1: …". */
class TfError extends Error {}

const NUMBER = /^[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?/;

/** Split `text` at top-level occurrences of characters in `seps` (outside (), [], {}, quotes). */
function splitTop(text, seps) {
  const parts = [];
  let depth = 0;
  let quote = null;
  let start = 0;
  for (let i = 0; i < text.length; i++) {
    const c = text[i];
    if (quote) {
      if (c === quote) quote = null;
      continue;
    }
    if (c === "'" || c === '"') quote = c;
    else if ("([{".includes(c)) depth++;
    else if (")]}".includes(c)) depth--;
    else if (depth === 0 && seps.includes(c)) {
      parts.push(text.slice(start, i));
      start = i + 1;
    }
  }
  if (depth !== 0 || quote) throw new TfError("the brackets or quotes do not balance");
  parts.push(text.slice(start));
  return parts;
}

/** Polynomial helpers: coefficient arrays, highest power first. */
function polyMul(a, b) {
  const out = new Array(a.length + b.length - 1).fill(0);
  a.forEach((x, i) => b.forEach((y, j) => { out[i + j] += x * y; }));
  return out;
}

function polyAdd(a, b) {
  const n = Math.max(a.length, b.length);
  const pa = new Array(n - a.length).fill(0).concat(a);
  const pb = new Array(n - b.length).fill(0).concat(b);
  return pa.map((x, i) => x + pb[i]);
}

function trimPoly(p) {
  let k = 0;
  while (k < p.length - 1 && p[k] === 0) k++;
  return p.slice(k);
}

/** A polynomial in s written as a sum of terms (`16.7s + 1`, `s^2+3*s+2`, `-s`), no parentheses. */
function parseSum(text) {
  const src = text.replace(/\s+/g, "").replace(/\*\*/g, "^");
  if (!src) throw new TfError("an empty polynomial");
  let poly = [0];
  let i = 0;
  while (i < src.length) {
    let sign = 1;
    if (src[i] === "+" || src[i] === "-") {
      if (src[i] === "-") sign = -1;
      i++;
    } else if (i > 0) {
      throw new TfError(`“${src}” is not a polynomial in s`);
    }
    let coef = 1;
    const m = NUMBER.exec(src.slice(i));
    let hasNumber = false;
    if (m) {
      coef = Number(m[0]);
      i += m[0].length;
      hasNumber = true;
    }
    let power = 0;
    if (src[i] === "*") i++;
    if (src[i] === "s") {
      i++;
      power = 1;
      if (src[i] === "^") {
        const p = /^\d+/.exec(src.slice(i + 1));
        if (!p) throw new TfError(`“${src}”: s^ needs a whole power`);
        power = Number(p[0]);
        i += 1 + p[0].length;
      }
    } else if (!hasNumber) {
      throw new TfError(`“${src}” is not a polynomial in s`);
    }
    const term = [sign * coef].concat(new Array(power).fill(0));
    poly = polyAdd(poly, term);
  }
  return trimPoly(poly);
}

/** Dead time of `exp(-τs)`-like text (`-τs`, `-τ*s`, `-s`), the part inside the exponent. */
function parseExponent(inner) {
  const src = inner.replace(/\s+/g, "");
  const m = /^-((?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?)?\*?s$/.exec(src);
  if (!m) throw new TfError(`the dead time “exp(${inner})” must read exp(-τs) with τ ≥ 0`);
  return m[1] === undefined ? 1 : Number(m[1]);
}

/**
 * A product of factors: numbers, `(polynomial)`, `exp(-τs)`/`e^(-τs)`/`e^{-τs}`, optionally
 * joined by `*` or spaces. Returns {poly, delay}.
 */
function parseProduct(text) {
  let src = text.trim();
  let poly = [1];
  let delay = 0;
  let any = false;
  while (src.length) {
    src = src.replace(/^[\s*]+/, "");
    if (!src.length) break;
    let m;
    if ((m = /^(?:exp|e\^)\s*([({])/.exec(src))) {
      const open = m[1];
      const close = open === "(" ? ")" : "}";
      const startInner = m[0].length;
      const end = matching(src, startInner - 1, open, close);
      delay += parseExponent(src.slice(startInner, end));
      src = src.slice(end + 1);
    } else if (src[0] === "(") {
      const end = matching(src, 0, "(", ")");
      const inner = src.slice(1, end);
      poly = polyMul(poly, inner.includes("(") ? parseProduct(inner).poly : parseSum(inner));
      src = src.slice(end + 1);
    } else if ((m = /^[+-]?(?:\d+\.?\d*|\.\d+)(?:[eE][+-]?\d+)?(?:\s*\*?\s*s(?:\^\d+)?)?/.exec(src)) && m[0].length) {
      poly = polyMul(poly, parseSum(m[0]));
      src = src.slice(m[0].length);
    } else if ((m = /^[+-]?s(?:\^\d+)?/.exec(src))) {
      poly = polyMul(poly, parseSum(m[0]));
      src = src.slice(m[0].length);
    } else if (src[0] === "-") {
      poly = poly.map((c) => -c);
      src = src.slice(1);
      continue;
    } else {
      throw new TfError(`cannot read “${src}”`);
    }
    any = true;
  }
  if (!any) throw new TfError("an empty factor");
  return { poly: trimPoly(poly), delay };
}

function matching(text, openAt, open, close) {
  let depth = 0;
  for (let i = openAt; i < text.length; i++) {
    if (text[i] === open) depth++;
    else if (text[i] === close) {
      depth--;
      if (depth === 0) return i;
    }
  }
  throw new TfError(`an unclosed “${open}”`);
}

/** One textbook element `num exp(-τs)/den`. */
function parseTextbookElement(text) {
  const parts = splitTop(text, "/");
  if (parts.length > 2) throw new TfError("more than one “/” at the top level: put the denominator in ( )");
  const top = parseProduct(parts[0]);
  if (parts.length === 1) return { num: top.poly, den: [1], delay: top.delay };
  const bottom = parseProduct(parts[1]);
  if (bottom.delay) throw new TfError("the dead time belongs in the numerator: exp(-τs) · num / den");
  return { num: top.poly, den: bottom.poly, delay: top.delay };
}

/** A MATLAB number or row vector `[16.7 1]` / `[16.7, 1]`. */
function parseVector(text) {
  const src = text.trim();
  const body = src.startsWith("[") && src.endsWith("]") ? src.slice(1, -1) : src;
  const items = body.split(/[\s,]+/).filter(Boolean);
  if (!items.length) throw new TfError(`“${src}” is not a number or a row vector`);
  return items.map((s) => {
    const m = NUMBER.exec(s);
    if (!m || m[0].length !== s.length) throw new TfError(`“${s}” is not a number`);
    return Number(s);
  });
}

const DELAY_NAMES = ["inputdelay", "outputdelay", "iodelay"];

/** One MATLAB element `tf(num, den, 'InputDelay', d, ...)` (optionally `-tf(...)`). */
function parseMatlabElement(text) {
  let src = text.trim();
  let sign = 1;
  if (src.startsWith("-")) {
    sign = -1;
    src = src.slice(1).trim();
  } else if (src.startsWith("+")) {
    src = src.slice(1).trim();
  }
  const m = /^tf\s*\(/.exec(src);
  if (!m) {
    const value = parseVector(src);  // a constant element, e.g. 0
    if (value.length !== 1) throw new TfError(`“${text.trim()}” is not tf(num, den, ...)`);
    return { num: [sign * value[0]], den: [1], delay: 0 };
  }
  const end = matching(src, m[0].length - 1, "(", ")");
  if (src.slice(end + 1).trim()) throw new TfError(`unexpected “${src.slice(end + 1).trim()}” after tf(...)`);
  const args = splitTop(src.slice(m[0].length, end), ",").map((s) => s.trim());
  if (args.length < 2) throw new TfError("tf needs a numerator and a denominator: tf(num, den)");
  const num = parseVector(args[0]).map((c) => sign * c);
  const den = parseVector(args[1]);
  let delay = 0;
  for (let k = 2; k < args.length; k += 2) {
    const name = args[k].replace(/^['"]|['"]$/g, "").toLowerCase();
    if (!DELAY_NAMES.includes(name)) {
      if (/^-?[\d.]+$/.test(args[k])) throw new TfError("tf's third argument would be a sample time: paste the continuous model (tf(num, den, 'InputDelay', τ))");
      throw new TfError(`tf option “${args[k]}”: only 'InputDelay', 'OutputDelay' or 'IODelay' are read`);
    }
    if (k + 1 >= args.length) throw new TfError(`${args[k]} needs a value`);
    const value = parseVector(args[k + 1]);
    if (value.length !== 1) throw new TfError(`${args[k]} of one element is one number`);
    delay += value[0];
  }
  return { num: trimPoly(num), den: trimPoly(den), delay };
}

/**
 * Parse a pasted transfer-function matrix.
 *
 * @param {string} text
 * @returns {{num: number[][][], den: number[][][], delay: number[][]}}
 * @throws {Error} saying where and what is wrong
 */
export function parseTfMatrix(text) {
  let src = String(text || "").trim();
  if (!src) throw new Error("Enter the transfer-function matrix, e.g. 12.8 exp(-1s)/(16.7s+1), -18.9 exp(-3s)/(21s+1); …");
  src = src.replace(/^[A-Za-z_]\w*\s*=\s*/, "").replace(/;\s*$/, "").trim();
  if (src.startsWith("[") && matchingSafe(src) === src.length - 1) src = src.slice(1, -1);
  src = src.replace(/\.\.\.\s*\n/g, " ");
  const matlab = /\btf\s*\(/.test(src);
  let rows;
  try {
    rows = splitTop(src, ";\n").map((r) => r.trim()).filter(Boolean);
  } catch (e) {
    throw new Error(`The matrix does not parse: ${e.message}.`);
  }
  const out = { num: [], den: [], delay: [] };
  rows.forEach((row, i) => {
    const cells = matlab ? splitMatlabRow(row) : splitTop(row, ",").map((c) => c.trim());
    const nums = [];
    const dens = [];
    const delays = [];
    cells.forEach((cell, j) => {
      if (!cell) throw new Error(`Row ${i + 1}, element ${j + 1} is empty.`);
      try {
        const el = matlab ? parseMatlabElement(cell) : parseTextbookElement(cell);
        if (!Number.isFinite(el.delay) || el.delay < 0) throw new TfError("the dead time must be a number ≥ 0");
        if ([...el.num, ...el.den].some((c) => !Number.isFinite(c))) throw new TfError("a coefficient is not a finite number");
        nums.push(el.num);
        dens.push(el.den);
        delays.push(el.delay);
      } catch (e) {
        if (e instanceof TfError) throw new Error(`Row ${i + 1}, element ${j + 1}: ${e.message}.`);
        throw e;
      }
    });
    if (i > 0 && nums.length !== out.num[0].length) {
      throw new Error(`Row ${i + 1} has ${nums.length} elements, row 1 has ${out.num[0].length}.`);
    }
    out.num.push(nums);
    out.den.push(dens);
    out.delay.push(delays);
  });
  if (!out.num.length) throw new Error("Enter the transfer-function matrix.");
  return out;
}

function matchingSafe(src) {
  try {
    return matching(src, 0, "[", "]");
  } catch {
    return -1;
  }
}

/** MATLAB row: elements separated by commas or by spaces at the top level. */
function splitMatlabRow(row) {
  const out = [];
  for (const piece of splitTop(row, ",")) {
    // spaces separate elements unless they sit inside tf( ) or before/after a sign
    const compact = piece.trim().replace(/([+-])\s+(?=tf\b)/g, "$1");
    for (const cell of splitTop(compact, " \t")) if (cell.trim()) out.push(cell.trim());
  }
  return out;
}

function polyText(p) {
  const n = p.length - 1;
  const terms = [];
  p.forEach((c, i) => {
    if (c === 0) return;
    const power = n - i;
    const mag = Math.abs(c);
    const coef = power > 0 && mag === 1 ? "" : String(mag);
    const s = power === 0 ? "" : power === 1 ? "s" : `s^${power}`;
    terms.push({ neg: c < 0, text: `${coef}${s}` });
  });
  if (!terms.length) return "0";
  return terms.map((t, k) => (k === 0 ? (t.neg ? "-" : "") + t.text : (t.neg ? " - " : " + ") + t.text)).join("");
}

/** The textbook notation of `{num, den, delay}` (parses back to the same numbers). */
export function tfMatrixToText(spec) {
  return spec.num.map((row, i) => row.map((num, j) => {
    const den = spec.den[i][j];
    const tau = spec.delay ? spec.delay[i][j] : 0;
    const top = num.length === 1 ? String(num[0]) : `(${polyText(num)})`;
    const dead = tau ? ` exp(-${tau}s)` : "";
    const bottom = den.length === 1 && den[0] === 1 ? "" : `/(${polyText(den)})`;
    return `${top}${dead}${bottom}`;
  }).join(", ")).join(";\n");
}
