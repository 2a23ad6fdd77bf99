"""Controllers: the matrix PID of eq. 22, LQR state feedback, and none."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np

from pidlab.core.errors import ParameterError, PidlabError
from pidlab.core.plants.base import Plant, as_matrix, as_vector

CONTROLLER_TYPES = ("none", "pid", "lqr")


@dataclass(frozen=True)
class Gains:
    """Matrix PID gains, each (p, q): u = K_P e + K_I e_I + K_D e_d."""

    Kp: np.ndarray
    Ki: np.ndarray
    Kd: np.ndarray

    @classmethod
    def zeros(cls, p: int, q: int) -> Gains:
        return cls(np.zeros((p, q)), np.zeros((p, q)), np.zeros((p, q)))

    def copy(self) -> Gains:
        return Gains(self.Kp.copy(), self.Ki.copy(), self.Kd.copy())

    def to_dict(self) -> dict[str, Any]:
        return {"Kp": self.Kp.tolist(), "Ki": self.Ki.tolist(), "Kd": self.Kd.tolist()}


@dataclass(frozen=True)
class Saturation:
    """Input limits on the controller's command (u0 + controller output), per input."""

    u_min: np.ndarray
    u_max: np.ndarray
    anti_windup: bool = True


@dataclass(frozen=True)
class Controller:
    """A controller in the one form the engine runs.

    u = u_base + K_P e + K_I e_I + K_D e_d − K_x (x − x_target), clipped to the saturation.
    A PID has K_x = 0 and u_base = u0; an LQR has zero PID gains, K_x = K and
    (x_target, u_base) the steady state that holds the reference; ``none`` is all zero.
    """

    type: str
    gains: Gains
    K: np.ndarray  # (p, n)
    saturation: Saturation | None = None
    spec: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = dict(self.spec)
        out["type"] = self.type
        if self.type == "pid":
            out.update(self.gains.to_dict())
        elif self.type == "lqr":
            out["K"] = self.K.tolist()
        if self.saturation is not None:
            out["u_min"] = self.saturation.u_min.tolist()
            out["u_max"] = self.saturation.u_max.tolist()
            out["anti_windup"] = self.saturation.anti_windup
        return out


def lqr_gain(plant: Plant, Q: np.ndarray, R: np.ndarray, u0: np.ndarray | None = None) -> np.ndarray:
    """LQR gain K (p, n) of the plant's model (continuous; discrete plants use dlqr).

    Uses python-control's ``lqr``; raises :class:`ParameterError` when no stabilising
    solution exists (e.g. Q not positive semi-definite or (A, B) not stabilisable).
    """
    lin = plant.linearization(u0)
    try:
        if lin.dt:
            K, _, _ = control.dlqr(lin.A, lin.B, Q, R)
        else:
            K, _, _ = control.lqr(lin.A, lin.B, Q, R)
    except Exception as exc:  # python-control raises several types (ControlArgument, LinAlgError...)
        raise ParameterError(f"LQR has no solution for this Q and R: {exc}", ("Q",)) from None
    K = np.asarray(K, dtype=float)
    if not np.isfinite(K).all():
        raise ParameterError("LQR gave a non-finite gain for this Q and R", ("Q",))
    return K


def make_controller(plant: Plant, spec: dict[str, Any] | None) -> Controller:
    """Build a :class:`Controller` from a request's controller object.

    ``spec`` None means the plant's reference LQR. A ``pid`` spec may omit any of
    Kp, Ki, Kd (zero). An ``lqr`` spec gives ``K``, or ``Q`` and ``R``; with none of
    them it is the plant's reference LQR. Optional ``u_min``/``u_max``
    (per input) saturate the command, with ``anti_windup`` (default true) for the PID.
    """
    if spec is not None and not isinstance(spec, dict):
        raise ParameterError("the controller must be an object with a 'type'", ())
    spec = dict(plant.defaults()["lqr"] if spec is None else spec)
    kind = spec.get("type")
    if kind not in CONTROLLER_TYPES:
        raise ParameterError(f"controller type must be one of {', '.join(CONTROLLER_TYPES)}", ("type",))
    p, q, n = plant.n_inputs, plant.n_outputs, plant.n_states
    gains = Gains.zeros(p, q)
    K = np.zeros((p, n))
    kept: dict[str, Any] = {}
    if kind == "pid":
        mats = {}
        for name in ("Kp", "Ki", "Kd"):
            raw = spec.get(name)
            mats[name] = np.zeros((p, q)) if raw is None else as_matrix(raw, name, (p, q))
        gains = Gains(mats["Kp"], mats["Ki"], mats["Kd"])
    elif kind == "lqr":
        if all(spec.get(name) is None for name in ("K", "Q", "R")):
            spec = {**plant.defaults()["lqr"], **{k: v for k, v in spec.items() if v is not None}}
        if spec.get("K") is not None:
            K = as_matrix(spec["K"], "K", (p, n))
        else:
            Q = as_matrix(spec.get("Q", np.eye(n).tolist()), "Q", (n, n))
            R = as_matrix(spec.get("R", np.eye(p).tolist()), "R", (p, p))
            if np.any(np.linalg.eigvalsh((Q + Q.T) / 2) < -1e-12):
                raise ParameterError("Q must be symmetric positive semi-definite", ("Q",))
            if np.any(np.linalg.eigvalsh((R + R.T) / 2) <= 0):
                raise ParameterError("R must be symmetric positive definite", ("R",))
            K = lqr_gain(plant, Q, R)
            kept = {"Q": Q.tolist(), "R": R.tolist()}
    saturation = None
    if spec.get("u_min") is not None or spec.get("u_max") is not None:
        lo = as_vector(spec.get("u_min", [-1e300] * p), "u_min", p, "one per input")
        hi = as_vector(spec.get("u_max", [1e300] * p), "u_max", p, "one per input")
        if np.any(lo >= hi):
            raise ParameterError("u_min must be below u_max for every input", ("u_min",))
        saturation = Saturation(lo, hi, bool(spec.get("anti_windup", True)))
    return Controller(kind, gains, K, saturation, kept)


def checked_controller(plant: Plant, spec: dict[str, Any] | None, field_name: str) -> Controller:
    """:func:`make_controller` with errors located under ``field_name``."""
    try:
        return make_controller(plant, spec)
    except PidlabError as err:
        raise err.at(field_name) from None
