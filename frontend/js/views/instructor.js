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

/** Show the sign-in form or the list, depending on the caller's role. */
export async function showInstructor() {
  const me = store.get("me") || {};
  $("[data-instructor-login]").hidden = Boolean(me.instructor);
  $("[data-instructor-panel]").hidden = !me.instructor;
  if (me.instructor) await refreshInstructor();
  else $("#instructor-code").focus();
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
    const msg = err instanceof ApiError && err.status === 401 ? "That instructor code is not right." : err.message;
    showFieldError(input, msg);
    input.focus();
  }
}

export async function refreshInstructor() {
  errorLine().textContent = "";
  const host = $("[data-instructor-list]");
  let items;
  try {
    items = await api.sessions(true);
  } catch (err) {
    if (err instanceof ApiError && (err.status === 401 || err.status === 403)) {
      store.set("me", { ...(store.get("me") || {}), instructor: false });
      await showInstructor();
    }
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
      h("td", {}, fmtTime(it.created_at)),
      h("td", {}, plantName(it.plant)),
      h("td", {}, statusBadge(it.status)),
      h("td", { class: "num" }, it.n_episodes ?? "—"),
      h("td", { class: "num" }, fmt(it.best_cost)),
      h(
        "td",
        { class: "row-actions" },
        h("button", { type: "button", class: "btn tiny", attrs: { "aria-label": `Open ${who}'s session` }, on: { click: () => onOpen(it.id) } }, "Open"),
        h("a", { class: "btn tiny ghost", href: api.exportUrl(it.id, "json"), download: `pidlab-${it.id}.json` }, "JSON"),
        h("button", {
          type: "button",
          class: "btn tiny danger-ghost",
          attrs: { "aria-label": `Delete ${who}'s session` },
          on: { click: (ev) => remove(it.id, ev.currentTarget) },
        }, "Delete"),
      ),
    );
  });
  replace(
    host,
    h(
      "table",
      { class: "list" },
      h("thead", {}, h("tr", {}, ["Who", "Created", "Plant", "Status", "Episodes", "Best cost", "Actions"].map((t) =>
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
