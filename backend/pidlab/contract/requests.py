"""Every request body of the API (and of ``pidlab run``), as pydantic models.

Requests are checked here for types, finiteness, signs and sizes; whether a vector has
the right length for the plant is the core's business (it raises a ``PidlabError``
located in the body). Vectors may be a single number, which the core broadcasts. Every
field left out falls back to the plant's default inside the core, so the API and the CLI
share one set of defaults.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Annotated, Any, Literal

from pydantic import ConfigDict, Field

from pidlab.contract.limits import (
    MAX_EPISODES,
    MAX_MARKOV,
    MAX_PATIENCE,
    MAX_REPEATS,
    MAX_SAMPLES,
    MAX_SIGNALS,
)
from pidlab.contract.plants import PlantRef, PlantSpec, StateSpaceSpec
from pidlab.contract.types import (
    ContractModel,
    FiniteFloat,
    InputVector,
    Name,
    NonNegative,
    NonNegativeOutputs,
    OutputVector,
    Positive,
    Seed,
    SignalMatrix,
    StateVector,
    Weight,
    tagged_union,
)
from pidlab.core import controllers, disturbances
from pidlab.core.controllers.pid import (
    DERIVATIVE_DOC,
    INTEGRAL_START_DOC,
    Derivative,
    IntegralStart,
)
from pidlab.core.disturbances.output import Spec as OutputDisturbanceSpec

# Example bodies for the OpenAPI page (and schemathesis's example phase).
_J_EQ33 = [[8.3e-05, 6.3e-05], [-2.9e-04, 3.69e-04]]
PROBE_EXAMPLES: Any = [
    {"plant": "catamaran"},
    {"plant": "catamaran", "u0": [10, 10], "delta_u": [20, 30], "settle_time": 4.0,
     "spacing": 3.0},
    {"plant": "quadruple-tank", "method": "least-squares", "repeats": 3,
     "noise_std": [0.01, 0.01], "seed": 1},
]
SIMULATION_EXAMPLES: Any = [
    {"plant": "catamaran"},
    {"plant": "catamaran", "controller": {"type": "pid", "Kp": [[94.47, -128.88], [73.48, 164.43]],
                                          "Kd": [[9.01, -11.94], [7.01, 15.23]]}},
    {"plant": {"id": "quadruple-tank", "params": {"operating_point": "P+"}},
     "controller": {"type": "none"}},
]
SESSION_EXAMPLES: Any = [
    {"plant": "catamaran"},
    {"plant": "catamaran", "weights": {"W_P": [100, 5000], "W_I": [0, 0], "W_D": [100, 1]},
     "eta": 1.0, "jacobian": _J_EQ33, "max_episodes": 52},
]
CONVERGENCE_EXAMPLES: Any = [
    {"plant": "catamaran", "eta": 1.0},
    {"plant": "catamaran", "jacobian": _J_EQ33, "eta": 2000.0},
]
DESCRIBE_EXAMPLES: Any = [
    {"plant": "quadruple-tank"},
    {"plant": {"type": "state-space", "A": [[0, 1], [-2, -3]], "B": [[0], [1]], "C": [[1, 0]],
               "dt": 0.05}},
]


def _examples(examples: Any) -> ConfigDict:
    return ConfigDict(json_schema_extra={"examples": examples})  # merged with ContractModel's


if TYPE_CHECKING:
    DisturbanceSpec = disturbances.DisturbanceSpec
    ControllerSpec = controllers.ControllerSpec
else:
    DisturbanceSpec = disturbances.Spec
    ControllerSpec = controllers.Spec


def _jacobian_kind(value: Any) -> str | None:
    if isinstance(value, list):
        return "jacobian-matrix"
    return "jacobian-probe" if value == "probe" else None


if TYPE_CHECKING:
    JacobianSpec = list[list[float]] | Literal["probe"]
else:
    JacobianSpec = tagged_union(
        {"jacobian-matrix": SignalMatrix, "jacobian-probe": Literal["probe"]}, _jacobian_kind,
        error_type="jacobian",
        message="must be a q×p matrix (outputs × inputs, a list of rows) or the string 'probe'")


def _horizon_kind(value: Any) -> str | None:
    if isinstance(value, int) and not isinstance(value, bool):
        return "horizon-samples"
    if isinstance(value, list):
        return "horizon-matrix"
    return "horizon-auto" if value == "auto" else None


Samples = Annotated[int, Field(strict=True, ge=1, le=MAX_SAMPLES)]
if TYPE_CHECKING:
    HorizonSpec = int | Literal["auto"] | list[list[int]]
else:
    HorizonSpec = tagged_union(
        {"horizon-samples": Samples, "horizon-auto": Literal["auto"],
         "horizon-matrix": Annotated[list[Annotated[list[Samples], Field(max_length=MAX_SIGNALS)]],
                                     Field(max_length=MAX_SIGNALS)]}, _horizon_kind,
        error_type="horizon",
        message="must be a whole number of samples (≥ 1), 'auto', or a q×p matrix of them "
                "(one per output–input pair)")

MarkovCount = Annotated[int, Field(strict=True, ge=1, le=MAX_MARKOV)]


class JacobianGradient(ContractModel):
    """The paper's gradient: Ĵ (read h samples after the pulse) with the regressor h back."""

    type: Literal["jacobian"]


