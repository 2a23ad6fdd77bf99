/** The Lab's current session: start, stream episodes (batched redraws), stop, finish, reopen. */

import { api, ApiError, openStream } from "../api.js";
import { $, h, replace, fmt, coalesce } from "../dom.js";
import { clearErrors, showApiErrors, showLocalErrors } from "../fields.js";
import { show, purge, costFigure, channelsFigure, gainsFigure, downloadPng, PID_COLOR, BASE_COLOR } from "../plots.js";
import { plantKey } from "../defaults.js";
import { store } from "../store.js";
import { SessionStatus, TERMINAL, queueWords } from "../status.js";
import { costSummary, gainsSummary, channelsSummary } from "../summaries.js";
import { matrixTable } from "../matrix.js";
import { readSessionBody } from "./learning.js";
import { normaliseTrace } from "./trajectory.js";
import { comparisonTable, gainsBlock, baselineName } from "./results.js";

/** localStorage key of the session shown in the Lab, so a reload shows it again. */
const LAST_SESSION = "pidlab.lastSession";

export function rememberSession(id) {
  try {
    if (id) localStorage.setItem(LAST_SESSION, id);
    else localStorage.removeItem(LAST_SESSION);
  } catch {
    /* storage blocked: a reload starts empty */
  }
}

export function rememberedSession() {
  try {
    return localStorage.getItem(LAST_SESSION);
  } catch {
    return null;
  }
}

const PNG_TITLES = {
  cost: "Episode cost",
  gains: "Gains K_P, K_I, K_D per episode",
  outputs: "Outputs",
  inputs: "Inputs",
};
const plotEls = () => ({
  cost: $('[data-plot="cost"]'),
  gains: $('[data-plot="gains"]'),
  outputs: $('[data-plot="outputs"]'),
  inputs: $('[data-plot="inputs"]'),
});

/** The session shown in the Lab; replaced (and its socket closed) when another is shown. */
let cur = null;

function blank(plant) {
  return {
    id: null,
    plant,
    spec: store.get("plantSpec"),
    episodes: [],
    traj: null, // {label, t, y, u}
    baseline: null, // {label, t, y, u}
    maxEpisodes: null,
    doc: null,
    stream: null,
    poll: null,
    dirty: { cost: true, traj: true },
  };
}

const redraw = coalesce(draw, 250);

export function initSession({ onFinished } = {}) {
  const els = plotEls();
  for (const key of Object.keys(els)) {
    $(`[data-png="${key}"]`).addEventListener("click", () => downloadPng(els[key], `pidlab-${key}`, pngTitle(key)));
  }
  store.on("plant", (plant) => {
    // A new plant: the Lab shows no session until one starts or is reopened.
    if (cur && cur.plant === plant) return;
    reset(plant);
  });
  finishedHook = onFinished || (() => {});
}
let finishedHook = () => {};

/** "Episode cost — <plant name>, session 1a2b3c4d, converged" */
function pngTitle(key) {
  const plant = cur && cur.plant ? cur.plant.name || cur.plant.id : "";
  const id = cur && cur.id ? `session ${cur.id.slice(0, 8)}` : "";
  const status = $("[data-status]").textContent;
  return [PNG_TITLES[key], [plant, id, status].filter(Boolean).join(", ")].filter(Boolean).join(" — ");
}

/** Drop the current session from the Lab: close its socket, stop polling, purge its plots. */
export function reset(plant = store.get("plant")) {
  if (cur) {
    if (cur.stream) cur.stream.close();
    clearInterval(cur.poll);
    clearInterval(cur.queuePoll);
  }
  for (const el of Object.values(plotEls())) purge(el);
  cur = blank(plant);
  store.set("session", null);
  store.set("running", false);
  setStatus("");
  setText("[data-episode-count]", "—");
  setText("[data-best-cost]", "—");
  setText("[data-reason]", "—");
  setText("[data-session-id]", "—");
  replace($("[data-comparison]"));
  replace($("[data-final-gains]"));
  replace($("[data-jhat-used]"));
  for (const el of document.querySelectorAll("[data-summary]")) el.textContent = "";
  $("[data-exports]").hidden = true;
  $("[data-results-note]").textContent = "The comparison appears when a session ends. Lower is better for every metric.";
  if (plant) {
    cur.dirty = { cost: true, traj: true };
    redraw();
  }
}

