/**
 * The Lab's current session: start (one POST), watch it learn over one paced WebSocket (steps,
 * episodes, the diverging episode, the end with the comparison), pause, change pace, skip,
 * replay an episode, stop, reopen. The state is the LabSession object (../session.js); this
 * view only renders it, and never reads the page back as state.
 */

import { api, ApiError, openPacedStream } from "../api.js";
import { $, h, replace, fmt, coalesce } from "../dom.js";
import { clearErrors, showApiErrors, showLocalErrors } from "../fields.js";
import { stream, purge, costFigure, channelsFigure, gainsFigure, downloadPng, PID_COLOR, BASE_COLOR } from "../plots.js";
import { plantKey } from "../defaults.js";
import { store } from "../store.js";
import { SessionStatus, TERMINAL, queueWords } from "../status.js";
import { costSummary, gainsSummary, channelsSummary } from "../summaries.js";
import { matrixTable } from "../matrix.js";
import { LabSession, Phase, DEFAULT_PACE } from "../session.js";
import { readSessionBody } from "./learning.js";
import { normaliseTrace } from "./trajectory.js";
import { comparisonTable, gainsBlock, baselineName } from "./results.js";

/** localStorage key of the session shown in the Lab, so a reload shows it again. */
const LAST_SESSION = "pidlab.lastSession";
const DIVERGED_COLOR = "#c0392b";
const PREVIOUS_COLOR = "#9aa3af";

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

/**
 * The session shown in the Lab, with what belongs to its view: its socket(s), timers and
 * what needs redrawing. Replaced (and its sockets closed) when another is shown.
 */
let cur = null;

function blank(plant) {
  const session = new LabSession({ plant });
  const v = {
    session,
    plant,
    spec: store.get("plantSpec"),
    stream: null,
    replayStream: null,
    reconnects: 0,
    dirty: { cost: true, traj: true },
    refit: new Set(),
  };
  listen(v);
  return v;
}

/** Trajectories redraw at most ten times a second, the cost and gains four times. */
const redrawTraj = coalesce((frame) => draw("traj", frame), 100);
const redrawCost = coalesce((frame) => draw("cost", frame), 250);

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
  const pace = $("[data-pace]");
  pace.value = DEFAULT_PACE;
  pace.addEventListener("change", () => {
    if (cur) {
      cur.session.pace = pace.value;
      if (cur.stream) cur.stream.send({ pace: pace.value });
    }
  });
  $("[data-pause]").addEventListener("click", () => {
    if (!cur || !cur.stream) return;
    cur.session.paused = !cur.session.paused;
    cur.stream.send({ pause: cur.session.paused });
    renderWatch(cur);
  });
  $("[data-skip]").addEventListener("click", () => {
    if (!cur || !cur.stream) return;
    cur.session.paused = false;
    cur.stream.send({ skip: true });
    renderWatch(cur);
  });
  const slider = $("[data-replay-episode]");
  slider.addEventListener("input", () => {
    $("[data-replay-label]").textContent = slider.value;
  });
  $("[data-replay-play]").addEventListener("click", () => cur && replay(cur, Number(slider.value)));
}
let finishedHook = () => {};

/** "Episode cost — <plant name>, session 1a2b3c4d, converged" */
function pngTitle(key) {
  const s = cur && cur.session;
  const plant = cur && cur.plant ? cur.plant.name || cur.plant.id : "";
  const id = s && s.id ? `session ${s.id.slice(0, 8)}` : "";
  return [PNG_TITLES[key], [plant, id, s ? s.status : ""].filter(Boolean).join(", ")].filter(Boolean).join(" — ");
}

function closeSockets(v) {
  if (v.stream) v.stream.close();
  if (v.replayStream) v.replayStream.close();
  v.stream = null;
  v.replayStream = null;
}

