"""Independent references: the paper's printed numbers and plain numpy/scipy re-derivations.

Nothing here imports pidlab. The numbers are copied from docs/paper.md (equation
numbers are the paper's); the functions recompute from those equations what the core
computes, by a different route (scipy's matrix exponential instead of python-control's
``sample_system``, the tank equations written out again, closed-loop matrices by hand).
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import expm

# -- docs/paper.md §6: the hydrofoil catamaran (column-order typo corrected) ----------------------
CAT_A = np.array(
    [
        [0.0, 1.0, 0.0, 0.0],
        [-109.21, -4.19, -5.69, -0.24],
        [0.0, 0.0, 0.0, 1.0],
        [-26.45, -3.54, -94.10, -6.43],
    ]
)
CAT_B = np.array([[0.0, 0.0], [1.68, 1.30], [0.0, 0.0], [-5.91, 7.61]])
CAT_C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
CAT_DT = 0.01

#: steady state for u = (10°, 10°), recomputed in docs/paper.md §6 (4 decimals)
STEADY_Y_10_10 = np.array([0.2674, 0.1055])
#: eq. 35 and eq. 36
Q_EQ35 = np.diag([500.0, 50.0, 100.0, 10.0])
R_EQ35 = np.diag([1.0, 0.8])
K_EQ36 = np.array([[3.06, 4.76, -3.16, -1.68], [4.39, 3.59, 3.66, 2.42]])
#: poles of the eq. 36 LQR loop (docs/paper.md §7)
LQR_POLES = np.array([-30.1, -8.4 + 7.0j, -8.4 - 7.0j, -4.6])
#: §5: the probe protocol and what the paper printed for it
PAPER_PROBE = {"u0": [10.0, 10.0], "delta_u": [20.0, 30.0], "settle_time": 4.0, "spacing": 3.0}
PROBE_Y0 = np.array([0.2675, 0.1055])
PROBE_Y_AFTER = np.array([[0.2692, 0.0997], [0.2694, 0.1165]])
J_EQ33 = 1e-2 * np.array([[0.0083, 0.0063], [-0.0290, 0.0369]])
#: §6: 100·C·B_d at Δt = 0.01 s, to 4 decimals
CBD_TIMES_100 = np.array([[0.0083, 0.0064], [-0.0290, 0.0371]])
#: eq. 39 weights (diagonals), eq. 40 gains and the loop poles they give (§7)
W_P_EQ39 = [100.0, 5000.0]
W_D_EQ39 = [100.0, 1.0]
KP_EQ40 = np.array([[94.47, -128.88], [73.48, 164.43]])
KD_EQ40 = np.array([[9.01, -11.94], [7.01, 15.23]])
PD_POLES_EQ40 = np.array([-181.0, -14.2 + 12.7j, -14.2 - 12.7j, -11.6])
#: §7: IAE over 5–15 s on paper-wave, learned PD vs eq. 36 LQR ("about")
IAE_PD = np.array([0.25, 0.10])
IAE_LQR = np.array([0.63, 1.1])

PAPER_WAVE = {"type": "wave", "amplitude": [5.0, 5.0], "frequency": 0.8, "phase": [0.0, 1.0]}


def paper_session_body(**overrides: object) -> dict:
    """docs/paper.md §7's learning experiment as a session body (Ĵ = eq. 33, eq. 39 weights)."""
    body = {
        "plant": "catamaran",
        "scenario": {"duration": 15.0, "control_start": 5.0, "disturbance": PAPER_WAVE},
        "weights": {"W_P": W_P_EQ39, "W_I": [0.0, 0.0], "W_D": W_D_EQ39},
        "eta": 1.0,
        "jacobian": J_EQ33.tolist(),
        "max_episodes": 52,
    }
    body.update(overrides)
    return body


def wave_body(amplitude: float, **overrides: object) -> dict:
    """The paper session with a stronger wave (§7: 10° drives the loop unstable)."""
    scenario = {"disturbance": {**PAPER_WAVE, "amplitude": [amplitude, amplitude]}}
    return paper_session_body(scenario=scenario, **overrides)


def zoh_expm(a: np.ndarray, b: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order hold by expm([[A, B], [0, 0]]·dt) (Van Loan), independent of python-control."""
    n, p = b.shape
    m = np.zeros((n + p, n + p))
    m[:n, :n] = a
    m[:n, n:] = b
    e = expm(m * dt)
    return e[:n, :n], e[:n, n:]


def continuous_pd_matrix(a, b, c, kp, kd):
    """A − B(Kp C + Kd C A): u = Kp e + Kd ė with e = −y, ė = −C(Ax + Bu) = −CAx when CB = 0."""
    return a - b @ (kp @ c + kd @ c @ a)


def discrete_pd_matrix(phi, gamma, c, kp, kd, dt):
    """Closed loop of u_k = Kp e_k + Kd (e_k − e_{k−1})/dt on the state [x_k; y_{k−1}]."""
    q = c.shape[0]
    top = np.hstack([phi - gamma @ (kp + kd / dt) @ c, gamma @ kd / dt])
    bottom = np.hstack([c, np.zeros((q, q))])
    return np.vstack([top, bottom])


# -- docs/paper.md §8: Johansson's quadruple tank ----------------------------------------------
TANK_AREA = np.array([28.0, 32.0, 28.0, 32.0])
TANK_OUTLET = np.array([0.071, 0.057, 0.071, 0.057])
GRAVITY = 981.0
TANK_HEIGHT = 20.0
TANK_POINTS = {
    # name: v, k, gamma, published levels
    "P-": ((3.00, 3.00), (3.33, 3.35), (0.70, 0.60), (12.4, 12.7, 1.8, 1.4)),
    "P+": ((3.15, 3.15), (3.14, 3.29), (0.43, 0.34), (12.6, 13.0, 4.8, 4.9)),
}


def tank_rhs(h: np.ndarray, v: np.ndarray, k, gamma) -> np.ndarray:
    """dh/dt from the four equations of docs/paper.md §8 (levels inside the tanks, h ≥ 0)."""
    a1, a2, a3, a4 = TANK_OUTLET
    A1, A2, A3, A4 = TANK_AREA
    r = np.sqrt(2 * GRAVITY * np.maximum(h, 0.0))
    return np.array(
        [
            (-a1 * r[0] + a3 * r[2] + gamma[0] * k[0] * v[0]) / A1,
            (-a2 * r[1] + a4 * r[3] + gamma[1] * k[1] * v[1]) / A2,
            (-a3 * r[2] + (1 - gamma[1]) * k[1] * v[1]) / A3,
            (-a4 * r[3] + (1 - gamma[0]) * k[0] * v[0]) / A4,
        ]
    )


def tank_steady_state(v, k, gamma) -> np.ndarray:
    """Levels where the §8 equations are at rest: outflow a_i√(2g h_i) equals inflow."""
    v1, v2 = v
    q3 = (1 - gamma[1]) * k[1] * v2
    q4 = (1 - gamma[0]) * k[0] * v1
    inflow = np.array([gamma[0] * k[0] * v1 + q3, gamma[1] * k[1] * v2 + q4, q3, q4])
    return (inflow / TANK_OUTLET) ** 2 / (2 * GRAVITY)


def numerical_jacobian(f, x: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """Central-difference Jacobian of f at x."""
    cols = []
    for i in range(x.shape[0]):
        dx = np.zeros_like(x)
        dx[i] = step
        cols.append((f(x + dx) - f(x - dx)) / (2 * step))
    return np.array(cols).T
