/** Wiring: theme, tabs, access gate, then the Lab, History and Instructor views. */

import { api } from "./api.js";
import { $, $$ } from "./dom.js";
import { retheme, livePlots, plotlyArrived } from "./plots.js";
import { store } from "./store.js";
import { showNumbersAsRead } from "./fields.js";
import { ensureAccess, initIdentity, initWhose, showWhose } from "./views/access.js";
import { initPlant, loadPlant, selectSpec, currentSpec } from "./views/plant.js";
import { initScenario, fillScenario } from "./views/scenario.js";
import { initProbe, setJacobian } from "./views/probe.js";
import { initLearning, fillLearning } from "./views/learning.js";
import {
  initSession, startLearning, stopLearning, openDocument, reset, drawTimes, trajDrawTimes, streamOpen, rememberedSession, rememberSession,
} from "./views/session.js";
import { initHistory, refreshHistory } from "./views/history.js";
import { initInstructor, showInstructor } from "./views/instructor.js";
import { initSweeps, restoreGrids, sweepState } from "./views/sweeps.js";
import { initPresets } from "./views/presets.js";

/* ------------------------------------------------------------------ theme */

function initTheme() {
  const btn = $("[data-theme-toggle]");
  const apply = (theme, remember) => {
    document.documentElement.dataset.theme = theme;
    btn.setAttribute("aria-checked", String(theme === "dark"));
    btn.title = theme === "dark" ? "Switch to the light theme" : "Switch to the dark theme";
    if (remember) {
      try {
        localStorage.setItem("pidlab.theme", theme);
      } catch {
        /* storage blocked: the choice lasts for this page only */
      }
    }
    retheme();
  };
  apply(document.documentElement.dataset.theme === "dark" ? "dark" : "light", false);
  btn.addEventListener("click", () => apply(document.documentElement.dataset.theme === "dark" ? "light" : "dark", true));
  // Follow the system while the user has not chosen.
  const mq = window.matchMedia("(prefers-color-scheme: dark)");
  mq.addEventListener("change", (e) => {
    let chosen = null;
    try {
      chosen = localStorage.getItem("pidlab.theme");
    } catch {
      /* ignore */
    }
    if (!chosen) apply(e.matches ? "dark" : "light", false);
  });
}

/* ------------------------------------------------------------------ tabs */

const onShow = {
  history: () => refreshHistory(),
  instructor: () => showInstructor(),
};

function selectTab(name, focus = false) {
  for (const tab of $$('[role="tab"]')) {
    const on = tab.dataset.tab === name;
    tab.setAttribute("aria-selected", String(on));
    tab.tabIndex = on ? 0 : -1;
    if (on && focus) tab.focus();
  }
  for (const view of $$("[data-view]")) view.hidden = view.dataset.view !== name;
  if (onShow[name]) onShow[name]();
  // Plots drawn while hidden have the wrong size; let Plotly re-measure.
  if (name === "lab") window.dispatchEvent(new Event("resize"));
}

function initTabs() {
  const tabs = $$('[role="tab"]');
  for (const tab of tabs) {
    tab.addEventListener("click", () => selectTab(tab.dataset.tab));
    tab.addEventListener("keydown", (ev) => {
      const i = tabs.indexOf(tab);
      let j = null;
      if (ev.key === "ArrowRight") j = (i + 1) % tabs.length;
      else if (ev.key === "ArrowLeft") j = (i - 1 + tabs.length) % tabs.length;
      else if (ev.key === "Home") j = 0;
      else if (ev.key === "End") j = tabs.length - 1;
      if (j !== null) {
        ev.preventDefault();
        selectTab(tabs[j].dataset.tab, true);
      }
    });
  }
}

/* ------------------------------------------------------------------ banner */

function banner(msg) {
  const el = $("[data-banner]");
  el.textContent = msg || "";
  el.hidden = !msg;
}

