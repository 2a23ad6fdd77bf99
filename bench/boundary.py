"""Benchmark: the measured η boundary of the paper session vs a brute-force scan at equal resolution.

Run: ``python bench/boundary.py [--repeats 5]``. The ladder-and-bisection search
(``pidlab.core.boundary.measure``) and a plain scan of η on a 5 % geometric grid over the
same six decades above the chosen η (stopping at the first divergence) are timed in the
same run; the ratio is what matters, since absolute times vary between machines.
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

from pidlab.core import boundary, jobs


def scan(run: jobs.SessionRun, decades: int = boundary.DECADES,
         resolution: float = boundary.RESOLUTION) -> float:
    """The first η on a geometric grid that diverges (the brute-force answer)."""
    eta0 = run.law.eta
    steps = int(np.ceil(decades * np.log(10) / np.log1p(resolution)))
    for eta in eta0 * (1 + resolution) ** np.arange(steps + 1):
        if boundary.run_learning(run, float(eta)).diverged:
            return float(eta)
    return float("inf")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    run = jobs.prepare_session({"plant": "catamaran"})
    boundary.measure(run)  # compile and warm up
    measured, scanned = [], []
    result: dict = {}
    first = float("nan")
    for _ in range(args.repeats):
        t = time.perf_counter()
        result = boundary.measure(run)
        measured.append(time.perf_counter() - t)
        t = time.perf_counter()
        first = scan(run)
        scanned.append(time.perf_counter() - t)
    m, s = statistics.median(measured), statistics.median(scanned)
    print(f"paper session: boundary η = {result['eta_boundary']:.4g}, diverges at "
          f"{result['diverges_at']['eta']:.4g} (episode {result['diverges_at']['episode']}); "
          f"brute-force scan's first divergence {first:.4g}")
    print(f"ladder + bisection {m * 1e3:.1f} ms ({len(result['trials'])} runs), "
          f"scan {s * 1e3:.1f} ms; scan / search = {s / m:.1f}x")


if __name__ == "__main__":
    main()
