"""Linear control laws in one discrete form, and the closed loop they make with a sampled plant.

Every controller pidlab analyses (the matrix PID exactly as the engine runs it, LQR state
feedback, LQR with integral action, LQG) is written as

    c⁺ = A_c c + B_y y + B_r r
    u  = C_c c + D_y y + D_r r − K_x x

in deviation variables around the operating point (x_op, u0): c are the controller's own
states, y = H x the measured output, r the reference, x the true plant state (only state
feedback reads it). With the plant x⁺ = Φ x + Γ (u + w), w the input disturbance, the
closed loop has the state ξ = (x, c).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from pidlab.core.plants.base import Plant


@dataclass(frozen=True)
class SampledPlant:
    """The plant's discrete (linearised) model at its sample time.

    Attributes
    ----------
    Phi : (n, n) array; Gamma : (n, p) array; H : (q, n) array
    dt : float, sample time in the plant's time unit
    linearized : bool, True for a nonlinear plant (model valid near ``u0``)
    u0 : (p,) array, the operating-point input of the linearisation
    continuous : (A, B) of the continuous model, or None for discrete-domain plants
    """

    Phi: np.ndarray
    Gamma: np.ndarray
    H: np.ndarray
    dt: float
    linearized: bool
    u0: np.ndarray
    continuous: tuple[np.ndarray, np.ndarray] | None

    @property
    def n(self) -> int:
        return int(self.Phi.shape[0])

    @property
    def p(self) -> int:
        return int(self.Gamma.shape[1])

    @property
    def q(self) -> int:
        return int(self.H.shape[0])


def sampled_plant(plant: Plant, u0: np.ndarray | None = None) -> SampledPlant:
    """The discrete model the engine steps (the linearisation at ``u0`` for nonlinear plants)."""
    if u0 is None:  # the plant's default operating point
        u = np.asarray(plant.defaults()["scenario"]["u0"], dtype=float)
    else:
        u = np.asarray(u0, dtype=float)
    at = None if plant.linear else u
    phi, gamma = plant.discrete_model(at)
    lin = plant.linearization(at)
    h = np.asarray(plant.kernel_model().H, dtype=float)
    cont = None if lin.dt else (np.asarray(lin.A, dtype=float), np.asarray(lin.B, dtype=float))
    return SampledPlant(np.asarray(phi, dtype=float), np.asarray(gamma, dtype=float), h,
                        float(plant.dt), not plant.linear, u, cont)


def reference_feedforward(sp: SampledPlant) -> tuple[np.ndarray, np.ndarray]:
    """(N_x, N_u): the steady state x* = N_x r, u* = N_u r that holds the reference r.

    The least-squares solution of Φ x* + Γ u* = x*, H x* = r, as the engine's
    ``lqr_target`` solves it, written as a linear map of r: (n, q) and (p, q).
    """
    n, p, q = sp.n, sp.p, sp.q
    lhs = np.block([[sp.Phi - np.eye(n), sp.Gamma], [sp.H, np.zeros((q, p))]])
    rhs = np.vstack([np.zeros((n, q)), np.eye(q)])
    sol = np.linalg.pinv(lhs) @ rhs
    return sol[:n], sol[n:]


@dataclass(frozen=True)
class LinearLaw:
    """A controller as c⁺ = A_c c + B_y y + B_r r, u = C_c c + D_y y + D_r r − K_x x.

    Attributes
    ----------
    A_c : (m, m); B_y, B_r : (m, q); C_c : (p, m); D_y, D_r : (p, q); K_x : (p, n)
    kind : str, ``none``, ``pid``, ``lqr``, ``lqi`` or ``lqg``
    states : names of the m controller states
    notes : sentences on what the form leaves out (saturation, dropped states, ...)
    design : what the design produced (gains, observer, poles), JSON-ready
    """

    A_c: np.ndarray
    B_y: np.ndarray
    B_r: np.ndarray
    C_c: np.ndarray
    D_y: np.ndarray
    D_r: np.ndarray
    K_x: np.ndarray
    kind: str
    states: tuple[str, ...] = ()
    notes: tuple[str, ...] = ()
    design: dict[str, Any] = field(default_factory=dict)

    @property
    def reads_state(self) -> bool:
        """True when the law feeds back the true plant state (no output loop to break)."""
        return bool(np.any(self.K_x))

    @property
    def is_zero(self) -> bool:
        """True when the law does not feed anything back (no loop at all)."""
        return not (np.any(self.D_y) or np.any(self.K_x) or (np.any(self.B_y) and np.any(self.C_c)))


def zero_law(sp: SampledPlant) -> LinearLaw:
    """No controller: u = 0 (the operating-point input only)."""
    p, q, n = sp.p, sp.q, sp.n
    return LinearLaw(np.zeros((0, 0)), np.zeros((0, q)), np.zeros((0, q)), np.zeros((p, 0)),
                     np.zeros((p, q)), np.zeros((p, q)), np.zeros((p, n)), "none")


def pid_law(sp: SampledPlant, Kp: np.ndarray, Ki: np.ndarray, Kd: np.ndarray,
            derivative_on_measurement: bool = False) -> LinearLaw:
    """The matrix PID of eq. 22 exactly as the engine runs it once control is on.

    e = r − y, e_I(t_n) = e_I(t_{n−1}) + e(t_n) Δt, e_d = (e(t_n) − e(t_{n−1})) / Δt (or,
    with ``derivative_on_measurement``, e_d = −(y(t_n) − y(t_{n−1})) / Δt), and
    u = K_P e + K_I e_I + K_D e_d. The controller states are e_I(t_{n−1}) and e(t_{n−1})
    (y(t_{n−1})) of the outputs whose K_I (resp. K_D) column is not zero: the others are
    computed by the engine but feed nothing back, so they are not part of the loop. Where
    the integral starts (control start or t₀) does not change the loop.

    Parameters
    ----------
    Kp, Ki, Kd : (p, q) arrays
    """
    dt, q = sp.dt, sp.q
    eye = np.eye(q)
    keep_i = np.flatnonzero(np.any(Ki, axis=0)).tolist()  # the outputs whose column is not zero
    keep_d = np.flatnonzero(np.any(Kd, axis=0)).tolist()
    s_i, s_d = eye[keep_i], eye[keep_d]  # selectors (m_i, q), (m_d, q)
    mi, md = len(keep_i), len(keep_d)
    m = mi + md
    a_c = np.zeros((m, m))
    a_c[:mi, :mi] = np.eye(mi)  # e_I(t_n) = e_I(t_{n-1}) + Δt e(t_n); the last sample is replaced
    c_c = np.hstack([Ki @ s_i.T, -(Kd @ s_d.T) / dt])
    k_e = Kp + dt * Ki + Kd / dt  # the gain on the current error
    b_e = np.vstack([dt * s_i, s_d])  # how e(t_n) enters the next controller state
    b_y, b_r, d_y, d_r = -b_e, b_e, -k_e, k_e
    names = [f"e_I[{i}](t-1)" for i in keep_i] + [f"e[{i}](t-1)" for i in keep_d]
    if derivative_on_measurement:
        # the stored sample is y(t_{n−1}) and K_D acts on −Δy/Δt: r enters only through K_P, K_I
        k_r = Kp + dt * Ki
        b_y = np.vstack([-dt * s_i, s_d])
        b_r = np.vstack([dt * s_i, np.zeros((md, q))])
        c_c = np.hstack([Ki @ s_i.T, (Kd @ s_d.T) / dt])
        d_y, d_r = -(k_r + Kd / dt), k_r
        names = names[:mi] + [f"y[{i}](t-1)" for i in keep_d]
    notes = []
    if mi < q:
        notes.append("integral states of outputs with a zero K_I column are left out: "
                     "they feed nothing back")
    return LinearLaw(a_c, b_y, b_r, c_c, d_y, d_r, np.zeros((sp.p, sp.n)), "pid", tuple(names),
                     tuple(notes))


def state_feedback_law(sp: SampledPlant, K: np.ndarray, kind: str = "lqr",
                       design: dict[str, Any] | None = None,
                       notes: tuple[str, ...] = ()) -> LinearLaw:
    """u = u* − K (x − x*) on the true state, (x*, u*) holding the reference (as the engine)."""
    nx, nu = reference_feedforward(sp)
    p, q = sp.p, sp.q
    return LinearLaw(np.zeros((0, 0)), np.zeros((0, q)), np.zeros((0, q)), np.zeros((p, 0)),
                     np.zeros((p, q)), nu + K @ nx, np.asarray(K, dtype=float), kind, (), notes,
                     design or {})


def engine_law(sp: SampledPlant, ctrl: Any) -> LinearLaw:
    """The :class:`LinearLaw` of a controller in the engine's form (``core.controllers``).

    The engine runs u = u_base + K_P e + K_I e_I + K_D e_d − K_x (x − x_target) with, for
    type ``lqr``, (x_target, u_base) the steady state holding r; so this is the PID law plus
    state feedback with the reference feedforward (an lqr, or an lqi mapped onto the engine).
    """
    own = getattr(ctrl, "linear_law", None)
    if own is not None:  # a type with states of its own (the LQG's estimate)
        return own(sp)
    g = ctrl.gains
    law = pid_law(sp, g.Kp, g.Ki, g.Kd)
    design = {"Kp": g.Kp.tolist(), "Ki": g.Ki.tolist(), "Kd": g.Kd.tolist()}
    if ctrl.type in ("lqr", "lqi"):  # simulate.STATE_FEEDBACK: x* and u* hold r
        K = np.asarray(ctrl.K, dtype=float)
        fb = state_feedback_law(sp, K)
        kind = "lqr" if not (np.any(g.Kp) or np.any(g.Ki) or np.any(g.Kd)) else "lqr+pid"
        return replace(law, K_x=K, D_r=law.D_r + fb.D_r, kind=kind,
                       design={"K": K.tolist(), **(design if kind != "lqr" else {})})
    if ctrl.type == "none":
        return zero_law(sp)
    return replace(law, design=design)


@dataclass(frozen=True)
class ClosedLoop:
    """ξ⁺ = A ξ + B_r r + B_w w + B_v v; y = C_y ξ (true output); u = C_u ξ + D_ur r + D_uv v.

    ξ = (x, c); v is measurement noise on y. Shapes: A (N, N), B_r (N, q), B_w (N, p),
    B_v (N, q), C_y (q, N), C_u (p, N), D_ur (p, q), D_uv (p, q).
    """

    A: np.ndarray
    B_r: np.ndarray
    B_w: np.ndarray
    B_v: np.ndarray
    C_y: np.ndarray
    C_u: np.ndarray
    D_ur: np.ndarray
    D_uv: np.ndarray
    states: tuple[str, ...]


def close_loop(sp: SampledPlant, law: LinearLaw) -> ClosedLoop:
    """The discrete closed loop of the sampled plant and ``law`` (deviation variables)."""
    phi, gam, h = sp.Phi, sp.Gamma, sp.H
    n, m, p = sp.n, law.A_c.shape[0], sp.p
    feed_x = law.D_y @ h - law.K_x  # (p, n): u's dependence on x
    a = np.empty((n + m, n + m))  # [[Φ + Γ feed_x, Γ C_c], [B_y H, A_c]]
    a[:n, :n] = phi + gam @ feed_x
    a[:n, n:] = gam @ law.C_c
    a[n:, :n] = law.B_y @ h
    a[n:, n:] = law.A_c
    b_r = np.vstack([gam @ law.D_r, law.B_r])
    b_w = np.vstack([gam, np.zeros((m, p))])
    b_v = np.vstack([gam @ law.D_y, law.B_y])
    c_y = np.hstack([h, np.zeros((sp.q, m))])
    c_u = np.hstack([feed_x, law.C_c])
    names = tuple(f"x{i + 1}" for i in range(n)) + law.states
    return ClosedLoop(a, b_r, b_w, b_v, c_y, c_u, law.D_r, law.D_y, names)


def input_loop(sp: SampledPlant, law: LinearLaw) -> tuple[np.ndarray, ...]:
    """(A, B, C, D) of the loop broken at the plant input, L_i (p×p), negative feedback.

    Inject u at the plant input, read what the controller sends back: L_i = −(u → u_c).
    """
    n, m, p = sp.n, law.A_c.shape[0], sp.p
    a = np.block([[sp.Phi, np.zeros((n, m))], [law.B_y @ sp.H, law.A_c]])
    b = np.vstack([sp.Gamma, np.zeros((m, p))])
    c = -np.hstack([law.D_y @ sp.H - law.K_x, law.C_c])
    return a, b, c, np.zeros((p, p))


def output_loop(sp: SampledPlant, law: LinearLaw) -> tuple[np.ndarray, ...]:
    """(A, B, C, D) of the loop broken at the measured output, L_o (q×q), negative feedback.

    Only defined when the law reads the outputs alone (no true-state feedback).
    """
    n, m, q = sp.n, law.A_c.shape[0], sp.q
    a = np.block([[law.A_c, np.zeros((m, n))], [sp.Gamma @ law.C_c, sp.Phi]])
    b = np.vstack([law.B_y, sp.Gamma @ law.D_y])
    c = -np.hstack([np.zeros((q, m)), sp.H])
    return a, b, c, np.zeros((q, q))