function setText(sel, text) {
  $(sel).textContent = text;
}

/** The status element shows exactly the API's status word; a queued session its place in line. */
function setStatus(word, doc = null) {
  const el = $("[data-status]");
  el.textContent = word || "";
  el.dataset.word = word || "";
  $("[data-status-empty]").hidden = Boolean(word);
  $("[data-queue]").textContent = word === SessionStatus.QUEUED ? queueWords(doc) : "";
}

const sessionScopes = () => [
  $('[data-scope="plant"]'), $('[data-scope="scenario"]'), $('[data-scope="jacobian"]'), $('[data-scope="session"]'),
];
const errorLine = () => $('[data-action-error="session"]');

/** Say what went wrong where the student is looking: scroll the message into view and focus it. */
function showStartError(text) {
  const el = errorLine();
  el.textContent = text;
  el.tabIndex = -1;
  el.scrollIntoView({ block: "nearest" });
  el.focus({ preventScroll: true });
}

/** Read the setup, POST the session, then stream it. */
export async function startLearning() {
  clearErrors(...sessionScopes());
  errorLine().textContent = "";
  const errors = [];
  const body = readSessionBody(errors);
  if (errors.length) {
    // A rejected Start leaves no earlier result on screen as if it were this one's.
    reset();
    rememberSession(null);
    showLocalErrors(errors);
    return;
  }
  const btn = $("[data-start]");
  btn.disabled = true;
  let created;
  try {
    created = await api.createSession(body);
  } catch (err) {
    btn.disabled = false;
    reset();
    rememberSession(null);
    if (err instanceof ApiError) {
      const rest = showApiErrors(err.fieldErrors, sessionScopes());
      if (rest.length || !err.fieldErrors.length) showStartError(rest.length ? rest.join(" ") : err.message);
    } else {
      showStartError(String(err.message || err));
    }
    return;
  }
  reset();
  const s = cur;
  s.id = created.id;
  rememberSession(s.id);
  s.maxEpisodes = body.max_episodes ?? null;
  setText("[data-session-id]", short(s.id));
  $("[data-session-id]").title = s.id;
  setStatus(created.status || SessionStatus.QUEUED, created);
  store.set("running", true);
  const stop = $("[data-stop]");
  stop.disabled = false;
  // Start is disabled while the session runs: keep the keyboard focus on the page (on Stop).
  stop.focus();
  connect(s);
  // The full request (every default filled in) tells us the exact scenario and baseline.
  try {
    const doc = await api.session(s.id);
    if (s !== cur) return;
    s.doc = s.doc || doc;
    s.maxEpisodes = (doc.request && doc.request.max_episodes) ?? s.maxEpisodes;
    if (!TERMINAL.has(doc.status) && $("[data-status]").textContent === SessionStatus.QUEUED) setStatus(doc.status, doc);
    showJacobianUsed(doc);
    watchQueue(s);
    runBaseline(s, doc.request || body);
  } catch {
    runBaseline(s, body);
  }
  $(".status-panel").scrollIntoView({ behavior: "smooth", block: "start" });
}

/** While the session waits for a worker, ask for its place in line every second. */
function watchQueue(s) {
  clearInterval(s.queuePoll);
  if ($("[data-status]").textContent !== SessionStatus.QUEUED) return;
  s.queuePoll = setInterval(async () => {
    if (s !== cur || $("[data-status]").textContent !== SessionStatus.QUEUED) {
      clearInterval(s.queuePoll);
      return;
    }
    try {
      const doc = await api.session(s.id);
      if (s === cur && $("[data-status]").textContent === SessionStatus.QUEUED && !TERMINAL.has(doc.status)) {
        setStatus(doc.status, doc);
      }
    } catch {
      /* the stream still tells us when it starts */
    }
  }, 1000);
}