/* ------------------------------------------------------------------ plotly */

/**
 * Run Plotly (preloaded by index.html) once the page is ready, so its parse does not delay the
 * forms; then draw the plots that waited for it, or say that it failed.
 */
function loadPlotly() {
  const arrived = () => {
    performance.mark("pidlab:plotly");
    document.documentElement.dataset.plotly = "true";
    plotlyArrived();
  };
  if (window.Plotly) {
    arrived();
    return;
  }
  const link = document.querySelector("link[data-plotly]");
  const script = document.createElement("script");
  script.src = link ? link.href : "";
  script.addEventListener("load", () => (window.Plotly ? arrived() : null), { once: true });
  script.addEventListener("error", () => banner("Plotly did not load from /vendor/; plots are unavailable."), { once: true });
  document.head.append(script);
}

/* ------------------------------------------------------------------ reopen */

/** Reopen a saved session in the Lab: its plant, its setup, its curves and result. */
async function openSession(id, { quiet = false } = {}) {
  let doc;
  try {
    doc = await api.session(id);
  } catch (err) {
    if (quiet) {
      // The remembered session is gone (deleted, another server): start empty.
      if (err.status === 404 || err.status === 403) rememberSession(null);
      return;
    }
    banner(`Could not open the session: ${err.message}`);
    return;
  }
  banner("");
  selectTab("lab");
  const req = doc.request || {};
  const spec = doc.plant || req.plant;
  reset();
  await selectSpec(spec);
  if (req.scenario) fillScenario(req.scenario);
  if (Array.isArray(doc.jacobian || req.jacobian)) setJacobian(doc.jacobian || req.jacobian, "from the saved session", savedGradient(doc));
  fillLearning(req);
  openDocument(doc);
  showWhose(doc); // a classmate's session says so
}

/** The probe-card gradient of a saved session (its document's `gradient`), so that running it
 * again learns with the same horizon or Markov parameters; null for the one-step Ĵ. */
function savedGradient(doc) {
  const g = doc.gradient;
  if (!g) return null;
  if (g.type === "impulse" && Array.isArray(g.markov)) return { kind: "impulse", markov: g.markov };
  const hor = g.horizon;
  if (Array.isArray(hor) && hor.flat().some((hh) => hh !== 1)) return { kind: "horizon", horizon: hor };
  return null;
}

/* ------------------------------------------------------------------ start */

async function main() {
  performance.mark("pidlab:start");
  initTheme();
  initTabs();
  showNumbersAsRead();
  try {
    await ensureAccess();
  } catch (err) {
    banner(err.message);
    return;
  }
  initIdentity();
  initWhose();
  initScenario();
  initProbe();
  initLearning({ onStart: startLearning, onStop: stopLearning });
  initSession({ onFinished: () => {} });
  initSweeps();
  initHistory({ open: openSession });
  initInstructor({ open: openSession });
  performance.mark("pidlab:access");
  try {
    // A preset empties the Lab's session area first: what is on screen is then what the form says.
    // The examples are asked for beside the catalog: one round trip less before ready.
    const presets = initPresets({ clear: () => { reset(); rememberSession(null); } });
    await initPlant();
    await Promise.all([loadPlant(currentSpec()), presets]);
  } catch (err) {
    banner(`Could not load the plants: ${err.message}`);
  }
  // A reload shows the session that was on screen (its plant, setup, curves and result).
  const last = rememberedSession();
  if (last) await openSession(last, { quiet: true });
  // ... and the last sweep and robustness study (fetched while the page gets ready).
  restoreGrids().catch((err) => console.error("restoring the last sweep or study:", err));
  document.documentElement.dataset.ready = "true";
  performance.mark("pidlab:ready");
  loadPlotly();
}

main();

// For debugging in the console and for browser tests (no behaviour depends on it).
window.pidlab = { store, livePlots, drawTimes, trajDrawTimes, streamOpen, sweepState };
