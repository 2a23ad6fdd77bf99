"""Closed-loop analysis: eigenvalues and stability, step responses, disk margins, S and T.

Everything is about the discrete loop the engine runs: the plant's model at its sample
time (for a nonlinear plant its linearisation at the operating point, labelled so) closed
by the controller written as a :class:`~pidlab.core.loop.LinearLaw` — the matrix PID with
its integral and backward-difference states, LQR, LQR with integral action, LQG or none.
Saturation and the actuator's range are left out (they are not linear); the result says so.

``stable`` means: every eigenvalue z of the closed-loop matrix has |z| < 1 − tolerance.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import replace
from typing import Any, NamedTuple

import control
import numpy as np

from pidlab.core import baselines
from pidlab.core.controllers import make_controller
from pidlab.core.errors import ParameterError, PidlabError
from pidlab.core.loop import (
    ClosedLoop,
    LinearLaw,
    SampledPlant,
    close_loop,
    engine_law,
    input_loop,
    output_loop,
    pid_law,
    sampled_plant,
    state_feedback_law,
    zero_law,
)
from pidlab.core.plants import catalog as plants
from pidlab.core.plants.base import Plant
from pidlab.core.scenario import make_scenario

TOLERANCE = baselines.STABILITY_TOL
UNSTABLE_MARGINS = "unstable loop: margins undefined"
FREQUENCY_POINTS = 60
FREQUENCY_DECADES = 4.0
TRACE_POINTS = 200
MIN_STEP_SAMPLES = 50
MAX_STEP_SAMPLES = 20_000
ANALYSED_TYPES = ("none", "pid", "lqr", "lqi", "lqg")


def _num(x: Any) -> float | None:
    """A finite float, or None."""
    try:
        v = float(x)
    except (TypeError, ValueError, OverflowError):
        return None
    return v if math.isfinite(v) else None


def _mat(a: np.ndarray) -> list[list[float]]:
    return np.asarray(a, dtype=float).tolist()


def time_unit(plant: Plant) -> str:
    """The plant's time unit ("s" unless the plant says otherwise)."""
    unit = getattr(plant, "time_unit", "s")
    return unit if isinstance(unit, str) and unit else "s"


# -- controllers ---------------------------------------------------------------------------------
def law_for(plant: Plant, sp: SampledPlant, spec: dict[str, Any] | None,
            noise_std: np.ndarray | None = None) -> LinearLaw:
    """The :class:`LinearLaw` of a request's controller object (None: the plant's reference LQR).

    ``pid``, ``none`` and an ``lqr`` given by its ``K`` are read exactly as the engine reads
    them (:func:`pidlab.core.controllers.make_controller`); an ``lqr`` by ``Q``/``R`` (with
    an optional ``design``), ``lqi`` and ``lqg`` are designed by :mod:`pidlab.core.baselines`.
    Errors are located relative to the controller object.
    """
    if spec is not None and not isinstance(spec, dict):
        raise ParameterError("the controller must be an object with a 'type'", ())
    spec = dict(plant.defaults()["lqr"] if spec is None else spec)
    kind = spec.get("type")
    if kind not in ANALYSED_TYPES:
        raise ParameterError(f"controller type must be one of {', '.join(ANALYSED_TYPES)}", ("type",))
    notes: list[str] = []
    if spec.get("u_min") is not None or spec.get("u_max") is not None:
        notes.append("the analysis is of the linear loop: the command limits u_min/u_max "
                     "(and anti-windup) are left out")
    if kind == "lqi" and spec.get("K_x") is None and spec.get("K_z") is None:
        law = baselines.lqi(plant, sp, spec)
    elif kind == "lqi":  # given gains: read as the engine runs them
        law = engine_law(sp, make_controller(plant, spec))
    elif kind == "lqg":
        law = baselines.lqg(plant, sp, spec, noise_std)
    elif kind == "lqr" and spec.get("K") is None:
        if spec.get("Q") is None and spec.get("R") is None and spec.get("design") is None:
            # the plant's reference LQR, as the engine builds it
            spec = {**plant.defaults()["lqr"], **{k: v for k, v in spec.items() if v is not None}}
        law = (baselines.lqr(plant, sp, spec) if spec.get("K") is None
               else state_feedback_law(sp, _gain(plant, spec), "lqr", {"K": spec["K"]}))
    else:
        ctrl = make_controller(plant, spec)
        if ctrl.type == "pid":
            law = pid_law(sp, ctrl.gains.Kp, ctrl.gains.Ki, ctrl.gains.Kd)
            law = replace(law, design={"Kp": _mat(ctrl.gains.Kp), "Ki": _mat(ctrl.gains.Ki),
                                     "Kd": _mat(ctrl.gains.Kd)})
        elif ctrl.type == "lqr":
            law = state_feedback_law(sp, ctrl.K, "lqr", {"K": _mat(ctrl.K)})
        else:
            law = zero_law(sp)
    if notes:
        law = replace(law, notes=law.notes + tuple(notes))
    return law