/** The Ĵ the session learns with, with where it came from (the server's probe when none was typed). */
function showJacobianUsed(doc) {
  const host = $("[data-jhat-used]");
  const plant = cur && cur.plant;
  if (!plant || !Array.isArray(doc.jacobian)) {
    replace(host);
    return;
  }
  const probed = (doc.request && doc.request.jacobian === "probe") || Boolean(doc.probe);
  const err = doc.probe && doc.probe.relative_error;
  const how = probed
    ? `probed by the server for this session${typeof err === "number" ? ` (relative error ${fmt(100 * err, 3)} %)` : ""}`
    : "as entered in step 3 (typed, pasted or from “Probe Jacobian”)";
  replace(
    host,
    h("div", { class: "jhat-used-block" },
      h("h3", {}, "Ĵ used"),
      matrixTable(doc.jacobian, { rows: plant.outputs, cols: plant.inputs, className: "jhat-table" }),
      h("p", { class: "hint", dataset: { jhatUsedSource: "" } }, `Ĵ ${how}.`)),
  );
}

const short = (id) => (id && id.length > 12 ? `${id.slice(0, 8)}…` : id || "—");

function connect(s) {
  s.stream = openStream(s.id, {
    onFrame: (f) => {
      if (s !== cur) return;
      if ($("[data-status]").textContent === SessionStatus.QUEUED) setStatus(SessionStatus.RUNNING);
      addEpisode(s, { index: f.index, cost: f.cost, gains: f.gains });
      const tr = normaliseTrace(f);
      if (tr) {
        s.traj = { label: `PID, episode ${f.index}`, ...tr };
        s.dirty.traj = true;
      }
      redraw();
    },
    onEnd: (f) => {
      if (s !== cur) return;
      setStatus(f.status);
      if (f.reason) setText("[data-reason]", f.reason);
      finish(s);
    },
    onClose: ({ ended, code }) => {
      if (s !== cur || ended) return;
      if (code === 1013 && (s.reconnects = (s.reconnects || 0) + 1) <= 5) {
        // The server dropped us for reading too slowly; reconnecting replays the episodes so far.
        setTimeout(() => s === cur && connect(s), 200);
        return;
      }
      // The socket dropped before the end frame: fall back to polling the document.
      s.poll = setInterval(async () => {
        try {
          const doc = await api.session(s.id);
          if (s !== cur) return;
          if (TERMINAL.has(doc.status)) {
            clearInterval(s.poll);
            finish(s, doc);
          }
        } catch {
          /* keep trying */
        }
      }, 1000);
    },
  });
}

function addEpisode(s, e) {
  const eps = s.episodes;
  if (eps.length && e.index <= eps[eps.length - 1].index) {
    const k = eps.findIndex((x) => x.index === e.index);
    if (k >= 0) eps[k] = e;
    else {
      eps.push(e);
      eps.sort((a, b) => a.index - b.index);
    }
  } else eps.push(e);
  s.dirty.cost = true;
}

async function runBaseline(s, req) {
  const body = { plant: req.plant || s.spec, scenario: req.scenario };
  if (req.baseline) body.controller = req.baseline;
  try {
    const sim = await api.simulate(body);
    if (s !== cur) return;
    const tr = normaliseTrace(sim);
    const name = baselineName(sim.controller || req.baseline);
    s.baseline = { label: sim.status === "diverged" ? `${name} (diverged)` : name, ...tr };
    s.baselineName = name;
    s.dirty.traj = true;
    redraw();
  } catch {
    /* the baseline overlay is a help, not a requirement */
  }
}

