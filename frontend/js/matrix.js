/** Matrices on the page: an editable grid, a read-only table, and a parser for pasted text. */

import { h, uid } from "./dom.js";
import { fmt, fmtInput, parseNumber } from "./format.js";

/**
 * An editable r×c grid of inputs with row and column headers.
 *
 * @param {HTMLElement} host
 * @param {object} o  {rows: [{name}], cols: [{name}], name: "Ĵ", loc: "jacobian", labelledBy, onInput}
 */
export function matrixEditor(host, o) {
  const cells = [];
  const table = h("table", { class: "matrix editable", attrs: { "aria-labelledby": o.labelledBy || null } });
  const head = h("tr", {}, h("th", { attrs: { scope: "col" } }, h("span", { class: "sr-only" }, "row \\ column")));
  for (const c of o.cols) head.append(h("th", { attrs: { scope: "col" } }, c.name));
  table.append(h("thead", {}, head));
  const body = h("tbody");
  o.rows.forEach((r, i) => {
    const tr = h("tr", {}, h("th", { attrs: { scope: "row" } }, r.name));
    cells.push([]);
    o.cols.forEach((c, j) => {
      const input = h("input", {
        type: "text",
        id: uid("m"),
        inputMode: "decimal",
        autocomplete: "off",
        spellcheck: false,
        dataset: { loc: `${o.loc}.${i}.${j}` },
        attrs: { "aria-label": `${o.name} row ${r.name}, column ${c.name}` },
        on: {
          input: () => o.onInput && o.onInput(),
          paste: (ev) => pasteBlock(ev, cells, i, j, o.onInput),
        },
      });
      cells[i].push(input);
      tr.append(h("td", { class: "field" }, input));
    });
    body.append(tr);
  });
  table.append(body);
  host.replaceChildren(table);

  return {
    el: table,
    cells,
    set(M) {
      cells.forEach((row, i) => row.forEach((cell, j) => {
        cell.value = M && M[i] && M[i][j] !== undefined ? fmtInput(M[i][j]) : "";
      }));
    },
    isEmpty() {
      return cells.every((row) => row.every((cell) => cell.value.trim() === ""));
    },
    /** The matrix, or null when empty; pushes `{el, msg}` problems into `errors`. */
    read(errors) {
      if (this.isEmpty()) return null;
      return cells.map((row) => row.map((cell) => {
        const r = parseNumber(cell.value);
        if (r.error || r.value === undefined) {
          errors.push({ el: cell, msg: r.error || "Every entry needs a number." });
          return 0;
        }
        return r.value;
      }));
    },
  };
}

/** Pasting several numbers into one cell fills the grid from that cell (rows by line or ";"). */
function pasteBlock(ev, cells, i0, j0, onInput) {
  const text = (ev.clipboardData || window.clipboardData).getData("text");
  // One number (possibly with a decimal comma, "1,5") is pasted as typed text.
  if (!/[\s;[\]]/.test(text.trim()) && !parseNumber(text).error) return;
  let M;
  try {
    M = parseMatrix(text);
  } catch {
    return; // not a matrix: let the browser paste it as text
  }
  if (M.length === 1 && M[0].length === 1) return;
  ev.preventDefault();
  M.forEach((row, di) => row.forEach((x, dj) => {
    const cell = cells[i0 + di] && cells[i0 + di][j0 + dj];
    if (cell) cell.value = fmtInput(x);
  }));
  if (onInput) onInput();
}

/** A read-only matrix table with row/column headers; `caption` is shown above it. */
export function matrixTable(M, { rows, cols, caption, digits = 4, className = "" } = {}) {
  const table = h("table", { class: `matrix ${className}` });
  if (caption) table.append(h("caption", {}, caption));
  if (cols) {
    const head = h("tr", {}, h("td"));
    for (const c of cols) head.append(h("th", { attrs: { scope: "col" } }, c.name));
    table.append(h("thead", {}, head));
  }
  const body = h("tbody");
  (M || []).forEach((row, i) => {
    const tr = h("tr");
    if (rows) tr.append(h("th", { attrs: { scope: "row" } }, rows[i] ? rows[i].name : String(i + 1)));
    for (const x of row) tr.append(h("td", { class: "num", title: String(x) }, fmt(x, digits)));
    body.append(tr);
  });
  table.append(body);
  return table;
}

/**
 * Parse a matrix typed or pasted by a person: JSON (`[[1,2],[3,4]]`), MATLAB-like
 * (`[1 2; 3 4]`), or one row per line with spaces/commas. Returns the matrix or throws an Error
 * whose message says what is wrong.
 */
export function parseMatrix(text) {
  const s = text.trim();
  if (!s) throw new Error("Enter the matrix.");
  if (s.startsWith("[[") || s.startsWith("[ [")) {
    let M;
    try {
      M = JSON.parse(s);
    } catch {
      throw new Error("This looks like JSON but does not parse; check the brackets and commas.");
    }
    return checkRect(M);
  }
  const inner = s.replace(/^\[/, "").replace(/\]$/, "");
  const rows = inner.split(/[;\n]+/).map((r) => r.trim()).filter(Boolean);
  const M = rows.map((r, i) => r.split(/[\s,]+/).filter(Boolean).map((tok) => {
    const x = Number(tok);
    if (!Number.isFinite(x)) throw new Error(`Row ${i + 1}: “${tok}” is not a number.`);
    return x;
  }));
  return checkRect(M);
}

function checkRect(M) {
  if (!Array.isArray(M) || !M.length || !M.every(Array.isArray)) throw new Error("A matrix is a list of rows.");
  const n = M[0].length;
  if (!n) throw new Error("A row is empty.");
  M.forEach((row, i) => {
    if (row.length !== n) throw new Error(`Row ${i + 1} has ${row.length} entries, row 1 has ${n}.`);
    row.forEach((x) => {
      if (typeof x !== "number" || !Number.isFinite(x)) throw new Error(`Row ${i + 1} has an entry that is not a number.`);
    });
  });
  return M;
}

/** Format a matrix as editable text (rows on lines, entries separated by spaces). */
export function matrixToText(M) {
  return (M || []).map((row) => row.map(fmtInput).join("  ")).join("\n");
}

/** A p×q matrix of zeros. */
export const zeros = (p, q) => Array.from({ length: p }, () => Array(q).fill(0));