def stability_summary(plant: Plant, u0: np.ndarray, ctrl: Any) -> dict[str, Any]:
    """A compact closed-loop verdict for a session document: stable, ρ, margins, no arrays.

    ``ctrl`` is an engine controller (``core.controllers.Controller``); ``u0`` the scenario's
    operating point (where a nonlinear plant is linearised).
    """
    sp = sampled_plant(plant, u0)
    return _summary(analyse(plant, sp, engine_law(sp, ctrl), steps=False))


def _quick(plant: Plant, sp: SampledPlant, law: LinearLaw) -> dict[str, Any]:
    """:func:`_summary` of ``analyse(steps=False, with_margins=False)`` without the disk
    margins, computed from the closed-loop matrix alone (no tables it would drop)."""
    verdict = _verdict(plant, sp, law, _checked_loop(sp, law).A, rows=False)
    return {
        "stable": verdict.stable,
        "spectral_radius": verdict.rho,
        "tolerance": TOLERANCE,
        "verdict": verdict.text,
        "linearized": sp.linearized,
        "eigenvalues": verdict.eigenvalues,
        "margins_note": _uncomputed_margins(verdict.stable)["note"],
        "notes": verdict.notes,
    }


def _summary(doc: dict[str, Any]) -> dict[str, Any]:
    margin = doc["margins"]
    return {
        "stable": doc["stable"],
        "spectral_radius": doc["spectral_radius"],
        "tolerance": doc["tolerance"],
        "verdict": doc["verdict"],
        "linearized": doc["plant"]["linearized"],
        "eigenvalues": [{"z": row["z"], "abs": row["abs"], "s": row["s"]}
                        for row in doc["eigenvalues"]],
        "disk_margin_input": (margin["input"] or {}).get("disk_margin"),
        "disk_margin_output": (margin["output"] or {}).get("disk_margin"),
        "margins_note": margin["note"],
        "notes": doc["notes"],
    }


def _gain(plant: Plant, spec: dict[str, Any]) -> np.ndarray:
    if spec.get("design") is not None:
        raise ParameterError("design applies to a gain designed from Q and R; a given K is "
                             "used as it is", ("design",))
    return make_controller(plant, {"type": "lqr", "K": spec["K"]}).K


# -- eigenvalues ---------------------------------------------------------------------------------
def eigen_table(a: np.ndarray, dt: float, full: bool = True) -> list[dict[str, Any]]:
    """Eigenvalues z of a discrete closed-loop matrix with s = ln z / Δt, largest |z| first.

    s is None for z = 0 (a pure delay: ln 0 is undefined); damping and natural frequency
    follow from s (``full`` False leaves those two out: a session document's short rows).
    """
    rows = []
    for z in sorted(np.linalg.eigvals(a), key=lambda z: (-abs(z), -z.imag)):
        mag = abs(z)
        row: dict[str, Any] = {"z": [float(z.real), float(z.imag)], "abs": float(mag)}
        if mag > 1e-300:
            s = np.log(complex(z)) / dt
            row["s"] = [float(s.real), float(s.imag)]
            if full:
                wn = abs(s)
                row["natural_frequency"] = _num(wn)
                row["damping"] = _num(-s.real / wn) if wn > 0 else None
        else:
            row["s"] = None
            if full:
                row["natural_frequency"] = None
                row["damping"] = None
        rows.append(row)
    return rows


