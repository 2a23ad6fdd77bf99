// The Sweep and Robustness panels' pure pieces: paths into a session body, the heat map's
// cells (the server's row-major index over [x, y]) and its diverged layer, the box plots.
import { test } from "node:test";
import assert from "node:assert/strict";
import {
  getPath, setPath, sweepPaths, sweepMetrics, heatmapFigure, boxFigure, robustMetrics, cellInfo, cellLabel, moveCell, specKey,
} from "../../frontend/js/gridfigures.js";

const plant = { outputs: [{ name: "heave", unit: "m" }, { name: "pitch", unit: "deg" }], inputs: [{ name: "bow", unit: "deg" }] };

test("paths: η and one entry per weight and output; set copies and leaves the base alone", () => {
  assert.deepEqual(sweepPaths(plant).map((p) => p.path),
    ["eta", "weights.W_P.0", "weights.W_P.1", "weights.W_I.0", "weights.W_I.1", "weights.W_D.0", "weights.W_D.1"]);
  const base = { eta: 1, weights: { W_P: [100, 5000] } };
  const body = setPath(setPath(base, "weights.W_P.1", 20000), "eta", 2);
  assert.deepEqual(body, { eta: 2, weights: { W_P: [100, 20000] } });
  assert.deepEqual(base, { eta: 1, weights: { W_P: [100, 5000] } });
  assert.equal(getPath(body, "weights.W_P.1"), 20000);
  assert.equal(getPath(body, "weights.W_I.0"), undefined);
  const made = setPath({}, "weights.W_D.1", 3);
  assert.ok(Array.isArray(made.weights.W_D) && made.weights.W_D[1] === 3);
});

test("heat map: cell (ix, iy) of index ix·ny + iy, log colour, diverged cells on their own layer", () => {
  const axes = [{ path: "eta", label: "η", values: [1, 10, 100] }, { path: "weights.W_P.1", label: "W_P", values: [1e3, 2e4] }];
  const rows = new Map();
  const row = (index, status, cost) => ({ index, status, best_cost: cost, episodes: 3, iae: [1, 2], max_abs_u: [5], diverged_at: status === "diverged" ? 4 : null });
  rows.set(0, row(0, "max_episodes", 100)); // η 1, W_P 1e3
  rows.set(3, row(3, "converged", 1000)); // η 10, W_P 2e4
  rows.set(5, row(5, "diverged", 1e9)); // η 100, W_P 2e4
  const metric = sweepMetrics(plant)[0];
  const fig = heatmapFigure({ axes, rows }, metric);
  const [heat, div, marks] = fig.data;
  assert.deepEqual(heat.z, [[2, null, null], [null, 3, null]]);
  assert.deepEqual(div.z, [[null, null, null], [null, null, 1]]);
  assert.deepEqual([marks.x, marks.y], [[2], [1]]);
  assert.equal(marks.showlegend, true);
  assert.match(heat.text[0][1], /pending/);
  assert.match(div.text[1][2], /diverged in episode 4/);
  assert.deepEqual(fig.layout.xaxis.range, [-0.5, 2.5]);
  assert.deepEqual(fig.layout.xaxis.ticktext, ["1", "10", "100"]);
  const episodes = heatmapFigure({ axes, rows }, sweepMetrics(plant).find((m) => m.key === "episodes"));
  assert.deepEqual(episodes.data[0].z[0], [3, null, null]); // a linear metric is not logged
  assert.ok(heatmapFigure(null, metric).empty);
});

test("box plots: one per controller, the metric's finite values", () => {
  const doc = {
    outputs: ["heave"], inputs: ["bow"],
    request: { controllers: [{ name: "learned" }, { name: "LQR" }] },
    rows: [
      { controller: "learned", disk_margin_input: 0.4, iae: [1] },
      { controller: "LQR", disk_margin_input: 1.4, iae: [2] },
      { controller: "learned", disk_margin_input: null, iae: [3] },
    ],
  };
  const [dm] = robustMetrics(doc);
  const fig = boxFigure(doc, dm);
  assert.deepEqual(fig.data.map((t) => [t.type, t.name, t.y]), [["box", "learned", [0.4]], ["box", "LQR", [1.4]]]);
  const iae = robustMetrics(doc).find((m) => m.key === "iae.0");
  assert.deepEqual(boxFigure(doc, iae).data[0].y, [1, 3]);
  assert.ok(boxFigure({ rows: [] }, dm).empty);
});

