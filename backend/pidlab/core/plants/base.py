"""The plant interface: a discrete-time process with a fixed sample time."""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any

import control
import numpy as np

from pidlab.core.engine import LinearDynamics


@dataclass(frozen=True)
class Signal:
    """A named input or output with its unit."""

    name: str
    unit: str

    def to_dict(self) -> dict[str, str]:
        return {"name": self.name, "unit": self.unit}


@dataclass(frozen=True)
class KernelModel:
    """What the compiled engine needs to step a plant.

    Attributes
    ----------
    dynamics : NamedTuple
        The plant's parameters for the engine; its class selects the compiled step
        (``LinearDynamics(Phi, Gamma)`` for x⁺ = Φx + Γu; a nonlinear plant registers its
        own with ``pidlab.core.engine.register_dynamics`` in a module beside the plant).
    H : (q, n) array
        Output matrix, y = H x (every plant here has a linear read-out).
    u_lo, u_hi : (p,) arrays or None
        The actuator's physical range; the applied input is clipped to it.
    """

    dynamics: Any
    H: np.ndarray
    #: Physical actuator range (p,) each; None: unlimited.
    u_lo: np.ndarray | None = None
    u_hi: np.ndarray | None = None

    @classmethod
    def linear(cls, phi: np.ndarray, gamma: np.ndarray, h: np.ndarray) -> KernelModel:
        """x⁺ = Φx + Γu, y = Hx."""
        return cls(LinearDynamics(np.ascontiguousarray(phi, dtype=float),
                                  np.ascontiguousarray(gamma, dtype=float)), h)


@dataclass(frozen=True)
class LinearModel:
    """A linear model, continuous (``dt`` = 0) or discrete, as four matrices."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float = 0.0

    def to_dict(self) -> dict[str, Any]:
        return {"A": self.A, "B": self.B, "C": self.C, "D": self.D}


def zoh(model: LinearModel, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation with python-control.

    Returns
    -------
    Phi : (n, n) array
    Gamma : (n, p) array
    """
    sysd = control.sample_system(control.ss(model.A, model.B, model.C, model.D), dt, method="zoh")
    return np.asarray(sysd.A, dtype=float), np.asarray(sysd.B, dtype=float)


class Plant(ABC):
    """A discrete-time process sampled every ``dt`` seconds.

    Subclasses set the attributes below and implement :meth:`kernel_model`,
    :meth:`steady_state` and :meth:`defaults`.
    """

    id: str
    name: str
    inputs: tuple[Signal, ...]
    outputs: tuple[Signal, ...]
    states: tuple[Signal, ...]
    dt: float
    #: The unit of ``dt``, of times in requests and of delays ("s" or "min").
    time_unit: str = "s"
    linear: bool
    #: |y| or |u| beyond this means the loop has blown up (in the plant's units).
    divergence_limit: float = 1e6
    params: dict[str, Any]
    #: The parameters ``{"id", "params"}`` takes, as a small schema the page renders:
    #: ``[{"name", "label", "type": "choice", "choices": [{"value", "label"}], "default"}]``.
    parameters: tuple[dict[str, Any], ...] = ()

    @property
    def n_inputs(self) -> int:
        return len(self.inputs)

    @property
    def n_outputs(self) -> int:
        return len(self.outputs)

    @property
    def n_states(self) -> int:
        return len(self.states)

    @abstractmethod
    def kernel_model(self) -> KernelModel:
        """Arrays for the compiled engine."""

    @abstractmethod
    def steady_state(self, u0: np.ndarray) -> np.ndarray:
        """State the plant settles at under the constant input ``u0`` ((p,) → (n,))."""

    @abstractmethod
    def linearization(self, u0: np.ndarray | None = None) -> LinearModel:
        """Continuous (or, for discrete plants, discrete) linear model around ``u0``."""

    @abstractmethod
    def defaults(self) -> dict[str, Any]:
        """Default request fields: ``scenario``, ``probe``, ``session``, ``lqr``.

        ``scenario`` holds every scenario field; ``probe`` the probe fields
        (``u0``, ``delta_u``, ``settle_time``, ``spacing``); ``session`` the
        weights, ``eta`` and ``max_episodes``; ``lqr`` the reference LQR
        controller spec (``K``, or ``Q`` and ``R``).
        """

    def probe_initial_state(self, u0: np.ndarray) -> np.ndarray:
        """State a probe experiment starts from (rest for linear plants, as in the paper)."""
        return np.zeros(self.n_states)

    def discrete_model(self, u0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """(Φ, Γ) of the (linearised) plant at its sample time."""
        lin = self.linearization(u0)
        if lin.dt:
            return lin.A, lin.B
        return zoh(lin, self.dt)

    def exact_jacobian(self, u0: np.ndarray | None = None) -> np.ndarray:
        """One-step Jacobian ∂y(t+dt)/∂u(t) = C·Γ of the (linearised) model, (q, p)."""
        _, gamma = self.discrete_model(u0)
        return np.asarray(self.linearization(u0).C @ gamma, dtype=float)

    def summary(self) -> dict[str, Any]:
        """The ``GET /api/plants`` entry."""
        return {
            "id": self.id,
            "name": self.name,
            "inputs": [s.to_dict() for s in self.inputs],
            "outputs": [s.to_dict() for s in self.outputs],
            "states": [s.to_dict() for s in self.states],
            "n_states": self.n_states,
            "dt": self.dt,
            "time_unit": self.time_unit,
            "linear": self.linear,
            "input_limits": self.input_limits(),
            "parameters": [dict(p) for p in self.parameters],
            "uncertain_parameters": self.uncertain_parameters(),
        }

    def uncertain_parameters(self) -> dict[str, float]:
        """Physical parameters a robustness study may perturb (name → nominal value); none here.

        A plant that publishes some also implements :meth:`with_parameters`.
        """
        return {}

    def with_parameters(self, values: dict[str, float]) -> Plant:
        """A copy of this plant with some of :meth:`uncertain_parameters` changed."""
        raise NotImplementedError(f"{type(self).__name__} publishes no uncertain parameters")

    def input_limits(self) -> dict[str, list[float]] | None:
        """The actuator range ``{"min": [...], "max": [...]}``, or None when unlimited."""
        km = self.kernel_model()
        if km.u_lo is None or km.u_hi is None:
            return None
        return {"min": km.u_lo.tolist(), "max": km.u_hi.tolist()}
