"""The paper's equations, one compiled helper per group, inlined into the loop.

Notation of docs/paper.md: e = d − y, e_I the integral and e_d the difference of the error,
W_P, W_I, W_D diagonal weights (here their (q,) diagonals), Ĵ the estimated Jacobian,
η the learning rate; the loop is at sample t_{n+1} and ``*_prev`` hold t_n.

    measure        y = H x + noise, and the guard on y
    tracking_error e = d − y
    integral       e_I(t_{n+1}) = e_I(t_n) + e(t_{n+1}) Δt
    error_difference        e_d(t_{n+1}) = (e(t_{n+1}) − e(t_n)) / Δt
    measurement_difference  e_d = −Δy/Δt, the option of differentiating the measurement
    stage_cost     C_P + C_I + C_D                              eqs. 23-25
    learn          ΔK = η Ĵᵀ W e(t_{n+1}) eᵀ(t_n), for P, I, D   eqs. 27, 29, 31
    keep_gains     a copy of K_P, K_I, K_D at a kept sample (no arithmetic)
    remember       the ring of the last L regressors ξ = (e, e_I, e_d) for the delayed law
    learn_delayed  ΔK = η Σ_t M_tᵀ W e(t_{n+1}) ξᵀ(t_{n+1−h_t}): horizon / impulse gradient
    control_law    u = u_base + K_P e + K_I e_I + K_D e_d (− K_x (x − x*)), saturated   eq. 22
    actuate        u + disturbance, the guard on u, the actuator's physical range

Each is ``@njit(inline="always")``: numba pastes it into the loop, so splitting the
equations costs nothing at run time. The arithmetic is written in the same order as the
single-function engine it replaced, so results are bit for bit the same.
"""

from __future__ import annotations

import math

from numba import njit

from pidlab.core.engine.arguments import EpisodeStatus


@njit(inline="always")
def measure(H, x, noise, k, limit, y):  # pragma: no cover
    """y ← H x + noise(t_k); NON_FINITE or OUTPUT_LIMIT when the loop has blown up, else OK."""
    for i in range(y.shape[0]):
        acc = 0.0
        for j in range(x.shape[0]):
            acc += H[i, j] * x[j]
        y[i] = acc + noise[k, i]
        if not math.isfinite(y[i]):
            return EpisodeStatus.NON_FINITE
        if abs(y[i]) > limit:
            return EpisodeStatus.OUTPUT_LIMIT
    return EpisodeStatus.OK


@njit(inline="always")
def tracking_error(ref, k, y, e):  # pragma: no cover
    """e ← d(t_k) − y."""
    for i in range(e.shape[0]):
        e[i] = ref[k, i] - y[i]


@njit(inline="always")
def integral(e, eI_prev, dt, first, eI):  # pragma: no cover
    """e_I ← e_I(t_n) + e Δt, or e Δt at the integral's ``first`` sample."""
    for i in range(e.shape[0]):
        eI[i] = e[i] * dt if first else eI_prev[i] + e[i] * dt


@njit(inline="always")
def error_difference(e, e_prev, dt, ed):  # pragma: no cover
    """e_d ← (e(t_{n+1}) − e(t_n)) / Δt, the paper's backward difference."""
    for i in range(ed.shape[0]):
        ed[i] = (e[i] - e_prev[i]) / dt


@njit(inline="always")
def measurement_difference(y, y_prev, dt, ed):  # pragma: no cover
    """e_d ← −(y(t_{n+1}) − y(t_n)) / Δt: derivative on the measurement (no kick on a step of d)."""
    for i in range(ed.shape[0]):
        ed[i] = -(y[i] - y_prev[i]) / dt


@njit(inline="always")
def stage_cost(e, eI, ed, W_P, W_I, W_D):  # pragma: no cover
    """C_P + C_I + C_D = ½ (eᵀ W_P e + e_Iᵀ W_I e_I + e_dᵀ W_D e_d) at one sample (eqs. 23-25)."""
    c = 0.0
    for i in range(e.shape[0]):
        c += W_P[i] * e[i] * e[i] + W_I[i] * eI[i] * eI[i] + W_D[i] * ed[i] * ed[i]
    return 0.5 * c


@njit(inline="always")
def learn(gains, learning, e, eI, ed, e_prev, eI_prev, ed_prev, step):  # pragma: no cover
    """K ← K + η Ĵᵀ W e(t_{n+1}) eᵀ(t_n) for K_P (eq. 27), K_I (eq. 29) and K_D (eq. 31).

    ``step`` (3, p) is scratch for the three column vectors η Ĵᵀ W e(t_{n+1}).
    """
    Jt, W_P, W_I, W_D, eta = learning.Jt, learning.W_P, learning.W_I, learning.W_D, learning.eta
    Kp, Ki, Kd = gains
    p, q = Jt.shape
    for a in range(p):
        sP = 0.0
        sI = 0.0
        sD = 0.0
        for i in range(q):
            sP += Jt[a, i] * W_P[i] * e[i]
            sI += Jt[a, i] * W_I[i] * eI[i]
            sD += Jt[a, i] * W_D[i] * ed[i]
        step[0, a] = eta * sP
        step[1, a] = eta * sI
        step[2, a] = eta * sD
    for a in range(p):
        for b in range(q):
            Kp[a, b] += step[0, a] * e_prev[b]
            Ki[a, b] += step[1, a] * eI_prev[b]
            Kd[a, b] += step[2, a] * ed_prev[b]


