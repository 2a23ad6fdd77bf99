// Figure builders (frontend/js/plots.js): clean log ticks, named gains, titled PNG exports, no cloud.
import { test } from "node:test";
import assert from "node:assert/strict";
import { logTicks, costFigure, gainsFigure, exportFigure, channelsFigure, column, CONFIG, stickyRange } from "../../frontend/js/plots.js";

const THEME = { bg: "#fff", fg: "#000", grid: "#eee", zero: "#ccc", muted: "#666", font: "sans-serif", width: 800 };
const INPUTS = [{ name: "bow foil", unit: "deg" }, { name: "stern foil", unit: "deg" }];
const OUTPUTS = [{ name: "heave", unit: "m" }, { name: "pitch", unit: "deg" }];

test("log ticks over several decades are the powers of ten inside the range, labelled 10ⁿ", () => {
  const t = logTicks(3.2, 4.1e5);
  assert.deepEqual(t.tickvals, [10, 100, 1000, 10000, 100000]);
  assert.deepEqual(t.ticktext, ["10", "10²", "10³", "10⁴", "10⁵"]);
});

test("log ticks over many decades thin to every other decade, never a mix of 2, 5 and 10ⁿ", () => {
  const t = logTicks(1e-6, 1e8);
  assert.ok(t.tickvals.length <= 8);
  for (const v of t.tickvals) assert.ok(Math.abs(Math.log10(v) - Math.round(Math.log10(v))) < 1e-12);
  for (const s of t.ticktext) assert.match(s, /^(1|10|10[⁻⁰¹²³⁴⁵⁶⁷⁸⁹]+)$/);
});

test("log ticks within a decade are 1-2-5 style values inside the range, written out", () => {
  const t = logTicks(7359, 40340); // the default session's first 8 episodes
  assert.deepEqual(t.tickvals, [10000, 20000, 30000]);
  assert.deepEqual(t.ticktext, ["10000", "20000", "30000"]);
  const narrow = logTicks(70.2, 75.9);
  assert.ok(narrow.tickvals.length >= 2);
  for (const v of narrow.tickvals) assert.ok(v >= 70.2 && v <= 75.9);
  assert.deepEqual(logTicks(0, 5), {});
  assert.deepEqual(logTicks(5, 5).tickvals, [5]);
});

test("the cost figure uses those ticks on a log axis", () => {
  const fig = costFigure([{ name: "PID", x: [1, 2, 3], y: [2.5e4, 400, 3] }])(THEME);
  assert.equal(fig.layout.yaxis.type, "log");
  assert.deepEqual(fig.layout.yaxis.tickvals, [10, 100, 1000, 10000]);
  assert.equal(costFigure([{ name: "PID", x: [], y: [] }])(THEME).empty, "No episodes yet");
});

test("every gain trace is named input←output error and shown in the legend", () => {
  const g = { Kp: [[1, 2], [3, 4]], Ki: [[0, 0], [0, 0]], Kd: [[5, 6], [7, 8]] };
  const fig = gainsFigure([{ index: 1, gains: g }, { index: 2, gains: g }], INPUTS, OUTPUTS)(THEME);
  assert.equal(fig.data.length, 12);
  assert.equal(new Set(fig.data.map((d) => d.name)).size, 12);
  assert.equal(fig.data[0].name, "K_P[bow foil←heave]");
  assert.equal(fig.data[1].name, "K_P[bow foil←pitch]");
  assert.equal(fig.data[2].name, "K_P[stern foil←heave]");
  assert.equal(fig.data[11].name, "K_D[stern foil←pitch]");
  assert.deepEqual(fig.data[1].y, [2, 2]); // Kp[0][1]: bow foil from the pitch error
  assert.deepEqual(fig.data[10].y, [7, 7]); // Kd[1][0]
  assert.equal(fig.layout.showlegend, true);
  assert.ok(fig.data.every((d) => d.showlegend !== false));
  // On a phone-width plot the legend goes below, beside it otherwise.
  assert.equal(fig.layout.legend.orientation, "v");
  assert.equal(gainsFigure([{ index: 1, gains: g }], INPUTS, OUTPUTS)({ ...THEME, width: 340 }).layout.legend.orientation, "h");
});

