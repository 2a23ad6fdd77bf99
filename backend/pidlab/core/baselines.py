"""Baseline designs a control engineer accepts: LQR (continuous or discrete), LQR with integral
action, and LQG (a Kalman filter on the measured outputs plus LQR).

Each design returns a :class:`~pidlab.core.loop.LinearLaw`, so :mod:`pidlab.core.analysis`
can analyse its closed loop. Designs are on the plant's model at its sample time (the
linearisation at ``u0`` for a nonlinear plant); all laws work in deviation variables.

- ``{"type": "lqr", "design": "continuous", "Q", "R"}``: K from ``control.lqr`` of the
  continuous model, then applied every Δt through the sample-and-hold (the paper's eq. 36).
- ``{"type": "lqr", "design": "discrete", "Q", "R"}``: K from ``control.dlqr`` of the ZOH
  model, minimising Σ xᵀQx + uᵀRu over the samples.
  Both apply u = u* − K (x − x*) on the true state, (x*, u*) the steady state holding r.
- ``{"type": "lqi", "Q", "Q_I", "R"}``: ``control.dlqr`` of the ZOH model augmented with the
  output-error integrals z⁺ = z + Δt (r − y); u = u* − K_x (x − x*) − K_z z.
- ``{"type": "lqg", "Q", "R", "Qn", "Rn"}``: K from ``control.dlqr`` and the stationary Kalman
  gain L from ``control.dlqe(Φ, Γ, H, Qn, Rn)``: the disturbance enters at the plant input
  with covariance Qn (p×p), the measurement noise has covariance Rn (q×q). The estimator is
  python-control's (predictor) form x̂⁺ = Φ x̂ + Γ u + L (y − H x̂), fed the measured,
  noisy outputs; u = u* − K (x̂ − x*).
"""

from __future__ import annotations

from typing import Any

import control
import numpy as np

from pidlab.core.controllers import Controller, Gains
from pidlab.core.controllers.lqr import NO_SOLUTION, Lqr
from pidlab.core.errors import ParameterError
from pidlab.core.loop import (
    LinearLaw,
    SampledPlant,
    close_loop,
    reference_feedforward,
    state_feedback_law,
)
from pidlab.core.plants.base import Plant
from pidlab.core.shapes import matrix

DESIGNS = ("continuous", "discrete")
#: |z| must stay below 1 − STABILITY_TOL for a loop to count as stable.
STABILITY_TOL = 1e-6


def spectral_radius(a: np.ndarray) -> float:
    """max |z| over the eigenvalues of a square matrix (0 for an empty one)."""
    return float(np.max(np.abs(np.linalg.eigvals(a)))) if a.size else 0.0


def default_weights(plant: Plant) -> tuple[np.ndarray, np.ndarray]:
    """(Q, R) of the plant's reference LQR; the paper's eq. 35 for the catamaran.

    Falls back to Q = CᵀC + 10⁻³ I, R = I when the plant names none.
    """
    d = plant.defaults()
    n, p = plant.n_states, plant.n_inputs
    lqr = d.get("lqr") or {}
    paper = d.get("paper") or {}
    q_raw = lqr.get("Q", paper.get("lqr_Q_eq35"))
    r_raw = lqr.get("R", paper.get("lqr_R_eq35"))
    h = plant.kernel_model().H
    q = np.asarray(q_raw, dtype=float) if q_raw is not None else h.T @ h + 1e-3 * np.eye(n)
    r = np.asarray(r_raw, dtype=float) if r_raw is not None else np.eye(p)
    return q, r


def _psd(raw: Any, name: str, size: int, definite: bool) -> np.ndarray:
    mat = matrix(raw, name, (size, size))
    if np.max(np.abs(mat - mat.T), initial=0.0) > 1e-9 * max(1.0, np.max(np.abs(mat), initial=0.0)):
        raise ParameterError(f"{name} must be symmetric", (name,))
    low = float(np.min(np.linalg.eigvalsh(mat))) if size else 0.0
    if definite and low <= 0:
        raise ParameterError(f"{name} must be positive definite", (name,))
    if not definite and low < -1e-12 * max(1.0, float(np.max(np.abs(mat), initial=0.0))):
        raise ParameterError(f"{name} must be positive semi-definite", (name,))
    return mat


def _solve(what: str, fn: Any, *args: Any, field: str = "Q") -> np.ndarray:
    try:
        gain = np.asarray(fn(*args)[0], dtype=float)
    except NO_SOLUTION as exc:
        raise ParameterError(f"{what} has no solution for these weights: {exc}", (field,)) from None
    if not np.isfinite(gain).all():
        raise ParameterError(f"{what} gave a non-finite gain for these weights", (field,))
    return gain