/** Drop the current session from the Lab: close its sockets, purge its plots (unless `keepPlots`). */
export function reset(plant = store.get("plant"), { keepPlots = false } = {}) {
  if (cur) closeSockets(cur);
  // A new session of the same plant keeps the plots' figures: its first draws then only move
  // data (a figure drawn afresh is a long task: about 50 ms for the gains plot).
  if (!keepPlots) for (const el of Object.values(plotEls())) purge(el);
  cur = blank(plant);
  store.set("session", null);
  store.set("running", false);
  renderStatus(cur);
  replace($("[data-comparison]"));
  replace($("[data-final-gains]"));
  replace($("[data-jhat-used]"));
  for (const el of document.querySelectorAll("[data-summary]")) el.textContent = "";
  $("[data-exports]").hidden = true;
  $("[data-results-note]").textContent = "The comparison appears when a session ends. Lower is better for every metric.";
  $("[data-diverged-note]").textContent = "";
  if (plant) {
    cur.dirty = { cost: true, traj: true };
    redrawCost();
    redrawTraj();
  }
}

function setText(sel, text) {
  $(sel).textContent = text;
}

const short = (id) => (id && id.length > 12 ? `${id.slice(0, 8)}…` : id || "—");

/** The one render of the session's status strip and of the buttons that depend on it. */
function renderStatus(v) {
  const s = v.session;
  const word = s.status || "";
  const el = $("[data-status]");
  el.textContent = word;
  el.dataset.word = word;
  $("[data-status-empty]").hidden = Boolean(word);
  $("[data-queue]").textContent = word === SessionStatus.QUEUED ? queueWords({ status: word, queue_position: s.queuePosition }) : "";
  setText("[data-reason]", s.reason || "—");
  setText("[data-session-id]", short(s.id));
  $("[data-session-id]").title = s.id || "";
  const n = s.episodes.length;
  setText("[data-episode-count]", n ? `${n}${s.maxEpisodes ? ` / ${s.maxEpisodes}` : ""}` : "—");
  const best = s.best;
  setText("[data-best-cost]", best ? `${fmt(best.cost)} (ep. ${best.index})` : "—");
  const live = s.phase === Phase.STREAMING || s.phase === Phase.DROPPED;
  const computing = live && !TERMINAL.has(s.status);
  $("[data-stop]").disabled = !computing || v.notMine === true;
  store.set("running", s.phase === Phase.STARTING || computing);
  renderWatch(v);
}

/** Pace, pause, skip and the replay slider. */
function renderWatch(v) {
  const s = v.session;
  const streaming = Boolean(v.stream && v.stream.open) && s.phase === Phase.STREAMING;
  const pause = $("[data-pause]");
  pause.disabled = !streaming;
  pause.textContent = s.paused ? "Resume" : "Pause";
  pause.setAttribute("aria-pressed", String(Boolean(s.paused)));
  $("[data-skip]").disabled = !streaming;
  const n = s.episodes.length + (s.diverged ? 1 : 0);
  const box = $("[data-replay]");
  box.hidden = !(s.ended && n > 0);
  const slider = $("[data-replay-episode]");
  if (s.ended && n > 0) {
    slider.max = String(n);
    if (Number(slider.value) > n || v.sliderFresh !== s.id) {
      slider.value = String(s.result && s.result.best_episode ? s.result.best_episode : n);
      v.sliderFresh = s.id;
    }
    $("[data-replay-label]").textContent = slider.value;
    $("[data-replay-play]").disabled = Boolean(v.replayStream && v.replayStream.open);
  }
  let note = "";
  if (s.paused) note = "paused";
  else if (s.replaying) note = `replaying episode ${s.replaying.index}`;
  else if (s.phase === Phase.STREAMING && TERMINAL.has(s.status) === false && s.current) note = `episode ${s.current.episode}`;
  setText("[data-watch-note]", note);
}