test("cells: the keyboard grid's names say where a cell is and what it holds, as the hover does", () => {
  const axes = [{ path: "eta", label: "η", values: [1, 10, 100] }, { path: "weights.W_P.1", label: "W_P", values: [1e3, 2e4] }];
  const rows = new Map([
    [3, { index: 3, status: "converged", best_cost: 1234, episodes: 7 }], // ix 1, iy 1
    [4, { index: 4, status: "diverged", best_cost: 9, diverged_at: 2 }], // ix 2, iy 0
    [1, { index: 1, status: "max_episodes", best_cost: null }], // ix 0, iy 1
  ]);
  const metric = sweepMetrics(plant)[0];
  const sweep = { axes, rows };
  assert.equal(cellLabel(sweep, metric, 1, 1), "η = 10, W_P = 20000: Best episode cost 1234 (converged)");
  assert.equal(cellLabel(sweep, metric, 2, 0), "η = 100, W_P = 1000: diverged in episode 2; Best episode cost of the best gains 9");
  assert.equal(cellLabel(sweep, metric, 0, 1), "η = 1, W_P = 20000: Best episode cost — (max_episodes)");
  assert.equal(cellLabel(sweep, metric, 0, 0), "η = 1, W_P = 1000: pending");
  const fig = heatmapFigure(sweep, metric);
  for (let ix = 0; ix < 3; ix++) {
    for (let iy = 0; iy < 2; iy++) {
      const { where, what } = cellInfo(sweep, metric, ix, iy);
      assert.equal(fig.data[0].text[iy][ix], [where, ...what].join("<br>"));
    }
  }
  assert.deepEqual(fig.layout.shapes, []);
  const outlined = heatmapFigure(sweep, metric, { bg: "#fff", fg: "#000" }, { ix: 2, iy: 1 });
  assert.deepEqual(outlined.layout.shapes.map((r) => [r.x0, r.x1, r.y0, r.y1, r.line.color]),
    [[1.54, 2.46, 0.54, 1.46, "#fff"], [1.54, 2.46, 0.54, 1.46, "#000"]]);
});

test("cells: keys move the cursor as the heat map is drawn (y upwards) and stop at the edges", () => {
  const at = { ix: 1, iy: 1 };
  const go = (key, ctrl = false, from = at) => moveCell(from, key, 3, 2, ctrl);
  assert.deepEqual(go("ArrowRight"), { ix: 2, iy: 1 });
  assert.deepEqual(go("ArrowLeft"), { ix: 0, iy: 1 });
  assert.deepEqual(go("ArrowDown"), { ix: 1, iy: 0 });
  assert.deepEqual(go("ArrowUp"), { ix: 1, iy: 1 }); // already the top row
  assert.deepEqual(go("ArrowRight", false, { ix: 2, iy: 0 }), { ix: 2, iy: 0 });
  assert.deepEqual(go("ArrowLeft", false, { ix: 0, iy: 0 }), { ix: 0, iy: 0 });
  assert.deepEqual(go("ArrowDown", false, { ix: 0, iy: 0 }), { ix: 0, iy: 0 });
  assert.deepEqual(go("Home"), { ix: 0, iy: 1 });
  assert.deepEqual(go("End"), { ix: 2, iy: 1 });
  assert.deepEqual(go("Home", true, { ix: 2, iy: 0 }), { ix: 0, iy: 1 });
  assert.deepEqual(go("End", true), { ix: 2, iy: 0 });
  assert.deepEqual(go("PageDown"), { ix: 1, iy: 0 });
  assert.deepEqual(go("PageUp", false, { ix: 1, iy: 0 }), { ix: 1, iy: 1 });
  assert.equal(go("Enter"), null);
  assert.equal(go("a"), null);
});

test("plant keys: equal specs give one key whatever their key order; different specs differ", () => {
  assert.equal(specKey({ id: "tank", params: { k1: 3, gamma1: 0.7 } }), specKey({ params: { gamma1: 0.7, k1: 3 }, id: "tank" }));
  assert.notEqual(specKey({ id: "tank", params: { k1: 3 } }), specKey({ id: "tank", params: { k1: 3.5 } }));
  assert.notEqual(specKey("catamaran"), specKey({ id: "catamaran" }));
  assert.equal(specKey("catamaran"), "\"catamaran\"");
  assert.equal(specKey(undefined), "null");
  assert.equal(specKey({ A: [[1, 0], [0, 1]] }), '{"A":[[1,0],[0,1]]}');
});