class ImpulseGradient(ContractModel):
    """The impulse-response gradient: ΔK = η Σ_j M_jᵀ W e(t_n) ξᵀ(t_{n−j}), j = 1…L."""

    type: Literal["impulse"]
    L: MarkovCount | None = Field(
        default=None, description="number of Markov parameters (default: the probe's L, or "
        "min(50, the probe's window))")
    markov: Annotated[list[SignalMatrix], Field(min_length=1, max_length=MAX_MARKOV)] | None = (
        Field(default=None, description="M_1…M_L given (each q×p) instead of the impulse probe"))


def _gradient_kind(value: Any) -> str | None:
    raw = value.get("type") if isinstance(value, dict) else getattr(value, "type", None)
    return f"gradient-{raw}" if raw in ("jacobian", "impulse") else None


if TYPE_CHECKING:
    GradientSpec = JacobianGradient | ImpulseGradient
else:
    GradientSpec = tagged_union(
        {"gradient-jacobian": JacobianGradient, "gradient-impulse": ImpulseGradient},
        _gradient_kind, error_type="gradient", message="type must be 'jacobian' or 'impulse'")

HORIZON_DOC = ("the sample h after the input at which the Jacobian is read (Ĵ_h, the h-th "
               "Markov parameter; default 1, the paper's one-step Jacobian): one h, a q×p "
               "matrix of them (per output–input pair), or \"auto\" (the probe picks, per pair, "
               "the first sample above the noise floor); the learner then uses the regressor "
               "delayed by h")


class ScenarioSpec(ContractModel):
    """One episode's conditions; every field falls back to the plant's default scenario."""

    duration: Positive | None = None
    control_start: NonNegative | None = None
    x0: StateVector | None = None
    u0: InputVector | None = None
    reference: OutputVector | None = None
    disturbance: DisturbanceSpec | None = None
    output_disturbance: OutputDisturbanceSpec | None = Field(
        default=None, description="a disturbance entering at the outputs through a "
        "transfer-function model with dead times (core.disturbances.output)")
    noise_std: NonNegativeOutputs | None = None
    seed: Seed | None = None
    name: Name | None = Field(
        default=None, description="informational (the default scenario's name); ignored"
    )


class ProbeFields(ContractModel):
    """The Jacobian experiment's settings (defaults: the plant's probe)."""

    u0: InputVector | None = None
    delta_u: InputVector | None = None
    settle_time: NonNegative | None = None
    spacing: FiniteFloat | None = None
    method: Literal["one-step", "least-squares", "impulse"] | None = None
    repeats: Annotated[int, Field(strict=True, ge=1, le=MAX_REPEATS)] | None = None
    noise_std: NonNegativeOutputs | None = None
    horizon: HorizonSpec | None = Field(
        default=None, description="read the response h samples after each pulse (Ĵ_h, the "
        "h-th Markov parameter of a linear plant; default 1, the paper's one-step Jacobian), "
        "a q×p matrix of h per pair, or \"auto\": per input–output pair the first sample "
        "above the noise floor")
    L: MarkovCount | None = Field(
        default=None, description="method \"impulse\": the number of Markov parameters "
        "M_1…M_L fitted (at most the window spacing / dt; default min(50, window))")
    seed: Seed | None = None


class ProbeRequest(ProbeFields):
    """``POST /api/probes``."""

    model_config = _examples(PROBE_EXAMPLES)

    plant: PlantSpec