/** Session events → what to render. */
function listen(v) {
  const s = v.session;
  const isCur = () => cur === v;
  s.addEventListener("status", () => isCur() && renderStatus(v));
  s.addEventListener("phase", () => isCur() && renderStatus(v));
  // the place in line comes over the stream (queue frames): no request while it waits
  s.addEventListener("queue", () => isCur() && renderStatus(v));
  s.addEventListener("start", () => {
    if (!isCur()) return;
    showJacobianUsed(v);
    v.dirty.traj = true;
    redrawTraj();
  });
  s.addEventListener("step", (ev) => {
    if (!isCur()) return;
    v.dirty.traj = true;
    redrawTraj();
    if (ev.detail && ev.detail.gains) {
      // the gains plot follows the learning sample by sample (at the cost and gains' pace)
      v.dirty.cost = true;
      redrawCost();
    }
  });
  s.addEventListener("episode", () => {
    if (!isCur()) return;
    v.dirty.cost = true;
    v.dirty.traj = true;
    renderStatus(v);
    redrawCost();
    redrawTraj();
  });
  s.addEventListener("diverged", () => {
    if (!isCur()) return;
    const d = s.diverged;
    setText("[data-diverged-note]", `Episode ${d.index} diverged: ${d.reason}. It is drawn in red up to where the guard stopped it.`);
    v.dirty.cost = true;
    v.dirty.traj = true;
    redrawCost();
    redrawTraj();
  });
  s.addEventListener("end", () => isCur() && finish(v));
  s.addEventListener("replay", (ev) => {
    if (!isCur()) return;
    v.dirty.traj = true;
    if (ev.detail.type === "end") renderWatch(v);
    redrawTraj();
  });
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

/** Read the setup, POST the session (the only request), then watch its one stream. */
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
  reset(store.get("plant"), { keepPlots: true });
  const v = cur;
  const s = v.session;
  s.maxEpisodes = body.max_episodes ?? null;
  s.pace = $("[data-pace]").value || DEFAULT_PACE;
  const btn = $("[data-start]");
  btn.disabled = true;
  s.posting();
  let created;
  try {
    created = await api.createSession(body);
  } catch (err) {
    btn.disabled = false;
    if (v !== cur) return;
    s.rejected(String(err.message || err));
    rememberSession(null);
    v.dirty = { cost: true, traj: true }; // no axes for a session that never started
    redrawCost();
    redrawTraj();
    if (err instanceof ApiError) {
      const rest = showApiErrors(err.fieldErrors, sessionScopes());
      if (rest.length || !err.fieldErrors.length) showStartError(rest.length ? rest.join(" ") : err.message);
    } else {
      showStartError(String(err.message || err));
    }
    renderStatus(v);
    return;
  }
  if (v !== cur) return;
  s.created(created);
  rememberSession(s.id);
  connect(v, s.pace);
  // Start is disabled while the session runs: keep the keyboard focus on the page (on Stop).
  $("[data-stop]").focus();
  $(".status-panel").scrollIntoView({ behavior: "smooth", block: "start" });
}

/** The Ĵ the session learns with, with where it came from (the server's probe when none was typed). */
function showJacobianUsed(v) {
  const s = v.session;
  const host = $("[data-jhat-used]");
  const plant = v.plant;
  if (!plant || !Array.isArray(s.jacobian)) {
    replace(host);
    return;
  }
  const probed = (s.request && s.request.jacobian === "probe") || Boolean(s.probe);
  const err = s.probe && s.probe.relative_error;
  const how = probed
    ? `probed by the server for this session${typeof err === "number" ? ` (relative error ${fmt(100 * err, 3)} %)` : ""}`
    : "as entered in step 3 (typed, pasted or from “Probe Jacobian”)";
  replace(
    host,
    h("div", { class: "jhat-used-block" },
      h("h3", {}, "Ĵ used"),
      matrixTable(s.jacobian, { rows: plant.outputs, cols: plant.inputs, className: "jhat-table" }),
      h("p", { class: "hint", dataset: { jhatUsedSource: "" } }, `Ĵ ${how}.`)),
  );
}