async function runBest(s, doc) {
  if (!doc.gains) return;
  const req = doc.request || {};
  const body = { plant: req.plant || doc.plant || s.spec, controller: { type: "pid", ...doc.gains } };
  if (req.scenario) body.scenario = req.scenario;
  try {
    const sim = await api.simulate(body);
    if (s !== cur) return;
    const tr = normaliseTrace(sim);
    const at = doc.best_episode !== undefined && doc.best_episode !== null ? `, episode ${doc.best_episode}` : "";
    s.traj = { label: `PID best${at}${sim.status === "diverged" ? " (diverged)" : ""}`, ...tr };
    s.dirty.traj = true;
    redraw();
  } catch {
    /* keep the last streamed episode */
  }
}

async function finish(s, doc = null) {
  if (s.finishing) return;
  s.finishing = true;
  if (s.stream) s.stream.close();
  try {
    if (!doc) {
      doc = await api.session(s.id);
      // The store may lag the end frame by a moment; ask again once.
      if (!TERMINAL.has(doc.status)) {
        await new Promise((r) => setTimeout(r, 300));
        doc = await api.session(s.id);
      }
    }
  } catch (err) {
    errorLine().textContent = `The session ended but its result could not be read: ${err.message}`;
    store.set("running", false);
    $("[data-stop]").disabled = true;
    return;
  }
  if (s !== cur) return;
  s.doc = doc;
  if (Array.isArray(doc.episodes) && doc.episodes.length) {
    s.episodes = doc.episodes.map((e) => ({ index: e.index, cost: e.cost, gains: e.gains }));
    s.dirty.cost = true;
  }
  showDocument(s, doc);
  store.set("running", false);
  const stop = $("[data-stop]");
  const hadFocus = document.activeElement === stop || document.activeElement === document.body;
  stop.disabled = true;
  // Stop is disabled now: focus goes back to Start, not to the top of the page.
  if (hadFocus) $("[data-start]").focus();
  if (doc.gains) {
    store.set("lastGains", { key: plantKey(s.spec), gains: doc.gains, label: `${doc.status}, ${s.episodes.length} episodes` });
  }
  runBest(s, doc);
  redraw();
  finishedHook(doc);
}

function showDocument(s, doc) {
  setStatus(doc.status, doc);
  setText("[data-reason]", doc.reason || "—");
  store.set("session", doc);
  renderResults(s, doc);
  showJacobianUsed(doc);
}

function renderResults(s, doc) {
  const plant = s.plant;
  const exports = $("[data-exports]");
  exports.hidden = !TERMINAL.has(doc.status);
  $('[data-export="json"]').href = api.exportUrl(doc.id, "json");
  $('[data-export="csv"]').href = api.exportUrl(doc.id, "csv");
  $('[data-export="trajectory"]').href = api.exportUrl(doc.id, "csv", "trajectory");
  const note = $("[data-results-note]");
  if (doc.comparison) {
    const req = doc.request || {};
    replace($("[data-comparison]"), comparisonTable(doc.comparison, plant, ["Learned PID", baselineName(req.baseline)]));
    note.textContent = "The PID's gains against the baseline on the same scenario, each held fixed. Lower is better for every metric.";
  } else {
    replace($("[data-comparison]"), h("p", { class: "muted" }, TERMINAL.has(doc.status) ? "No comparison for this session (no episode completed)." : ""));
  }
  if (doc.gains) {
    const at = doc.best_episode !== undefined && doc.best_episode !== null ? ` (best: episode ${doc.best_episode})` : "";
    replace($("[data-final-gains]"), gainsBlock(doc.gains, plant, `Final gains${at}`));
  }
}

/** Ask the server to stop the current session; the stream then ends with "stopped". */
export async function stopLearning() {
  const s = cur;
  if (!s || !s.id) return;
  $("[data-stop]").disabled = true;
  try {
    const doc = await api.stopSession(s.id);
    if (s !== cur) return;
    if (doc && TERMINAL.has(doc.status)) {
      setStatus(doc.status);
      if (!s.stream || !s.stream.open) finish(s, doc);
    }
  } catch (err) {
    errorLine().textContent = err.message;
    $("[data-stop]").disabled = !store.get("running");
  }
}