class SimulationRequest(ContractModel):
    """``POST /api/simulations``."""

    model_config = _examples(SIMULATION_EXAMPLES)

    plant: PlantSpec
    scenario: ScenarioSpec | None = None
    controller: ControllerSpec | None = None


class Weights(ContractModel):
    """Diagonal weights of eqs. 23-25; a vector is the diagonal."""

    W_P: Weight | None = None
    W_I: Weight | None = None
    W_D: Weight | None = None


class InitialGains(ContractModel):
    Kp: SignalMatrix | None = None
    Ki: SignalMatrix | None = None
    Kd: SignalMatrix | None = None


class SessionRequest(ContractModel):
    """``POST /api/sessions``: a learning session."""

    model_config = _examples(SESSION_EXAMPLES)

    plant: PlantSpec
    scenario: ScenarioSpec | None = None
    weights: Weights | None = None
    eta: Positive | None = None
    jacobian: JacobianSpec | None = None
    probe: ProbeFields | None = Field(
        default=None, description="the probe experiment used when jacobian is 'probe'"
    )
    horizon: HorizonSpec | None = Field(default=None, description=HORIZON_DOC)
    gradient: GradientSpec | None = Field(
        default=None, description="the learning law's gradient: {\"type\": \"jacobian\"} "
        "(default; Ĵ at its horizon) or {\"type\": \"impulse\", \"L\"?, \"markov\"?}")
    max_episodes: Annotated[int, Field(strict=True, ge=1, le=MAX_EPISODES)] | None = None
    tolerance: Positive | None = None
    patience: Annotated[int, Field(strict=True, ge=1, le=MAX_PATIENCE)] | None = None
    initial_gains: InitialGains | None = None
    baseline: ControllerSpec | None = None
    measure_boundary: bool | None = Field(
        default=None, description="when true, the finished session's convergence also carries "
        "the measured η boundary (core.boundary: about ten more runs of this session)")
    integral_start: IntegralStart | None = Field(default=None, description=INTEGRAL_START_DOC)
    derivative: Derivative | None = Field(default=None, description=DERIVATIVE_DOC)


class ConvergenceRequest(ContractModel):
    """``POST /api/convergence``: eq. 21 for a Jacobian estimate and a learning rate."""

    model_config = _examples(CONVERGENCE_EXAMPLES)

    plant: PlantSpec
    jacobian: JacobianSpec | None = None
    probe: ProbeFields | None = None
    horizon: HorizonSpec | None = Field(default=None, description=HORIZON_DOC)
    gradient: GradientSpec | None = None
    eta: Positive | None = None
    scenario: ScenarioSpec | None = None


class DescribeRequest(ContractModel):
    """``POST /api/plants/describe``."""

    model_config = _examples(DESCRIBE_EXAMPLES)

    plant: PlantSpec


class AccessRequest(ContractModel):
    """``POST /api/access``."""

    code: Annotated[str, Field(max_length=500)]
    role: Literal["student", "instructor"] = "student"


class NameRequest(ContractModel):
    """``PUT /api/me``: the display name (null clears it)."""

    name: Annotated[str, Field(max_length=60)] | None


class SessionPatch(ContractModel):
    """``PATCH /api/sessions/{id}``: the session's name (null or empty clears it)."""

    name: Annotated[str, Field(max_length=80)] | None


class ClassDeleteRequest(ContractModel):
    """``POST /api/class/delete``: sessions by id, and every session of some students."""

    ids: Annotated[list[Annotated[str, Field(max_length=100)]], Field(max_length=1000)] = []
    students: Annotated[list[Annotated[str, Field(max_length=40)]], Field(max_length=1000)] = []


#: ``pidlab run`` spec kinds and the body each is.
RUN_KINDS: dict[str, type[ContractModel]] = {
    "probe": ProbeRequest, "simulation": SimulationRequest, "session": SessionRequest,
}

__all__ = [
    "AccessRequest", "ConvergenceRequest", "DescribeRequest", "GradientSpec", "ImpulseGradient",
    "InitialGains", "JacobianGradient", "NameRequest",
    "PlantRef", "PlantSpec", "ProbeFields", "ProbeRequest", "RUN_KINDS", "ScenarioSpec",
    "SessionRequest", "SimulationRequest", "StateSpaceSpec", "Weights",
]