/** The session's one stream. A drop (1013: too slow; or a lost connection) reconnects. */
function connect(v, pace) {
  const s = v.session;
  v.stream = openPacedStream(s.id, {
    pace,
    onFrame: (f) => {
      if (v === cur) s.handle(f);
    },
    onClose: ({ ended, code }) => {
      if (v !== cur) return;
      v.stream = null;
      renderWatch(v);
      if (ended || s.ended) return;
      s.dropped();
      if (code !== 4404 && code !== 4401 && code !== 4403 && (v.reconnects += 1) <= 5) {
        setTimeout(() => {
          if (v !== cur) return;
          s.reconnecting();
          v.dirty = { cost: true, traj: true };
          connect(v, code === 1013 ? "instant" : s.pace);
        }, 300 * v.reconnects);
        return;
      }
      errorLine().textContent = `The connection to the session was lost (code ${code}); open it again from the history.`;
      renderStatus(v);
    },
  });
  renderWatch(v);
}

/** Play one episode of an ended session again, from the server's store: nothing is recomputed. */
function replay(v, index) {
  const s = v.session;
  if (!s.ended || !s.id) return;
  if (v.replayStream) v.replayStream.close();
  s.startReplay(index);
  const pace = $("[data-pace]").value;
  v.replayStream = openPacedStream(s.id, {
    pace: pace === "lab" || pace === "instant" ? "5x" : pace,
    episode: index,
    onFrame: (f) => v === cur && s.handle(f),
    onClose: () => {
      if (v !== cur) return;
      if (s.replaying) s.handle({ type: "end" });
      v.replayStream = null;
      renderWatch(v);
    },
  });
  renderWatch(v);
}

function finish(v) {
  const s = v.session;
  if (v.stream) v.stream.close();
  v.stream = null;
  const doc = s.document();
  // whose it is, from the document it was opened with: a classmate's stays theirs on screen
  for (const key of ["mine", "owner", "name"]) {
    if (v.opened && v.opened[key] !== undefined && doc[key] === undefined) doc[key] = v.opened[key];
  }
  store.set("session", doc);
  renderStatus(v);
  renderResults(v, doc);
  showJacobianUsed(v);
  const stop = $("[data-stop]");
  const hadFocus = document.activeElement === stop || document.activeElement === document.body;
  // Stop is disabled now: focus goes back to Start, not to the top of the page.
  if (hadFocus) $("[data-start]").focus();
  if (doc.gains) {
    store.set("lastGains", { key: plantKey(v.spec), gains: doc.gains, label: `${doc.status}, ${s.episodes.length} episodes` });
  }
  v.dirty = { cost: true, traj: true };
  v.refit = new Set(["cost", "gains", "outputs", "inputs"]);
  redrawCost();
  redrawTraj();
  finishedHook(doc);
}

