"""A custom linear plant from the user's A, B, C, D (continuous or discrete)."""

from __future__ import annotations

from typing import Any

import numpy as np

from pidlab.contract.messages import validate
from pidlab.contract.plants import StateSpaceSpec
from pidlab.core.errors import ParameterError
from pidlab.core.plants.base import KernelModel, LinearModel, Plant, Signal, zoh
from pidlab.core.shapes import matrix

#: Larger model entries are a units problem, and overflow the discretisation or the LQR.
MAX_ENTRY = 1e9


class StateSpacePlant(Plant):
    """x⁺ = Φx + Γu, y = Hx; continuous models are discretised by zero-order hold at ``dt``.

    The direct term D is accepted for completeness but must be zero: the learning law
    assumes the input acts on the output one sample later (J = CΓ).
    """

    id = "state-space"
    linear = True

    def __init__(self, spec: StateSpaceSpec | dict[str, Any]) -> None:
        spec = validate(StateSpaceSpec, spec)
        a = matrix(spec.A, "A", (None, None))
        n = a.shape[0]
        if a.shape != (n, n):
            raise ParameterError(f"A must be square, got {a.shape[0]}×{a.shape[1]}", ("A",))
        b = matrix(spec.B, "B", (n, None))
        c = matrix(spec.C, "C", (None, n))
        p, q = b.shape[1], c.shape[0]
        d = np.zeros((q, p)) if spec.D is None else matrix(spec.D, "D", (q, p))
        if np.any(d != 0):
            i, j = np.argwhere(d != 0)[0]
            raise ParameterError(
                "D must be zero: the PID learning law needs the input to reach the output one "
                "sample later (J = CΓ)",
                ("D", int(i), int(j)),
            )
        for name, mat in (("A", a), ("B", b), ("C", c)):
            if np.abs(mat).max(initial=0.0) > MAX_ENTRY:
                i, j = np.argwhere(np.abs(mat) > MAX_ENTRY)[0]
                raise ParameterError(f"{name} has entries beyond ±{MAX_ENTRY:g}: rescale the model's "
                                     "units", (name, int(i), int(j)))
        dt = spec.dt
        domain = spec.domain or "continuous"
        self.dt = dt
        self.domain = domain
        self.name = spec.name or f"Custom state-space ({n} states, {p} inputs, {q} outputs)"
        self.inputs = _signals(spec.input_names, p, "u", "input_names")
        self.outputs = _signals(spec.output_names, q, "y", "output_names")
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
        return KernelModel.linear(phi, gamma, self._model.C)

    def steady_state(self, u0: np.ndarray) -> np.ndarray:
        phi, gamma = self._discrete
        n = phi.shape[0]
        x, *_ = np.linalg.lstsq(np.eye(n) - phi, gamma @ u0, rcond=None)
        return np.asarray(x, dtype=float)

    def defaults(self) -> dict[str, Any]:
        return linear_defaults(self.n_states, self.n_inputs, self.n_outputs, self.dt,
                               self._model.C)


def linear_defaults(n: int, p: int, q: int, dt: float, c: np.ndarray, *, span: int = 0,
                    lqr_design: str | None = None) -> dict[str, Any]:
    """The defaults of a linear plant with ``n`` states, ``p`` inputs, ``q`` outputs ``y = c x``.

    A unit step on every reference, a probe pulsing each input by 1, the P-only
    weights and an LQR with ``Q = cᵀc + 10⁻³ I``. ``span``: the longest input delay
    in samples, added to the run and twice to the probe's spacing.
    """
    lqr: dict[str, Any] = {"type": "lqr"}
    if lqr_design is not None:
        lqr["design"] = lqr_design
    lqr["Q"] = (c.T @ c + 1e-3 * np.eye(n)).tolist()
    lqr["R"] = np.eye(p).tolist()
    return {
        "scenario": {
            "duration": (1000 + span) * dt,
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
            "settle_time": 10 * dt,
            "spacing": (100 + 2 * span) * dt,
        },
        "session": {
            "weights": {"W_P": [1.0] * q, "W_I": [0.0] * q, "W_D": [0.0] * q},
            "eta": 1.0,
            "max_episodes": 52,
        },
        "lqr": lqr,
    }


def _signals(names: list[str] | None, count: int, prefix: str, field: str) -> tuple[Signal, ...]:
    if names is None:
        return tuple(Signal(f"{prefix}{i + 1}", "") for i in range(count))
    if len(names) != count:
        raise ParameterError(f"{field} must be a list of {count} names, got {len(names)}", (field,))
    return tuple(Signal(s, "") for s in names)
