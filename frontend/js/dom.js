/** Small DOM helpers: build elements with text (never HTML strings), find hooks; formatting re-exported. */

export { fmt, fmtInput, channelLabel } from "./format.js";

/**
 * Create an element. `props` keys: `class`, `text`, `dataset`, `attrs`, `on` (event map), or any
 * DOM property (e.g. `type`, `value`, `disabled`). Children are nodes or strings (as text).
 */
export function h(tag, props = {}, ...children) {
  const el = document.createElement(tag);
  for (const [key, value] of Object.entries(props || {})) {
    if (value === undefined || value === null) continue;
    if (key === "class") el.className = value;
    else if (key === "text") el.textContent = value;
    else if (key === "dataset") Object.assign(el.dataset, value);
    else if (key === "attrs") for (const [a, v] of Object.entries(value)) { if (v !== false && v != null) el.setAttribute(a, v === true ? "" : String(v)); }
    else if (key === "on") for (const [ev, fn] of Object.entries(value)) el.addEventListener(ev, fn);
    else el[key] = value;
  }
  for (const child of children.flat()) {
    if (child === null || child === undefined || child === false) continue;
    el.append(child instanceof Node ? child : document.createTextNode(String(child)));
  }
  return el;
}

/** `document.querySelector` for a `data-*` hook, e.g. `$("[data-start]")`. */
export const $ = (sel, root = document) => root.querySelector(sel);
export const $$ = (sel, root = document) => Array.from(root.querySelectorAll(sel));

/** Replace an element's children. */
export function replace(el, ...children) {
  el.replaceChildren(...children.flat().filter((c) => c !== null && c !== undefined && c !== false));
}

let _uid = 0;
/** A page-unique id for label/for and aria-describedby wiring. */
export const uid = (prefix = "f") => `${prefix}-${++_uid}`;

/** A date/time string from an ISO timestamp or epoch seconds. */
export function fmtTime(value) {
  if (value === null || value === undefined || value === "") return "—";
  const d = typeof value === "number" ? new Date(value * (value < 1e12 ? 1000 : 1)) : new Date(value);
  if (Number.isNaN(d.getTime())) return String(value);
  return d.toLocaleString(undefined, { dateStyle: "medium", timeStyle: "short" });
}

/** Collapse several calls into one per animation frame, at most once every `minMs`. */
export function coalesce(fn, minMs = 250) {
  let scheduled = false;
  let last = 0;
  const run = (frameTime) => {
    scheduled = false;
    last = performance.now();
    fn(frameTime);
  };
  return function schedule() {
    if (scheduled) return;
    scheduled = true;
    const wait = Math.max(0, last + minMs - performance.now());
    setTimeout(() => requestAnimationFrame(run), wait);
  };
}

/** Debounce: run `fn` once `ms` after the last call. */
export function debounce(fn, ms) {
  let timer = null;
  return (...args) => {
    clearTimeout(timer);
    timer = setTimeout(() => fn(...args), ms);
  };
}