/** Show a saved session (already loaded plant) in the Lab; streams it if it is still running. */
export function openDocument(doc) {
  reset();
  const s = cur;
  s.id = doc.id;
  rememberSession(doc.id);
  s.doc = doc;
  s.maxEpisodes = doc.request && doc.request.max_episodes;
  s.episodes = (doc.episodes || []).map((e) => ({ index: e.index, cost: e.cost, gains: e.gains }));
  s.dirty.cost = true;
  setText("[data-session-id]", short(doc.id));
  $("[data-session-id]").title = doc.id;
  runBaseline(s, doc.request || { plant: doc.plant });
  if (TERMINAL.has(doc.status)) {
    showDocument(s, doc);
    if (doc.gains) {
      store.set("lastGains", { key: plantKey(s.spec), gains: doc.gains, label: `${doc.status}, ${s.episodes.length} episodes` });
    }
    runBest(s, doc);
  } else {
    setStatus(doc.status, doc);
    showJacobianUsed(doc);
    store.set("running", true);
    $("[data-stop]").disabled = doc.mine === false;
    connect(s);
    watchQueue(s);
  }
  redraw();
}

/* ------------------------------------------------------------------ drawing */

/** Redraw times (ms, last 500): lets tests check that plots update in batches, not per frame. */
export const drawTimes = [];

function draw() {
  const s = cur;
  if (!s || !s.plant) return;
  drawTimes.push(performance.now());
  if (drawTimes.length > 500) drawTimes.shift();
  const els = plotEls();
  const plant = s.plant;
  const jobs = [];
  if (s.dirty.cost) {
    s.dirty.cost = false;
    const eps = s.episodes;
    jobs.push(() => show(els.cost, costFigure([{ name: "PID", x: eps.map((e) => e.index), y: eps.map((e) => e.cost), color: PID_COLOR }])));
    jobs.push(() => show(els.gains, gainsFigure(eps, plant.inputs, plant.outputs)));
    setText('[data-summary="cost"]', costSummary(eps));
    setText('[data-summary="gains"]', gainsSummary(eps, plant.inputs, plant.outputs));
    const n = eps.length;
    setText("[data-episode-count]", n ? `${n}${s.maxEpisodes ? ` / ${s.maxEpisodes}` : ""}` : "—");
    if (n) {
      let best = eps[0];
      for (const e of eps) if (e.cost < best.cost) best = e;
      setText("[data-best-cost]", `${fmt(best.cost)} (ep. ${best.index})`);
    }
  }
  if (s.dirty.traj) {
    s.dirty.traj = false;
    const ys = [];
    const us = [];
    if (s.traj) {
      ys.push({ name: s.traj.label, t: s.traj.t, rows: s.traj.y, color: PID_COLOR });
      us.push({ name: s.traj.label, t: s.traj.t, rows: s.traj.u, color: PID_COLOR, shape: "hv" });
    }
    if (s.baseline) {
      ys.push({ name: s.baseline.label, t: s.baseline.t, rows: s.baseline.y, color: BASE_COLOR, dash: "dash" });
      us.push({ name: s.baseline.label, t: s.baseline.t, rows: s.baseline.u, color: BASE_COLOR, dash: "dash", shape: "hv" });
    }
    jobs.push(() => show(els.outputs, channelsFigure(plant.outputs, ys, { empty: "Outputs of the current episode appear here" })));
    jobs.push(() => show(els.inputs, channelsFigure(plant.inputs, us, { empty: "Inputs of the current episode appear here" })));
    setText('[data-summary="outputs"]', channelsSummary(plant.outputs, ys));
    setText('[data-summary="inputs"]', channelsSummary(plant.inputs, us));
  }
  // One plot per animation frame: no single long task, the page stays responsive while streaming.
  const next = () => {
    if (s !== cur) return;
    const job = jobs.shift();
    if (!job) return;
    job();
    if (jobs.length) requestAnimationFrame(next);
  };
  next();
}

/** For tests: is a stream open right now? */
export const streamOpen = () => Boolean(cur && cur.stream && cur.stream.open);
