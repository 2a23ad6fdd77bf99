"""LQR state feedback u = u* − K (x − x*), K given or designed from Q and R."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, Any, Literal

import control
import numpy as np
from pydantic import Field, StringConstraints

from pidlab.contract.types import OutputMatrix, SignalMatrix, StateMatrix
from pidlab.core.controllers.base import Controller, ControllerSpec, Gains, saturation
from pidlab.core.errors import ParameterError
from pidlab.core.plants.base import Plant
from pidlab.core.shapes import matrix

TYPE = "lqr"

#: What python-control (and slycot under it) raise when Riccati has no usable solution.
NO_SOLUTION = (control.ControlArgument, ValueError, ArithmeticError)


class Spec(ControllerSpec):
    type: Literal["lqr"]
    K: OutputMatrix | None = None  # inputs × states
    Q: StateMatrix | None = None
    R: SignalMatrix | None = None
    design: Literal["continuous", "discrete"] | None = Field(default=None, description=(
        "continuous: control.lqr of the continuous model, applied through the sample-and-hold "
        "(the paper's eq. 36); discrete: control.dlqr of the zero-order-hold model"))
    notes: list[Annotated[str, StringConstraints(max_length=1000)]] | None = Field(
        default=None, max_length=10, description="what the design said (informational; ignored)")

    def given(self) -> bool:
        return any(m is not None for m in (self.K, self.Q, self.R))


@dataclass(frozen=True)
class Lqr(Controller):
    """An LQR: its design is K, and the Q and R it came from when it was designed here
    (``extra``: what another designer, e.g. an LQI, reports about it)."""

    Q: np.ndarray | None = None
    R: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def design(self) -> dict[str, Any]:
        out: dict[str, Any] = {**self.extra, "K": self.K.tolist()}
        if self.Q is not None and self.R is not None:
            out.update(Q=self.Q.tolist(), R=self.R.tolist())
        return out


def _definite(m: np.ndarray, strict: bool) -> bool:
    """Whether the symmetric part of ``m`` is positive (semi-)definite, scaled first so
    entries near the float limit do not overflow."""
    scale = float(np.abs(m).max(initial=0.0))
    if scale == 0.0:
        return not strict
    s = m / scale
    eig = np.linalg.eigvalsh((s + s.T) / 2)
    return bool(np.all(eig > 0) if strict else np.all(eig >= -1e-12))


def lqr_gain(plant: Plant, Q: np.ndarray, R: np.ndarray, u0: np.ndarray | None = None
             ) -> np.ndarray:
    """LQR gain K (p, n) of the plant's model (continuous; discrete plants use dlqr).

    Raises :class:`ParameterError` located at ``Q`` when no stabilising solution exists
    (e.g. (A, B) not stabilisable, or weights too extreme for floating point).
    """
    lin = plant.linearization(u0)
    try:
        with np.errstate(all="ignore"):
            if lin.dt:
                K, _, _ = control.dlqr(lin.A, lin.B, Q, R)
            else:
                K, _, _ = control.lqr(lin.A, lin.B, Q, R)
    except NO_SOLUTION as exc:
        why = " ".join(str(exc).split())
        raise ParameterError(f"LQR has no solution for this Q and R: {why}", ("Q",)) from None
    K = np.asarray(K, dtype=float)
    if not np.isfinite(K).all():
        raise ParameterError("LQR gave a non-finite gain for this Q and R", ("Q",))
    return K


def build(plant: Plant, spec: Spec) -> Lqr:
    """K from the spec, or designed from Q and R (identity when omitted); a spec with none
    of K, Q, R is the plant's reference LQR (its saturation fields still apply)."""
    p, n = plant.n_inputs, plant.n_states
    if spec.design is not None and spec.K is None:
        return _designed(plant, spec)
    design = spec if spec.given() else Spec.model_validate(plant.defaults()["lqr"])
    sat = saturation(plant, spec)
    zeros = Gains.zeros(p, plant.n_outputs)
    if design.K is not None:  # a given K is used as it is (a design named with it is a label)
        label = {"design": spec.design, "notes": spec.notes} if spec.design else {}
        q_given = None if design.Q is None or not spec.design else matrix(design.Q, "Q", (n, n))
        r_given = None if design.R is None or not spec.design else matrix(design.R, "R", (p, p))
        return Lqr(TYPE, zeros, matrix(design.K, "K", (p, n)), sat, q_given, r_given,
                   extra={k: v for k, v in label.items() if v is not None})
    Q = np.eye(n) if design.Q is None else matrix(design.Q, "Q", (n, n))
    R = np.eye(p) if design.R is None else matrix(design.R, "R", (p, p))
    if not _definite(Q, strict=False):
        raise ParameterError("Q must be symmetric positive semi-definite", ("Q",))
    if not _definite(R, strict=True):
        raise ParameterError("R must be symmetric positive definite", ("R",))
    return Lqr(TYPE, zeros, lqr_gain(plant, Q, R), sat, Q, R)


def _designed(plant: Plant, spec: Spec) -> Lqr:
    """An explicit ``design`` (core.baselines.lqr): Q and R default to the plant's LQR
    weights; a continuous design unstable once sampled says so in ``notes``."""
    from pidlab.core import baselines  # baselines reads this package: import it when used
    from pidlab.core.loop import sampled_plant

    law = baselines.lqr(plant, sampled_plant(plant), spec.model_dump(exclude_none=True))
    info: dict[str, Any] = {"design": law.design["design"]}
    if law.notes:
        info["notes"] = list(law.notes)
    return Lqr(TYPE, Gains.zeros(plant.n_inputs, plant.n_outputs), law.K_x,
               saturation(plant, spec), np.asarray(law.design["Q"]), np.asarray(law.design["R"]),
               info)