def continuous_reference(plant: Plant, sp: SampledPlant, law: LinearLaw) -> dict[str, Any] | None:
    """The same gains in continuous time (no sampling, an ideal derivative), for comparison.

    For a PID: ė = −C ẋ, so (I + K_D C B) u = −(K_P C + K_D C A) x + K_I z, ż = e.
    None for a discrete-domain plant and for the discrete-only designs (lqi, lqg).
    """
    if sp.continuous is None or law.kind in ("lqi", "lqg"):
        return None
    a, b = sp.continuous
    c = sp.H
    if law.kind == "pid":
        kp, ki, kd = (np.asarray(law.design[k]) for k in ("Kp", "Ki", "Kd"))
        m = np.eye(sp.p) + kd @ c @ b
        if abs(np.linalg.det(m)) < 1e-12:
            return {"eigenvalues": None, "stable": None,
                    "note": "I + K_D C B is singular: the ideal-derivative loop is not proper"}
        keep = [i for i in range(sp.q) if np.any(ki[:, i])]
        sel = np.eye(sp.q)[keep]
        minv = np.linalg.inv(m)
        top = np.hstack([a - b @ minv @ (kp @ c + kd @ c @ a), b @ minv @ ki @ sel.T])
        bottom = np.hstack([-sel @ c, np.zeros((len(keep), len(keep)))])
        ac = np.vstack([top, bottom])
        note = ("the same gains in continuous time with an ideal derivative (no sampling): what "
                "a continuous-time analysis of these gains predicts, not what the engine runs")
    elif law.kind == "lqr":
        ac = a - b @ law.K_x
        note = ("the same K in continuous time (no sampling): the design's own poles, not what "
                "the engine runs")
    else:
        ac = a
        note = "the continuous model's own poles"
    eig = sorted(np.linalg.eigvals(ac), key=lambda s: (-s.real, -s.imag))
    return {"eigenvalues": [[float(s.real), float(s.imag)] for s in eig],
            "stable": bool(all(s.real < 0 for s in eig)), "note": note}


# -- step responses ------------------------------------------------------------------------------
def step_horizon(a: np.ndarray, dt: float) -> int:
    """Samples of the step responses: about six time constants of the slowest stable mode."""
    mags = np.abs(np.linalg.eigvals(a)) if a.size else np.zeros(1)
    slow = float(np.max(mags[mags < 1.0], initial=0.0))
    if slow <= 1e-12:
        return MIN_STEP_SAMPLES
    tau = -1.0 / math.log(slow)  # in samples
    return int(min(max(6.0 * tau, MIN_STEP_SAMPLES), MAX_STEP_SAMPLES))


_INFO_KEYS = {"RiseTime": "rise_time", "SettlingTime": "settling_time", "Overshoot": "overshoot",
              "Undershoot": "undershoot", "Peak": "peak", "PeakTime": "peak_time",
              "SteadyStateValue": "steady_state"}


#: Below this fraction of the peak deviation a final value counts as "back to where it started".
RETURNS_TO_ZERO = 0.05


def _info(y: np.ndarray, t: np.ndarray) -> dict[str, Any]:
    """``control.step_info`` of one response, finite numbers only.

    Rise time, settling time and overshoot are relative to the final value; for a response
    that returns (nearly) to 0 (a coupled output, a rejected disturbance) they are undefined
    and null, and ``settling_time_of_peak`` (last time |y − y_final| exceeds 2 % of the peak
    deviation) says when it has died out.
    """
    with warnings.catch_warnings(), np.errstate(all="ignore"):
        warnings.simplefilter("ignore")
        raw = control.step_info(y, t)
    info: dict[str, Any] = {ours: _num(raw.get(theirs)) for theirs, ours in _INFO_KEYS.items()}
    final = float(y[-1])
    peak = float(np.max(np.abs(y))) if y.size else 0.0
    band = 0.02 * peak
    outside = np.nonzero(np.abs(y - final) > band)[0]
    info["settling_time_of_peak"] = (float(t[min(outside[-1] + 1, t.size - 1)]) if outside.size
                                     else 0.0) if peak > 0 else None
    info["returns_to_zero"] = bool(abs(final) < RETURNS_TO_ZERO * peak) if peak > 0 else True
    if info["returns_to_zero"]:
        for key in ("rise_time", "settling_time", "overshoot", "undershoot"):
            info[key] = None
    return info


