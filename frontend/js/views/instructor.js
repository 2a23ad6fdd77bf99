/**
 * Instructor tab: sign in with the instructor code; then the class, one row per student (name,
 * sessions, best cost, last activity), sorted and filtered, refreshed live; open a student's
 * session; delete the sessions of chosen students or reset the class (each after a
 * confirmation); download the class as CSV; sign out.
 */

import { api, ApiError } from "../api.js";
import { $, h, replace, fmt, fmtTime } from "../dom.js";
import { clearErrors, showFieldError } from "../fields.js";
import { store } from "../store.js";
import { plantName, statusBadge, sessionLabel } from "./history.js";

/** Seconds between two live refreshes of the class. */
export const LIVE_SECONDS = 5;

let onOpen = () => {};
let rows = [];
let timer = null;
const state = { sort: "last_activity", dir: -1, filter: "", picked: new Set(), open: new Set() };
const errorLine = () => $('[data-action-error="instructor"]');
const isInstructor = () => Boolean((store.get("me") || {}).instructor);
const visible = () => !$("[data-view=instructor]").hidden && !document.hidden;

export function initInstructor({ open }) {
  onOpen = open;
  $("[data-instructor-form]").addEventListener("submit", signIn);
  $("[data-instructor-refresh]").addEventListener("click", refreshInstructor);
  $("[data-class-filter]").addEventListener("input", (ev) => {
    state.filter = ev.target.value.trim().toLowerCase();
    render();
  });
  $("[data-class-live]").addEventListener("change", schedule);
  $("[data-class-delete]").addEventListener("click", askDeletePicked);
  $("[data-class-reset]").addEventListener("click", askReset);
  $("[data-instructor-signout]").addEventListener("click", signOut);
  $("[data-class-csv]").href = api.classExportUrl();
  document.addEventListener("visibilitychange", schedule);
}

/** Show the tab: the sign-in form, or the class (and start the live refresh). */
export async function showInstructor() {
  const me = store.get("me") || {};
  $("[data-instructor-login]").hidden = Boolean(me.instructor);
  $("[data-instructor-panel]").hidden = !me.instructor;
  $("[data-instructor-role]").textContent = me.instructor
    ? "Signed in as instructor: you see every student and may delete any session."
    : "";
  if (me.instructor) await refreshInstructor();
  schedule();
}

/** Refresh every LIVE_SECONDS while the tab is on screen, signed in and "live" is ticked. */
function schedule() {
  clearInterval(timer);
  timer = null;
  if (!isInstructor() || !$("[data-class-live]").checked) return;
  timer = setInterval(() => {
    if (visible() && isInstructor()) refreshInstructor({ quiet: true });
  }, LIVE_SECONDS * 1000);
}

async function signIn(ev) {
  ev.preventDefault();
  const input = $("#instructor-code");
  clearErrors($("[data-instructor-form]"));
  if (!input.value) {
    showFieldError(input, "Enter the instructor code.");
    input.focus();
    return;
  }
  try {
    await api.access(input.value, "instructor");
    input.value = "";
    store.set("me", await api.me());
    await showInstructor();
    $("[data-class-filter]").focus();
  } catch (err) {
    const msg = err instanceof ApiError && err.status === 401 ? err.message || "That instructor code is not right." : err.message;
    showFieldError(input, msg);
    input.focus();
  }
}

async function signOut() {
  try {
    await api.signOut("instructor");
  } catch (err) {
    errorLine().textContent = err.message;
    return;
  }
  store.set("me", await api.me());
  rows = [];
  state.picked.clear();
  replace($("[data-instructor-list]"));
  await showInstructor();
  $("#instructor-code").focus();
}

export async function refreshInstructor({ quiet = false } = {}) {
  if (!quiet) errorLine().textContent = "";
  try {
    rows = await api.classView();
  } catch (err) {
    if (err instanceof ApiError && err.status === 403) {
      // The instructor sign-in expired or was revoked: back to the form.
      store.set("me", await api.me());
      await showInstructor();
      return;
    }
    if (!quiet) errorLine().textContent = err.message;
    return;
  }
  const known = new Set(rows.map((r) => r.student));
  for (const s of [...state.picked]) if (!known.has(s)) state.picked.delete(s);
  $("[data-class-updated]").textContent = `updated ${new Date().toLocaleTimeString()}`;
  render();
}