@njit(inline="always")
def keep_gains(Kp, Ki, Kd, G, j):  # pragma: no cover
    """G[:, j] ← (K_P, K_I, K_D): the working gains at a kept sample (a copy, no arithmetic).

    The gains come as flat (p q,) views of the (p, q) matrices, ``G`` is (3, m, p q).
    """
    for o in range(Kp.shape[0]):
        G[0, j, o] = Kp[o]
        G[1, j, o] = Ki[o]
        G[2, j, o] = Kd[o]


@njit(inline="always")
def remember(ring, k, e, eI, ed):  # pragma: no cover
    """ring[k mod L] ← (e, e_I, e_d)(t_k): the regressors of the last L samples."""
    r = k % ring.shape[0]
    for i in range(e.shape[0]):
        ring[r, 0, i] = e[i]
        ring[r, 1, i] = eI[i]
        ring[r, 2, i] = ed[i]


@njit(inline="always")
def learn_delayed(gains, learning, e, eI, ed, ring, k, k_on, step):  # pragma: no cover
    """K ← K + η Σ_t M_tᵀ W e(t_k) ξᵀ(t_{k−h_t}) for K_P, K_I, K_D (docs/paper.md §3).

    Tap t is the matrix ``learning.Mt[t]`` (p, q) = M_tᵀ with the regressor ξ = e, e_I,
    e_d from h_t = ``learning.lags[t]`` samples back, read from ``ring`` (``remember``).
    A regressor from before control start ``k_on`` is skipped: the gains did not act
    then. One tap at lag 1 is :func:`learn`'s arithmetic in the same order, so the same
    bits.
    """
    Mt, lags = learning.Mt, learning.lags
    W_P, W_I, W_D, eta = learning.W_P, learning.W_I, learning.W_D, learning.eta
    Kp, Ki, Kd = gains
    m, p, q = Mt.shape
    L = ring.shape[0]
    for t in range(m):
        s = k - lags[t]
        if s < k_on:
            continue
        r = s % L
        for a in range(p):
            sP = 0.0
            sI = 0.0
            sD = 0.0
            for i in range(q):
                sP += Mt[t, a, i] * W_P[i] * e[i]
                sI += Mt[t, a, i] * W_I[i] * eI[i]
                sD += Mt[t, a, i] * W_D[i] * ed[i]
            step[0, a] = eta * sP
            step[1, a] = eta * sI
            step[2, a] = eta * sD
        for a in range(p):
            for b in range(q):
                Kp[a, b] += step[0, a] * ring[r, 0, b]
                Ki[a, b] += step[1, a] * ring[r, 1, b]
                Kd[a, b] += step[2, a] * ring[r, 2, b]


@njit(inline="always")
def control_law(law, gains, e, eI, ed, x, u):  # pragma: no cover
    """u ← u_base + K_P e + K_I e_I + K_D e_d − K_x (x − x*) (eq. 22 plus LQR feedback).

    With ``law.saturate`` the command is clipped to [u_min, u_max]; returns whether it was.
    """
    Kp, Ki, Kd = gains
    Kx, x_target, u_base, u_min, u_max = law.Kx, law.x_target, law.u_base, law.u_min, law.u_max
    saturate = law.saturate
    clipped = False
    for a in range(u.shape[0]):
        acc = u_base[a]
        for b in range(e.shape[0]):
            acc += Kp[a, b] * e[b] + Ki[a, b] * eI[b] + Kd[a, b] * ed[b]
        for j in range(x.shape[0]):
            acc -= Kx[a, j] * (x[j] - x_target[j])
        if saturate:
            if acc < u_min[a]:
                acc = u_min[a]
                clipped = True
            elif acc > u_max[a]:
                acc = u_max[a]
                clipped = True
        u[a] = acc
    return clipped


@njit(inline="always")
def actuate(u, dist, k, u_lo, u_hi, limit, applied):  # pragma: no cover
    """u ← u + disturbance(t_k), guarded, then clipped to the actuator's range [u_lo, u_hi].

    Writes the applied input to row k of ``applied``; returns (status, whether the
    actuator clipped).
    """
    clipped = False
    for a in range(u.shape[0]):
        u[a] += dist[k, a]
        if not math.isfinite(u[a]):
            return EpisodeStatus.NON_FINITE, clipped
        if abs(u[a]) > limit:
            return EpisodeStatus.INPUT_LIMIT, clipped
        if u[a] < u_lo[a] or u[a] > u_hi[a]:
            u[a] = min(max(u[a], u_lo[a]), u_hi[a])
            clipped = True
        applied[k, a] = u[a]
    return EpisodeStatus.OK, clipped