def step_responses(plant: Plant, sp: SampledPlant, loop: ClosedLoop) -> dict[str, Any]:
    """A unit reference step on each output and a unit input-disturbance step on each input.

    python-control ``step_response`` of the closed loop (outputs y and u), ``step_info``
    per output (2 % settling band, 10-90 % rise, overshoot in % of the final value; a
    figure that is undefined, e.g. overshoot of a response that returns to 0, is null).
    """
    samples = step_horizon(loop.A, sp.dt)
    t = np.arange(samples) * sp.dt
    outputs = np.vstack([loop.C_y, loop.C_u])
    idx = np.unique(np.linspace(0, samples - 1, min(samples, TRACE_POINTS)).round().astype(int))
    out: dict[str, Any] = {"samples": samples, "t_final": float(t[-1]), "dt": sp.dt,
                           "t": t[idx].tolist()}
    y_names = [s.name for s in plant.outputs]
    u_names = [s.name for s in plant.inputs]
    for name, b, d, labels in (
        ("reference", loop.B_r, np.vstack([np.zeros((sp.q, sp.q)), loop.D_ur]), y_names),
        ("disturbance", loop.B_w, np.zeros((sp.q + sp.p, sp.p)), u_names),
    ):
        sys = control.ss(loop.A, b, outputs, d, sp.dt)
        resp = control.step_response(sys, t, squeeze=False)
        yout = np.asarray(resp.outputs)  # (q + p, inputs, samples)
        rows = []
        for j, label in enumerate(labels):
            rows.append({
                "step_on": label,
                "outputs": [{"name": y_names[i], **_info(yout[i, j], t)} for i in range(sp.q)],
                "max_abs_u": [_num(np.max(np.abs(yout[sp.q + a, j]))) for a in range(sp.p)],
                "y": [np.nan_to_num(yout[i, j, idx]).tolist() for i in range(sp.q)],
                "u": [np.nan_to_num(yout[sp.q + a, j, idx]).tolist() for a in range(sp.p)],
            })
        out[name] = rows
    return out


# -- margins and sensitivities ---------------------------------------------------------------------
def frequency_grid(dt: float) -> np.ndarray:
    """A log grid of ω (rad per time unit) over four decades up to the Nyquist frequency π/Δt."""
    top = math.pi / dt
    return np.logspace(math.log10(top) - FREQUENCY_DECADES, math.log10(top), FREQUENCY_POINTS)


def _freqresp(abcd: tuple[np.ndarray, ...], omega: np.ndarray, dt: float) -> np.ndarray:
    """G(e^{jωΔt}) for each ω: (len(omega), outputs, inputs)."""
    a, b, c, d = abcd
    z = np.exp(1j * omega * dt)
    eye = np.eye(a.shape[0])
    out = np.empty((omega.size, c.shape[0], b.shape[1]), dtype=complex)
    for k, zk in enumerate(z):
        out[k] = c @ np.linalg.solve(zk * eye - a, b) + d if a.size else d
    return out


def _disk(abcd: tuple[np.ndarray, ...], omega: np.ndarray, dt: float) -> dict[str, Any]:
    """Balanced (skew 0) disk margin of a loop L with python-control ``disk_margins``."""
    sys = control.ss(*abcd, dt)
    try:
        with warnings.catch_warnings(), np.errstate(all="ignore"):
            warnings.simplefilter("ignore")
            dm, dgm, dpm = control.disk_margins(sys, omega, skew=0.0, returnall=True)
    except Exception as exc:  # slycot missing, or ab13md failing on an ill-posed point
        return {"disk_margin": None, "note": f"disk margins could not be computed: {exc}"}
    dm = np.asarray(dm, dtype=float)
    k = int(np.nanargmin(dm))
    alpha = float(dm[k])
    lo = (1 - alpha / 2) / (1 + alpha / 2)
    hi = (1 + alpha / 2) / (1 - alpha / 2) if alpha < 2 else math.inf
    return {
        "disk_margin": _num(alpha),
        "gain_margin_db": _num(np.min(dgm)),
        "gain_range": [_num(lo), _num(hi)],
        "phase_margin_deg": _num(np.min(dpm)),
        "frequency": _num(omega[k]),
    }


def _sigmas(abcd: tuple[np.ndarray, ...], omega: np.ndarray, dt: float) -> dict[str, Any]:
    """Singular values of S = (I + L)⁻¹ and T = L (I + L)⁻¹ at each ω, largest first."""
    lresp = _freqresp(abcd, omega, dt)
    eye = np.eye(lresp.shape[1])
    s = np.linalg.inv(eye + lresp)
    t = eye - s
    sv_s = np.linalg.svd(s, compute_uv=False)
    sv_t = np.linalg.svd(t, compute_uv=False)
    ks, kt = int(np.argmax(sv_s[:, 0])), int(np.argmax(sv_t[:, 0]))
    return {"S": sv_s.tolist(), "T": sv_t.tolist(),
            "S_peak": float(sv_s[ks, 0]), "S_peak_frequency": float(omega[ks]),
            "T_peak": float(sv_t[kt, 0]), "T_peak_frequency": float(omega[kt])}


