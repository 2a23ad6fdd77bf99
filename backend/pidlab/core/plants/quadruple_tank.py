"""Johansson's quadruple tank (IEEE TCST 2000): nonlinear, with operating points P− and P+."""

from __future__ import annotations

import copy
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from pidlab.core.errors import ParameterError
from pidlab.core.plants.base import KernelModel, LinearModel, Plant, Signal
from pidlab.core.plants.quadruple_tank_dynamics import TankParameters

G = 981.0  # cm/s²
AREA = np.array([28.0, 32.0, 28.0, 32.0])  # A1..A4, cm²
OUTLET = np.array([0.071, 0.057, 0.071, 0.057])  # a1..a4, cm²
TANK_HEIGHT = 20.0  # cm
DT = 1.0  # s
SUBSTEPS = 10  # RK4 steps per sample
PUMP_RANGE = (0.0, 10.0)  # V: a pump cannot run backwards


@dataclass(frozen=True)
class OperatingPoint:
    """Pump voltages v [V], pump gains k [cm³/(V·s)] and valve splits γ of one setting."""

    name: str
    v: tuple[float, float]
    k: tuple[float, float]
    gamma: tuple[float, float]
    published_levels: tuple[float, float, float, float]


OPERATING_POINTS = {
    "P-": OperatingPoint("P-", (3.00, 3.00), (3.33, 3.35), (0.70, 0.60), (12.4, 12.7, 1.8, 1.4)),
    "P+": OperatingPoint("P+", (3.15, 3.15), (3.14, 3.29), (0.43, 0.34), (12.6, 13.0, 4.8, 4.9)),
}
_ALIASES = {"P-": "P-", "P−": "P-", "p-": "P-", "minimum-phase": "P-", "P+": "P+", "p+": "P+",
            "non-minimum-phase": "P+"}