test("a session still learning gets its axes before its first episode, a finished one the empty text", () => {
  // while learning (xMax given) the plot is drawn with the final figure's traces, one gap each,
  // so the first episode only adds points to it (no full redraw while the session streams)
  const cost = costFigure([{ name: "PID", x: [], y: [] }], { xMax: 52 })(THEME);
  assert.equal(cost.empty, undefined);
  assert.deepEqual(cost.data.map((d) => d.x), [[null]]); // a gap: an empty trace has no legend entry
  assert.deepEqual(cost.layout.xaxis.range, [0, 52]);
  const g = { Kp: [[1, 2], [3, 4]], Ki: [[0, 0], [0, 0]], Kd: [[5, 6], [7, 8]] };
  const empty = gainsFigure([], INPUTS, OUTPUTS, { xMax: 52 })(THEME);
  const full = gainsFigure([{ index: 1, gains: g }], INPUTS, OUTPUTS, { xMax: 52 })(THEME);
  assert.equal(empty.data.length, 12);
  assert.ok(empty.data.every((d) => d.x.length === 1 && d.x[0] === null && d.y[0] === null));
  assert.deepEqual(empty.data.map((d) => d.name), full.data.map((d) => d.name));
  assert.deepEqual(Object.keys(empty.layout).sort(), Object.keys(full.layout).sort());
  assert.equal(gainsFigure([], INPUTS, OUTPUTS)(THEME).empty, "No episodes yet");
});

test("an exported figure has a title, room for it, and its legend", () => {
  const fig = channelsFigure(OUTPUTS, [{ name: "PID", t: [0, 1], rows: [[0, 1], [2, 3]] }])(THEME);
  const out = exportFigure(fig, "Outputs — catamaran");
  assert.equal(out.layout.title.text, "Outputs — catamaran");
  assert.ok(out.layout.margin.t >= 48);
  assert.equal(out.layout.showlegend, true);
  assert.equal(out.data, fig.data);
  assert.equal(fig.layout.title, undefined, "the on-screen figure is not changed");
});

test("no share-to-cloud, no Chart Studio, no logo", () => {
  assert.equal(CONFIG.showSendToCloud, false);
  assert.equal(CONFIG.showEditInChartStudio, false);
  assert.equal(CONFIG.displaylogo, false);
});

test("column picks one channel of per-time rows", () => {
  assert.deepEqual(column([[1, 2], [3, 4]], 1), [2, 4]);
  assert.deepEqual(column(null, 0), []);
});

test("a streamed axis keeps its range while the data stay inside it, and moves a few times as they grow", () => {
  const first = stickyRange(null, -0.8, 1.1);
  assert.ok(first[0] <= -0.8 && first[1] >= 1.1);
  assert.equal(stickyRange(first, -0.7, 1.0), first); // inside, most of it filled: the same array
  const wider = stickyRange(first, -0.8, 3);
  assert.ok(wider[1] >= 3 && wider[0] <= -0.8);
  const narrow = stickyRange(wider, 0.01, 0.02); // fills a sliver of it: drawn again around the data
  assert.ok(narrow[0] <= 0.01 && narrow[1] >= 0.02 && narrow[1] - narrow[0] < 0.1);
  // an episode axis from 0 growing one episode at a time to 60 moves at most 8 times
  let r = null;
  let moves = 0;
  for (let n = 1; n <= 60; n++) {
    const next = stickyRange(r, 1, n, { pad: 0, tozero: true });
    assert.ok(next[0] === 0 && next[1] >= n);
    if (next !== r) moves += 1;
    r = next;
  }
  assert.ok(moves <= 8, String(moves));
  assert.equal(stickyRange(null, NaN, 1), null);
  const flat = stickyRange(null, 2, 2);
  assert.ok(flat[0] < 2 && flat[1] > 2);
});
