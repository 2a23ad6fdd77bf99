"""What a finished session's comparison says in words: which gains, which cost, which information.

A student believes the labels. So the comparison names the gains it evaluates (the best
gains, frozen, or the gains kept after learning diverged, or the initial gains when no
episode improved on them), defines the cost it reports, says which signals each controller
used (an LQR feeds back the true, noise-free state; the PID and an LQG only the measured,
noisy outputs), and the session document states the two conventions the run used.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pidlab.core.status import SessionStatus

#: The engine compiles one loop per convention set: warm-up runs each.
CONVENTION_SETS = tuple({"integral_start": i, "derivative": d}
                        for i in ("control_start", "t0") for d in ("error", "measurement"))
DEFAULT_CONVENTIONS = {"integral_start": "control_start", "derivative": "error"}

_INTEGRAL = {
    "control_start": ("e_I sums from control start: e_I(t_on) = e(t_on) Δt (pidlab's default; "
                      "the open-loop error before it is not integrated)"),
    "t0": ("e_I sums from the first sample t₀ as the paper writes, e_I(t_n) = Σ_{k≤n} e(t_k) Δt: "
           "it already holds the open-loop error when control starts"),
}
_DERIVATIVE = {
    "error": "e_d = (e(t_n) − e(t_{n−1}))/Δt, the backward difference of the error (the paper)",
    "measurement": ("e_d = −(y(t_n) − y(t_{n−1}))/Δt, the difference of the measurement (no kick "
                    "when the reference steps)"),
}
#: What each baseline type feeds back.
_INFORMATION = {
    "lqr": "the true plant state x (state feedback), which no measurement noise reaches",
    "lqi": ("the true plant state x and the integrals of the measured errors (state feedback "
            "on a noise-free x)"),
    "lqg": ("the measured outputs y, the same noisy samples as the PID, through a Kalman "
            "filter (dlqe) that estimates x"),
    "pid": "the measured outputs y (the same samples as the learned PID)",
    "none": "nothing (open loop at u0)",
}
_NAMES = {"lqr": "LQR", "lqi": "LQI", "lqg": "LQG", "pid": "Baseline PID", "none": "Open loop"}


def conventions_document(conventions: dict[str, str]) -> dict[str, Any]:
    """The session document's ``conventions``: the two choices the run used, in words."""
    i, d = conventions["integral_start"], conventions["derivative"]
    return {"integral_start": i, "derivative": d,
            "integral_meaning": _INTEGRAL[i], "derivative_meaning": _DERIVATIVE[d]}


def episode_conventions(ctrl: Any, session: dict[str, str]) -> dict[str, str]:
    """The conventions one comparison run uses: the session's, except those a baseline PID
    names itself (its own law)."""
    out = dict(session)
    for key, default in DEFAULT_CONVENTIONS.items():
        own = getattr(ctrl, key, None)
        if own is not None and own != default:
            out[key] = own
    return out


def cost_definition(run: Any) -> str:
    """The cost the comparison reports, in words (the same sum the learning minimises)."""
    conv = run.conventions
    unit = run.plant.time_unit or "s"
    integral = "control start" if conv["integral_start"] == "control_start" else "t₀"
    diff = "error" if conv["derivative"] == "error" else "measurement"
    return (f"episode cost, gains frozen: the sum over the samples after control start "
            f"(t = {run.scenario.control_start:g} {unit}) of ½ (eᵀ W_P e + e_Iᵀ W_I e_I + "
            f"e_dᵀ W_D e_d) with the session's weights (eqs. 23–25), e_I summed from "
            f"{integral}, e_d the difference of the {diff}; each controller runs the scenario "
            "once with its gains held fixed. The status bar's best cost is the same sum during "
            "a learning episode, while the gains change at every sample, so it differs.")


def comparison_labels(run: Any) -> dict[str, Any]:
    """The comparison's words: ``labels``, ``evaluated``, ``learning``, ``cost_definition``,
    ``information`` and ``notes`` (see the module's docstring)."""
    learner = run.learner
    diverged = learner.status == SessionStatus.DIVERGED
    best = int(learner.best_episode)
    cost = learner.best_cost
    if best >= 2:
        gains = (f"the gains that entered episode {best} (learning cost {cost:.4g}, the "
                 "lowest), held fixed")
    elif best == 1:
        gains = ("the initial gains, held fixed: no later episode did better than episode 1, "
                 "which started from them")
    else:
        gains = "the initial gains, held fixed: no learning episode finished"
    if diverged:
        where = learner.reason.split(":")[0] if learner.reason else "learning diverged"
        evaluated = f"learning diverged ({where}); kept and evaluated here: {gains}"
        pid_label = (f"PID kept after divergence (episode {best} gains, frozen)" if best >= 2
                     else "Initial gains (learning diverged)")
    else:
        evaluated = f"best gains, frozen: {gains}"
        pid_label = ("Learned PID (best gains, frozen)" if best >= 2
                     else "Initial PID gains (frozen; not improved by learning)")
    base = run.baseline
    kind = base.type
    design: Any = base.design()
    base_name = _NAMES.get(kind, "Baseline")
    if kind == "lqr" and isinstance(design, dict) and design.get("design"):
        base_name = f"LQR ({design['design']})"
    noise = np.asarray(run.scenario.noise_std, dtype=float)
    noisy = bool(np.any(noise > 0))
    measured = ("the measured outputs y = H x + v, with the scenario's measurement noise "
                f"(std {np.round(noise, 12).tolist()})" if noisy else
                "the measured outputs y = H x (this scenario has no measurement noise)")
    info = {"pid": measured, "baseline": _INFORMATION.get(kind, "its own law")}
    notes: list[str] = []
    offered = None
    if kind in ("lqr", "lqi"):
        base_label = f"{base_name}, true state"
        offered = {"type": "lqg"}
        if noisy:
            notes.append(
                f"The {_NAMES[kind]} feeds back the true, noise-free state while the PID sees "
                "only the noisy measured outputs: this comparison favours the baseline. "
                "The baseline {\"type\": \"lqg\"} (a Kalman filter on the same measurements) "
                "compares on equal information.")
        else:
            notes.append(
                f"The {_NAMES[kind]} feeds back the full state x, which the PID does not "
                "measure (it sees the outputs only); {\"type\": \"lqg\"} estimates x from the "
                "outputs instead.")
    elif kind == "lqg":
        base_label = "LQG, measured outputs"
    else:
        base_label = base_name
    return {
        "labels": {"pid": pid_label, "baseline": base_label},
        "evaluated": {"pid": evaluated, "baseline": f"{base_label}: its design, fixed"},
        "learning": {"status": str(learner.status), "diverged": diverged,
                     "best_episode": best or None, "learned": best >= 2 and not diverged,
                     "marks": not diverged},
        "cost_definition": cost_definition(run),
        "conventions": conventions_document(run.conventions),
        "information": info,
        "measurement_noise": noisy,
        "equal_information_baseline": offered,
        "notes": notes,
    }
