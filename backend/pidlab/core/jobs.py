"""The core's facade: probe, simulation, convergence and learning sessions from request bodies.

The API and the CLI both call only these functions, so they share one set of defaults
and one set of checks. A body is its contract model (:mod:`pidlab.contract.requests`),
or the plain dict of docs/api.md, validated here with the same model; every error is a
:class:`PidlabError` whose ``loc`` is the path of the field in the body.
"""

from __future__ import annotations

import copy
import threading
from collections import OrderedDict
from collections.abc import Callable, Iterator
from dataclasses import replace
from typing import Any

import numpy as np

from pidlab import encoding
from pidlab.contract.limits import MAX_SESSION_SAMPLES
from pidlab.contract.messages import validate
from pidlab.contract.plants import PlantSpec
from pidlab.contract.requests import (
    ConvergenceRequest,
    ProbeRequest,
    SessionRequest,
    SimulationRequest,
    Weights,
)
from pidlab.core import analysis, boundary, gradient, learning, verdicts
from pidlab.core.controllers import Controller, checked_controller
from pidlab.core.controllers.pid import Pid
from pidlab.core.engine import display
from pidlab.core.errors import ParameterError, PidlabError
from pidlab.core.learning import FRAME_POINTS
from pidlab.core.loop import SampledPlant, sampled_plant
from pidlab.core.metrics import metrics
from pidlab.core.plants import catalog as plants
from pidlab.core.plants.base import Plant
from pidlab.core.probe import make_plan
from pidlab.core.probe import run_probe as _run_probe
from pidlab.core.scenario import Scenario, make_scenario
from pidlab.core.shapes import matrix, vector
from pidlab.core.simulate import LearningLaw, Trajectory, simulate
from pidlab.core.status import SessionStatus

Body = dict[str, Any]
#: A session's measured η boundary (``measure_boundary``) stops refining after this long.
BOUNDARY_TIME_LIMIT = 20.0


def _plant(spec: PlantSpec) -> Plant:
    try:
        return plants.resolve(spec)
    except PidlabError as err:
        raise err.at("plant") from None


def _scenario(plant: Plant, req: SimulationRequest | SessionRequest | ConvergenceRequest
              ) -> Scenario:
    try:
        return make_scenario(plant, req.scenario)
    except PidlabError as err:
        raise err.at("scenario") from None


def _trajectory_metrics(plant: Plant, traj: Trajectory) -> dict[str, Any]:
    return metrics(traj.t, traj.y, traj.u, traj.ref, traj.w, traj.u0, traj.k_on, plant.dt)


def run_probe(body: ProbeRequest | Body) -> dict[str, Any]:
    """``POST /api/probes``: the Jacobian experiment of eq. 32 (or least squares)."""
    req = validate(ProbeRequest, body)
    plant = _plant(req.plant)
    return _run_probe(plant, make_plan(plant, req)).to_dict()


def run_simulation(body: SimulationRequest | Body) -> dict[str, Any]:
    """``POST /api/simulations``: one closed-loop run with metrics.

    An unstable loop is cut where it blew up: ``status`` is then ``"diverged"`` and
    ``reason`` says what exceeded which limit when; metrics cover what ran.
    """
    req = validate(SimulationRequest, body)
    plant = _plant(req.plant)
    scenario = _scenario(plant, req)
    controller = checked_controller(plant, req.controller, "controller").for_scenario(
        plant, scenario)
    traj = simulate(plant, scenario, controller)
    return {
        **traj.to_dict(),
        "metrics": _trajectory_metrics(plant, traj),
        "controller": controller.to_dict(),
        "scenario": scenario.to_dict(),
        "status": "diverged" if traj.diverged else "ok",
        "reason": f"the closed loop is unstable: {traj.reason}" if traj.diverged else None,
    }


def convergence(body: ConvergenceRequest | Body) -> dict[str, Any]:
    """``POST /api/convergence``: eq. 21's spectral radius and the safe η range."""
    req = validate(ConvergenceRequest, body)
    plant = _plant(req.plant)
    plan = gradient.resolve(plant, req)
    eta = float(plant.defaults()["session"]["eta"] if req.eta is None else req.eta)
    return learning.convergence(*plan.convergence_pair(plant, _scenario(plant, req).u0), eta)


