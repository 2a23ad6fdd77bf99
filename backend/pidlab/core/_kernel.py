"""The compiled closed-loop engine: one episode of plant + controller (+ learning) per call.

This is pidlab's hot loop, compiled with numba (``cache=True`` keeps the machine code on
disk, ``nogil=True`` lets sessions run in parallel threads). Dimensions are tiny (n ≤ 50,
p, q ≤ 10), so explicit loops beat numpy calls here. Everything else in the core is
plain numpy around it; ``pidlab.core.simulate`` is the only caller.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from pidlab.core.plants.base import KIND_QUADRUPLE_TANK

OK = 0
NON_FINITE = 1
OUTPUT_LIMIT = 2
INPUT_LIMIT = 3
COST_LIMIT = 4


@njit(cache=True, nogil=True)
def _tank_rhs(h, v, prm, out):  # pragma: no cover - compiled
    # prm: A1..A4, a1..a4, g, k1, k2, gamma1, gamma2, height, substeps
    g = prm[8]
    q0 = prm[4] * math.sqrt(2.0 * g * max(h[0], 0.0))
    q1 = prm[5] * math.sqrt(2.0 * g * max(h[1], 0.0))
    q2 = prm[6] * math.sqrt(2.0 * g * max(h[2], 0.0))
    q3 = prm[7] * math.sqrt(2.0 * g * max(h[3], 0.0))
    k1, k2, g1, g2 = prm[9], prm[10], prm[11], prm[12]
    out[0] = (-q0 + q2 + g1 * k1 * v[0]) / prm[0]
    out[1] = (-q1 + q3 + g2 * k2 * v[1]) / prm[1]
    out[2] = (-q2 + (1.0 - g2) * k2 * v[1]) / prm[2]
    out[3] = (-q3 + (1.0 - g1) * k1 * v[0]) / prm[3]


@njit(cache=True, nogil=True)
def _tank_step(x, v, prm, dt, xn):  # pragma: no cover - compiled
    """RK4 with substeps over one sample, pumps held; levels clamped to [0, height]."""
    m = int(prm[14])
    hgt = prm[13]
    h = dt / m
    k1 = np.empty(4)
    k2 = np.empty(4)
    k3 = np.empty(4)
    k4 = np.empty(4)
    tmp = np.empty(4)
    cur = x.copy()
    for _ in range(m):
        _tank_rhs(cur, v, prm, k1)
        for i in range(4):
            tmp[i] = cur[i] + 0.5 * h * k1[i]
        _tank_rhs(tmp, v, prm, k2)
        for i in range(4):
            tmp[i] = cur[i] + 0.5 * h * k2[i]
        _tank_rhs(tmp, v, prm, k3)
        for i in range(4):
            tmp[i] = cur[i] + h * k3[i]
        _tank_rhs(tmp, v, prm, k4)
        for i in range(4):
            val = cur[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
            cur[i] = min(max(val, 0.0), hgt)
    for i in range(4):
        xn[i] = cur[i]


@njit(cache=True, nogil=True)
def run_episode(  # pragma: no cover - compiled
    kind, Phi, Gamma, H, prm, u_lo, u_hi, dt,
    x0, u0, u_base, x_target, ref, dist, noise, k_on,
    Kp, Ki, Kd, Kx, u_min, u_max, saturate, anti_windup,
    learn, Jt, WP, WI, WD, eta,
    limit, cost_limit,
    Y, U,
):
    """Run one episode; learn the PID gains in place when ``learn``.

    Shapes: Phi (n, n), Gamma (n, p), H (q, n), ref/noise (N, q), dist (N, p),
    Kp/Ki/Kd (p, q), Kx (p, n), Jt (p, q) = Ĵᵀ, WP/WI/WD (q,) diagonals;
    u_lo/u_hi (p,) are the actuator's physical range: the applied input (command plus
    disturbance) is clipped to it after the divergence checks, and while it is clipped
    the PID integral is held (conditional integration), as with the controller's own
    saturation when ``anti_windup``.
    Y (N, q) and U (N, p) are filled with the measured output and the applied input.

    Returns (status, k_end, cost): ``k_end`` is the number of valid rows in Y and U
    (N when status is OK), ``cost`` the episode cost Σ (C_P + C_I + C_D) over the
    control window (eqs. 23-25, evaluated at every t_{n+1} once control is on).
    """
    N = ref.shape[0]
    n = x0.shape[0]
    p = u0.shape[0]
    q = ref.shape[1]
    x = x0.copy()
    xn = np.empty(n)
    y = np.empty(q)
    e = np.empty(q)
    e_prev = np.zeros(q)
    eI = np.zeros(q)
    eI_prev = np.zeros(q)
    ed = np.zeros(q)
    ed_prev = np.zeros(q)
    u = np.empty(p)
    gP = np.empty(p)
    gI = np.empty(p)
    gD = np.empty(p)
    cost = 0.0
    for k in range(N):
        # measure
        for i in range(q):
            acc = 0.0
            for j in range(n):
                acc += H[i, j] * x[j]
            y[i] = acc + noise[k, i]
            if not math.isfinite(y[i]):
                return NON_FINITE, k, cost
            if abs(y[i]) > limit:
                return OUTPUT_LIMIT, k, cost
            Y[k, i] = y[i]
            e[i] = ref[k, i] - y[i]
        if k == 0:
            for i in range(q):
                e_prev[i] = e[i]
        if k >= k_on:
            for i in range(q):
                eI[i] = eI_prev[i] + e[i] * dt if k > k_on else e[i] * dt
                ed[i] = (e[i] - e_prev[i]) / dt
            if k > k_on:
                c = 0.0
                for i in range(q):
                    c += WP[i] * e[i] * e[i] + WI[i] * eI[i] * eI[i] + WD[i] * ed[i] * ed[i]
                cost += 0.5 * c
                if not math.isfinite(cost):
                    return NON_FINITE, k, cost
                if cost > cost_limit:
                    return COST_LIMIT, k, cost
                if learn:
                    # eqs. 27, 29, 31: ΔK = η Ĵᵀ W e(t_{n+1}) eᵀ(t_n)
                    for a in range(p):
                        sP = 0.0
                        sI = 0.0
                        sD = 0.0
                        for i in range(q):
                            sP += Jt[a, i] * WP[i] * e[i]
                            sI += Jt[a, i] * WI[i] * eI[i]
                            sD += Jt[a, i] * WD[i] * ed[i]
                        gP[a] = eta * sP
                        gI[a] = eta * sI
                        gD[a] = eta * sD
                    for a in range(p):
                        for b in range(q):
                            Kp[a, b] += gP[a] * e_prev[b]
                            Ki[a, b] += gI[a] * eI_prev[b]
                            Kd[a, b] += gD[a] * ed_prev[b]
            # control law (eq. 22) plus state feedback for LQR
            clipped = False
            for a in range(p):
                acc = u_base[a]
                for b in range(q):
                    acc += Kp[a, b] * e[b] + Ki[a, b] * eI[b] + Kd[a, b] * ed[b]
                for j in range(n):
                    acc -= Kx[a, j] * (x[j] - x_target[j])
                if saturate:
                    if acc < u_min[a]:
                        acc = u_min[a]
                        clipped = True
                    elif acc > u_max[a]:
                        acc = u_max[a]
                        clipped = True
                u[a] = acc
            hold = clipped and anti_windup
        else:
            hold = False
            for a in range(p):
                u[a] = u0[a]
        for a in range(p):
            u[a] += dist[k, a]
            if not math.isfinite(u[a]):
                return NON_FINITE, k, cost
            if abs(u[a]) > limit:
                return INPUT_LIMIT, k, cost
            if u[a] < u_lo[a] or u[a] > u_hi[a]:
                u[a] = min(max(u[a], u_lo[a]), u_hi[a])
                hold = hold or k >= k_on  # the actuator saturated: no windup either
            U[k, a] = u[a]
        if hold:
            # conditional integration: hold the integral while the input is clipped
            for i in range(q):
                eI[i] = eI_prev[i] if k > k_on else 0.0
        # advance the plant one sample
        if kind == KIND_QUADRUPLE_TANK:
            _tank_step(x, u, prm, dt, xn)
        else:
            for i in range(n):
                acc = 0.0
                for j in range(n):
                    acc += Phi[i, j] * x[j]
                for a in range(p):
                    acc += Gamma[i, a] * u[a]
                xn[i] = acc
        for i in range(n):
            x[i] = xn[i]
        for i in range(q):
            e_prev[i] = e[i]
            eI_prev[i] = eI[i]
            ed_prev[i] = ed[i]
    return OK, N, cost
