"""The core's facade: probe, simulation, convergence and learning sessions from request bodies.

The API and the CLI both call only these functions, so they share one set of defaults
and one set of checks. Bodies are plain dicts (the JSON documents of docs/api.md); every
error is a :class:`PidlabError` whose ``loc`` is the path of the field in the body.
"""

from __future__ import annotations

import threading
from collections.abc import Iterator
from typing import Any

import numpy as np

from pidlab.core import learning
from pidlab.core.controllers import Controller, checked_controller
from pidlab.core.errors import ParameterError, PidlabError
from pidlab.core.metrics import metrics
from pidlab.core.plants import catalog as plants
from pidlab.core.plants.base import Plant, as_matrix, as_vector
from pidlab.core.probe import make_plan
from pidlab.core.probe import run_probe as _run_probe
from pidlab.core.scenario import Scenario, make_scenario
from pidlab.core.simulate import LearningLaw, Trajectory, simulate

MAX_EPISODES = 1000
MAX_SESSION_SAMPLES = 20_000_000  # episodes × samples per episode


def _plant(body: dict[str, Any]) -> Plant:
    if not isinstance(body, dict):
        raise ParameterError("the body must be a JSON object", ())
    if body.get("plant") is None:
        raise ParameterError("plant is required: a catalog id such as 'catamaran'", ("plant",))
    try:
        return plants.resolve(body["plant"])
    except PidlabError as err:
        raise err.at("plant") from None


def _scenario(plant: Plant, body: dict[str, Any]) -> Scenario:
    spec = body.get("scenario")
    if spec is not None and not isinstance(spec, dict):
        raise ParameterError("scenario must be an object", ("scenario",))
    try:
        return make_scenario(plant, spec)
    except PidlabError as err:
        raise err.at("scenario") from None


def _trajectory_metrics(plant: Plant, traj: Trajectory) -> dict[str, Any]:
    return metrics(traj.t, traj.y, traj.u, traj.ref, traj.w, traj.u0, traj.k_on, plant.dt)


def run_probe(body: dict[str, Any]) -> dict[str, Any]:
    """``POST /api/probes``: the Jacobian experiment of eq. 32 (or least squares)."""
    plant = _plant(body)
    return _run_probe(plant, make_plan(plant, body)).to_dict()


def run_simulation(body: dict[str, Any]) -> dict[str, Any]:
    """``POST /api/simulations``: one closed-loop run with metrics.

    An unstable loop is cut where it blew up: ``status`` is then ``"diverged"`` and
    ``reason`` says what exceeded which limit when; metrics cover what ran.
    """
    plant = _plant(body)
    scenario = _scenario(plant, body)
    controller = checked_controller(plant, body.get("controller"), "controller")
    traj = simulate(plant, scenario, controller)
    return {
        **traj.to_dict(),
        "metrics": _trajectory_metrics(plant, traj),
        "controller": controller.to_dict(),
        "scenario": scenario.to_dict(),
        "status": "diverged" if traj.diverged else "ok",
        "reason": f"the closed loop is unstable: {traj.reason}" if traj.diverged else None,
    }


def _jacobian(plant: Plant, body: dict[str, Any]) -> tuple[np.ndarray, dict[str, Any] | None]:
    """Ĵ from the body (a matrix, or "probe" for the plant's default experiment)."""
    raw = body.get("jacobian", "probe")
    if raw is None or raw == "probe":
        probe_spec = body.get("probe") or {}
        if not isinstance(probe_spec, dict):
            raise ParameterError("probe must be an object of probe fields", ("probe",))
        try:
            result = _run_probe(plant, make_plan(plant, probe_spec))
        except PidlabError as err:
            raise err.at("probe") from None
        summary = {"jacobian": result.jacobian.tolist(), "relative_error": result.relative_error,
                   "y0": result.y0.tolist()}
        jac = result.jacobian
    elif isinstance(raw, str):
        raise ParameterError("jacobian must be a q×p matrix or the string 'probe'", ("jacobian",))
    else:
        jac = as_matrix(raw, "jacobian", (plant.n_outputs, plant.n_inputs))
        summary = None
    if not np.any(jac):
        raise ParameterError("jacobian is all zeros: learning needs to know which way each input "
                             "moves each output", ("jacobian",))
    return jac, summary


