"""One-step, horizon-h and impulse-response gradients side by side (docs/paper.md §11).

For each case (the catamaran of the paper, the quadruple tank at P+, the Wood–Berry column)
and each gradient, a learning session runs from zero gains through pidlab's core, exactly
as ``POST /api/sessions`` would (the bodies are the presets ``examples/gradient-*.json``).
A gradient is run at the η its preset names; the η scan below each table says what the
neighbouring rates do (``--scan``). The table gives the session's end, the episodes, the
cost of the first and best episode, the IAE of the initial gains and of the best gains
(per output, over the control window), their ratio, and the baselines' IAE on the same
scenario: the plant's reference LQR (the session's own comparison) and, for Wood–Berry,
the LQR with integral action and the LQG.

    PYTHONPATH=backend python scripts/gradient_study.py [--scan] [--figures docs/figures]

Figures (cost per episode, and the best episode's outputs) need matplotlib; without it the
script prints the tables only.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from pidlab.core import jobs

ROOT = Path(__file__).resolve().parents[1]
EXAMPLES = ROOT / "examples"

#: (case, gradient label, preset file) in table order.
CASES: list[tuple[str, str, str]] = [
    ("catamaran", "one-step (paper)", "gradient-catamaran-one-step.json"),
    ("catamaran", "horizon auto", "gradient-catamaran-horizon.json"),
    ("catamaran", "impulse", "gradient-catamaran-impulse.json"),
    ("quadruple tank P+", "one-step (paper)", "gradient-tank-p-plus-one-step.json"),
    ("quadruple tank P+", "horizon auto", "gradient-tank-p-plus-horizon.json"),
    ("quadruple tank P+", "impulse", "gradient-tank-p-plus-impulse.json"),
    ("Wood–Berry", "one-step (paper)", "gradient-wood-berry-one-step.json"),
    ("Wood–Berry", "horizon auto", "gradient-wood-berry-horizon.json"),
    ("Wood–Berry", "impulse", "gradient-wood-berry-impulse.json"),
]

#: Extra baselines simulated on the same scenario (plant id → controllers).
EXTRA_BASELINES: dict[str, list[tuple[str, dict[str, Any]]]] = {
    "wood-berry": [("LQI (dlqr + integral)", {"type": "lqi"}), ("LQG (dlqr + Kalman)", {"type": "lqg"})],
    "quadruple-tank": [("LQI (dlqr + integral)", {"type": "lqi"})],
}


def load(name: str) -> dict[str, Any]:
    body = json.loads((EXAMPLES / name).read_text())
    body.pop("kind", None)
    return dict(body)


def plant_id(body: dict[str, Any]) -> str:
    plant = body["plant"]
    return plant if isinstance(plant, str) else str(plant.get("id", plant.get("type")))


def iae_of(body: dict[str, Any], controller: dict[str, Any]) -> list[float] | str:
    """IAE per output of ``controller`` on the session's scenario (or why it could not run)."""
    try:
        res = jobs.run_simulation({"plant": body["plant"], "scenario": body.get("scenario") or {},
                                   "controller": controller})
    except Exception as err:  # noqa: BLE001 - a baseline the engine cannot run is reported
        return f"not run: {' '.join(str(err).split())[:80]}"
    if res.get("status") == "diverged":
        return "diverged"
    return [float(v) for v in res["metrics"]["iae"]]


def run_case(body: dict[str, Any]) -> dict[str, Any]:
    """One session to its end: status, costs, the gains' IAE before and after."""
    try:
        run = jobs.prepare_session(body)
    except Exception as err:  # noqa: BLE001 - e.g. the zero one-step Jacobian is refused
        return {"status": "refused", "reason": " ".join(str(err).split()), "costs": []}
    costs = [record.to_dict()["cost"] for record in run]
    out = run.outcome()
    request = run.request
    gains = {k: np.asarray(v, dtype=float).tolist() for k, v in request["initial_gains"].items()}
    initial = iae_of(body, {"type": "pid", **gains})  # the session's start (zero gains here)
    comp = out.get("comparison") or {}
    best = comp.get("pid", {}).get("iae")
    base = comp.get("baseline", {}).get("iae")
    return {"status": run.status, "reason": run.reason, "costs": costs,
            "best_cost": out.get("best_cost"), "initial_iae": initial, "best_iae": best,
            "baseline_iae": base, "eta": request["eta"],
            "gradient": (out.get("gradient") or {}).get("type", "jacobian"),
            "best_trajectory": out.get("best_trajectory")}