def _weights(plant: Plant, given: Weights | None) -> dict[str, np.ndarray]:
    """The diagonals of W_P, W_I, W_D (eqs. 23-25), each (q,)."""
    defaults = validate(Weights, plant.defaults()["session"]["weights"])
    q = plant.n_outputs
    out: dict[str, np.ndarray] = {}
    for name in ("W_P", "W_I", "W_D"):
        raw = getattr(given, name, None) if given is not None else None
        value = getattr(defaults, name) if raw is None else raw
        if isinstance(value, list) and value and isinstance(value[0], list):
            mat = matrix(value, name, (q, q))
            off = np.argwhere(mat != np.diag(np.diag(mat)))
            if off.size:
                raise ParameterError(f"{name} must be diagonal (give its diagonal as a list)",
                                     ("weights", name, int(off[0][0]), int(off[0][1])))
            diag = np.diag(mat).copy()
            if np.any(diag < 0):
                k = int(np.nonzero(diag < 0)[0][0])
                raise ParameterError(f"{name} must not have negative entries",
                                     ("weights", name, k, k))
        else:
            try:
                diag = vector(value, name, q, "one per output")
            except PidlabError as err:
                raise err.at("weights") from None
        out[name] = diag
    if not any(np.any(v) for v in out.values()):
        raise ParameterError("all weights are zero: nothing to learn", ("weights",))
    return out