function renderResults(v, doc) {
  const plant = v.plant;
  const exports = $("[data-exports]");
  exports.hidden = !TERMINAL.has(doc.status);
  $('[data-export="json"]').href = api.exportUrl(doc.id, "json");
  $('[data-export="csv"]').href = api.exportUrl(doc.id, "csv");
  $('[data-export="trajectory"]').href = api.exportUrl(doc.id, "csv", "trajectory");
  const note = $("[data-results-note]");
  if (doc.comparison) {
    const req = doc.request || {};
    replace($("[data-comparison]"), comparisonTable(doc.comparison, plant, ["Learned PID", baselineName(req.baseline)], doc.gradient));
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
  const v = cur;
  if (!v || !v.session.id) return;
  $("[data-stop]").disabled = true;
  try {
    await api.stopSession(v.session.id);
    // Stopped means "show me where it is": the rest of the stream at once, then the end.
    if (v === cur && v.stream) {
      v.session.paused = false;
      v.stream.send({ skip: true });
    }
  } catch (err) {
    errorLine().textContent = err.message;
    if (v === cur) renderStatus(v);
  }
}

/**
 * Show a saved session (its plant already loaded) in the Lab: its stream again, at once for an
 * ended session (start: baseline; end: comparison and the best gains' run), at the chosen pace
 * for a running one. Nothing is recomputed.
 */
export function openDocument(doc) {
  reset();
  const v = cur;
  const s = v.session;
  v.notMine = doc.mine === false;
  v.opened = doc;
  rememberSession(doc.id);
  s.open(doc);
  renderStatus(v);
  connect(v, TERMINAL.has(doc.status) ? "instant" : $("[data-pace]").value || DEFAULT_PACE);
}

/* ------------------------------------------------------------------ drawing */

/**
 * Redraw times (ms, last 500) of the cost and gains plots, and of the outputs and inputs: lets
 * tests check that plots update in batches (at most 4 and 10 times a second), not per frame.
 */
export const drawTimes = [];
export const trajDrawTimes = [];

const trace = (tr) => normaliseTrace(tr) || { t: [], y: [], u: [] };

/** The series of the outputs and inputs plots for what the session is showing now. */
function trajectorySeries(v) {
  const s = v.session;
  const list = [];
  const add = (name, tr, opts) => {
    const n = trace(tr);
    if (n.t.length) list.push({ name, ...n, ...opts });
  };
  const comparison = s.result && s.result.comparison;
  if (s.replaying) {
    add(`replay: episode ${s.replaying.index}`, s.replaying, { color: PID_COLOR });
  } else if (s.ended && comparison && comparison.pid && comparison.pid.trajectory) {
    const at = s.result.best_episode ? `, episode ${s.result.best_episode}` : "";
    add(`PID best gains, fixed${at}`, comparison.pid.trajectory, { color: PID_COLOR });
  } else if (s.current) {
    if (s.previous) add(`episode ${s.previous.index}`, s.previous, { color: PREVIOUS_COLOR, width: 1 });
    add(`episode ${s.current.episode}`, s.current, { color: PID_COLOR });
  } else if (s.previous) {
    // Between two episodes the last one is drawn as it was while it ran, beside the one before
    // it: the figure keeps its traces, so the next step only moves their data (no full redraw).
    if (s.older && !s.ended) add(`episode ${s.older.index}`, s.older, { color: PREVIOUS_COLOR, width: 1 });
    add(`episode ${s.previous.index}`, s.previous, { color: PID_COLOR });
  }
  if (s.diverged && !s.replaying) {
    add(`episode ${s.diverged.index} (diverged)`, s.diverged, { color: DIVERGED_COLOR, width: 1.4 });
  }
  const base = s.baseline || (comparison && comparison.baseline && comparison.baseline.trajectory);
  if (base) {
    const name = baselineName(s.request && s.request.baseline);
    add(base.blew_up ? `${name} (diverged)` : name, base, { color: BASE_COLOR, dash: "dash" });
  }
  return list;
}

/**
 * Plot jobs waiting for an animation frame, by plot: one plot is drawn per frame, so no two
 * plots' work lands in one task (a newer job for a plot replaces the one still waiting).
 */
const plotJobs = new Map();
let plotFrame = 0;
let jobFrameTime = null;

function runPlotJob(frameTime) {
  plotFrame = 0;
  const first = plotJobs.entries().next();
  if (first.done) return;
  const [key, job] = first.value;
  plotJobs.delete(key);
  jobFrameTime = frameTime;
  job();
  if (plotJobs.size && !plotFrame) plotFrame = requestAnimationFrame(runPlotJob);
}

/** Queue `jobs` ([plot key, job]); the first runs now if no plot was drawn in this frame yet. */
function queuePlots(jobs, frameTime) {
  for (const [key, job] of jobs) {
    plotJobs.delete(key);
    plotJobs.set(key, job);
  }
  if (!plotJobs.size) return;
  if (!plotFrame && frameTime !== undefined && frameTime !== jobFrameTime) runPlotJob(frameTime);
  else if (!plotFrame) plotFrame = requestAnimationFrame(runPlotJob);
}

function draw(what, frameTime) {
  const v = cur;
  if (!v || !v.plant) return;
  if (what === "cost" ? !v.dirty.cost : !v.dirty.traj) return;
  const times = what === "cost" ? drawTimes : trajDrawTimes;
  times.push(performance.now());
  if (times.length > 500) times.shift();
  const els = plotEls();
  const plant = v.plant;
  const s = v.session;
  const jobs = [];
  if (what === "cost") {
    v.dirty.cost = false;
    const eps = s.episodes.slice();
    const series = [{ name: "PID", x: eps.map((e) => e.index), y: eps.map((e) => e.cost), color: PID_COLOR }];
    if (s.diverged) {
      const top = eps.length ? Math.max(...eps.map((e) => e.cost)) : 1;
      const y = Number.isFinite(s.diverged.cost) && s.diverged.cost > 0 ? s.diverged.cost : top * 10;
      series.push({
        name: `diverged (episode ${s.diverged.index})`, x: [s.diverged.index], y: [y], color: DIVERGED_COLOR,
        mode: "markers", symbol: "x", markerSize: 11, hovertext: s.diverged.reason,
      });
    }
    // While learning, the episode axes span the session's last possible episode (they need not
    // move), and are drawn before the first episode; a session not (yet) accepted shows no axes.
    const learning = [Phase.STARTING, Phase.STREAMING, Phase.DROPPED].includes(s.phase);
    const xMax = learning ? s.maxEpisodes : null;
    jobs.push(["cost", (fresh) => stream(els.cost, costFigure(series, { xMax }), { fresh })]);
    const points = s.gainPoints.slice();
    jobs.push(["gains", (fresh) => stream(els.gains, gainsFigure(eps, plant.inputs, plant.outputs, { xMax, points }), { fresh })]);
    setText('[data-summary="cost"]', costSummary(eps) + (s.diverged ? ` Episode ${s.diverged.index} diverged (marked ✕): ${s.diverged.reason}.` : ""));
    setText('[data-summary="gains"]', gainsSummary(eps, plant.inputs, plant.outputs));
  } else {
    v.dirty.traj = false;
    const list = trajectorySeries(v);
    const ys = list.map((x) => ({ name: x.name, t: x.t, rows: x.y, color: x.color, dash: x.dash, width: x.width }));
    const us = list.map((x) => ({ name: x.name, t: x.t, rows: x.u, color: x.color, dash: x.dash, width: x.width, shape: "hv" }));
    const shapes = [];
    if (s.diverged && s.diverged.t && s.diverged.t.length && !s.replaying) {
      const tc = s.diverged.t[s.diverged.t.length - 1];
      shapes.push({ type: "line", xref: "x", yref: "paper", x0: tc, x1: tc, y0: 0, y1: 1, line: { color: DIVERGED_COLOR, width: 1, dash: "dot" } });
    }
    const firstStep = s.current && !v.stepDrawn;
    jobs.push(["outputs", (fresh) => {
      stream(els.outputs, channelsFigure(plant.outputs, ys, { empty: "Outputs of the current episode appear here", shapes }), { fresh });
      // For the browser benchmark: when the first step of this session was on screen.
      if (firstStep) {
        v.stepDrawn = true;
        performance.mark("pidlab:first-step");
      }
    }]);
    jobs.push(["inputs", (fresh) => stream(els.inputs, channelsFigure(plant.inputs, us, { empty: "Inputs of the current episode appear here", shapes }), { fresh })]);
    setText('[data-summary="outputs"]', channelsSummary(plant.outputs, ys));
    setText('[data-summary="inputs"]', channelsSummary(plant.inputs, us));
    renderWatch(v);
  }
  // One plot per animation frame: no single long task, the page stays responsive while streaming.
  // Once the session has ended, each plot's axes fit its data again (once: a replay keeps them).
  queuePlots(jobs.map(([key, job]) => [key, () => v === cur && job(v.refit.delete(key))]), frameTime);
}

/** For tests: is a stream open right now? */
export const streamOpen = () => Boolean(cur && ((cur.stream && cur.stream.open) || (cur.replayStream && cur.replayStream.open)));
