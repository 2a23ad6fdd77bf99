/** Instructor tab: sign in with the instructor code, list everyone's sessions, delete any. */

import { api, ApiError } from "../api.js";
import { $, h, replace, fmt, fmtTime } from "../dom.js";
import { clearErrors, showFieldError } from "../fields.js";
import { store } from "../store.js";
import { plantName, statusBadge } from "./history.js";

let onOpen = () => {};
const errorLine = () => $('[data-action-error="instructor"]');

export function initInstructor({ open }) {
  onOpen = open;
  $("[data-instructor-form]").addEventListener("submit", signIn);
  $("[data-instructor-refresh]").addEventListener("click", refreshInstructor);
}

/**
 * Everyone's sessions are listed for anyone (`?all=1`); deleting someone else's needs the
 * instructor credential, so the sign-in form shows until the caller holds it.
 */
export async function showInstructor() {
  const me = store.get("me") || {};
  $("[data-instructor-login]").hidden = Boolean(me.instructor);
  $("[data-instructor-panel]").hidden = false;
  $("[data-instructor-role]").textContent = me.instructor
    ? "Signed in as instructor: you may delete any session."
    : "You may open anyone’s session; sign in with the instructor code to delete other people’s.";
  await refreshInstructor();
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
  } catch (err) {
    const msg = err instanceof ApiError && err.status === 401 ? sentence(err.message, "That instructor code is not right.") : err.message;
    showFieldError(input, msg);
    input.focus();
  }
}

/** The server's words as a sentence ("that is not the code" → "That is not the code."). */
function sentence(text, fallback) {
  if (!text) return fallback;
  const t = text.trim();
  return t.charAt(0).toUpperCase() + t.slice(1) + (/[.!?]$/.test(t) ? "" : ".");
}

export async function refreshInstructor() {
  errorLine().textContent = "";
  const host = $("[data-instructor-list]");
  let items;
  try {
    items = await api.sessions(true);
  } catch (err) {
    errorLine().textContent = err.message;
    return;
  }
  if (!items.length) {
    replace(host, h("p", { class: "muted" }, "Nobody has run a session yet."));
    return;
  }
  const rows = items.map((it) => {
    const who = it.owner || "anonymous";
    return h(
      "tr",
      { dataset: { sessionId: it.id } },
      h("td", {}, who, it.mine ? h("span", { class: "muted small" }, " (you)") : null),
      h(
        "td",
        {},
        h(
        "div",
        { class: "row-actions" },
        h("button", { type: "button", class: "btn tiny", attrs: { "aria-label": `Open ${who}'s session` }, on: { click: () => onOpen(it.id) } }, "Open"),
        h("a", { class: "btn tiny ghost", href: api.exportUrl(it.id, "json"), download: `pidlab-${it.id}.json` }, "JSON"),
        (store.get("me") || {}).instructor || it.mine ? h("button", {
          type: "button",
          class: "btn tiny danger-ghost",
          attrs: { "aria-label": `Delete ${who}'s session` },
          on: { click: (ev) => remove(it.id, ev.currentTarget) },
        }, "Delete") : null,
        ),
      ),
      h("td", {}, fmtTime(it.created_at)),
      h("td", {}, it.plant_name || plantName(it.plant)),
      h("td", {}, statusBadge(it.status)),
      h("td", { class: "num" }, it.n_episodes ?? "—"),
      h("td", { class: "num" }, fmt(it.best_cost)),
    );
  });
  replace(
    host,
    h(
      "table",
      { class: "list" },
      h("thead", {}, h("tr", {}, ["Who", "Actions", "Created", "Plant", "Status", "Episodes", "Best cost"].map((t) =>
        h("th", { attrs: { scope: "col" }, class: t === "Episodes" || t === "Best cost" ? "num" : "" }, t)))),
      h("tbody", {}, rows),
    ),
  );
}

async function remove(id, btn) {
  btn.disabled = true;
  try {
    await api.deleteSession(id);
    await refreshInstructor();
  } catch (err) {
    errorLine().textContent = err.message;
    btn.disabled = false;
  }
}
