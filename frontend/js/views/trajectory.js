/** Trajectories from the API in one layout: `{t: [N], y: [N][q], u: [N][p]}` (per-time rows). */

function asRows(M, n) {
  if (!Array.isArray(M) || !M.length) return [];
  if (!Array.isArray(M[0])) return M.map((v) => [v]); // a single channel as a flat list
  if (M.length === n) return M;
  if (M[0].length === n) {
    // channel-major (one list per channel): transpose
    const out = new Array(n);
    for (let k = 0; k < n; k++) out[k] = M.map((row) => row[k]);
    return out;
  }
  return M;
}

export function normaliseTrace(tr) {
  if (!tr || !Array.isArray(tr.t)) return null;
  const n = tr.t.length;
  return { t: tr.t, y: asRows(tr.y, n), u: asRows(tr.u, n) };
}
