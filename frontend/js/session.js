/**
 * The session on the Lab's page, as one object: its id, status, episodes and trajectories, fed
 * by the frames of its one paced stream (docs/api.md, "Paced stream"). No DOM here: the view
 * listens to its events and renders; nothing is ever read back from the page.
 *
 * Phases and their transitions (anything else throws, so a bug cannot leave the page in a
 * state no one planned for):
 *
 *   idle ──post──▶ starting ──created──▶ streaming ──end──▶ ended
 *                     │                     │
 *                  rejected              dropped (socket gone before the end) ──reconnect──▶ streaming
 *
 * `open(doc)` goes idle → streaming for a saved session. Events (CustomEvent, `detail` is
 * this object unless said): "phase", "status", "start", "queue" (detail: the queue frame: the
 * place in line while it waits), "step" (detail: the step frame),
 * "episode" (detail: the episode frame), "diverged", "end", "replay" (detail: the frame).
 */

import { TERMINAL } from "./status.js";

export const Phase = Object.freeze({
  IDLE: "idle",
  STARTING: "starting",
  REJECTED: "rejected",
  STREAMING: "streaming",
  DROPPED: "dropped",
  ENDED: "ended",
});

const NEXT = {
  idle: ["starting", "streaming"],
  starting: ["streaming", "rejected"],
  rejected: [],
  streaming: ["ended", "dropped"],
  dropped: ["streaming", "ended"],
  ended: [],
};

/** The pace the Lab starts with: the paper session in about 25 s (docs/api.md). */
export const DEFAULT_PACE = "lab";

/** An empty trajectory being filled step by step: {episode, t, y, u, e}. */
const emptyTrace = (episode) => ({ episode, t: [], y: [], u: [], e: [] });

export class LabSession extends EventTarget {
  constructor({ plant = null, maxEpisodes = null } = {}) {
    super();
    this.phase = Phase.IDLE;
    this.id = null;
    this.status = null;
    this.reason = null;
    this.plant = plant;
    this.request = null;
    this.jacobian = null;
    this.probe = null;
    this.gradient = null;
    this.convergence = null;
    this.maxEpisodes = maxEpisodes;
    /** while queued, the place in line (1 = next to start): from the POST, then the queue frames */
    this.queuePosition = null;
    /** [{index, cost, gains}] in index order */
    this.episodes = [];
    /**
     * The gains as they were learned, [{x, gains}] in x order: x = k − 1 + t/T for episode k's
     * samples (T its span; a few per step frame, when step frames carry gains), and x = k for
     * the gains episode k ended with.
     */
    this.gainPoints = [];
    /** samples of an episode frame (start frame's frame_points), for thinning the gains' */
    this.framePoints = 300;
    /** the episode being drawn, sample chunk by sample chunk */
    this.current = null;
    /** the last complete episode {index, t, y, u, e} */
    this.previous = null;
    /** the complete episode before that one (drawn beside it until the next episode's first step) */
    this.older = null;
    this.baseline = null;
    this.diverged = null;
    /** the end frame's results: gains, best_episode, best_cost, comparison */
    this.result = null;
    this.error = null;
    this.paused = false;
    this.pace = DEFAULT_PACE;
    this.replaying = null;
  }

  _emit(type, detail = this) {
    this.dispatchEvent(new CustomEvent(type, { detail }));
  }

  /** Move to `phase`; throws on a transition the diagram above does not have. */
  transition(phase) {
    if (phase === this.phase) return;
    if (!(NEXT[this.phase] || []).includes(phase)) {
      throw new Error(`session: no transition from ${this.phase} to ${phase}`);
    }
    this.phase = phase;
    this._emit("phase");
  }

  _setStatus(status, reason = this.reason) {
    if (status === this.status && reason === this.reason) return;
    this.status = status;
    this.reason = reason ?? null;
    this._emit("status");
  }

  get ended() {
    return this.phase === Phase.ENDED;
  }

  get best() {
    let best = null;
    for (const e of this.episodes) if (best === null || e.cost < best.cost) best = e;
    return best;
  }

  /** The POST went out. */
  posting() {
    this.transition(Phase.STARTING);
  }

  /** The POST was refused (the message is the server's or the network's). */
  rejected(message) {
    this.error = message;
    this.transition(Phase.REJECTED);
  }

  /** The POST answered `{id, status, queue_position}`: the stream comes next. */
  created({ id, status, queue_position: position = null }) {
    this.id = id;
    this.queuePosition = position;
    this.transition(Phase.STREAMING);
    this._setStatus(status || "queued", null);
  }

  /** Show a saved session (its document from the history): streamed again, never recomputed. */
  open(doc) {
    this.id = doc.id;
    this.request = doc.request || null;
    this.maxEpisodes = (doc.request && doc.request.max_episodes) ?? this.maxEpisodes;
    this.queuePosition = doc.queue_position ?? null;
    this.transition(Phase.STREAMING);
    // An ended session's status comes with its end frame, with everything else it ended with.
    if (!TERMINAL.has(doc.status)) this._setStatus(doc.status, doc.reason ?? null);
  }

  /** The socket closed before the end frame. */
  dropped() {
    if (this.phase === Phase.STREAMING) this.transition(Phase.DROPPED);
  }

  /** A new socket replays the session from its start (frames are the same). */
  reconnecting() {
    this.transition(Phase.STREAMING);
    this.episodes = [];
    this.gainPoints = [];
    this.current = null;
    this.diverged = null;
  }