def margins(sp: SampledPlant, law: LinearLaw, stable: bool) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """(disk margins at the plant input and output, singular values of S and T)."""
    if not stable:
        return ({"input": None, "output": None, "note": UNSTABLE_MARGINS},
                None)
    if law.is_zero:
        return ({"input": None, "output": None, "note": "no controller: there is no loop to break"},
                None)
    omega = frequency_grid(sp.dt)
    li = input_loop(sp, law)
    result: dict[str, Any] = {"input": _disk(li, omega, sp.dt), "output": None, "note": None,
                              "skew": 0.0,
                              "meaning": ("balanced disk margins (skew 0): simultaneous, independent "
                                          "gain and phase changes in every channel that the loop "
                                          "tolerates, worst case over the frequency grid")}
    sens: dict[str, Any] = {"omega": omega.tolist(), "input": _sigmas(li, omega, sp.dt),
                            "output": None}
    if law.reads_state:
        result["note"] = ("state feedback on the true state: the loop is broken at the plant input "
                          "only (there is no output loop)")
    else:
        lo = output_loop(sp, law)
        result["output"] = _disk(lo, omega, sp.dt)
        sens["output"] = _sigmas(lo, omega, sp.dt)
    return result, sens


# -- the analysis --------------------------------------------------------------------------------
class _Verdict(NamedTuple):
    eigenvalues: list[dict[str, Any]]
    rho: float
    stable: bool
    text: str
    notes: list[str]


def _checked_loop(sp: SampledPlant, law: LinearLaw) -> ClosedLoop:
    loop = close_loop(sp, law)
    if not np.isfinite(loop.A).all():
        raise ParameterError("the closed-loop matrix overflows: the gains or the model are too "
                             "large to analyse", ("controller",))
    return loop


def _verdict(plant: Plant, sp: SampledPlant, law: LinearLaw, a: np.ndarray,
             rows: bool = True) -> _Verdict:
    """Eigenvalues, ρ, ``stable`` and the verdict sentence of the closed-loop matrix ``a``.

    ``rows`` False gives the short eigenvalue rows (z, |z|, s) of a session document.
    """
    eig = eigen_table(a, sp.dt, full=rows) if a.size else []
    rho = float(max((row["abs"] for row in eig), default=0.0))
    stable = rho < 1.0 - TOLERANCE
    notes = list(law.notes)
    if sp.linearized:
        notes.insert(0, "nonlinear plant: this is the loop of its linearisation at the operating "
                        f"point u0 = {np.round(sp.u0, 6).tolist()}, valid for small deviations")
    if stable:
        text = (f"stable: every closed-loop eigenvalue has |z| < 1 (largest {rho:.6g}; "
                f"tolerance {TOLERANCE:g})")
    else:
        growth = math.log(rho) / sp.dt if rho > 0 else 0.0
        text = (f"unstable: the largest closed-loop eigenvalue has |z| = {rho:.6g} ≥ 1 − "
                f"{TOLERANCE:g}; deviations grow by about ×e every "
                f"{(1 / growth if growth > 0 else math.inf):.3g} {time_unit(plant)}")
    return _Verdict(eig, rho, bool(stable), text, notes)


def _uncomputed_margins(stable: bool) -> dict[str, Any]:
    return {"input": None, "output": None, "note": (
        UNSTABLE_MARGINS if not stable else
        "not computed here: POST /api/analysis with this controller gives them")}