def _poles(a: np.ndarray) -> list[list[float]]:
    return [[float(z.real), float(z.imag)] for z in sorted(np.linalg.eigvals(a), key=lambda z: -abs(z))]


def lqr(plant: Plant, sp: SampledPlant, spec: dict[str, Any]) -> LinearLaw:
    """LQR with ``design`` ``continuous`` (``control.lqr`` then sampled) or ``discrete`` (``dlqr``).

    The default design is continuous for continuous-domain plants (the paper's eq. 36) and
    discrete for discrete-domain ones. A continuous design whose sampled loop is unstable
    says so and gives the discrete design's spectral radius for the same weights.
    """
    q0, r0 = default_weights(plant)
    design = spec.get("design") or ("continuous" if sp.continuous is not None else "discrete")
    if design not in DESIGNS:
        raise ParameterError("design must be 'continuous' or 'discrete'", ("design",))
    if design == "continuous" and sp.continuous is None:
        raise ParameterError("this plant's model is discrete-time: only the discrete design "
                             "(dlqr) exists; use \"design\": \"discrete\"", ("design",))
    Q = _psd(spec["Q"] if spec.get("Q") is not None else q0, "Q", sp.n, definite=False)
    R = _psd(spec["R"] if spec.get("R") is not None else r0, "R", sp.p, definite=True)
    notes: list[str] = []
    info: dict[str, Any] = {"design": design, "Q": Q.tolist(), "R": R.tolist()}
    if design == "continuous":
        assert sp.continuous is not None
        a, b = sp.continuous
        K = _solve("continuous LQR", control.lqr, a, b, Q, R)
        info["continuous_poles"] = _poles(a - b @ K)
        info["method"] = ("control.lqr on the continuous model (the paper's eq. 36), applied "
                          f"every Δt = {sp.dt:g} through the sample-and-hold")
        rho = spectral_radius(sp.Phi - sp.Gamma @ K)
        if rho >= 1 - STABILITY_TOL:
            k_d = _solve("discrete LQR", control.dlqr, sp.Phi, sp.Gamma, Q, R)
            rho_d = spectral_radius(sp.Phi - sp.Gamma @ k_d)
            notes.append(
                f"the continuous-time design is unstable once sampled at Δt = {sp.dt:g} "
                f"(closed-loop spectral radius {rho:.4g} ≥ 1); the discrete design "
                f"{{\"type\": \"lqr\", \"design\": \"discrete\"}} (dlqr on the zero-order-hold "
                f"model, same Q and R) gives spectral radius {rho_d:.4g}"
                + (" and is stable" if rho_d < 1 - STABILITY_TOL else ""))
            info["discrete_alternative"] = {"K": k_d.tolist(), "spectral_radius": rho_d}
    else:
        K = _solve("discrete LQR", control.dlqr, sp.Phi, sp.Gamma, Q, R)
        info["method"] = (f"control.dlqr on the zero-order-hold model at Δt = {sp.dt:g} "
                          "(Σ xᵀQx + uᵀRu over the samples)")
    info["K"] = K.tolist()
    return state_feedback_law(sp, K, "lqr", info, tuple(notes))


def lqi(plant: Plant, sp: SampledPlant, spec: dict[str, Any]) -> LinearLaw:
    """LQR with integral action: dlqr of the model augmented with z⁺ = z + Δt (r − y).

    ``Q`` weighs the plant state (n×n), ``Q_I`` the integrals (q×q; default H Q Hᵀ's
    diagonal, each integral weighted like its output), ``R`` the inputs.
    u = u* − K_x (x − x*) − K_z z on the true state.
    """
    q0, r0 = default_weights(plant)
    n, p, q, dt = sp.n, sp.p, sp.q, sp.dt
    Q = _psd(spec["Q"] if spec.get("Q") is not None else q0, "Q", n, definite=False)
    qi0 = np.diag(np.maximum(np.diag(sp.H @ Q @ sp.H.T), 1e-6))
    QI = _psd(spec["Q_I"] if spec.get("Q_I") is not None else qi0, "Q_I", q, definite=False)
    R = _psd(spec["R"] if spec.get("R") is not None else r0, "R", p, definite=True)
    a_aug = np.block([[sp.Phi, np.zeros((n, q))], [-dt * sp.H, np.eye(q)]])
    b_aug = np.vstack([sp.Gamma, np.zeros((q, p))])
    q_aug = np.block([[Q, np.zeros((n, q))], [np.zeros((q, n)), QI]])
    K = _solve("LQR with integral action", control.dlqr, a_aug, b_aug, q_aug, R)
    kx, kz = K[:, :n], K[:, n:]
    nx, nu = reference_feedforward(sp)
    info = {"design": "discrete", "Q": Q.tolist(), "Q_I": QI.tolist(), "R": R.tolist(),
            "K_x": kx.tolist(), "K_z": kz.tolist(),
            "method": (f"control.dlqr on the zero-order-hold model at Δt = {dt:g} augmented with "
                       "the output-error integrals z⁺ = z + Δt (r − y)")}
    return LinearLaw(np.eye(q), -dt * np.eye(q), dt * np.eye(q), -kz, np.zeros((p, q)),
                     nu + kx @ nx, kx, "lqi", tuple(f"z[{i}]" for i in range(q)), (), info)


