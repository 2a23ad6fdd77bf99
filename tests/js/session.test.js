// The Lab's session object (frontend/js/session.js): its phases, and what the frames do to it.
import { test } from "node:test";
import assert from "node:assert/strict";
import { LabSession, Phase } from "../../frontend/js/session.js";

const step = (episode, t0, n) => ({
  type: "step", episode, start: 0, n,
  t: Array.from({ length: n }, (_, k) => t0 + k),
  y: Array.from({ length: n }, () => [1, 2]),
  u: Array.from({ length: n }, () => [0.5, 0.25]),
  e: Array.from({ length: n }, () => [-1, -2]),
});
const episode = (index, cost) => ({ type: "episode", index, cost, gains: { Kp: [[index]], Ki: [[0]], Kd: [[0]] }, t: [0, 1, 2, 3], y: [[1, 2]], u: [[0, 0]] });
const start = { type: "start", id: "abc", status: "running", request: { max_episodes: 3, plant: "catamaran" }, max_episodes: 3, baseline: { t: [0, 1], y: [[0, 0], [1, 1]], u: [[0, 0], [0, 0]] } };
const end = { type: "end", status: "max_episodes", reason: "reached the limit", gains: { Kp: [[2]] }, best_episode: 2, best_cost: 5, comparison: { pid: { iae: [1] }, baseline: { iae: [2] } } };

function record(s) {
  const seen = [];
  for (const type of ["phase", "status", "start", "step", "episode", "diverged", "end", "replay"]) {
    s.addEventListener(type, () => seen.push(type === "phase" ? `phase:${s.phase}` : type === "status" ? `status:${s.status}` : type));
  }
  return seen;
}

test("a new session goes idle → starting → streaming → ended, telling each change once", () => {
  const s = new LabSession();
  const seen = record(s);
  assert.equal(s.phase, Phase.IDLE);
  s.posting();
  s.created({ id: "abc", status: "queued" });
  assert.equal(s.id, "abc");
  assert.equal(s.status, "queued");
  for (const f of [start, step(1, 0, 2), step(1, 2, 2), episode(1, 10), episode(2, 5), episode(3, 7), end]) s.handle(f);
  assert.equal(s.phase, Phase.ENDED);
  assert.equal(s.status, "max_episodes");
  assert.equal(s.reason, "reached the limit");
  assert.deepEqual(seen, [
    "phase:starting", "phase:streaming", "status:queued", "status:running", "start", "step", "step",
    "episode", "episode", "episode", "phase:ended", "status:max_episodes", "end",
  ]);
});

test("step frames build the current episode in order; its episode frame closes it", () => {
  const s = new LabSession();
  s.open({ id: "abc", status: "running" });
  s.handle(start);
  s.handle(step(1, 0, 3));
  s.handle(step(1, 3, 2));
  assert.deepEqual(s.current.t, [0, 1, 2, 3, 4]);
  assert.equal(s.current.y.length, 5);
  assert.deepEqual(s.current.e[0], [-1, -2]);
  s.handle(episode(1, 10));
  assert.equal(s.current, null);
  assert.equal(s.previous.index, 1);
  s.handle(step(2, 0, 1));
  assert.equal(s.current.episode, 2);
  assert.deepEqual(s.current.t, [0]);
});

test("episodes are kept once each, in order; the best is the lowest cost", () => {
  const s = new LabSession();
  s.open({ id: "abc", status: "running" });
  for (const f of [episode(1, 10), episode(2, 5), episode(2, 5), episode(3, 7)]) s.handle(f);
  assert.deepEqual(s.episodes.map((e) => e.index), [1, 2, 3]);
  assert.equal(s.best.index, 2);
});

test("the start frame brings the baseline and the request; the end frame the results", () => {
  const s = new LabSession();
  s.open({ id: "abc", status: "running" });
  s.handle(start);
  assert.deepEqual(s.baseline.t, [0, 1]);
  assert.equal(s.maxEpisodes, 3);
  s.handle(end);
  const doc = s.document();
  assert.equal(doc.best_episode, 2);
  assert.deepEqual(doc.comparison.pid.iae, [1]);
  assert.equal(doc.plant, "catamaran");
});

test("a diverging episode is kept with its reason", () => {
  const s = new LabSession();
  s.open({ id: "abc", status: "running" });
  s.handle(episode(1, 10));
  s.handle(step(2, 0, 2));
  s.handle({ type: "diverged", index: 2, reason: "an input exceeded 10000 deg at t = 7.96 s", cost: null, t: [0, 1], y: [[1, 1], [2, 2]], u: [[0, 0], [1, 1]], e: [] });
  assert.equal(s.diverged.index, 2);
  assert.match(s.diverged.reason, /t = 7.96 s/);
  assert.equal(s.current, null);
  s.handle({ ...end, status: "diverged" });
  assert.equal(s.status, "diverged");
});

test("transitions the diagram does not have are refused", () => {
  const s = new LabSession();
  assert.throws(() => s.transition(Phase.ENDED), /no transition from idle to ended/);
  s.posting();
  s.rejected("Eta must be positive");
  assert.equal(s.error, "Eta must be positive");
  assert.throws(() => s.created({ id: "x" }), /rejected to streaming/);
  const t = new LabSession();
  t.open({ id: "abc", status: "running" });
  t.handle(end);
  t.handle({ ...end, status: "stopped" }); // nothing comes after the end
  t.handle(episode(9, 1));
  assert.equal(t.status, "max_episodes");
  assert.equal(t.episodes.length, 0);
});

test("a dropped stream reconnects and replays from the start without duplicating episodes", () => {
  const s = new LabSession();
  s.open({ id: "abc", status: "running" });
  s.handle(episode(1, 10));
  s.dropped();
  assert.equal(s.phase, Phase.DROPPED);
  s.reconnecting();
  assert.equal(s.phase, Phase.STREAMING);
  s.handle(episode(1, 10));
  s.handle(episode(2, 9));
  assert.deepEqual(s.episodes.map((e) => e.index), [1, 2]);
});

test("a replay of one episode of an ended session fills its own trace, not the session's", () => {
  const s = new LabSession();
  s.open({ id: "abc", status: "running" });
  s.handle(episode(1, 10));
  assert.throws(() => s.startReplay(1), /ended session/);
  s.handle(end);
  const events = [];
  s.addEventListener("replay", (ev) => events.push(ev.detail.type));
  s.startReplay(1);
  s.handle(start);
  s.handle(step(1, 0, 2));
  s.handle(episode(1, 10));
  s.handle(end);
  assert.deepEqual(events, ["begin", "step", "episode", "end"]);
  assert.equal(s.replaying, null);
  assert.deepEqual(s.episodes.map((e) => e.index), [1]);
  assert.equal(s.status, "max_episodes");
});

test("a reopened ended session shows its status when its end frame arrives, not before", () => {
  const s = new LabSession();
  s.open({ id: "abc", status: "max_episodes", reason: "reached the limit" });
  assert.equal(s.status, null);
  s.handle({ ...start, status: "max_episodes" });
  assert.equal(s.status, null);
  s.handle(episode(1, 10));
  s.handle(end);
  assert.equal(s.status, "max_episodes");
});