class SessionRun:
    """A prepared learning session: iterate it to run its episodes.

    Everything is validated in the constructor; nothing runs until iteration. The
    object is driven by one thread; :meth:`stop` may be called from any thread.
    """

    def __init__(self, body: SessionRequest | Body, *, sample_gains: bool = False) -> None:
        req = validate(SessionRequest, body)
        plant = _plant(req.plant)
        self.plant = plant
        defaults = plant.defaults()["session"]
        self.scenario = _scenario(plant, req)
        w = _weights(plant, req.weights)
        eta = float(defaults["eta"] if req.eta is None else req.eta)
        max_episodes = int(defaults["max_episodes"] if req.max_episodes is None
                           else req.max_episodes)
        if max_episodes * self.scenario.n_samples > MAX_SESSION_SAMPLES:
            raise ParameterError(
                f"max_episodes × samples per episode may be at most {MAX_SESSION_SAMPLES}: "
                "use fewer episodes or a shorter duration", ("max_episodes",))
        tolerance = learning.StopRule.tolerance if req.tolerance is None else req.tolerance
        patience = learning.StopRule.patience if req.patience is None else req.patience
        self.gradient = gradient.resolve(plant, req)
        self.jacobian, self.probe = self.gradient.jacobian, self.gradient.probe
        init = req.initial_gains
        pid = checked_controller(
            plant, {"type": "pid", **(init.model_dump(exclude_none=True) if init else {})},
            "initial_gains")
        self.baseline: Controller = checked_controller(
            plant, req.baseline, "baseline").for_scenario(plant, self.scenario)
        self.law = LearningLaw(self.jacobian, w["W_P"], w["W_I"], w["W_D"], eta,
                               self.gradient.taps())
        self.conventions: dict[str, str] = {
            "integral_start": req.integral_start or "control_start",
            "derivative": req.derivative or "error"}
        self.learner = learning.Learner(plant, self.scenario, pid,
                                        self.law, learning.StopRule(max_episodes, tolerance, patience),
                                        integral_start=self.conventions["integral_start"],
                                        derivative=self.conventions["derivative"],
                                        gain_points=FRAME_POINTS if sample_gains and 3 *
                                        plant.n_inputs * plant.n_outputs <= MAX_SAMPLE_GAINS
                                        else None)
        self.convergence = learning.convergence(
            *self.gradient.convergence_pair(plant, self.scenario.u0), eta)
        self.request = {
            "plant": req.model_dump(include={"plant"}, exclude_none=True)["plant"],
            "scenario": self.scenario.to_dict(),
            "weights": {k: v.tolist() for k, v in w.items()},
            "eta": eta,
            **self.gradient.request,  # jacobian, horizon or probe, gradient
            "max_episodes": max_episodes,
            "tolerance": tolerance,
            "patience": patience,
            "initial_gains": pid.gains.to_dict(),
            "baseline": self.baseline.to_dict(),
            **self.conventions,
        }
        self.measure_boundary = bool(req.measure_boundary)
        if self.measure_boundary:
            self.request["measure_boundary"] = True
        self._failure: str | None = None
        self._outcome: dict[str, Any] | None = None
        self._lock = threading.Lock()
        self._baseline: Trajectory | None = None
        self._baseline_lock = threading.Lock()
        self._fixed_best: Trajectory | None = None
        # the summary's parts that never change, made once: the server asks for a summary
        # after every episode, and the gradient's alone took 9 of its 12 µs
        self._fixed_parts = {"jacobian": self.jacobian.tolist(), "probe": self.probe,
                             "gradient": self.gradient.to_dict(), "plant": self.request["plant"],
                             "request": self.request,
                             "conventions": verdicts.conventions_document(self.conventions)}

    # -- running -------------------------------------------------------------------
    def __iter__(self) -> Iterator[learning.EpisodeRecord]:
        try:
            yield from self.learner
        except Exception as exc:  # a bug must end the session as failed, not kill a worker
            self._failure = f"internal error in episode {self.learner.best_episode + 1}: {exc!r}"

    def stop(self) -> None:
        self.learner.stop()

    @property
    def status(self) -> SessionStatus:
        return SessionStatus.FAILED if self._failure else self.learner.status

    @property
    def reason(self) -> str | None:
        return self._failure or self.learner.reason

    def best_gains(self) -> dict[str, Any]:
        return self.learner.best_gains().to_dict()

    def best_trajectory(self) -> dict[str, Any] | None:
        """Full-resolution {t, y, u} of the comparison's fixed-gain run of the best gains.

        The run the comparison's ``pid`` metrics describe (the best gains held fixed, no
        learning), so the exported trajectory and the comparison agree; ``None`` before
        :meth:`outcome` (a session that failed has no comparison and no trajectory).
        """
        traj = self._fixed_best
        return None if traj is None else traj.to_dict()

    def baseline_trajectory(self) -> Trajectory:
        """The baseline controller on this scenario (computed once, from any thread).

        The stream's ``start`` frame shows it, and the comparison's ``baseline`` metrics
        are of this same run.
        """
        with self._baseline_lock:
            if self._baseline is None:
                conv = verdicts.episode_conventions(self.baseline, self.conventions)
                self._baseline = simulate(
                    self.plant, self.scenario, self.baseline, self.law,
                    integral_start=conv["integral_start"], derivative=conv["derivative"])
            return self._baseline

    def diverged_episode(self) -> dict[str, Any] | None:
        """The episode that diverged, cut where the guard tripped (display resolution)."""
        if self.learner.diverged is None:
            return None
        index, traj = self.learner.diverged
        return {"index": index, "reason": traj.reason or "the gains became infinite",
                "cost": traj.cost if np.isfinite(traj.cost) else None,
                **traj.to_dict(FRAME_POINTS)}

    # -- results -------------------------------------------------------------------
    def summary(self) -> dict[str, Any]:
        """Session-document fields beside id/status/reason/episodes, so far."""
        best = self.learner.best_episode
        measured = (self._outcome or {}).get("measured")
        return {
            "gains": self.best_gains(),
            "best_episode": best or None,
            "best_cost": self.learner.best_cost if best else None,
            "convergence": (self.convergence if measured is None
                            else {**self.convergence, "measured": measured}),
            "comparison": self._outcome["comparison"] if self._outcome else None,
            "diverged_episode": self.diverged_episode(),
            **self._fixed_parts,
        }

    def outcome(self) -> dict[str, Any]:
        """The final summary, with the comparison of the best PID against the baseline."""
        with self._lock:
            if self._outcome is None:
                outcome: dict[str, Any] = {"comparison": self._compare()}
                if self.measure_boundary and not self._failure:
                    outcome["measured"] = boundary.measure(self, time_limit=BOUNDARY_TIME_LIMIT)
                self._outcome = outcome
        return self.summary()

    def learned_side(self) -> dict[str, Any]:
        """The comparison's ``pid`` half alone: the best gains' fixed run and loop verdict
        (what a sweep row reports; no baseline, no second verdict, no words). Call after
        the episodes; equal to ``outcome()["comparison"]["pid"]``."""
        with self._lock:
            if self._outcome is not None:
                return dict(self._outcome["comparison"]["pid"])
            return self._pid_half(sampled_plant(self.plant, self.scenario.u0))[0]

    def _pid_half(self, sp: SampledPlant) -> tuple[dict[str, Any], dict[str, Any]]:
        """(the comparison's pid side, the best gains' loop verdict); keeps the fixed run."""
        best = self.learner.best_gains()
        loop = analysis.gains_verdict(self.plant, sp, best)
        pid_ctrl = Pid.of(self.plant, best)
        conv = verdicts.episode_conventions(pid_ctrl, self.conventions)
        self._fixed_best = simulate(self.plant, self.scenario, pid_ctrl, self.law,
                                    integral_start=conv["integral_start"],
                                    derivative=conv["derivative"])
        return self._compared(self._fixed_best, loop), loop

    def _compare(self) -> dict[str, Any]:
        sp = sampled_plant(self.plant, self.scenario.u0)
        pid, best_loop = self._pid_half(sp)
        loops: dict[str, Any] = {
            "best": best_loop, "final": analysis.gains_verdict(self.plant, sp, self.learner.gains)}
        baseline, loops["baseline"] = _BASELINES.get(self._baseline_key(),
                                                     lambda: self._baseline_half(sp))
        loops["meaning"] = analysis.SESSION_ANALYSIS_MEANING
        return {"pid": pid, "baseline": baseline,
                "baseline_controller": self.baseline.to_dict(), "analysis": loops,
                **verdicts.comparison_labels(self)}

    def _compared(self, traj: Trajectory, loop: dict[str, Any]) -> dict[str, Any]:
        """One side of the comparison: a run with fixed gains (no learning), its loop's verdict."""
        out = _trajectory_metrics(self.plant, traj)
        # the run itself at display resolution (the stream's start and end frames)
        out["trajectory"] = traj.to_dict(FRAME_POINTS)
        out["cost"] = traj.cost if np.isfinite(traj.cost) else None
        # stable: the closed loop's eigenvalues (core.analysis); the episode guard is
        # reported apart, as blew up with its reason
        out["stable"] = loop["stable"]
        out["spectral_radius"] = loop["spectral_radius"]
        out["blew_up"] = traj.diverged
        out["blew_up_reason"] = traj.reason or None
        return out

    def _baseline_half(self, sp: SampledPlant) -> tuple[dict[str, Any], dict[str, Any]]:
        loop = analysis.controller_verdict(self.plant, sp, self.baseline)
        return self._compared(self.baseline_trajectory(), loop), loop

    def _baseline_key(self) -> str:
        """What the baseline's run and verdict depend on: the request less what only the
        learning reads (nothing learned enters them), with Ĵ itself when it was probed."""
        learning_only = ("max_episodes", "tolerance", "patience", "initial_gains",
                         "measure_boundary")
        kept = {k: v for k, v in self.request.items() if k not in learning_only}
        return encoding.dumps({**kept, "jacobian": self.jacobian}).decode()


