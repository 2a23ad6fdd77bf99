"""Robustness Monte Carlo: fixed controllers on randomly perturbed copies of a plant.

A spec is ``{"plant", "controllers": [...], "uncertainty": {"A": σ_A, "B": σ_B, "delay": d,
"params": {name: σ}}, "scenarios"?: [...], "samples": N, "seed"?}``, validated by the
contract's :class:`~pidlab.contract.grid.RobustnessRequest`. Sample ``s`` draws from
``default_rng([seed, s])`` (so a sample is the same whichever batch or worker draws it):

* ``A``, ``B`` (linear plants): every entry of the model's A and B × ``1 + σ·ε``, ε standard
  normal (entrywise relative Gaussian uncertainty), run as a custom ``state-space`` plant;
* ``params`` (plants that publish :meth:`~pidlab.core.plants.base.Plant.uncertain_parameters`,
  e.g. the quadruple tank's pump gains and valve splits): each named parameter ×
  ``1 + σ·ε``; a draw outside the parameter's physical range makes the sample ``invalid``;
* ``delay`` (linear plants): a whole number δ of samples drawn uniformly. A plant without
  dead time gets δ ∈ 0..d samples of extra delay on every input (a shift register in front
  of the model; the register starts at u0, the loop's operating point); a transfer-function
  plant with dead time gets δ ∈ −min(d, its shortest delay)..d added to every element's
  delay (the model is realised again, starting at rest at u0).

Every controller is designed once on the nominal plant and then held fixed, as it would be
on a real boat, and runs through every scenario. Each run gives IAE and max |u| per channel
(the metrics of ``POST /api/simulations``); per controller and sample the discrete closed
loop without saturation gives the spectral radius, which decides stability (ρ < 1), and,
when it is stable, the balanced disk margins at the plant input and output
(:func:`pidlab.core.analysis.margins`, python-control's ``disk_margins``, as in
``POST /api/analysis``). A nonlinear plant's loop is its linearisation at the operating point.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from pidlab.contract.grid import RobustnessRequest, Uncertainty
from pidlab.contract.limits import (
    MAX_ROBUSTNESS_CONTROLLERS,
    MAX_ROBUSTNESS_RUNS,
    MAX_ROBUSTNESS_SAMPLES,
    MAX_ROBUSTNESS_SCENARIOS,
    MAX_STATES,
)
from pidlab.contract.limits import MAX_SIGMA as MAX_SIGMA
from pidlab.contract.messages import validate
from pidlab.contract.plants import TransferFunctionSpec
from pidlab.core import analysis
from pidlab.core.controllers import Controller, make_controller
from pidlab.core.errors import ParameterError, PidlabError
from pidlab.core.loop import close_loop, engine_law, sampled_plant
from pidlab.core.metrics import metrics
from pidlab.core.plants import catalog as plants
from pidlab.core.plants.base import KernelModel, LinearModel, Plant, Signal
from pidlab.core.plants.transfer_function import TransferFunctionPlant
from pidlab.core.scenario import Scenario, make_scenario
from pidlab.core.simulate import STATE_FEEDBACK, simulate

MAX_SAMPLES = MAX_ROBUSTNESS_SAMPLES
MAX_RUNS = MAX_ROBUSTNESS_RUNS
MAX_CONTROLLERS = MAX_ROBUSTNESS_CONTROLLERS
MAX_SCENARIOS = MAX_ROBUSTNESS_SCENARIOS
QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)


@dataclasses.dataclass(frozen=True)
class Draw:
    """One sample's plant and what was drawn for it."""

    plant: Plant
    delay: int  # extra input delay in samples (0 without delay uncertainty)
    params: dict[str, float]  # the drawn parameter values (empty without params uncertainty)
    fresh_state: bool  # the model was realised again: scenarios start at rest at u0