  /** Apply one frame of the stream (a parsed JSON object). */
  handle(frame) {
    if (!frame || typeof frame.type !== "string") return;
    if (this.replaying) {
      this._replayFrame(frame);
      return;
    }
    if (this.phase === Phase.ENDED) return; // nothing comes after the end
    switch (frame.type) {
      case "start":
        this.id = frame.id || this.id;
        this.request = frame.request || this.request;
        this.jacobian = frame.jacobian ?? null;
        this.probe = frame.probe ?? null;
        this.gradient = frame.gradient ?? null;
        this.convergence = frame.convergence ?? null;
        this.maxEpisodes = frame.max_episodes ?? this.maxEpisodes;
        if (frame.plant && !this.plant) this.plant = frame.plant;
        this.baseline = frame.baseline || null;
        this.framePoints = frame.frame_points || this.framePoints;
        if (frame.status === "queued" || frame.status === "running") this._setStatus(frame.status, null);
        this._emit("start");
        break;
      case "queue":
        this.queuePosition = frame.position ?? null;
        if (frame.status === "running" && this.status === "queued") this._setStatus("running", null);
        this._emit("queue", frame);
        break;
      case "step": {
        if (!this.current || this.current.episode !== frame.episode) this.current = emptyTrace(frame.episode);
        const c = this.current;
        c.t.push(...frame.t);
        c.y.push(...frame.y);
        c.u.push(...frame.u);
        c.e.push(...(frame.e || []));
        if (frame.gains) this._stepGains(frame);
        if (this.status === "queued") this._setStatus("running", null);
        this._emit("step", frame);
        break;
      }
      case "episode": {
        const ep = { index: frame.index, cost: frame.cost, gains: frame.gains };
        const last = this.episodes[this.episodes.length - 1];
        if (last && ep.index <= last.index) {
          const k = this.episodes.findIndex((x) => x.index === ep.index);
          if (k >= 0) this.episodes[k] = ep;
        } else {
          this.episodes.push(ep);
        }
        this.gainPoints.push({ x: frame.index, gains: frame.gains });
        this.older = this.previous;
        this.previous = { index: frame.index, t: frame.t, y: frame.y, u: frame.u };
        this.current = null;
        if (this.status === "queued") this._setStatus("running", null);
        this._emit("episode", frame);
        break;
      }
      case "diverged":
        this.diverged = { index: frame.index, reason: frame.reason, cost: frame.cost, t: frame.t, y: frame.y, u: frame.u, e: frame.e };
        this.current = null;
        this._emit("diverged");
        break;
      case "end":
        this.result = {
          gains: frame.gains ?? null,
          best_episode: frame.best_episode ?? null,
          best_cost: frame.best_cost ?? null,
          comparison: frame.comparison ?? null,
          convergence: frame.convergence ?? null,
        };
        if (frame.convergence) this.convergence = frame.convergence;
        this.current = null;
        this.transition(Phase.ENDED);
        this._setStatus(frame.status, frame.reason ?? null);
        this._emit("end");
        break;
      default:
        break;
    }
  }

  /** An episode's span T: the baseline's (same scenario), else the last complete episode's. */
  get span() {
    const last = (tr) => (tr && Array.isArray(tr.t) && tr.t.length ? tr.t[tr.t.length - 1] : null);
    return last(this.baseline) || last(this.previous) || null;
  }

  /** Keep about 30 of an episode's per-sample gains (every m-th sample, and its last). */
  _stepGains(frame) {
    const T = this.span;
    const { Kp, Ki, Kd } = frame.gains;
    if (!(T > 0) || !Array.isArray(Kp)) return;
    const every = Math.max(1, Math.round(this.framePoints / 30));
    for (let i = 0; i < frame.t.length; i++) {
      if ((frame.start + i + 1) % every !== 0) continue;
      const x = frame.episode - 1 + Math.min(1, frame.t[i] / T);
      this.gainPoints.push({ x, gains: { Kp: Kp[i], Ki: Ki && Ki[i], Kd: Kd && Kd[i] } });
    }
  }

  /** A replay of one episode of this (ended) session: its frames go to "replay" events. */
  startReplay(index) {
    if (!this.ended) throw new Error("session: replay needs an ended session");
    this.replaying = { index, t: [], y: [], u: [], e: [] };
    this._emit("replay", { type: "begin", index });
  }

  _replayFrame(frame) {
    const r = this.replaying;
    if (frame.type === "step") {
      r.t.push(...frame.t);
      r.y.push(...frame.y);
      r.u.push(...frame.u);
      r.e.push(...(frame.e || []));
    } else if (frame.type === "episode" || frame.type === "diverged") {
      Object.assign(r, { t: frame.t, y: frame.y, u: frame.u, e: frame.e || r.e, done: true });
    } else if (frame.type === "end") {
      this.replaying = null;
      this._emit("replay", { type: "end", index: r.index, trace: r });
      return;
    } else {
      return;
    }
    this._emit("replay", { type: frame.type, index: r.index, trace: r });
  }

  /** The document the rest of the page knows (history, "last learned" gains). */
  document() {
    return {
      id: this.id,
      status: this.status,
      reason: this.reason,
      episodes: this.episodes.slice(),
      request: this.request,
      jacobian: this.jacobian,
      probe: this.probe,
      gradient: this.gradient,
      convergence: this.convergence,
      plant: this.request ? this.request.plant : null,
      ...(this.result || {}),
    };
  }
}