class _BaselineCache:
    """The last few baselines' half of a comparison, by :meth:`SessionRun._baseline_key`.

    A class runs the same default session many times; its baseline (the plant's reference
    LQR on the default scenario) gives the same run and the same verdict each time. A hit
    returns a copy, so a caller may change what it gets.
    """

    def __init__(self, size: int = 32) -> None:
        self._size = size
        self._items: OrderedDict[str, tuple[dict[str, Any], dict[str, Any]]] = OrderedDict()
        self._lock = threading.Lock()

    def get(self, key: str, make: Callable[[], tuple[dict[str, Any], dict[str, Any]]]
            ) -> tuple[dict[str, Any], dict[str, Any]]:
        with self._lock:
            found = self._items.get(key)
            if found is not None:
                self._items.move_to_end(key)
        if found is None:
            found = make()
            with self._lock:
                self._items[key] = found
                while len(self._items) > self._size:
                    self._items.popitem(last=False)
        return copy.deepcopy(found)


_BASELINES = _BaselineCache()


#: Numbers per sample (3·p·q) up to which a streamed session keeps the gains at its frame's
#: samples for the paced stream's step frames: every catalog plant (2 × 2, 12 numbers). A
#: bound on what a session stores: at 12 they add at most 3600 numbers to an episode frame
#: (a 10 × 10 plant would add 90 000, 15 times the frame's largest outputs and inputs).
MAX_SAMPLE_GAINS = 12


def prepare_session(body: SessionRequest | Body, *, sample_gains: bool = False) -> SessionRun:
    """Validate a ``POST /api/sessions`` body and return the session, not yet run.

    ``sample_gains``: keep the gains at the episode frames' samples (what the paced stream's
    step frames show; the server's sessions), for plants with 3·p·q ≤
    :data:`MAX_SAMPLE_GAINS`. Off by default: a sweep point or ``pidlab run`` shows no steps,
    and keeping them costs the engine about a tenth of its time."""
    return SessionRun(body, sample_gains=sample_gains)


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
    """Load (or compile, on first use) the engine for every catalog plant, so no user waits.

    The kernel is cached on disk by numba; a server calls this at start-up in a thread
    and the container image calls it at build time. Each plant runs one short episode.
    """
    display.warmup()  # the stream frames' compiled copies and checks
    for plant_id in plants.plant_ids():
        dt = plants.get_plant(plant_id).dt
        for conventions in verdicts.CONVENTION_SETS:  # a loop is compiled per convention set
            run = prepare_session({"plant": plant_id, "max_episodes": 1, **conventions,
                                   "scenario": {"duration": 30 * dt, "control_start": 0.0}})
            for _ in run:
                pass
            # the delayed-regressor loop too (horizon and impulse gradients): one tap at lag 1
            law = replace(run.law, taps=(np.array([1]), run.law.jacobian[None]))
            for _ in learning.Learner(run.plant, run.scenario, run.learner.pid, law,
                                      learning.StopRule(1),
                                      integral_start=conventions["integral_start"],
                                      derivative=conventions["derivative"]):
                pass
