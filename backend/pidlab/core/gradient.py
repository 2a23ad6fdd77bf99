"""The learning law's gradient: which plant knowledge the gain update uses (docs/paper.md §3).

Three kinds, one law in the engine, ΔK = η Σ_t M_tᵀ W e(t_n) ξᵀ(t_{n−h_t}):

- **one-step** (the paper, eqs. 27/29/31): Ĵ ≈ ∂y(t+Δt)/∂u(t) with the regressor ξ one
  sample back. The engine's own ``learn`` runs it, bit for bit as before.
- **horizon**: Ĵ_h read h samples after the pulse, the regressor h samples back; per pair
  (i, j) its own h_ij (the probe's "auto" horizon matrix): tap ℓ holds the entries of Ĵ
  whose h_ij = ℓ.
- **impulse**: the first L Markov parameters M_1…M_L, one tap per lag j.

:func:`resolve` reads a session (or convergence) body: ``jacobian`` (matrix or "probe"),
``horizon``, ``gradient`` and ``probe``, runs the probe when needed, and returns a
:class:`GradientPlan`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from pidlab.contract.requests import ConvergenceRequest, SessionRequest
from pidlab.core.errors import DimensionError, ParameterError, PidlabError
from pidlab.core.plants.base import Plant
from pidlab.core.probe import make_plan, markov_parameter, markov_parameters, run_probe
from pidlab.core.shapes import matrix

Taps = tuple[np.ndarray, np.ndarray]


def horizon_taps(jacobian: np.ndarray, horizon: np.ndarray) -> Taps:
    """(lags, matrices) of a per-pair horizon Jacobian: for each distinct h, the entries of
    Ĵ (q, p) whose pair was read at h (the others zero)."""
    lags = np.unique(horizon)
    mats = np.stack([np.where(horizon == h, jacobian, 0.0) for h in lags])
    keep = np.array([bool(np.any(m)) for m in mats])
    return lags[keep].astype(np.int64), mats[keep]


def impulse_taps(markov: np.ndarray) -> Taps:
    """(lags, matrices) of the impulse-response gradient: lag j holds M_j (all-zero M_j,
    e.g. within a dead time, are left out: they add nothing)."""
    keep = np.array([bool(np.any(m)) for m in markov])
    return (np.arange(1, markov.shape[0] + 1, dtype=np.int64)[keep],
            np.ascontiguousarray(markov[keep], dtype=float))


@dataclass(frozen=True)
class GradientPlan:
    """What the learner uses, and what eq. 21 compares.

    ``kind`` is ``"jacobian"`` or ``"impulse"``; ``jacobian`` (q, p) is Ĵ_h (for the impulse
    gradient M̂_1); ``horizon`` (q, p) the h of each pair (None for impulse); ``markov``
    (L, q, p) the Markov parameters (impulse only). ``probe`` is the session document's
    probe summary (None when no probe ran); ``request`` the body fields that say it again,
    defaults filled in.
    """

    kind: str
    jacobian: np.ndarray
    horizon: np.ndarray | None
    markov: np.ndarray | None
    probe: dict[str, Any] | None
    request: dict[str, Any]

    @property
    def one_step(self) -> bool:
        return self.kind == "jacobian" and self.horizon is not None and bool(np.all(self.horizon == 1))

    def taps(self) -> Taps | None:
        """None for the paper's one-step law, else the delayed law's (lags, matrices)."""
        if self.one_step:
            return None
        if self.markov is not None:
            return impulse_taps(self.markov)
        assert self.horizon is not None
        return horizon_taps(self.jacobian, self.horizon)

    def convergence_pair(self, plant: Plant, u0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(J, Ĵ) for eq. 21: the model's one-step J (the paper), its per-pair Markov
        parameters at the horizon, or for the impulse gradient the stacks [M_1 … M_L]
        (q, p·L) of the model and of the estimate, so J Ĵᵀ = Σ_j M_j M̂_jᵀ."""
        if self.one_step:
            return plant.exact_jacobian(u0), self.jacobian
        if self.markov is not None:
            true = markov_parameters(plant, u0, self.markov.shape[0])
            return np.hstack(list(true)), np.hstack(list(self.markov))
        assert self.horizon is not None
        q, p = self.jacobian.shape
        cache = {int(h): markov_parameter(plant, u0, int(h)) for h in np.unique(self.horizon)}
        true = np.array([[cache[int(self.horizon[i, j])][i, j] for j in range(p)]
                         for i in range(q)])
        return true, self.jacobian

    def to_dict(self) -> dict[str, Any]:
        """The session document's ``gradient``: kind, horizon or L (and M̂), and a label."""
        if self.markov is not None:
            L = int(self.markov.shape[0])
            return {"type": "impulse", "L": L, "markov": self.markov,
                    "label": f"impulse response M_1…M_{L}: ΔK = η Σ_j M_jᵀ W e(t_n) ξᵀ(t_(n−j)), "
                             f"j = 1…{L}"}
        assert self.horizon is not None
        if self.one_step:
            label = "one-step Jacobian (the paper's eqs. 27/29/31): ΔK = η Ĵᵀ W e(t_n) ξᵀ(t_(n−1))"
        else:
            hs = np.unique(self.horizon)
            which = f"h = {int(hs[0])}" if hs.size == 1 else \
                f"h per pair {int(hs.min())}…{int(hs.max())}"
            label = (f"horizon Jacobian Ĵ_h ({which}): ΔK = η Ĵ_hᵀ W e(t_n) ξᵀ(t_(n−h)), "
                     "each pair's term with ξ delayed by its own h")
        return {"type": "jacobian", "horizon": self.horizon, "label": label}


