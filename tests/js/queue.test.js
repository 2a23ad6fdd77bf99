// A queued session's place in line on the Lab's session object (frontend/js/session.js): from the
// POST's answer, then from the paced stream's queue frames (docs/api.md, "Paced stream").
import { test } from "node:test";
import assert from "node:assert/strict";
import { LabSession } from "../../frontend/js/session.js";
import { queueWords } from "../../frontend/js/status.js";

const words = (s) => queueWords({ status: s.status, queue_position: s.queuePosition });
const queued = (position, waiting) => ({ type: "queue", status: "queued", position, waiting });

test("the place in line follows the queue frames; the last one says it runs", () => {
  const s = new LabSession();
  const seen = [];
  s.addEventListener("queue", (ev) => seen.push(ev.detail.position));
  s.addEventListener("status", () => seen.push(s.status));
  s.posting();
  s.created({ id: "abc", status: "queued", queue_position: 3 });
  assert.equal(words(s), "3rd in line");
  s.handle({ type: "start", id: "abc", status: "queued", request: {}, baseline: null });
  s.handle(queued(3, 4));
  s.handle(queued(2, 3));
  assert.equal(words(s), "2nd in line");
  s.handle(queued(1, 2));
  assert.equal(words(s), "next in line");
  assert.equal(s.status, "queued");
  s.handle({ type: "queue", status: "running", position: null, waiting: 1 });
  assert.equal(s.status, "running");
  assert.equal(s.queuePosition, null);
  assert.equal(words(s), "");
  assert.deepEqual(seen, ["queued", 3, 2, 1, "running", null]);
});

test("a reopened queued session starts from its document's place; a stale queue frame cannot undo running", () => {
  const s = new LabSession();
  s.open({ id: "abc", status: "queued", queue_position: 2 });
  assert.equal(words(s), "2nd in line");
  s.handle({ type: "step", episode: 1, start: 0, n: 1, t: [0], y: [[0]], u: [[0]], e: [[0]] });
  assert.equal(s.status, "running");
  s.handle({ type: "queue", status: "running", position: null, waiting: 0 });
  assert.equal(s.status, "running");
  s.handle({ type: "end", status: "stopped", reason: "stopped by the user" });
  s.handle(queued(1, 1)); // nothing comes after the end
  assert.equal(s.status, "stopped");
  assert.equal(words(s), "");
});
