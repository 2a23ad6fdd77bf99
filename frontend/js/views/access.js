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