Request = SessionRequest | ConvergenceRequest


def _probe(plant: Plant, fields: dict[str, Any]) -> Any:
    try:
        return run_probe(plant, make_plan(plant, fields))
    except PidlabError as err:
        raise err.at("probe") from None


def resolve(plant: Plant, req: Request) -> GradientPlan:
    """The gradient a session (or ``POST /api/convergence``) body asks for.

    The gradient follows the probe unless ``gradient`` says otherwise: an impulse probe
    (``probe.method: "impulse"``) means the impulse gradient. ``horizon`` is the probe's
    when the Jacobian comes from the probe (giving both, different, is refused), or says at
    which sample a given Jacobian matrix was read (default 1).
    """
    q, p = plant.n_outputs, plant.n_inputs
    given = req.gradient
    fields: dict[str, Any] = req.probe.model_dump(exclude_none=True) if req.probe else {}
    from_probe = req.jacobian is None or req.jacobian == "probe"
    kind = given.type if given is not None else (
        "impulse" if from_probe and fields.get("method") == "impulse" else "jacobian")
    if kind == "impulse":
        return _impulse(plant, req, fields, from_probe)
    if from_probe and fields.get("method") == "impulse":
        raise ParameterError("the impulse probe estimates Markov parameters for the impulse "
                             "gradient: use gradient type 'impulse', or another probe method",
                             ("gradient", "type"))
    summary: dict[str, Any] | None
    request: dict[str, Any] = {"gradient": {"type": "jacobian"}}
    if from_probe:
        if req.horizon is not None:
            if "horizon" in fields and fields["horizon"] != req.horizon:
                raise ParameterError("horizon differs from probe.horizon: give it once (with "
                                     "jacobian 'probe' it is the probe's)", ("horizon",))
            fields["horizon"] = req.horizon
        result = _probe(plant, fields)
        jac = result.jacobian
        hor = np.asarray(result.horizon, dtype=np.int64)
        summary = {"jacobian": jac.tolist(), "relative_error": result.relative_error,
                   "y0": result.y0.tolist()}
        if not np.all(hor == 1):
            summary["horizon"] = hor.tolist()
        request["jacobian"] = "probe"
        request["probe"] = fields
    else:
        jac = matrix(req.jacobian, "jacobian", (q, p))  # type: ignore[arg-type]
        hor = _matrix_horizon(req.horizon, q, p)
        summary = None
        request["jacobian"] = jac.tolist()
        request["horizon"] = req.horizon if req.horizon is not None else 1
    if not np.any(jac):
        raise ParameterError("jacobian is all zeros: learning needs to know which way each input "
                             "moves each output", ("jacobian",))
    return GradientPlan("jacobian", jac, hor, None, summary, request)


