/** REST and WebSocket client for the pidlab API: the only module that talks to the server. */

import { inPageWords } from "./fields.js";

const BASE = "/api";

/** An API answer that was not 2xx, with its field errors (if any) in plain words. */
export class ApiError extends Error {
  constructor(status, body, retryAfter = null) {
    super(describe(status, body, retryAfter));
    this.name = "ApiError";
    this.status = status;
    this.body = body;
    this.retryAfter = retryAfter;
  }

  /** Field errors as `[{loc: ["scenario", "duration"], msg}]`, the leading "body" dropped. */
  get fieldErrors() {
    const detail = this.body && this.body.detail;
    if (!Array.isArray(detail)) return [];
    return detail.map((d) => {
      const loc = Array.isArray(d.loc) ? d.loc.slice() : [];
      if (loc[0] === "body" || loc[0] === "query" || loc[0] === "path") loc.shift();
      return { loc, msg: inPageWords(loc, String(d.msg ?? "invalid value")) };
    });
  }
}

/** The server's words as the page's (field names as the page labels them): fields.js's one mapper. */
function cleanMsg(msg, loc = []) {
  const at = Array.isArray(loc) ? loc.slice() : [];
  if (at[0] === "body" || at[0] === "query" || at[0] === "path") at.shift();
  return inPageWords(at, msg);
}

function describe(status, body, retryAfter) {
  const detail = body && body.detail;
  if (typeof detail === "string") return cleanMsg(detail);
  if (Array.isArray(detail) && detail.length) {
    return detail.map((d) => cleanMsg(String(d.msg ?? ""), d.loc)).join(" ");
  }
  if (status === 401) return "This server needs an access code.";
  if (status === 403) return "Only the owner of this session (or an instructor) may do that.";
  if (status === 404) return "Not found: it may have been deleted.";
  if (status === 429) {
    return `Too many requests; try again${retryAfter ? ` in ${retryAfter} s` : " shortly"}.`;
  }
  if (status === 0) return "The pidlab server cannot be reached. Is `pidlab serve` running?";
  return `The server answered ${status}.`;
}

async function request(method, path, { body, query, signal } = {}) {
  let url = BASE + path;
  if (query) {
    const qs = new URLSearchParams();
    for (const [k, v] of Object.entries(query)) if (v !== undefined && v !== null) qs.set(k, String(v));
    const s = qs.toString();
    if (s) url += "?" + s;
  }
  const init = { method, credentials: "same-origin", signal, headers: { Accept: "application/json" } };
  if (body !== undefined) {
    init.headers["Content-Type"] = "application/json";
    init.body = JSON.stringify(body);
  }
  let res;
  try {
    res = await fetch(url, init);
  } catch (err) {
    if (err && err.name === "AbortError") throw err;
    throw new ApiError(0, null);
  }
  if (res.status === 204) return null;
  const text = await res.text();
  let data = null;
  if (text) {
    try {
      data = JSON.parse(text);
    } catch {
      data = null; // not JSON (a proxy's or static server's error page): describe by status
    }
  }
  if (!res.ok) {
    const ra = res.headers.get("Retry-After");
    const err = new ApiError(res.status, data, ra);
    if (res.status === 401 && path !== "/access") window.dispatchEvent(new CustomEvent("pidlab:unauthorized"));
    throw err;
  }
  return data;
}

export const api = {
  health: () => request("GET", "/health"),
  me: () => request("GET", "/me"),
  setName: (name) => request("PUT", "/me", { body: { name } }),
  access: (code, role) => request("POST", "/access", { body: role ? { code, role } : { code } }),

  plants: () => request("GET", "/plants"),
  plant: (id) => request("GET", `/plants/${encodeURIComponent(id)}`),
  /** Describe any plant spec (catalog id with params, or a custom state-space model). */
  describePlant: (plant) => request("POST", "/plants/describe", { body: { plant } }),

  presets: () => request("GET", "/presets"),
  probe: (body) => request("POST", "/probes", { body }),
  simulate: (body, signal) => request("POST", "/simulations", { body, signal }),
  convergence: (body, signal) => request("POST", "/convergence", { body, signal }),
  boundary: (body, signal) => request("POST", "/convergence/boundary", { body, signal }),

  createSession: (body) => request("POST", "/sessions", { body }),
  session: (id) => request("GET", `/sessions/${encodeURIComponent(id)}`),
  stopSession: (id) => request("POST", `/sessions/${encodeURIComponent(id)}/stop`),
  sessions: (all = false) => request("GET", "/sessions", { query: all ? { all: 1 } : undefined }),
  deleteSession: (id) => request("DELETE", `/sessions/${encodeURIComponent(id)}`),
  renameSession: (id, name) => request("PATCH", `/sessions/${encodeURIComponent(id)}`, { body: { name } }),
  /** The best trajectory as CSV text, or null when the session has none (409) or is gone. */
  trajectoryCsv: async (id) => {
    const res = await fetch(api.exportUrl(id, "csv", "trajectory"), { credentials: "same-origin" });
    return res.ok ? res.text() : null;
  },
  classView: () => request("GET", "/class"),
  classDelete: (body) => request("POST", "/class/delete", { body }),
  classReset: () => request("DELETE", "/class"),
  classExportUrl: () => `${BASE}/class/export`,
  signOut: (role = "instructor") => request("DELETE", "/access", { query: { role } }),
  exportUrl: (id, format, what) => {
    const qs = new URLSearchParams({ format });
    if (what) qs.set("what", what);
    return `${BASE}/sessions/${encodeURIComponent(id)}/export?${qs}`;
  },

  /** Grid jobs: `kind` is "sweeps" or "robustness" (the path segment). */
  createGrid: (kind, body) => request("POST", `/${kind}`, { body }),
  grid: (kind, id) => request("GET", `/${kind}/${encodeURIComponent(id)}`),
  stopGrid: (kind, id) => request("POST", `/${kind}/${encodeURIComponent(id)}/stop`),
  gridExportUrl: (kind, id, format) => `${BASE}/${kind}/${encodeURIComponent(id)}/export?format=${format}`,
};

