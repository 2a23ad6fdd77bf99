"""Benchmark: a 52-episode paper-wave learning session through pidlab's core vs a plain numpy loop.

Run: ``python bench/learning.py [--repeats 7]``. Prints both medians and their ratio
(goal: the core at least 20× faster). Both are measured in the same run, since the
machines are noisy and absolute times are not comparable between runs.

``numpy_reference_session`` is the plain numpy implementation of docs/paper.md §2-3 the
benchmark compares against; tests/core/test_learning.py also checks the core's
gains and costs against it, so it must stay a straightforward reading of the paper.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Any

import numpy as np
from scipy.linalg import expm

# docs/paper.md §6 and §7, written out here so the reference shares no code with pidlab.
A = np.array([[0, 1, 0, 0], [-109.21, -4.19, -5.69, -0.24], [0, 0, 0, 1], [-26.45, -3.54, -94.10, -6.43]])
B = np.array([[0, 0], [1.68, 1.30], [0, 0], [-5.91, 7.61]])
C = np.array([[1.0, 0, 0, 0], [0, 0, 1.0, 0]])
DT = 0.01
JACOBIAN_EQ33 = 1e-2 * np.array([[0.0083, 0.0063], [-0.0290, 0.0369]])
W_P, W_I, W_D, ETA = np.array([100.0, 5000.0]), np.zeros(2), np.array([100.0, 1.0]), 1.0

PAPER_BODY: dict[str, Any] = {
    "plant": "catamaran",
    "jacobian": JACOBIAN_EQ33.tolist(),
    "max_episodes": 52,
    "weights": {"W_P": W_P.tolist(), "W_I": W_I.tolist(), "W_D": W_D.tolist()},
    "eta": ETA,
}


def zoh(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order hold by the matrix exponential of [[A, B], [0, 0]] (scipy, not python-control)."""
    n, p = b.shape
    m = np.zeros((n + p, n + p))
    m[:n, :n], m[:n, n:] = a, b
    e = expm(m * dt)
    return e[:n, :n], e[:n, n:]


def paper_wave(amplitude: float = 5.0, duration: float = 15.0) -> np.ndarray:
    """w(t_k) of the paper-wave scenario: (N, 2)."""
    t = np.arange(int(round(duration / DT)) + 1) * DT
    return amplitude * np.sin(2 * np.pi * 0.8 * t[:, None] + np.array([0.0, 1.0]))


def numpy_reference_session(
    episodes: int = 52,
    amplitude: float = 5.0,
    control_start: float = 5.0,
    jacobian: np.ndarray = JACOBIAN_EQ33,
    weights: tuple[np.ndarray, np.ndarray, np.ndarray] = (W_P, W_I, W_D),
    eta: float = ETA,
) -> tuple[list[float], np.ndarray, np.ndarray, np.ndarray]:
    """Learn matrix PD(I) gains on paper-wave with plain numpy, one sample at a time.

    ``weights`` are the diagonals of W_P, W_I, W_D. Returns the episode costs and the
    final Kp, Ki, Kd (each (2, 2)).
    """
    w_p, w_i, w_d = weights
    phi, gamma = zoh(A, B, DT)
    w = paper_wave(amplitude)
    k_on = int(round(control_start / DT))
    jt = jacobian.T
    kp, ki, kd = np.zeros((2, 2)), np.zeros((2, 2)), np.zeros((2, 2))
    costs = []
    for _ in range(episodes):
        x = np.zeros(4)
        e_prev = ei_prev = ed_prev = np.zeros(2)
        cost = 0.0
        for k in range(w.shape[0]):
            e = -(C @ x)  # reference 0
            if k >= k_on:
                ei = (ei_prev if k > k_on else np.zeros(2)) + e * DT
                ed = (e - e_prev) / DT
                if k > k_on:
                    cost += 0.5 * (e @ (w_p * e) + ei @ (w_i * ei) + ed @ (w_d * ed))
                    kp = kp + eta * np.outer(jt @ (w_p * e), e_prev)
                    ki = ki + eta * np.outer(jt @ (w_i * ei), ei_prev)
                    kd = kd + eta * np.outer(jt @ (w_d * ed), ed_prev)
                u = kp @ e + ki @ ei + kd @ ed
            else:
                ei, ed = np.zeros(2), (e - e_prev) / DT if k else np.zeros(2)
                u = np.zeros(2)
            x = phi @ x + gamma @ (u + w[k])
            e_prev, ei_prev, ed_prev = e, ei, ed
        costs.append(cost)
    return costs, kp, ki, kd


def core_session() -> dict[str, Any]:
    """The same session through pidlab's core, as the API and CLI run it."""
    from pidlab.core import jobs

    run = jobs.prepare_session(PAPER_BODY)
    episodes = [record.to_dict() for record in run]
    return {"episodes": episodes, **run.outcome()}


def _median_time(fn: Any, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    start = time.perf_counter()
    core_session()  # loads (or compiles) the cached kernel
    warm = time.perf_counter() - start
    t_core = _median_time(core_session, args.repeats)
    t_numpy = _median_time(numpy_reference_session, max(3, args.repeats // 2))
    print(f"first core session (kernel load/compile included): {warm * 1e3:8.1f} ms")
    print(f"core session, 52 episodes (median of {args.repeats}):     {t_core * 1e3:8.1f} ms")
    print(f"plain numpy loop, 52 episodes:                    {t_numpy * 1e3:8.1f} ms")
    print(f"ratio numpy / core: {t_numpy / t_core:.1f}x (goal >= 20x)")


if __name__ == "__main__":
    main()
