"""A custom linear plant from the user's A, B, C, D (continuous or discrete)."""

from __future__ import annotations

from typing import Any

import numpy as np

from pidlab.core.errors import ParameterError
from pidlab.core.plants.base import (
    KIND_LINEAR,
    KernelModel,
    LinearModel,
    Plant,
    Signal,
    as_matrix,
    zoh,
)

MAX_STATES = 50
MAX_SIGNALS = 10
#: Larger model entries are a units problem, and overflow the discretisation or the LQR.
MAX_ENTRY = 1e9


class StateSpacePlant(Plant):
    """x⁺ = Φx + Γu, y = Hx; continuous models are discretised by zero-order hold at ``dt``.

    The direct term D is accepted for completeness but must be zero: the learning law
    assumes the input acts on the output one sample later (J = CΓ).
    """

    id = "state-space"
    linear = True

    def __init__(self, spec: dict[str, Any]) -> None:
        a = as_matrix(spec.get("A"), "A", (None, None))
        n = a.shape[0]
        if a.shape != (n, n):
            raise ParameterError(f"A must be square, got {a.shape[0]}×{a.shape[1]}", ("A",))
        if n > MAX_STATES:
            raise ParameterError(f"A may have at most {MAX_STATES} states, got {n}", ("A",))
        b = as_matrix(spec.get("B"), "B", (n, None))
        c = as_matrix(spec.get("C"), "C", (None, n))
        p, q = b.shape[1], c.shape[0]
        if p > MAX_SIGNALS or q > MAX_SIGNALS:
            raise ParameterError(f"at most {MAX_SIGNALS} inputs and outputs are supported", ("B",))
        d_raw = spec.get("D")
        d = np.zeros((q, p)) if d_raw is None else as_matrix(d_raw, "D", (q, p))
        if np.any(d != 0):
            raise ParameterError(
                "D must be zero: the PID learning law needs the input to reach the output one "
                "sample later (J = CΓ)",
                ("D",),
            )
        for name, mat in (("A", a), ("B", b), ("C", c)):
            if np.abs(mat).max(initial=0.0) > MAX_ENTRY:
                raise ParameterError(f"{name} has entries beyond ±{MAX_ENTRY:g}: rescale the model's "
                                     "units", (name,))
        dt_raw = spec.get("dt")
        if dt_raw is None:
            raise ParameterError("dt (the sample time in seconds) is required", ("dt",))
        dt = float(dt_raw) if isinstance(dt_raw, (int, float)) and not isinstance(dt_raw, bool) else np.nan
        if not np.isfinite(dt) or dt <= 0:
            raise ParameterError(f"dt must be a positive number of seconds, got {dt_raw}", ("dt",))
        domain = spec.get("domain", "continuous")
        if domain not in ("continuous", "discrete"):
            raise ParameterError("domain must be 'continuous' or 'discrete'", ("domain",))
        self.dt = dt
        self.domain = domain
        self.name = spec.get("name") or f"Custom state-space ({n} states, {p} inputs, {q} outputs)"
        self.inputs = _signals(spec.get("input_names"), p, "u", "input_names")
        self.outputs = _signals(spec.get("output_names"), q, "y", "output_names")
        self.states = tuple(Signal(f"x{i + 1}", "") for i in range(n))
        self._model = LinearModel(a, b, c, d, dt if domain == "discrete" else 0.0)
        if domain == "discrete":
            self._discrete = (a, b)
        else:
            self._discrete = zoh(self._model, dt)
        if not all(np.isfinite(m).all() for m in self._discrete):
            raise ParameterError("the model could not be discretised at this dt", ("A",))
        if not np.any(c @ self._discrete[1]):
            raise ParameterError(
                "C·Γ is zero: no input moves any output within one sample, so the one-step "
                "Jacobian the learning law needs is zero",
                ("C",),
            )
        self.params = {}

    def linearization(self, u0: np.ndarray | None = None) -> LinearModel:
        return self._model

    def discrete_model(self, u0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        return self._discrete

    def kernel_model(self) -> KernelModel:
        phi, gamma = self._discrete
        return KernelModel(KIND_LINEAR, phi, gamma, self._model.C)

    def steady_state(self, u0: np.ndarray) -> np.ndarray:
        phi, gamma = self._discrete
        n = phi.shape[0]
        x, *_ = np.linalg.lstsq(np.eye(n) - phi, gamma @ u0, rcond=None)
        return np.asarray(x, dtype=float)

    def defaults(self) -> dict[str, Any]:
        n, p, q = self.n_states, self.n_inputs, self.n_outputs
        c = self._model.C
        duration = 1000 * self.dt
        return {
            "scenario": {
                "duration": duration,
                "control_start": 0.0,
                "x0": [0.0] * n,
                "u0": [0.0] * p,
                "reference": [1.0] * q,
                "disturbance": {"type": "none"},
                "noise_std": [0.0] * q,
                "seed": 0,
            },
            "scenario_name": "unit-step-reference",
            "probe": {
                "u0": [0.0] * p,
                "delta_u": [1.0] * p,
                "settle_time": 10 * self.dt,
                "spacing": 100 * self.dt,
            },
            "session": {
                "weights": {"W_P": [1.0] * q, "W_I": [0.0] * q, "W_D": [0.0] * q},
                "eta": 1.0,
                "max_episodes": 52,
            },
            "lqr": {"type": "lqr", "Q": (c.T @ c + 1e-3 * np.eye(n)).tolist(), "R": np.eye(p).tolist()},
        }


def _signals(names: Any, count: int, prefix: str, field: str) -> tuple[Signal, ...]:
    if names is None:
        return tuple(Signal(f"{prefix}{i + 1}", "") for i in range(count))
    if not isinstance(names, list) or len(names) != count or not all(isinstance(s, str) for s in names):
        raise ParameterError(f"{field} must be a list of {count} names", (field,))
    return tuple(Signal(s, "") for s in names)