def _matrix_horizon(horizon: Any, q: int, p: int) -> np.ndarray:
    if horizon is None:
        return np.ones((q, p), dtype=np.int64)
    if horizon == "auto":
        raise ParameterError("horizon 'auto' needs the probe (jacobian 'probe'); with a given "
                             "jacobian matrix say at which sample it was read", ("horizon",))
    if isinstance(horizon, int):
        return np.full((q, p), horizon, dtype=np.int64)
    hor = np.asarray(horizon, dtype=np.int64)
    if hor.shape != (q, p):
        raise ParameterError(f"horizon must be one number or a {q}×{p} matrix (outputs × inputs)",
                             ("horizon",))
    return hor


def _impulse(plant: Plant, req: Request, fields: dict[str, Any], from_probe: bool
             ) -> GradientPlan:
    q, p = plant.n_outputs, plant.n_inputs
    given = req.gradient
    if req.horizon is not None:
        raise ParameterError("the impulse gradient uses every lag 1…L; horizon is for the "
                             "jacobian gradient", ("horizon",))
    if not from_probe:
        raise ParameterError("the impulse gradient uses Markov parameters (gradient.markov or "
                             "the impulse probe), not a Jacobian matrix: leave jacobian out",
                             ("jacobian",))
    L = getattr(given, "L", None)
    given_markov = getattr(given, "markov", None)
    request: dict[str, Any]
    if given_markov is not None:
        if req.probe is not None:
            raise ParameterError("gradient.markov is given, so no probe runs: leave probe out",
                                 ("probe",))
        markov = _markov_stack(given_markov, q, p)
        if L is not None and markov.shape[0] != L:
            raise ParameterError(f"L = {L} but gradient.markov has {markov.shape[0]} matrices",
                                 ("gradient", "L"))
        summary = None
        request = {"gradient": {"type": "impulse", "L": int(markov.shape[0]),
                                "markov": markov.tolist()}}
        where: tuple[str, ...] = ("gradient", "markov")
    else:
        method = fields.get("method")
        if method not in (None, "impulse"):
            raise ParameterError("the impulse gradient needs the impulse probe: leave "
                                 "probe.method out or set it to 'impulse'", ("probe", "method"))
        if L is not None and fields.get("L") not in (None, L):
            raise ParameterError("gradient.L differs from probe.L: give it once",
                                 ("gradient", "L"))
        fields = {**fields, "method": "impulse", **({"L": L} if L is not None else {})}
        result = _probe(plant, fields)
        markov = result.markov
        fields["L"] = int(markov.shape[0])
        summary = {"jacobian": result.jacobian.tolist(), "relative_error": result.relative_error,
                   "y0": result.y0.tolist(), "L": int(markov.shape[0])}
        request = {"jacobian": "probe", "probe": fields,
                   "gradient": {"type": "impulse", "L": int(markov.shape[0])}}
        where = ("probe",)
    if not np.any(markov):
        raise ParameterError("the Markov parameters are all zeros: learning needs to know which "
                             "way each input moves each output", where)
    return GradientPlan("impulse", np.ascontiguousarray(markov[0]), None, markov, summary,
                        request)


def _markov_stack(mats: list[Any], q: int, p: int) -> np.ndarray:
    """gradient.markov as (L, q, p); a wrong shape is located at its matrix's index."""
    out = []
    for j, m in enumerate(mats):
        try:
            out.append(matrix(m, f"gradient.markov[{j}]", (q, p)))
        except DimensionError as err:
            raise DimensionError(err.msg, ("gradient", "markov", j, *err.loc[1:])) from None
    return np.stack(out)