class RobustnessPlan:
    """A validated robustness study: the nominal plant, fixed controllers, scenarios."""

    def __init__(self, spec: dict[str, Any] | RobustnessRequest) -> None:
        req = validate(RobustnessRequest, spec)
        try:
            plant = plants.resolve(req.plant)
        except PidlabError as err:
            raise err.at("plant") from None
        self.plant = plant
        self.model = plant.linearization()
        raw_scen: list[Any] = list(req.scenarios) if req.scenarios is not None else [None]
        self.scenarios: list[Scenario] = []
        for k, s in enumerate(raw_scen):
            try:
                self.scenarios.append(make_scenario(plant, s))
            except PidlabError as err:
                raise err.at("scenarios", k) from None
        self.names: list[str] = []
        self.controllers: list[Controller] = []
        for i, c in enumerate(req.controllers):
            name = c.get("name", f"{c.get('type', 'controller')} {i + 1}")
            if not isinstance(name, str) or not name.strip():
                raise ParameterError("name must be a non-empty string", ("controllers", i, "name"))
            if name in self.names:
                raise ParameterError(f"two controllers are named {name!r}", ("controllers", i, "name"))
            body = {k: v for k, v in c.items() if k != "name"}
            self.names.append(name)
            try:
                self.controllers.append(make_controller(plant, body))
            except PidlabError as err:
                raise err.at("controllers", i) from None
        self._uncertainty(req.uncertainty or Uncertainty())
        samples = req.samples
        runs = samples * len(self.controllers) * len(self.scenarios)
        if runs > MAX_RUNS:
            raise ParameterError(f"samples × controllers × scenarios = {runs}; at most {MAX_RUNS}",
                                 ("samples",))
        self.samples = samples
        self.seed = 0 if req.seed is None else req.seed
        unc: dict[str, Any] = dict(self.sigma)
        if self.delay:
            unc["delay"] = self.delay
        if self.param_sigma:
            unc["params"] = dict(self.param_sigma)
        plant_spec = req.plant if isinstance(req.plant, str) else \
            req.plant.model_dump(exclude_none=True)
        self.request = {
            "plant": plant_spec,
            "controllers": [{"name": n, **c.to_dict()} for n, c in zip(self.names, self.controllers,
                                                                       strict=True)],
            "uncertainty": unc,
            "scenarios": [s.to_dict() for s in self.scenarios],
            "samples": samples,
            "seed": self.seed,
        }

    def _uncertainty(self, unc: Uncertainty) -> None:
        """Check the uncertainty against the plant (the contract checked types and ranges)."""
        plant = self.plant
        self.sigma = {"A": float(unc.A or 0.0), "B": float(unc.B or 0.0)}
        if not plant.linear:
            for key in ("A", "B"):
                if self.sigma[key]:
                    raise ParameterError(
                        f"uncertainty {key} perturbs a linear model's matrices; {plant.name} is "
                        "nonlinear: give relative σ of its physical parameters in params ("
                        + ", ".join(plant.uncertain_parameters()) + ")", ("uncertainty", key))
        published = plant.uncertain_parameters()
        self.param_sigma: dict[str, float] = {}
        for name, sigma in sorted((unc.params or {}).items()):
            if name not in published:
                have = ", ".join(published) or "none: use A and B" if plant.linear else "none"
                raise ParameterError(f"{plant.name} publishes no parameter {name!r} (it has "
                                     f"{have})", ("uncertainty", "params", name))
            self.param_sigma[name] = float(sigma)
        self.delay = int(unc.delay or 0)
        self.tf_dead_time = (isinstance(plant, TransferFunctionPlant)
                             and int(plant.delay_samples.max()) > 0)
        self.delay_range = (0, self.delay)
        if not self.delay:
            return
        if not plant.linear:
            raise ParameterError("delay uncertainty needs a linear plant (a nonlinear plant's "
                                 "dynamics run compiled, without an input register)",
                                 ("uncertainty", "delay"))
        if self.tf_dead_time:
            assert isinstance(plant, TransferFunctionPlant)
            self.delay_range = (-min(self.delay, int(plant.delay_samples.min())), self.delay)
            for i, ctrl in enumerate(self.controllers):
                if ctrl.type in STATE_FEEDBACK:
                    raise ParameterError(
                        f"controller {self.names[i]!r} feeds back the model's state, which a "
                        "different dead time changes: delay uncertainty on a transfer-function "
                        "plant with dead time compares output-feedback controllers (pid, none)",
                        ("uncertainty", "delay"))
        elif plant.n_states + plant.n_inputs * self.delay > MAX_STATES:
            most = (MAX_STATES - plant.n_states) // plant.n_inputs
            raise ParameterError(f"a delay of {self.delay} samples on each of {plant.n_inputs} "
                                 f"inputs makes {plant.n_states + plant.n_inputs * self.delay} "
                                 f"states; at most {MAX_STATES}, so at most {most} samples here",
                                 ("uncertainty", "delay"))

    # -- one sample ----------------------------------------------------------------
    def draw(self, sample: int) -> Draw:
        """Sample ``sample``'s plant. Raises PidlabError when the drawn plant is not valid."""
        rng = np.random.default_rng([self.seed, sample])
        a, b = self.model.A, self.model.B
        a_eps = rng.standard_normal(a.shape)
        b_eps = rng.standard_normal(b.shape)
        p_eps = {name: float(rng.standard_normal()) for name in self.param_sigma}
        lo, hi = self.delay_range
        delta = int(rng.integers(lo, hi + 1)) if self.delay else 0
        plant = self.plant
        fresh = False
        values: dict[str, float] = {}
        if self.param_sigma:
            nominal = plant.uncertain_parameters()
            values = {k: nominal[k] * (1.0 + s * p_eps[k]) for k, s in self.param_sigma.items()}
            try:
                plant = plant.with_parameters(values)
            except PidlabError as err:
                raise err.at("uncertainty") from None
        if delta and self.tf_dead_time:
            plant = _shift_delays(plant, delta)
            fresh = True
        if self.sigma["A"] or self.sigma["B"]:
            model = plant.linearization() if plant is not self.plant else self.model
            a, b = model.A, model.B
            if fresh:
                a_eps = np.random.default_rng([self.seed, sample, 1]).standard_normal(a.shape)
                b_eps = np.random.default_rng([self.seed, sample, 2]).standard_normal(b.shape)
            spec = {"type": "state-space", "A": (a * (1.0 + self.sigma["A"] * a_eps)).tolist(),
                    "B": (b * (1.0 + self.sigma["B"] * b_eps)).tolist(),
                    "C": model.C.tolist(), "dt": plant.dt,
                    "domain": "discrete" if model.dt else "continuous"}
            plant = _like(plants.resolve(spec), self.plant)
        if delta and not self.tf_dead_time:
            plant = _with_input_delay(plant, delta)
        return Draw(plant, delta, values, fresh)

    def perturbed(self, sample: int) -> Plant:
        """The plant of sample ``sample``."""
        return self.draw(sample).plant

    def _runs(self, draw: Draw) -> tuple[list[Controller], list[Scenario]]:
        """The controllers and scenarios as they apply to the drawn plant's state."""
        n = draw.plant.n_states
        extra = n - self.plant.n_states
        ctrls = [c if extra == 0 else dataclasses.replace(c, K=_fit_gain(c, n, draw.fresh_state))
                 for c in self.controllers]
        scens = []
        for s in self.scenarios:
            if extra == 0 and not draw.fresh_state:
                scens.append(s)
            elif draw.fresh_state:
                scens.append(dataclasses.replace(s, x0=draw.plant.steady_state(s.u0)))
            else:  # the input register holds the operating point
                scens.append(dataclasses.replace(
                    s, x0=np.concatenate([s.x0, np.tile(s.u0, extra // self.plant.n_inputs)])))
        return ctrls, scens

    def run_sample(self, sample: int) -> list[dict[str, Any]]:
        """Every controller through every scenario on sample ``sample``'s plant: one row each."""
        extra: dict[str, Any] = {}
        try:
            draw = self.draw(sample)
        except PidlabError as err:  # e.g. the drawn model cannot be discretised
            return [{"controller": n, "scenario": k, "sample": sample, "status": "invalid",
                     "reason": err.msg, "stable": False, "spectral_radius": None,
                     "disk_margin_input": None, "disk_margin_output": None,
                     "iae": None, "max_abs_u": None}
                    for n in self.names for k in range(len(self.scenarios))]
        if self.delay:
            extra["delay"] = draw.delay
        if self.param_sigma:
            extra["params"] = draw.params
        plant = draw.plant
        ctrls, scens = self._runs(draw)
        rows = []
        for name, ctrl in zip(self.names, ctrls, strict=True):
            rho, dm_in, dm_out = loop_figures(plant, ctrl)
            for k, scen in enumerate(scens):
                traj = simulate(plant, scen, ctrl)
                m = metrics(traj.t, traj.y, traj.u, traj.ref, traj.w, traj.u0, traj.k_on, plant.dt)
                rows.append({
                    "controller": name, "scenario": k, "sample": sample,
                    "status": "diverged" if traj.diverged else "ok",
                    "reason": traj.reason if traj.diverged else None,
                    "stable": bool(rho is not None and rho < 1.0),
                    "spectral_radius": rho,
                    "disk_margin_input": dm_in,
                    "disk_margin_output": dm_out,
                    "iae": _finite(m["iae"]),
                    "max_abs_u": _finite(m["max_abs_u"]),
                    **extra,
                })
        return rows


def _like(plant: Plant, nominal: Plant) -> Plant:
    plant.divergence_limit = nominal.divergence_limit
    return plant


def _fit_gain(ctrl: Controller, n: int, fresh: bool) -> np.ndarray:
    """The controller's state-feedback K for a model of ``n`` states: zero columns for the
    input register (the controller does not measure it); a re-realised model only reaches
    here with output-feedback controllers, whose K is zero."""
    k = np.asarray(ctrl.K, dtype=float)
    p = k.shape[0]
    if fresh or not np.any(k):
        return np.zeros((p, n))
    return np.hstack([k, np.zeros((p, n - k.shape[1]))])


class DelayedPlant(Plant):
    """A linear plant with ``k`` more samples of delay on every input: the discrete model
    x⁺ = Φx + Γ r_k, r_1⁺ = u, r_j⁺ = r_{j−1}, y = H x (the register is part of the state)."""

    linear = True

    def __init__(self, plant: Plant, k: int) -> None:
        phi, gamma = plant.discrete_model()
        h = np.asarray(plant.kernel_model().H, dtype=float)
        n, p = gamma.shape
        size = n + p * k
        a = np.zeros((size, size))
        a[:n, :n] = phi
        a[:n, n + p * (k - 1):] = gamma
        for j in range(1, k):
            a[n + p * j: n + p * (j + 1), n + p * (j - 1): n + p * j] = np.eye(p)
        b = np.zeros((size, p))
        b[n:n + p] = np.eye(p)
        self._phi, self._gamma = a, b
        self._h = np.hstack([h, np.zeros((h.shape[0], p * k))])
        self.id = plant.id
        self.name = f"{plant.name}, {k} more samples of input delay"
        self.inputs, self.outputs = plant.inputs, plant.outputs
        self.states = plant.states + tuple(Signal(f"u{j + 1}(t-{i + 1})", "")
                                           for i in range(k) for j in range(p))
        self.dt, self.time_unit = plant.dt, plant.time_unit
        self.divergence_limit = plant.divergence_limit
        self.params = {}
        self._defaults = plant.defaults()

    def kernel_model(self) -> KernelModel:
        return KernelModel.linear(self._phi, self._gamma, self._h)

    def steady_state(self, u0: np.ndarray) -> np.ndarray:
        x, *_ = np.linalg.lstsq(np.eye(self._phi.shape[0]) - self._phi, self._gamma @ u0,
                                rcond=None)
        return np.asarray(x, dtype=float)

    def linearization(self, u0: np.ndarray | None = None) -> LinearModel:
        return LinearModel(self._phi, self._gamma, self._h,
                           np.zeros((self._h.shape[0], self._gamma.shape[1])), self.dt)

    def discrete_model(self, u0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        return self._phi, self._gamma

    def defaults(self) -> dict[str, Any]:
        return self._defaults  # the scenarios are the nominal plant's (x0 padded by the caller)


def _with_input_delay(plant: Plant, k: int) -> Plant:
    """``plant`` (linear) with ``k`` more samples of delay on every input."""
    return DelayedPlant(plant, k)


def _shift_delays(plant: Plant, delta: int) -> Plant:
    """A transfer-function plant with every element's delay moved by ``delta`` samples."""
    assert isinstance(plant, TransferFunctionPlant)
    spec: TransferFunctionSpec = plant.spec
    d = np.maximum(plant.delay_samples + delta, 0) * plant.dt
    raw = spec.model_dump(exclude_none=True)
    raw["delay"] = d.tolist()
    try:
        return _like(TransferFunctionPlant(raw), plant)
    except PidlabError as err:
        raise err.at("uncertainty", "delay") from None


def _finite(values: Sequence[Any]) -> list[float | None]:
    return [float(v) if v is not None and math.isfinite(v) else None for v in values]


def closed_loop_matrix(plant: Plant, ctrl: Controller) -> np.ndarray:
    """The discrete closed-loop matrix of the engine's control law, no saturation, no noise.

    The one construction of :mod:`pidlab.core.loop` (also behind ``POST /api/analysis``):
    state ``[x, e_I(t−1), e(t−1)]``, with the integral (previous-error) state of an output
    only when its K_I (K_D) column is not zero, since an unused integrator or delay would
    add an eigenvalue of 1 or 0 that is not part of the loop.
    """
    sp = sampled_plant(plant)
    return close_loop(sp, engine_law(sp, ctrl)).A


def closed_loop_radius(plant: Plant, ctrl: Controller) -> float | None:
    """Spectral radius of :func:`closed_loop_matrix` (None if it cannot be computed)."""
    m = closed_loop_matrix(plant, ctrl)
    if not np.isfinite(m).all():
        return None
    try:
        rho = float(np.max(np.abs(np.linalg.eigvals(m))))
    except np.linalg.LinAlgError:
        return None
    return rho if math.isfinite(rho) else None


def loop_figures(plant: Plant, ctrl: Controller) -> tuple[float | None, float | None, float | None]:
    """(spectral radius, disk margin at the plant input, at the plant output) of the
    unsaturated discrete loop; the margins are None when the loop is not stable (or, at the
    output, for state feedback, which has no output loop)."""
    sp = sampled_plant(plant)
    law = engine_law(sp, ctrl)
    m = close_loop(sp, law).A
    if not np.isfinite(m).all():
        return None, None, None
    try:
        rho = float(np.max(np.abs(np.linalg.eigvals(m)))) if m.size else 0.0
    except np.linalg.LinAlgError:
        return None, None, None
    if not math.isfinite(rho):
        return None, None, None
    if not rho < 1.0 - analysis.TOLERANCE:
        return rho, None, None
    try:
        result, _ = analysis.margins(sp, law, stable=True)
    except (np.linalg.LinAlgError, ValueError, ArithmeticError):
        return rho, None, None
    dm_in, dm_out = ((result[k] or {}).get("disk_margin") for k in ("input", "output"))
    return rho, dm_in, dm_out


def plan(spec: dict[str, Any]) -> RobustnessPlan:
    """Validate a robustness spec; runs nothing."""
    return RobustnessPlan(spec)


def run_samples(spec: dict[str, Any], samples: Sequence[int]) -> list[dict[str, Any]]:
    """Rows of some samples (the unit of work of one Dask task)."""
    study = RobustnessPlan(spec)
    return [row for s in samples for row in study.run_sample(s)]


def _stats(values: list[float]) -> dict[str, float | None]:
    if not values:
        return {"mean": None, "std": None, "min": None, "max": None,
                **{f"p{round(q * 100)}": None for q in QUANTILES}}
    arr = np.asarray(values, dtype=float)
    out: dict[str, float | None] = {"mean": float(arr.mean()), "std": float(arr.std()),
                                    "min": float(arr.min()), "max": float(arr.max())}
    for q, v in zip(QUANTILES, np.quantile(arr, QUANTILES), strict=True):
        out[f"p{round(q * 100)}"] = float(v)
    return out


def summarize(study: RobustnessPlan, rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Per controller: fraction stable and the distribution of ρ, the disk margins (over
    the stable samples) and IAE and max |u| per channel."""
    out = []
    outputs = [s.name for s in study.plant.outputs]
    inputs = [s.name for s in study.plant.inputs]
    for name in study.names:
        mine = [r for r in rows if r["controller"] == name]
        per_sample = {r["sample"]: r for r in mine}
        rhos = [r["spectral_radius"] for r in per_sample.values() if r["spectral_radius"] is not None]
        stable = [r["stable"] for r in per_sample.values()]
        entry: dict[str, Any] = {
            "controller": name,
            "samples": len(per_sample),
            "fraction_stable": (sum(stable) / len(stable)) if stable else None,
            "spectral_radius": _stats(rhos),
            "disk_margin_input": _stats([r["disk_margin_input"] for r in per_sample.values()
                                         if r.get("disk_margin_input") is not None]),
            "disk_margin_output": _stats([r["disk_margin_output"] for r in per_sample.values()
                                          if r.get("disk_margin_output") is not None]),
            "iae": {o: _stats([r["iae"][i] for r in mine if r["iae"] and r["iae"][i] is not None])
                    for i, o in enumerate(outputs)},
            "max_abs_u": {u: _stats([r["max_abs_u"][i] for r in mine
                                     if r["max_abs_u"] and r["max_abs_u"][i] is not None])
                          for i, u in enumerate(inputs)},
        }
        out.append(entry)
    return out


def document(study: RobustnessPlan, rows: Sequence[dict[str, Any]], *, status: str = "finished",
             reason: str | None = None) -> dict[str, Any]:
    """The result: the request as run, one row per (controller, scenario, sample), summaries."""
    ordered = sorted(rows, key=lambda r: (r["sample"], study.names.index(r["controller"]),
                                          r["scenario"]))
    return {
        "kind": "robustness",
        "status": status,
        "reason": reason,
        "request": study.request,
        "outputs": [s.name for s in study.plant.outputs],
        "inputs": [s.name for s in study.plant.inputs],
        "summary": summarize(study, ordered),
        "rows": ordered,
    }


def run_robustness(spec: dict[str, Any]) -> dict[str, Any]:
    """Plan and run a whole study in this process."""
    study = RobustnessPlan(spec)
    rows = [row for s in range(study.samples) for row in study.run_sample(s)]
    return document(study, rows)
