/** One-paragraph text summaries of the plots, for screen readers and for anyone at a glance. No DOM. */

import { channelLabel, fmt } from "./format.js";
import { gainName } from "./plots.js";

const GAINS = [["Kp", "K_P"], ["Ki", "K_I"], ["Kd", "K_D"]];

/** "5 episodes; cost 120 at episode 1, 7.3 at episode 5; lowest 7.1 at episode 4, 17× below the first." */
export function costSummary(episodes) {
  const eps = (episodes || []).filter((e) => typeof e.cost === "number");
  if (!eps.length) return "No episodes yet.";
  const first = eps[0];
  const last = eps[eps.length - 1];
  let best = first;
  for (const e of eps) if (e.cost < best.cost) best = e;
  const n = `${eps.length} episode${eps.length === 1 ? "" : "s"}`;
  if (eps.length === 1) return `${n}: cost ${fmt(first.cost)}.`;
  const ratio = best.cost > 0 && first.cost > 0 ? first.cost / best.cost : null;
  const factor = ratio && ratio >= 1.05 ? `, ${fmt(ratio, 3)}× below the first` : "";
  return `${n}; cost ${fmt(first.cost)} at episode ${first.index}, ${fmt(last.cost)} at episode ${last.index}; ` +
    `lowest ${fmt(best.cost)} at episode ${best.index}${factor}.`;
}

/** The gains after the last episode, matrix by matrix, each entry named by the signals it connects. */
export function gainsSummary(episodes, inputs, outputs) {
  const last = (episodes || [])[episodes.length - 1];
  if (!last || !last.gains) return "No episodes yet.";
  const parts = GAINS.map(([kind, label]) => {
    const M = last.gains[kind] || [];
    const entries = [];
    inputs.forEach((inp, i) => outputs.forEach((out, j) => {
      const v = M[i] ? M[i][j] : 0;
      entries.push(`${gainName(label, inp, out)} ${fmt(v)}`);
    }));
    return entries.every((e) => e.endsWith(" 0")) ? `${label} all 0` : entries.join(", ");
  });
  return `Gains after episode ${last.index}: ${parts.join("; ")}.`;
}

/** Peak |value| of each channel for each series: "heave [m]: PID, episode 3 peak 0.012, LQR peak 0.034." */
export function channelsSummary(channels, series) {
  const live = (series || []).filter((s) => s.t && s.t.length);
  if (!live.length) return "No trajectory yet.";
  const span = live[0].t;
  const head = `From t = ${fmt(span[0])} to ${fmt(span[span.length - 1])} s. `;
  const lines = channels.map((ch, j) => {
    const peaks = live.map((s) => {
      let peak = 0;
      for (const row of s.rows || []) {
        const v = Array.isArray(row) ? row[j] : row;
        if (typeof v === "number" && Math.abs(v) > peak) peak = Math.abs(v);
      }
      return `${s.name} peak |${ch.name}| ${fmt(peak)}`;
    });
    return `${channelLabel(ch)}: ${peaks.join(", ")}`;
  });
  return head + lines.join("; ") + ".";
}