def convergence(body: dict[str, Any]) -> dict[str, Any]:
    """``POST /api/convergence``: eq. 21's spectral radius and the safe η range."""
    plant = _plant(body)
    jac, _ = _jacobian(plant, body)
    eta = body.get("eta", plant.defaults()["session"]["eta"])
    eta = _positive(eta, "eta")
    true_j = plant.exact_jacobian(_scenario(plant, body).u0)
    return learning.convergence(true_j, jac, eta)


def _positive(value: Any, name: str) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        raise ParameterError(f"{name} must be a finite number", (name,))
    if value <= 0:
        raise ParameterError(f"{name} must be positive", (name,))
    return float(value)


def _weight(raw: Any, name: str, q: int) -> np.ndarray:
    try:
        arr = np.array(raw, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a list of {q} numbers (its diagonal)", (name,)) from None
    if arr.ndim == 2:
        mat = as_matrix(raw, name, (q, q))
        if np.any(mat != np.diag(np.diag(mat))):
            raise ParameterError(f"{name} must be diagonal (give its diagonal as a list)", (name,))
        diag = np.diag(mat).copy()
    else:
        diag = as_vector(raw, name, q, "one per output")
    if np.any(diag < 0):
        raise ParameterError(f"{name} must not have negative entries", (name,))
    return diag


def _int_in(value: Any, name: str, lo: int, hi: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or not lo <= value <= hi:
        raise ParameterError(f"{name} must be an integer from {lo} to {hi}", (name,))
    return value


class SessionRun:
    """A prepared learning session: iterate it to run its episodes.

    Everything is validated in the constructor; nothing runs until iteration. The
    object is driven by one thread; :meth:`stop` may be called from any thread.
    """

    def __init__(self, body: dict[str, Any]) -> None:
        plant = _plant(body)
        self.plant = plant
        defaults = plant.defaults()["session"]
        self.scenario = _scenario(plant, body)
        q = plant.n_outputs
        weights = body.get("weights") or {}
        if not isinstance(weights, dict):
            raise ParameterError("weights must be an object with W_P, W_I, W_D", ("weights",))
        unknown = set(weights) - {"W_P", "W_I", "W_D"}
        if unknown:
            raise ParameterError(f"unknown weight {sorted(unknown)[0]!r}; use W_P, W_I, W_D",
                                 ("weights", sorted(unknown)[0]))
        w: dict[str, np.ndarray] = {}
        for name in ("W_P", "W_I", "W_D"):
            raw = weights.get(name)
            try:
                w[name] = _weight(defaults["weights"][name] if raw is None else raw, name, q)
            except PidlabError as err:
                raise err.at("weights") from None
        if not any(np.any(v) for v in w.values()):
            raise ParameterError("all weights are zero: nothing to learn", ("weights",))
        eta = _positive(body.get("eta", defaults["eta"]), "eta")
        max_episodes = _int_in(body.get("max_episodes", defaults["max_episodes"]), "max_episodes",
                               1, MAX_EPISODES)
        if max_episodes * self.scenario.n_samples > MAX_SESSION_SAMPLES:
            raise ParameterError(
                f"max_episodes × samples per episode may be at most {MAX_SESSION_SAMPLES}: "
                "use fewer episodes or a shorter duration", ("max_episodes",))
        tolerance = body.get("tolerance", learning.StopRule.tolerance)
        tolerance = _positive(tolerance, "tolerance")
        patience = _int_in(body.get("patience", learning.StopRule.patience), "patience", 1, 1000)
        self.jacobian, self.probe = _jacobian(plant, body)
        init = body.get("initial_gains") or {}
        if not isinstance(init, dict):
            raise ParameterError("initial_gains must be an object with Kp, Ki, Kd", ("initial_gains",))
        pid = checked_controller(plant, {"type": "pid", **{k: init.get(k) for k in ("Kp", "Ki", "Kd")}},
                                 "initial_gains")
        self.baseline: Controller = checked_controller(plant, body.get("baseline"), "baseline")
        self.law = LearningLaw(self.jacobian, w["W_P"], w["W_I"], w["W_D"], eta)
        self.learner = learning.Learner(plant, self.scenario, pid,
                                        self.law, learning.StopRule(max_episodes, tolerance, patience))
        self.convergence = learning.convergence(plant.exact_jacobian(self.scenario.u0),
                                                self.jacobian, eta)
        self.request = {
            "plant": body["plant"],
            "scenario": self.scenario.to_dict(),
            "weights": {k: v.tolist() for k, v in w.items()},
            "eta": eta,
            "jacobian": self.jacobian.tolist() if self.probe is None else "probe",
            "max_episodes": max_episodes,
            "tolerance": tolerance,
            "patience": patience,
            "initial_gains": pid.gains.to_dict(),
            "baseline": self.baseline.to_dict(),
        }
        if self.probe is not None:
            self.request["probe"] = body.get("probe") or {}
        self._failure: str | None = None
        self._outcome: dict[str, Any] | None = None
        self._lock = threading.Lock()

    # -- running -------------------------------------------------------------------
    def __iter__(self) -> Iterator[learning.EpisodeRecord]:
        try:
            yield from self.learner
        except Exception as exc:  # a bug must end the session as failed, not kill a worker
            self._failure = f"internal error in episode {self.learner.best_episode + 1}: {exc!r}"

    def stop(self) -> None:
        self.learner.stop()

    @property
    def status(self) -> str:
        return "failed" if self._failure else self.learner.status

    @property
    def reason(self) -> str | None:
        return self._failure or self.learner.reason

    def best_gains(self) -> dict[str, Any]:
        return self.learner.best_gains().to_dict()

    def best_trajectory(self) -> dict[str, Any] | None:
        """Full-resolution {t, y, u} of the lowest-cost episode (None before the first)."""
        traj = self.learner.best_trajectory
        return None if traj is None else traj.to_dict()

    # -- results -------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        """Session-document fields beside id/status/reason/episodes, so far."""
        best = self.learner.best_episode
        return {
            "gains": self.best_gains(),
            "best_episode": best or None,
            "best_cost": self.learner.best_cost if best else None,
            "convergence": self.convergence,
            "comparison": self._outcome["comparison"] if self._outcome else None,
            "jacobian": self.jacobian.tolist(),
            "probe": self.probe,
            "plant": self.request["plant"],
            "request": self.request,
        }

    def outcome(self) -> dict[str, Any]:
        """The final summary, with the comparison of the best PID against the baseline."""
        with self._lock:
            if self._outcome is None:
                self._outcome = {"comparison": self._compare()}
        return self.summary()

    def _compare(self) -> dict[str, Any]:
        best = self.learner.best_gains()
        pid = Controller("pid", best, np.zeros((self.plant.n_inputs, self.plant.n_states)))
        out: dict[str, Any] = {}
        for name, ctrl in (("pid", pid), ("baseline", self.baseline)):
            traj = simulate(self.plant, self.scenario, ctrl, self.law)
            out[name] = _trajectory_metrics(self.plant, traj)
            out[name]["cost"] = traj.cost if np.isfinite(traj.cost) else None
            out[name]["stable"] = not traj.diverged
        out["baseline_controller"] = self.baseline.to_dict()
        return out


def prepare_session(body: dict[str, Any]) -> SessionRun:
    """Validate a ``POST /api/sessions`` body and return the session, not yet run."""
    if not isinstance(body, dict):
        raise ParameterError("the body must be a JSON object", ())
    return SessionRun(body)


def session_document(
    session_id: str,
    *,
    status: str,
    reason: str | None,
    episodes: list[dict[str, Any]],
    summary: dict[str, Any],
) -> dict[str, Any]:
    """The ``GET /api/sessions/{id}`` document (also what ``pidlab run`` prints for a session)."""
    return {"id": session_id, "status": status, "reason": reason, "episodes": episodes, **summary}


def warmup() -> None:
    """Load (or compile, on first use) the engine for every plant kind, so no user waits.

    The kernel is cached on disk by numba; a server calls this at start-up in a thread
    and the container image calls it at build time.
    """
    for plant in ("catamaran", "quadruple-tank"):
        run = prepare_session({"plant": plant, "max_episodes": 1,
                               "scenario": {"duration": 30.0 if plant != "catamaran" else 1.0,
                                            "control_start": 0.0}})
        for _ in run:
            pass
