"""How a plant's dynamics plug into the engine: a NamedTuple of parameters and its step.

A plant gives the engine its parameters as a NamedTuple (its *dynamics*); the engine
advances the state with the step registered for that NamedTuple's class::

    step(dynamics, x, u, dt, x_next)   # x (n,), u (p,) held over one sample -> x_next (n,)

compiled with numba. ``LinearDynamics`` (x⁺ = Φx + Γu) is registered here; a nonlinear
plant registers its own next to the plant (``plants/quadruple_tank_dynamics.py``) with
:func:`register_dynamics`. The loop calls :func:`advance`, which numba resolves at compile
time to the registered step, so one compiled loop exists per kind of dynamics and the
loop itself names no plant.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from typing import Any, NamedTuple, TypeVar

import numpy as np
from numba import njit, types
from numba.core.errors import TypingError
from numba.extending import overload

Step = Any  # a numba dispatcher: step(dynamics, x, u, dt, x_next) -> None

_STEPS: dict[type, Step] = {}

F = TypeVar("F", bound=Callable[..., Any])


def register_dynamics(kind: type) -> Callable[[F], F]:
    """Decorator: make the compiled ``step`` the dynamics of NamedTuple class ``kind``."""

    def register(step: F) -> F:
        if not hasattr(step, "py_func"):
            raise TypeError("register a numba-compiled step (@njit)")
        _STEPS[kind] = step
        return step

    return register


def step_of(kind: type) -> Step:
    """The compiled step registered for ``kind``."""
    try:
        return _STEPS[kind]
    except KeyError:
        raise LookupError(f"no plant dynamics registered for {kind.__name__}") from None


def step_source(kind: type) -> str:
    """Path of the file that defines the step of ``kind`` (part of the engine's cache key)."""
    return inspect.getsourcefile(step_of(kind).py_func) or ""


def advance(dynamics: Any, x: np.ndarray, u: np.ndarray, dt: float, x_next: np.ndarray) -> None:
    """x_next ← the plant's state one sample after x under the held input u."""
    step_of(type(dynamics))(dynamics, x, u, dt, x_next)


@overload(advance, inline="always")
def _advance(dynamics, x, u, dt, x_next):
    kind = getattr(dynamics, "instance_class", None) if isinstance(dynamics, types.BaseNamedTuple) else None
    step = _STEPS.get(kind) if kind is not None else None
    if step is None:
        raise TypingError(f"no plant dynamics registered for {dynamics}")

    def impl(dynamics, x, u, dt, x_next):
        step(dynamics, x, u, dt, x_next)

    return impl


class LinearDynamics(NamedTuple):
    """x⁺ = Φ x + Γ u: Phi (n, n), Gamma (n, p), the plant discretised at its sample time."""

    Phi: np.ndarray
    Gamma: np.ndarray


@register_dynamics(LinearDynamics)
@njit(inline="always")
def linear_step(dyn, x, u, dt, x_next):  # pragma: no cover - compiled
    Phi, Gamma = dyn
    n = x.shape[0]
    p = u.shape[0]
    for i in range(n):
        acc = 0.0
        for j in range(n):
            acc += Phi[i, j] * x[j]
        for a in range(p):
            acc += Gamma[i, a] * u[a]
        x_next[i] = acc