class QuadrupleTank(Plant):
    """Levels h1..h4 [cm] of four coupled tanks fed by two pumps [V]; outputs h1, h2.

    Pump voltages are clipped to 0–10 V (the applied input a trajectory reports).
    """

    id = "quadruple-tank"
    inputs = (Signal("pump 1", "V"), Signal("pump 2", "V"))
    outputs = (Signal("h1", "cm"), Signal("h2", "cm"))
    states = (Signal("h1", "cm"), Signal("h2", "cm"), Signal("h3", "cm"), Signal("h4", "cm"))
    dt = DT
    linear = False
    divergence_limit = 1e6
    parameters = ({
        "name": "operating_point", "label": "Operating point", "type": "choice", "default": "P-",
        "choices": [{"value": "P-", "label": "P− (minimum phase)"},
                    {"value": "P+", "label": "P+ (non-minimum phase)"}],
    },)

    def __init__(self, params: dict[str, Any] | None = None) -> None:
        params = dict(params or {})
        unknown = set(params) - {"operating_point"}
        if unknown:
            name = sorted(unknown)[0]
            raise ParameterError(
                f"unknown quadruple-tank parameter {name!r}; the only one is 'operating_point'",
                ("params", name),
            )
        raw = params.get("operating_point", "P-")
        key = _ALIASES.get(raw) if isinstance(raw, str) else None
        if key is None:
            raise ParameterError(
                "operating_point must be 'P-' (minimum phase) or 'P+' (non-minimum phase)",
                ("params", "operating_point"),
            )
        self.op = OPERATING_POINTS[key]
        self.params = {"operating_point": key}
        phase = "minimum phase" if key == "P-" else "non-minimum phase"
        self.name = f"Quadruple tank, {key} ({phase})"
        self.v_op = np.array(self.op.v)
        self.h_op = self.steady_state(self.v_op)

    def kernel_model(self) -> KernelModel:
        k1, k2 = self.op.k
        g1, g2 = self.op.gamma
        A1, A2, A3, A4 = (float(a) for a in AREA)
        a1, a2, a3, a4 = (float(a) for a in OUTLET)
        dynamics = TankParameters(A1=A1, A2=A2, A3=A3, A4=A4, a1=a1, a2=a2, a3=a3, a4=a4,
                                  g=G, k1=k1, k2=k2, gamma1=g1, gamma2=g2,
                                  height=TANK_HEIGHT, substeps=SUBSTEPS)
        return KernelModel(dynamics, np.eye(2, 4), u_lo=np.full(2, PUMP_RANGE[0]),
                           u_hi=np.full(2, PUMP_RANGE[1]))

    def steady_state(self, u0: np.ndarray) -> np.ndarray:
        k1, k2 = self.op.k
        g1, g2 = self.op.gamma
        v1, v2 = np.maximum(np.asarray(u0, dtype=float), 0.0)
        flow3 = (1 - g2) * k2 * v2
        flow4 = (1 - g1) * k1 * v1
        flow1 = g1 * k1 * v1 + flow3
        flow2 = g2 * k2 * v2 + flow4
        flows = np.array([flow1, flow2, flow3, flow4])
        with np.errstate(over="ignore"):  # absurd voltages overflow to inf, then clip to full
            h = (flows / OUTLET) ** 2 / (2 * G)
        return np.asarray(np.clip(h, 0.0, TANK_HEIGHT), dtype=float)

    def linearization(self, u0: np.ndarray | None = None) -> LinearModel:
        v = self.v_op if u0 is None else np.asarray(u0, dtype=float)
        h = np.maximum(self.steady_state(v), 1e-6)
        t = AREA / OUTLET * np.sqrt(2 * h / G)  # time constants T_i [s]
        k1, k2 = self.op.k
        g1, g2 = self.op.gamma
        a = np.diag(-1 / t)
        a[0, 2] = AREA[2] / (AREA[0] * t[2])
        a[1, 3] = AREA[3] / (AREA[1] * t[3])
        b = np.array(
            [
                [g1 * k1 / AREA[0], 0.0],
                [0.0, g2 * k2 / AREA[1]],
                [0.0, (1 - g2) * k2 / AREA[2]],
                [(1 - g1) * k1 / AREA[3], 0.0],
            ]
        )
        return LinearModel(a, b, np.eye(2, 4), np.zeros((2, 2)))

    def uncertain_parameters(self) -> dict[str, float]:
        """The pump gains k1, k2 [cm³/(V·s)] and valve splits γ1, γ2 of the operating point."""
        (k1, k2), (g1, g2) = self.op.k, self.op.gamma
        return {"k1": k1, "k2": k2, "gamma1": g1, "gamma2": g2}

    def with_parameters(self, values: dict[str, float]) -> QuadrupleTank:
        """This tank with other pump gains or valve splits (a gain > 0, a split in (0, 1))."""
        now = self.uncertain_parameters()
        unknown = set(values) - set(now)
        if unknown:
            raise ParameterError(f"unknown tank parameter {sorted(unknown)[0]!r}", ("params",))
        new = {**now, **{k: float(v) for k, v in values.items()}}
        for name in ("k1", "k2"):
            if not new[name] > 0:
                raise ParameterError(f"{name} = {new[name]:.4g}: a pump gain must be positive",
                                     ("params", name))
        for name in ("gamma1", "gamma2"):
            if not 0 < new[name] < 1:
                raise ParameterError(f"{name} = {new[name]:.4g}: a valve split must be between "
                                     "0 and 1", ("params", name))
        other = copy.copy(self)
        other.op = replace(self.op, k=(new["k1"], new["k2"]), gamma=(new["gamma1"], new["gamma2"]))
        other.h_op = other.steady_state(other.v_op)
        return other

    def probe_initial_state(self, u0: np.ndarray) -> np.ndarray:
        """A tank probe starts settled at ``u0`` (waiting minutes for the levels is pointless)."""
        return self.steady_state(u0)

    def defaults(self) -> dict[str, Any]:
        y_op = self.h_op[:2]
        return {
            "scenario": {
                "duration": 600.0,
                "control_start": 20.0,
                "x0": self.h_op.tolist(),
                "u0": self.v_op.tolist(),
                "reference": (y_op + np.array([1.0, 0.0])).tolist(),
                "disturbance": {"type": "step", "time": 300.0, "amplitude": [0.0, -0.3]},
                "noise_std": [0.0, 0.0],
                "seed": 0,
            },
            "scenario_name": "setpoint-step",
            "probe": {"u0": self.v_op.tolist(), "delta_u": [0.5, 0.5], "settle_time": 5.0,
                      "spacing": 200.0},
            "session": {
                "weights": {"W_P": [1.0, 1.0], "W_I": [0.01, 0.01], "W_D": [0.0, 0.0]},
                "eta": 1.0,
                "max_episodes": 52,
            },
            "lqr": {"type": "lqr", "Q": np.diag([10.0, 10.0, 1.0, 1.0]).tolist(),
                    "R": np.eye(2).tolist()},
            "operating_point": {
                "name": self.op.name,
                "v": list(self.op.v),
                "k": list(self.op.k),
                "gamma": list(self.op.gamma),
                "levels": self.h_op.tolist(),
                "published_levels": list(self.op.published_levels),
            },
        }
