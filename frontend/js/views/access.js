/** Access code gate (asked once, before anything else) and the "your name" field. */

import { api, ApiError } from "../api.js";
import { $ } from "../dom.js";
import { clearErrors, showFieldError } from "../fields.js";
import { store } from "../store.js";

/** Resolve once the caller may use the API; shows the gate dialog when the server needs a code. */
export async function ensureAccess() {
  let me = await api.me();
  store.set("me", me);
  if (me.access_required && !me.authorized) {
    await askForCode();
    me = await api.me();
    store.set("me", me);
  }
  return me;
}

let pending = null;

function askForCode() {
  if (pending) return pending;
  const dialog = $("[data-gate]");
  const form = $("[data-gate-form]");
  const input = $("#gate-code");
  pending = new Promise((resolve) => {
    const onSubmit = async (ev) => {
      ev.preventDefault();
      clearErrors(form);
      if (!input.value) {
        showFieldError(input, "Enter the access code.");
        input.focus();
        return;
      }
      try {
        await api.access(input.value);
        form.removeEventListener("submit", onSubmit);
        input.value = "";
        dialog.close();
        pending = null;
        resolve();
      } catch (err) {
        const msg = err instanceof ApiError && err.status === 401
          ? "That is not the access code. Ask your instructor for the class code."
          : err.message;
        showFieldError(input, msg);
        input.select();
      }
    };
    form.addEventListener("submit", onSubmit);
    // The page is unusable without the code: Escape does not dismiss the gate.
    dialog.addEventListener("cancel", (ev) => ev.preventDefault());
    dialog.showModal();
    input.focus();
  });
  return pending;
}

/** Wire the "your name" form; a later 401 (code changed, cookie gone) brings the gate back. */
export function initIdentity() {
  const form = $("[data-name-form]");
  const input = $("#me-name");
  const saved = $("[data-name-saved]");
  const me = store.get("me") || {};
  input.value = me.name || "";
  if (me.label) {
    input.placeholder = me.label;
    input.title = `Shown to the instructor; without a name you appear as “${me.label}”.`;
  }
  form.addEventListener("submit", async (ev) => {
    ev.preventDefault();
    clearErrors(form);
    saved.textContent = "";
    try {
      const res = await api.setName(input.value.trim());
      store.set("me", res && typeof res === "object" ? { ...store.get("me"), ...res } : await api.me());
      saved.textContent = "saved";
      setTimeout(() => (saved.textContent = ""), 2500);
    } catch (err) {
      const fe = err instanceof ApiError ? err.fieldErrors : [];
      showFieldError(input, fe.length ? fe.map((e) => e.msg).join(" ") : err.message);
    }
  });
  window.addEventListener("pidlab:unauthorized", () => {
    if ((store.get("me") || {}).access_required !== false) askForCode().then(async () => store.set("me", await api.me()));
  });
}

/* ------------------------------------------------------------ whose session is on screen */

/** The session document (or `{mine: true}` for one just started) whose owner the Lab names. */
let onScreen = null;

/** Say whose session the Lab shows (null: none). */
export function showWhose(doc) {
  onScreen = doc;
  const el = $("[data-whose]");
  if (!el) return;
  if (!doc) {
    el.hidden = true;
    el.textContent = "";
    delete el.dataset.mine;
    return;
  }
  const me = store.get("me") || {};
  const named = doc.name ? ` “${doc.name}”` : "";
  el.hidden = false;
  el.dataset.mine = String(doc.mine !== false);
  el.textContent = doc.mine !== false
    ? `On screen: your session${named} (you are ${me.name || me.label || "this browser"}).`
    : `On screen: ${doc.owner || "another student"}’s session${named}. You are viewing it; only its owner can stop it.`;
}

/** Keep the line true as sessions start, end and are reopened (app.js names reopened ones). */
export function initWhose() {
  // the Lab is emptied (session null) before it shows another session or starts one
  store.on("session", (doc) => showWhose(doc || null));
  store.on("running", (running) => {
    if (running && !onScreen) showWhose({ mine: true }); // a session just started here
  });
  store.on("me", () => showWhose(onScreen));
}
