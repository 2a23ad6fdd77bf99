"""Robustness Monte Carlo: fixed controllers on randomly perturbed copies of a linear plant.

A spec is ``{"plant", "controllers": [...], "uncertainty": {"A": σ_A, "B": σ_B},
"scenarios"?: [...], "samples": N, "seed"?}``. Sample ``s`` multiplies every entry of the
plant's continuous A and B by ``1 + σ·ε`` with ε standard normal (entrywise relative
Gaussian uncertainty, drawn from ``default_rng([seed, s])`` so a sample is the same
whichever batch or worker draws it), builds that model as a custom ``state-space`` plant,
and runs every controller — designed once on the nominal plant and then held fixed, as it
would be on a real boat — through every scenario. Each run gives IAE and max |u| per channel
(the metrics of ``POST /api/simulations``) and the spectral radius of the discrete closed
loop without saturation, which decides stability (ρ < 1).

Not covered: uncertainty of the dead time and of a nonlinear plant's physical parameters.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from pidlab.core.controllers import Controller, make_controller
from pidlab.core.errors import ParameterError, PidlabError
from pidlab.core.loop import close_loop, engine_law, sampled_plant
from pidlab.core.metrics import metrics
from pidlab.core.plants import catalog as plants
from pidlab.core.plants.base import Plant
from pidlab.core.scenario import Scenario, make_scenario
from pidlab.core.simulate import simulate

MAX_SAMPLES = 10_000
#: samples × controllers × scenarios
MAX_RUNS = 40_000
MAX_CONTROLLERS = 10
MAX_SCENARIOS = 10
MAX_SIGMA = 10.0
QUANTILES = (0.05, 0.25, 0.5, 0.75, 0.95)


class RobustnessPlan:
    """A validated robustness study: the nominal plant, fixed controllers, scenarios."""

    def __init__(self, spec: dict[str, Any]) -> None:
        if not isinstance(spec, dict):
            raise ParameterError("the body must be a JSON object", ())
        unknown = set(spec) - {"kind", "plant", "controllers", "uncertainty", "scenarios",
                               "samples", "seed"}
        if unknown:
            name = sorted(unknown)[0]
            raise ParameterError(f"unknown field {name!r}", (name,))
        if spec.get("plant") is None:
            raise ParameterError("plant is required", ("plant",))
        try:
            plant = plants.resolve(spec["plant"])
        except PidlabError as err:
            raise err.at("plant") from None
        if not plant.linear:
            raise ParameterError("robustness runs on linear plants only (the catamaran or a "
                                 "state-space model): a nonlinear plant's uncertainty is in its "
                                 "physical parameters, which is not supported yet", ("plant",))
        self.plant = plant
        self.model = plant.linearization()
        raw_scen = spec.get("scenarios")
        if raw_scen is None:
            raw_scen = [None]
        if not isinstance(raw_scen, list) or not raw_scen or len(raw_scen) > MAX_SCENARIOS:
            raise ParameterError(f"scenarios must be a list of 1 to {MAX_SCENARIOS} scenario "
                                 "objects (null: the plant's default)", ("scenarios",))
        self.scenarios: list[Scenario] = []
        for k, s in enumerate(raw_scen):
            if s is not None and not isinstance(s, dict):
                raise ParameterError("a scenario must be an object or null", ("scenarios", k))
            try:
                self.scenarios.append(make_scenario(plant, s))
            except PidlabError as err:
                raise err.at("scenarios", k) from None
        raw_ctrl = spec.get("controllers")
        if not isinstance(raw_ctrl, list) or not raw_ctrl or len(raw_ctrl) > MAX_CONTROLLERS:
            raise ParameterError(f"controllers must be a list of 1 to {MAX_CONTROLLERS} controller "
                                 "objects", ("controllers",))
        self.names: list[str] = []
        self.controllers: list[Controller] = []
        for i, c in enumerate(raw_ctrl):
            if not isinstance(c, dict):
                raise ParameterError("a controller must be an object with a 'type'", ("controllers", i))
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
        unc = spec.get("uncertainty") or {}
        if not isinstance(unc, dict):
            raise ParameterError("uncertainty must be an object {\"A\": σ, \"B\": σ}", ("uncertainty",))
        extra = set(unc) - {"A", "B"}
        if extra:
            name = sorted(extra)[0]
            raise ParameterError(f"uncertainty {name!r} is not supported: give relative σ for A "
                                 "and B (delay and parameter uncertainty are not done yet)",
                                 ("uncertainty", name))
        self.sigma: dict[str, float] = {}
        for key in ("A", "B"):
            v = unc.get(key, 0.0)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) \
                    or not 0 <= v <= MAX_SIGMA:
                raise ParameterError(f"uncertainty {key} must be a relative σ from 0 to {MAX_SIGMA:g}",
                                     ("uncertainty", key))
            self.sigma[key] = float(v)
        samples = spec.get("samples", 100)
        if isinstance(samples, bool) or not isinstance(samples, int) or not 1 <= samples <= MAX_SAMPLES:
            raise ParameterError(f"samples must be a whole number from 1 to {MAX_SAMPLES}", ("samples",))
        runs = samples * len(self.controllers) * len(self.scenarios)
        if runs > MAX_RUNS:
            raise ParameterError(f"samples × controllers × scenarios = {runs}; at most {MAX_RUNS}",
                                 ("samples",))
        self.samples = samples
        seed = spec.get("seed", 0)
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ParameterError("seed must be a non-negative integer", ("seed",))
        self.seed = seed
        self.request = {
            "plant": spec["plant"],
            "controllers": [{"name": n, **c.to_dict()} for n, c in zip(self.names, self.controllers,
                                                                       strict=True)],
            "uncertainty": dict(self.sigma),
            "scenarios": [s.to_dict() for s in self.scenarios],
            "samples": samples,
            "seed": seed,
        }

    # -- one sample ----------------------------------------------------------------
    def perturbed(self, sample: int) -> Plant:
        """The plant of sample ``sample``: A, B entrywise × (1 + σ ε), as a state-space plant."""
        rng = np.random.default_rng([self.seed, sample])
        a, b = self.model.A, self.model.B
        a_s = a * (1.0 + self.sigma["A"] * rng.standard_normal(a.shape))
        b_s = b * (1.0 + self.sigma["B"] * rng.standard_normal(b.shape))
        spec = {"type": "state-space", "A": a_s.tolist(), "B": b_s.tolist(),
                "C": self.model.C.tolist(), "dt": self.plant.dt,
                "domain": "discrete" if self.model.dt else "continuous"}
        plant = plants.resolve(spec)
        plant.divergence_limit = self.plant.divergence_limit
        return plant

    def run_sample(self, sample: int) -> list[dict[str, Any]]:
        """Every controller through every scenario on sample ``sample``'s plant: one row each."""
        try:
            plant = self.perturbed(sample)
        except PidlabError as err:  # e.g. the drawn model cannot be discretised
            return [{"controller": n, "scenario": k, "sample": sample, "status": "invalid",
                     "reason": err.msg, "stable": False, "spectral_radius": None,
                     "iae": None, "max_abs_u": None}
                    for n in self.names for k in range(len(self.scenarios))]
        rows = []
        for name, ctrl in zip(self.names, self.controllers, strict=True):
            rho = closed_loop_radius(plant, ctrl)
            for k, scen in enumerate(self.scenarios):
                traj = simulate(plant, scen, ctrl)
                m = metrics(traj.t, traj.y, traj.u, traj.ref, traj.w, traj.u0, traj.k_on, plant.dt)
                rows.append({
                    "controller": name, "scenario": k, "sample": sample,
                    "status": "diverged" if traj.diverged else "ok",
                    "reason": traj.reason if traj.diverged else None,
                    "stable": bool(rho is not None and rho < 1.0),
                    "spectral_radius": rho,
                    "iae": _finite(m["iae"]),
                    "max_abs_u": _finite(m["max_abs_u"]),
                })
        return rows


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
    """Per controller: fraction stable and the distribution of ρ, IAE and max |u| per channel."""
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