def _total(v: Any) -> float | None:
    return float(sum(v)) if isinstance(v, list) else None


def fmt_iae(v: Any) -> str:
    if isinstance(v, list):
        return f"{sum(v):.4g} ({', '.join(f'{x:.3g}' for x in v)})"
    return str(v) if v is not None else "—"


def table(rows: list[dict[str, Any]]) -> str:
    head = ("| case | gradient | η | end | episodes | cost first → best | IAE initial | "
            "IAE best (per output) | initial / best | IAE LQR baseline |")
    lines = [head, "|" + " --- |" * 10]
    for r in rows:
        res = r["result"]
        ratio = "—"
        ti, tb = _total(res.get("initial_iae")), _total(res.get("best_iae"))
        if ti is not None and tb:
            ratio = f"{ti / tb:.1f}×"
        costs = res["costs"]
        cost = f"{costs[0]:.4g} → {min(costs):.4g}" if costs else "—"
        end = res["status"] if res["status"] != "refused" else "refused (422)"
        lines.append(
            f"| {r['case']} | {r['label']} | {res.get('eta', '—')} | {end} | {len(costs)} | "
            f"{cost} | {fmt_iae(res.get('initial_iae'))} | {fmt_iae(res.get('best_iae'))} | "
            f"{ratio} | {fmt_iae(res.get('baseline_iae'))} |")
    return "\n".join(lines)


def figures(rows: list[dict[str, Any]], out_dir: Path) -> list[Path]:
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        print("(matplotlib is not installed: no figures)", file=sys.stderr)
        return []
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    by_case: dict[str, list[dict[str, Any]]] = {}
    for r in rows:
        by_case.setdefault(r["case"], []).append(r)
    for case, items in by_case.items():
        fig, ax = plt.subplots(figsize=(6, 3.2))
        for r in items:
            costs = r["result"]["costs"]
            if costs:
                ax.semilogy(range(1, len(costs) + 1), costs, marker=".", label=r["label"])
        ax.set_xlabel("episode")
        ax.set_ylabel("episode cost")
        ax.set_title(f"{case}: cost per episode")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        slug = "".join(ch if ch.isalnum() else "-" for ch in case.lower()).strip("-")
        path = out_dir / f"gradient-{slug}.svg"
        fig.savefig(path, metadata={"Date": None})
        plt.close(fig)
        written.append(path)
    return written


def scan(body: dict[str, Any], factors: tuple[float, ...] = (3.0, 1.0 / 3.0)) -> list[str]:
    """What η × each factor does (end, episodes, IAE best)."""
    lines = []
    for f in factors:
        b = {**body, "eta": body.get("eta", 1.0) * f}
        res = run_case(b)
        lines.append(f"    η = {b['eta']:.3g}: {res['status']}, {len(res['costs'])} episodes, "
                     f"IAE best {fmt_iae(res.get('best_iae'))}")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scan", action="store_true", help="also run each session at η×3 and η/3")
    ap.add_argument("--figures", type=Path, default=None, help="write SVG figures here")
    ap.add_argument("--only", default=None, help="run only the cases whose name contains this")
    args = ap.parse_args(argv)
    rows = []
    for case, label, name in CASES:
        if args.only and args.only.lower() not in case.lower():
            continue
        body = load(name)
        result = run_case(body)
        rows.append({"case": case, "label": label, "file": name, "body": body, "result": result})
        print(f"{case:18s} {label:18s} {result['status']:12s} {len(result['costs']):3d} episodes "
              f"IAE best {fmt_iae(result.get('best_iae'))}", file=sys.stderr)
        if result["status"] == "refused":
            print(f"    refused: {result['reason'][:160]}", file=sys.stderr)
        if args.scan and result["status"] != "refused":
            for line in scan(body):
                print(line, file=sys.stderr)
    print(table(rows))
    seen = set()
    for r in rows:
        pid = plant_id(r["body"])
        if pid in seen or pid not in EXTRA_BASELINES:
            continue
        seen.add(pid)
        for name, ctrl in EXTRA_BASELINES[pid]:
            print(f"\n{r['case']}, {name}: IAE {fmt_iae(iae_of(r['body'], ctrl))}")
    if args.figures is not None:
        for path in figures(rows, args.figures):
            print(f"wrote {path}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