def lqg(plant: Plant, sp: SampledPlant, spec: dict[str, Any],
        noise_std: np.ndarray | None = None) -> LinearLaw:
    """dlqr state feedback on a stationary Kalman estimate from the measured, noisy outputs.

    ``Qn`` (p×p) is the covariance of the disturbance at the plant input (default I),
    ``Rn`` (q×q) that of the measurement noise (default diag(noise_std²), or 10⁻⁴ I where
    the scenario has no noise). ``K`` (p×n) and ``L`` (n×q), when both are given, are used
    as they are instead of the designs.
    """
    q0, r0 = default_weights(plant)
    n, p, q = sp.n, sp.p, sp.q
    Q = _psd(spec["Q"] if spec.get("Q") is not None else q0, "Q", n, definite=False)
    R = _psd(spec["R"] if spec.get("R") is not None else r0, "R", p, definite=True)
    std = np.zeros(q) if noise_std is None else np.asarray(noise_std, dtype=float)
    rn0 = np.diag(np.where(std > 0, std**2, 1e-4))
    Qn = _psd(spec["Qn"] if spec.get("Qn") is not None else np.eye(p), "Qn", p, definite=False)
    Rn = _psd(spec["Rn"] if spec.get("Rn") is not None else rn0, "Rn", q, definite=True)
    given = [spec.get(k) is not None for k in ("K", "L")]
    if any(given) and not all(given):
        raise ParameterError("give both K and L, or neither (to design them)",
                             ("L" if given[0] else "K",))
    if all(given):  # used as given (a session document's echo reproduces its baseline)
        K, L = matrix(spec["K"], "K", (p, n)), matrix(spec["L"], "L", (n, q))
    else:
        K = _solve("discrete LQR", control.dlqr, sp.Phi, sp.Gamma, Q, R)
        L = _solve("Kalman filter (dlqe)", control.dlqe, sp.Phi, sp.Gamma, sp.H, Qn, Rn,
                   field="Qn")
    nx, nu = reference_feedforward(sp)
    ff = nu + K @ nx
    a_c = sp.Phi - sp.Gamma @ K - L @ sp.H
    info = {"design": "discrete", "Q": Q.tolist(), "R": R.tolist(), "Qn": Qn.tolist(),
            "Rn": Rn.tolist(), "K": K.tolist(), "L": L.tolist(),
            "estimator_poles": _poles(sp.Phi - L @ sp.H),
            "method": ("control.dlqr for K and control.dlqe(Φ, Γ, H, Qn, Rn) for the Kalman gain L; "
                       "x̂⁺ = Φ x̂ + Γ u + L (y − H x̂) on the measured outputs, u = u* − K (x̂ − x*)")}
    return LinearLaw(a_c, L, sp.Gamma @ ff, -K, np.zeros((p, q)), ff, np.zeros((p, n)), "lqg",
                     tuple(f"x̂{i + 1}" for i in range(n)), (), info)


def sampled_spectral_radius(sp: SampledPlant, law: LinearLaw) -> float:
    """Spectral radius of the closed loop of ``law`` on the sampled plant."""
    return spectral_radius(close_loop(sp, law).A)


def engine_controller(sp: SampledPlant, law: LinearLaw) -> Controller:
    """The engine's :class:`~pidlab.core.controllers.Controller` for an lqr or lqi design.

    The engine runs u = u_base + K_P e + K_I e_I + K_D e_d − K_x (x − x_target) with
    e_I(t_n) = e_I(t_{n−1}) + Δt e(t_n) and (x_target, u_base) = (x*, u*). The integral of
    the LQI, z(t_n) = e_I(t_n) − Δt e(t_n), so −K_z z = −K_z e_I + Δt K_z e: K_P = Δt K_z,
    K_I = −K_z. An lqg needs an observer inside the loop, which the engine does not run.
    """
    if law.kind == "lqr":
        return Lqr("lqr", Gains.zeros(sp.p, sp.q), law.K_x, None, extra=dict(law.design))
    if law.kind == "lqi":
        kz = -law.C_c
        return Lqr("lqr", Gains(sp.dt * kz, -kz, np.zeros((sp.p, sp.q))), law.K_x, None,
                   extra=dict(law.design))
    raise ParameterError(f"the engine cannot run a {law.kind} controller yet", ("type",))