/* ------------------------------------------------------------------ the table */

const who = (r) => r.name || r.student;
const COLUMNS = [
  { key: "name", label: "Student", value: (r) => who(r).toLowerCase() },
  { key: "sessions", label: "Sessions", value: (r) => r.sessions, num: true },
  { key: "best_cost", label: "Best cost", value: (r) => (r.best_cost === null ? Infinity : r.best_cost), num: true },
  { key: "last_activity", label: "Last activity", value: (r) => (r.last_activity ? Date.parse(r.last_activity) : 0) },
];

/** The rows shown: filtered by name or label, sorted by the chosen column. */
export function arrange(all, { sort, dir, filter }) {
  const col = COLUMNS.find((c) => c.key === sort) || COLUMNS[3];
  const f = (filter || "").toLowerCase();
  return all
    .filter((r) => !f || who(r).toLowerCase().includes(f) || r.student.toLowerCase().includes(f))
    .sort((a, b) => {
      const x = col.value(a);
      const y = col.value(b);
      if (x < y) return -dir;
      if (x > y) return dir;
      return a.student < b.student ? -1 : 1;
    });
}

function render() {
  const host = $("[data-instructor-list]");
  const shown = arrange(rows, state);
  $("[data-class-count]").textContent = `${shown.length} of ${rows.length} student${rows.length === 1 ? "" : "s"}`;
  updateBulk();
  if (!rows.length) {
    replace(host, h("p", { class: "muted" }, "Nobody has run a session or entered a name yet."));
    return;
  }
  const head = h(
    "tr",
    {},
    h("th", { attrs: { scope: "col" } }, h("span", { class: "sr-only" }, "Select")),
    COLUMNS.map((c) => {
      const on = state.sort === c.key;
      return h(
        "th",
        { attrs: { scope: "col", "aria-sort": on ? (state.dir > 0 ? "ascending" : "descending") : "none" }, class: c.num ? "num" : "" },
        h("button", {
          type: "button",
          class: "sort",
          dataset: { sort: c.key },
          on: {
            click: () => {
              state.dir = on ? -state.dir : c.key === "name" || c.key === "best_cost" ? 1 : -1;
              state.sort = c.key;
              render();
              $(`[data-sort="${c.key}"]`).focus();
            },
          },
        }, c.label, h("span", { class: "sort-mark", attrs: { "aria-hidden": "true" } }, on ? (state.dir > 0 ? " ▲" : " ▼") : "")),
      );
    }),
    h("th", { attrs: { scope: "col" } }, "Actions"),
  );
  const body = [];
  for (const r of shown) {
    body.push(studentRow(r));
    if (state.open.has(r.student)) body.push(sessionsRow(r));
  }
  replace(host, h("table", { class: "list class-list" }, h("thead", {}, head), h("tbody", {}, body)));
}

function studentRow(r) {
  const pick = h("input", {
    type: "checkbox",
    checked: state.picked.has(r.student),
    attrs: { "aria-label": `Select ${who(r)}` },
    on: {
      change: (ev) => {
        if (ev.target.checked) state.picked.add(r.student);
        else state.picked.delete(r.student);
        updateBulk();
      },
    },
  });
  const expanded = state.open.has(r.student);
  return h(
    "tr",
    { dataset: { student: r.student } },
    h("td", {}, pick),
    h("td", {}, h("span", { class: "student-name" }, who(r)), r.name ? h("span", { class: "muted small" }, ` ${r.student}`) : null),
    h("td", { class: "num" }, String(r.sessions), r.active ? h("span", { class: "muted small" }, ` (${r.active} running)`) : null),
    h("td", { class: "num", dataset: { bestCost: "" } }, fmt(r.best_cost)),
    h("td", {}, r.last_activity ? fmtTime(r.last_activity) : "—"),
    h(
      "td",
      {},
      h(
        "div",
        { class: "row-actions" },
        r.best_session
          ? h("button", { type: "button", class: "btn tiny", attrs: { "aria-label": `Open ${who(r)}'s best session` }, on: { click: () => onOpen(r.best_session) } }, "Open best")
          : null,
        r.sessions
          ? h("button", {
            type: "button",
            class: "btn tiny ghost",
            attrs: { "aria-expanded": String(expanded), "aria-label": `${who(r)}'s sessions` },
            on: {
              click: () => {
                if (expanded) state.open.delete(r.student);
                else state.open.add(r.student);
                render();
              },
            },
          }, expanded ? "Hide sessions" : "Sessions")
          : null,
      ),
    ),
  );
}

