"""The hydrofoil catamaran of the paper (eq. 34, with the column-order typo corrected)."""

from __future__ import annotations

from typing import Any

import numpy as np

from pidlab.core.plants.base import KernelModel, LinearModel, Plant, Signal

# docs/paper.md §6: the model that reproduces the paper's own numbers.
A = np.array(
    [
        [0.0, 1.0, 0.0, 0.0],
        [-109.21, -4.19, -5.69, -0.24],
        [0.0, 0.0, 0.0, 1.0],
        [-26.45, -3.54, -94.10, -6.43],
    ]
)
B = np.array([[0.0, 0.0], [1.68, 1.30], [0.0, 0.0], [-5.91, 7.61]])
C = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])
D = np.zeros((2, 2))
DT = 0.01

#: Eq. 35 weights and eq. 36 gain of the paper's LQR.
LQR_Q = np.diag([500.0, 50.0, 100.0, 10.0])
LQR_R = np.diag([1.0, 0.8])
LQR_K_EQ36 = np.array([[3.06, 4.76, -3.16, -1.68], [4.39, 3.59, 3.66, 2.42]])
#: Eq. 33 (estimated Jacobian) and eq. 40 (learned PD gains).
JACOBIAN_EQ33 = 1e-2 * np.array([[0.0083, 0.0063], [-0.0290, 0.0369]])
KP_EQ40 = np.array([[94.47, -128.88], [73.48, 164.43]])
KD_EQ40 = np.array([[9.01, -11.94], [7.01, 15.23]])


class Catamaran(Plant):
    """Heave z [m] and pitch θ [deg] of a hydrofoil catamaran, bow/stern foil angles [deg]."""

    id = "catamaran"
    name = "Hydrofoil catamaran (Lim & Chung, eq. 34)"
    inputs = (Signal("bow foil", "deg"), Signal("stern foil", "deg"))
    outputs = (Signal("heave", "m"), Signal("pitch", "deg"))
    states = (
        Signal("heave", "m"),
        Signal("heave rate", "m/s"),
        Signal("pitch", "deg"),
        Signal("pitch rate", "deg/s"),
    )
    dt = DT
    linear = True
    divergence_limit = 1e4

    def __init__(self) -> None:
        self.params: dict[str, Any] = {}
        self._model = LinearModel(A, B, C, D)
        self._discrete = self.discrete_model()

    def linearization(self, u0: np.ndarray | None = None) -> LinearModel:
        return self._model

    def discrete_model(self, u0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        if hasattr(self, "_discrete"):
            return self._discrete
        return super().discrete_model(u0)

    def kernel_model(self) -> KernelModel:
        phi, gamma = self._discrete
        return KernelModel.linear(phi, gamma, C)

    def steady_state(self, u0: np.ndarray) -> np.ndarray:
        return np.asarray(np.linalg.solve(A, -B @ u0), dtype=float)

    def defaults(self) -> dict[str, Any]:
        return {
            "scenario": {
                "duration": 15.0,
                "control_start": 5.0,
                "x0": [0.0, 0.0, 0.0, 0.0],
                "u0": [0.0, 0.0],
                "reference": [0.0, 0.0],
                "disturbance": {
                    "type": "wave",
                    "amplitude": [5.0, 5.0],
                    "frequency": 0.8,
                    "phase": [0.0, 1.0],
                },
                "noise_std": [0.0, 0.0],
                "seed": 0,
            },
            "scenario_name": "paper-wave",
            "probe": {"u0": [10.0, 10.0], "delta_u": [20.0, 30.0], "settle_time": 4.0, "spacing": 3.0},
            "session": {
                "weights": {"W_P": [100.0, 5000.0], "W_I": [0.0, 0.0], "W_D": [100.0, 1.0]},
                "eta": 1.0,
                "max_episodes": 52,
            },
            "lqr": {"type": "lqr", "K": LQR_K_EQ36.tolist()},
            "paper": {
                "jacobian_eq33": JACOBIAN_EQ33.tolist(),
                "gains_eq40": {
                    "Kp": KP_EQ40.tolist(), "Ki": [[0.0, 0.0], [0.0, 0.0]], "Kd": KD_EQ40.tolist()
                },
                "lqr_Q_eq35": LQR_Q.tolist(),
                "lqr_R_eq35": LQR_R.tolist(),
            },
        }
