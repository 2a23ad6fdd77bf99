"""The quadruple tank's physics for the engine: Johansson's four level equations, stepped by RK4.

    A1 dh1/dt = −a1 √(2g h1) + a3 √(2g h3) + γ1 k1 v1
    A2 dh2/dt = −a2 √(2g h2) + a4 √(2g h4) + γ2 k2 v2
    A3 dh3/dt = −a3 √(2g h3) + (1 − γ2) k2 v2
    A4 dh4/dt = −a4 √(2g h4) + (1 − γ1) k1 v1

(docs/paper.md §8; levels h [cm], pump voltages v [V]). The engine holds the pumps over a
sample and calls :func:`step`; ``QuadrupleTank.kernel_model`` builds the parameters.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from pidlab.core.engine import register_dynamics


class TankParameters(NamedTuple):
    """Johansson's notation: cross-sections A_i and outlet areas a_i [cm²], gravity g [cm/s²],
    pump gains k_i [cm³/(V·s)], valve splits γ_i, the tanks' height [cm], and the number of
    RK4 substeps per sample."""

    A1: float
    A2: float
    A3: float
    A4: float
    a1: float
    a2: float
    a3: float
    a4: float
    g: float
    k1: float
    k2: float
    gamma1: float
    gamma2: float
    height: float
    substeps: int


@njit(inline="always")
def level_rates(p, h, v, out):  # pragma: no cover - compiled
    """out ← dh/dt of the four equations (a tank below its outlet gives no outflow)."""
    q1 = p.a1 * math.sqrt(2.0 * p.g * max(h[0], 0.0))
    q2 = p.a2 * math.sqrt(2.0 * p.g * max(h[1], 0.0))
    q3 = p.a3 * math.sqrt(2.0 * p.g * max(h[2], 0.0))
    q4 = p.a4 * math.sqrt(2.0 * p.g * max(h[3], 0.0))
    out[0] = (-q1 + q3 + p.gamma1 * p.k1 * v[0]) / p.A1
    out[1] = (-q2 + q4 + p.gamma2 * p.k2 * v[1]) / p.A2
    out[2] = (-q3 + (1.0 - p.gamma2) * p.k2 * v[1]) / p.A3
    out[3] = (-q4 + (1.0 - p.gamma1) * p.k1 * v[0]) / p.A4


@register_dynamics(TankParameters)
@njit(cache=True, nogil=True)
def step(p, x, v, dt, x_next):  # pragma: no cover - compiled
    """x_next ← the levels one sample after x: RK4 in ``p.substeps`` steps, pumps held,
    each level clamped to [0, height] after every substep (a tank cannot go below empty
    or hold more than full)."""
    h = dt / p.substeps
    k1 = np.empty(4)
    k2 = np.empty(4)
    k3 = np.empty(4)
    k4 = np.empty(4)
    tmp = np.empty(4)
    cur = x.copy()
    for _ in range(p.substeps):
        level_rates(p, cur, v, k1)
        for i in range(4):
            tmp[i] = cur[i] + 0.5 * h * k1[i]
        level_rates(p, tmp, v, k2)
        for i in range(4):
            tmp[i] = cur[i] + 0.5 * h * k2[i]
        level_rates(p, tmp, v, k3)
        for i in range(4):
            tmp[i] = cur[i] + h * k3[i]
        level_rates(p, tmp, v, k4)
        for i in range(4):
            val = cur[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            cur[i] = min(max(val, 0.0), p.height)
    for i in range(4):
        x_next[i] = cur[i]