/**
 * One WebSocket under `/api` (`path` with its query): every JSON text frame goes to
 * `onFrame(frame)` (an `end` frame marks the stream ended), `onClose({code, ended})` once.
 * `send(message)` sends a JSON message (held until the socket is open); `close()` is
 * idempotent and stops all callbacks. With `unauthorized`, a 4401 close also tells the page
 * that the server needs the access code.
 */
function openSocket(path, { onFrame, onClose, unauthorized = true }) {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  const ws = new WebSocket(`${proto}//${location.host}${BASE}${path}`);
  let closed = false;
  let ended = false;
  const pending = [];
  ws.addEventListener("open", () => {
    for (const text of pending.splice(0)) ws.send(text);
  });
  ws.addEventListener("message", (ev) => {
    if (closed) return;
    let frame;
    try {
      frame = JSON.parse(ev.data);
    } catch {
      return;
    }
    if (frame.type === "end") ended = true;
    if (onFrame) onFrame(frame);
  });
  ws.addEventListener("close", (ev) => {
    if (closed) return;
    closed = true;
    if (unauthorized && ev.code === 4401) window.dispatchEvent(new CustomEvent("pidlab:unauthorized"));
    if (onClose) onClose({ code: ev.code, ended });
  });
  // An error is always followed by a close event, which is where we react.
  ws.addEventListener("error", () => {});
  return {
    send(message) {
      if (closed) return;
      const text = JSON.stringify(message);
      if (ws.readyState === WebSocket.OPEN) ws.send(text);
      else pending.push(text);
    },
    close() {
      if (closed) return;
      closed = true;
      try {
        ws.close(1000);
      } catch {
        /* already closing */
      }
    },
    get open() {
      return !closed;
    },
  };
}

/** `onFrame` of a stream whose frames are `kind` (one callback) and then one `end`. */
const framesOf = (kind, onKind, onEnd) => (frame) => {
  if (frame.type === kind) onKind && onKind(frame);
  else if (frame.type === "end") onEnd && onEnd(frame);
};

/**
 * Open the stream of a grid job ("sweeps" or "robustness"): `onPoint(row)` per finished point
 * (or sample row), `onEnd(frame)` once, `onClose({code, ended})`. Returns `{close()}`.
 */
export function openGridStream(kind, id, { onPoint, onEnd, onClose }) {
  return openSocket(`/${kind}/${encodeURIComponent(id)}/stream`, {
    onFrame: framesOf("point", onPoint, onEnd), onClose, unauthorized: false,
  });
}

/**
 * Open the episode stream of a session.
 *
 * Calls `onFrame(frame)` for every episode frame, `onEnd(frame)` once for the end frame, and
 * `onClose({code, ended})` when the socket closes (also after an end). Returns `{close()}`;
 * closing is idempotent and stops all callbacks.
 */
export function openStream(id, { onFrame, onEnd, onClose }) {
  return openSocket(`/sessions/${encodeURIComponent(id)}/stream`, {
    onFrame: framesOf("episode", onFrame, onEnd), onClose,
  });
}

/**
 * The paced stream of a session (docs/api.md, "Paced stream"): every frame goes to `onFrame`;
 * `send({pause} | {pace} | {skip})` steers it; `onClose({code, ended})` once at the end.
 */
export function openPacedStream(id, { pace = "lab", episode = null, onFrame, onClose }) {
  const query = new URLSearchParams({ pace });
  if (episode !== null) query.set("episode", String(episode));
  return openSocket(`/sessions/${encodeURIComponent(id)}/stream?${query}`, { onFrame, onClose });
}
