import { ordinal } from "./format.js";

/**
 * Session statuses: the same words as the backend's `pidlab.core.status.SessionStatus`
 * (a Python test keeps the two lists equal).
 */

export const SessionStatus = Object.freeze({
  QUEUED: "queued",
  RUNNING: "running",
  CONVERGED: "converged",
  MAX_EPISODES: "max_episodes",
  STOPPED: "stopped",
  DIVERGED: "diverged",
  FAILED: "failed",
});

/** A session in one of these has ended: it will send no more episodes. */
export const TERMINAL = new Set([
  SessionStatus.CONVERGED,
  SessionStatus.MAX_EPISODES,
  SessionStatus.STOPPED,
  SessionStatus.DIVERGED,
  SessionStatus.FAILED,
]);

export const isTerminal = (status) => TERMINAL.has(status);

/**
 * A queued session's place in line from its document's `queue_position` (1 = next to start):
 * "1st in line", "3rd in line"; "" when the server did not say.
 */
export function queueWords(doc) {
  const pos = doc && doc.queue_position;
  if (!doc || doc.status !== SessionStatus.QUEUED || !Number.isInteger(pos) || pos < 1) return "";
  return pos === 1 ? "next in line" : `${ordinal(pos)} in line`;
}
