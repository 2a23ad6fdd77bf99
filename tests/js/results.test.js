// Comparison marks, plot summaries, statuses and plant parameters: the page's pure logic.
import { test } from "node:test";
import assert from "node:assert/strict";
import { better, baselineName } from "../../frontend/js/views/results.js";
import { costSummary, gainsSummary, channelsSummary } from "../../frontend/js/summaries.js";
import { SessionStatus, TERMINAL, isTerminal, queueWords } from "../../frontend/js/status.js";
import { paramValues, plantSpec } from "../../frontend/js/params.js";

test("better: the lower value wins, a missing value (not settled) loses, equal is a tie", () => {
  assert.equal(better(0.26, 0.63), "a");
  assert.equal(better(1.11, 0.11), "b");
  assert.equal(better(null, 4.2), "b");
  assert.equal(better(4.2, undefined), "a");
  assert.equal(better(null, null), null);
  assert.equal(better(1, 1), null);
  assert.equal(better(1, 1 + 1e-14), null, "a rounding difference is a tie");
  assert.equal(better(-2, -1), "a");
  assert.equal(baselineName({ type: "lqr" }), "LQR");
  assert.equal(baselineName({ type: "none" }), "Open loop");
  assert.equal(baselineName(undefined), "LQR");
});

test("cost summary names first, last and lowest episode and the factor", () => {
  const eps = [{ index: 1, cost: 1200 }, { index: 2, cost: 90 }, { index: 3, cost: 100 }];
  const s = costSummary(eps);
  assert.match(s, /^3 episodes/);
  assert.match(s, /1200 at episode 1/);
  assert.match(s, /100 at episode 3/);
  assert.match(s, /lowest 90 at episode 2/);
  assert.match(s, /13\.3× below the first/); // 1200 / 90 = 13.33
  assert.equal(costSummary([]), "No episodes yet.");
});

test("gains and channel summaries name every entry and peak", () => {
  const g = { Kp: [[1, 2], [3, 4]], Ki: [[0, 0], [0, 0]], Kd: [[0.5, 0], [0, 0]] };
  const ins = [{ name: "u1" }, { name: "u2" }];
  const outs = [{ name: "y1", unit: "m" }, { name: "y2", unit: "" }];
  const s = gainsSummary([{ index: 7, gains: g }], ins, outs);
  assert.match(s, /after episode 7/);
  assert.match(s, /K_P\[u2←y1\] 3/);
  assert.match(s, /K_I all 0/);
  assert.match(s, /K_D\[u1←y1\] 0\.5/);
  const c = channelsSummary(outs, [{ name: "PID", t: [0, 1, 2], rows: [[0, 1], [-3, 2], [1, 0]] }]);
  assert.match(c, /y1 \[m\]: PID peak \|y1\| 3/);
  assert.match(c, /y2: PID peak \|y2\| 2/);
});

test("statuses: seven words, five terminal; queue words only for a queued session", () => {
  assert.deepEqual(Object.values(SessionStatus).sort(),
    ["converged", "diverged", "failed", "max_episodes", "queued", "running", "stopped"]);
  assert.deepEqual([...TERMINAL].sort(), ["converged", "diverged", "failed", "max_episodes", "stopped"]);
  assert.equal(isTerminal("running"), false);
  assert.equal(queueWords({ status: "queued", queue_position: 1 }), "next in line");
  assert.equal(queueWords({ status: "queued", queue_position: 3 }), "3rd in line");
  assert.equal(queueWords({ status: "queued" }), "");
  assert.equal(queueWords({ status: "running", queue_position: 2 }), "");
  assert.equal(queueWords(null), "");
});

test("plant parameters: defaults, known choices only, the bare id when there are none", () => {
  const params = [{
    name: "operating_point", label: "Operating point", type: "choice", default: "P-",
    choices: [{ value: "P-", label: "P− (minimum phase)" }, { value: "P+", label: "P+ (non-minimum phase)" }],
  }];
  assert.deepEqual(paramValues(params), { operating_point: "P-" });
  assert.deepEqual(paramValues(params, { operating_point: "P+" }), { operating_point: "P+" });
  assert.deepEqual(paramValues(params, { operating_point: "P0" }), { operating_point: "P-" });
  assert.deepEqual(plantSpec("quadruple-tank", params, { operating_point: "P+" }),
    { id: "quadruple-tank", params: { operating_point: "P+" } });
  assert.equal(plantSpec("catamaran", [], {}), "catamaran");
  assert.equal(plantSpec("catamaran", undefined, {}), "catamaran");
});