def analyse(plant: Plant, sp: SampledPlant, law: LinearLaw, steps: bool = True,
            with_margins: bool = True) -> dict[str, Any]:
    """The closed-loop analysis document of ``law`` on the sampled plant (JSON-ready, finite).

    ``steps`` / ``with_margins`` False leave out the step responses / the disk margins and
    S, T (the costly parts), e.g. for a session document; the result then says so.
    """
    loop = _checked_loop(sp, law)
    v = _verdict(plant, sp, law, loop.A)
    stable, rho, unit = v.stable, v.rho, time_unit(plant)
    try:
        if with_margins:
            margin, sens = margins(sp, law, stable)
        else:
            margin, sens = _uncomputed_margins(stable), None
    except (np.linalg.LinAlgError, ValueError, ArithmeticError) as exc:
        why = f"margins could not be computed for this loop: {exc}"
        margin, sens = {"input": None, "output": None, "note": why}, None
    step, step_why = None, None
    if stable and steps:
        try:
            step = step_responses(plant, sp, loop)
        except (np.linalg.LinAlgError, ValueError, ArithmeticError) as exc:
            step_why = f"step responses could not be computed for this loop: {exc}"
    elif not stable:
        step_why = "unstable loop: the step responses grow without bound"
    return {
        "plant": {"id": plant.id, "name": plant.name, "linearized": sp.linearized,
                  "operating_point": {"u0": sp.u0.tolist()} if sp.linearized else None,
                  "dt": sp.dt, "time_unit": unit},
        "controller": {"type": law.kind, **law.design, "states": list(law.states)},
        "closed_loop": {"A": _mat(loop.A), "states": list(loop.states), "order": int(loop.A.shape[0]),
                        "form": ("ξ(t_{n+1}) = A ξ(t_n) + B_r r + B_w w with ξ = (plant state, "
                                 "controller states), deviations from the operating point")},
        "eigenvalues": v.eigenvalues,
        "spectral_radius": rho,
        "stable": stable,
        "tolerance": TOLERANCE,
        "stability_rule": (f"stable means every eigenvalue z of the sampled closed loop "
                           f"(Δt = {sp.dt:g} {unit}) has |z| < 1 − {TOLERANCE:g}"),
        "verdict": v.text,
        "continuous": continuous_reference(plant, sp, law),
        "step": step,
        "step_note": step_why,
        "margins": margin,
        "sensitivity": sens,
        "sensitivity_note": None if sens is not None else margin["note"],
        "notes": v.notes,
        "time_unit": unit,
        "frequency_unit": f"rad/{unit}",
    }


def analyse_request(body: dict[str, Any]) -> dict[str, Any]:
    """``POST /api/analysis`` ``{plant, controller, scenario?}``: the closed-loop analysis.

    The scenario (optional) gives the operating point ``u0`` of a nonlinear plant's
    linearisation and ``noise_std`` for the LQG's default measurement covariance.
    """
    if not isinstance(body, dict):
        raise ParameterError("the body must be a JSON object", ())
    if body.get("plant") is None:
        raise ParameterError("plant is required: a catalog id such as 'catamaran'", ("plant",))
    try:
        plant = plants.resolve(body["plant"])
    except PidlabError as err:
        raise err.at("plant") from None
    scen = body.get("scenario")
    if scen is not None and not isinstance(scen, dict):
        raise ParameterError("scenario must be an object", ("scenario",))
    try:
        scenario = make_scenario(plant, scen)
    except PidlabError as err:
        raise err.at("scenario") from None
    sp = sampled_plant(plant, scenario.u0)
    try:
        law = law_for(plant, sp, body.get("controller"), scenario.noise_std)
    except PidlabError as err:
        raise err.at("controller") from None
    return analyse(plant, sp, law)


SESSION_ANALYSIS_MEANING = (
    "stable: every eigenvalue z of the sampled closed loop has |z| < 1 − "
    f"{TOLERANCE:g}; the episode guard is reported separately as blew up")


def gains_verdict(plant: Plant, sp: SampledPlant, gains: Any) -> dict[str, Any]:
    """The closed-loop verdict of PID gains (``Gains``) as a session document carries it."""
    law = replace(pid_law(sp, gains.Kp, gains.Ki, gains.Kd),
                  design={"Kp": _mat(gains.Kp), "Ki": _mat(gains.Ki), "Kd": _mat(gains.Kd)})
    return _quick(plant, sp, law)


def controller_verdict(plant: Plant, sp: SampledPlant, ctrl: Any) -> dict[str, Any]:
    """The same verdict of an engine controller (read with :func:`~pidlab.core.loop.engine_law`)."""
    return _quick(plant, sp, engine_law(sp, ctrl))


def session_analysis(plant: Plant, u0: np.ndarray, gains: dict[str, Any],
                     baseline: Any) -> dict[str, Any]:
    """The closed-loop verdicts a finished session carries: one per named PID gain set
    (e.g. ``{"best": Gains, "final": Gains}``) and one for the baseline controller.

    Each is the closed loop's eigenvalues, spectral radius and ``stable`` (well under a
    millisecond: no margins or step responses, which ``POST /api/analysis`` gives); a
    baseline the engine runs as its own form (PID, LQR) is read with
    :func:`~pidlab.core.loop.engine_law`.
    """
    sp = sampled_plant(plant, u0)
    out: dict[str, Any] = {name: gains_verdict(plant, sp, g) for name, g in gains.items()}
    out["baseline"] = controller_verdict(plant, sp, baseline)
    out["meaning"] = SESSION_ANALYSIS_MEANING
    return out