function sessionsRow(r) {
  const items = r.recent || [];
  return h(
    "tr",
    { class: "sub-row", dataset: { sessionsOf: r.student } },
    h(
      "td",
      { attrs: { colspan: String(COLUMNS.length + 2) } },
      h(
        "table",
        { class: "list sub" },
        h("caption", { class: "sr-only" }, `${who(r)}'s sessions`),
        h("tbody", {}, items.map((it) => h(
          "tr",
          { dataset: { sessionId: it.id } },
          h("td", {}, sessionLabel(it)),
          h("td", {}, it.plant_name || plantName(it.plant)),
          h("td", {}, statusBadge(it.status)),
          h("td", { class: "num" }, `${it.n_episodes} ep.`),
          h("td", { class: "num" }, fmt(it.best_cost)),
          h("td", {}, h("button", { type: "button", class: "btn tiny", attrs: { "aria-label": `Open ${who(r)}'s ${sessionLabel(it)}` }, on: { click: () => onOpen(it.id) } }, "Open")),
        ))),
      ),
      r.sessions > items.length ? h("p", { class: "muted small" }, `The newest ${items.length} of ${r.sessions}.`) : null,
    ),
  );
}

/* ------------------------------------------------------------------ bulk delete, reset */

function updateBulk() {
  const n = state.picked.size;
  const btn = $("[data-class-delete]");
  btn.disabled = n === 0;
  btn.textContent = n ? `Delete sessions of ${n} student${n === 1 ? "" : "s"}…` : "Delete sessions of selected…";
}

/** An inline "are you sure" with the consequences in numbers; `action` runs on Yes. */
function confirmBar(text, yesLabel, action) {
  const bar = $("[data-class-confirm]");
  const yes = h("button", { type: "button", class: "btn small danger" }, yesLabel);
  const no = h("button", { type: "button", class: "btn small ghost" }, "Cancel");
  const close = () => {
    replace(bar);
    bar.hidden = true;
  };
  yes.addEventListener("click", async () => {
    yes.disabled = true;
    try {
      await action();
      close();
    } catch (err) {
      errorLine().textContent = err.message;
      yes.disabled = false;
    }
  });
  no.addEventListener("click", close);
  bar.addEventListener("keydown", (ev) => ev.key === "Escape" && close(), { once: true });
  replace(bar, h("span", { attrs: { role: "alert" } }, text), yes, no);
  bar.hidden = false;
  no.focus();
}

function askDeletePicked() {
  const picked = rows.filter((r) => state.picked.has(r.student));
  const sessions = picked.reduce((n, r) => n + r.sessions, 0);
  const names = picked.map(who).join(", ");
  confirmBar(
    `Delete all ${sessions} session${sessions === 1 ? "" : "s"} of ${names}? This cannot be undone.`,
    "Yes, delete them",
    async () => {
      const res = await api.classDelete({ students: picked.map((r) => r.student) });
      state.picked.clear();
      say(`Deleted ${res.sessions} session${res.sessions === 1 ? "" : "s"}.`);
      await refreshInstructor();
    },
  );
}

function askReset() {
  const sessions = rows.reduce((n, r) => n + r.sessions, 0);
  confirmBar(
    `Reset the class? This deletes all ${sessions} session${sessions === 1 ? "" : "s"} of ${rows.length} student${rows.length === 1 ? "" : "s"} and forgets every name. It cannot be undone.`,
    "Yes, reset the class",
    async () => {
      const res = await api.classReset();
      state.picked.clear();
      state.open.clear();
      say(`The class is reset: ${res.sessions} session${res.sessions === 1 ? "" : "s"} deleted, ${res.names} name${res.names === 1 ? "" : "s"} forgotten.`);
      await refreshInstructor();
    },
  );
}

function say(text) {
  $("[data-class-said]").textContent = text;
}
