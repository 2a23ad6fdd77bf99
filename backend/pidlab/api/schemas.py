"""Every request and response schema of the API (pydantic v2), in one place.

Requests are checked here for types, finiteness and sizes only; whether a vector
has the right length for the plant is the core's business (it raises a
``PidlabError`` located in the body). Vectors may be a single number, which the
core broadcasts, as the CLI accepts the same documents.
"""

from __future__ import annotations

import math
from functools import partial
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Discriminator, Field, PlainValidator, Tag
from pydantic import WithJsonSchema as _Schema
from pydantic_core import PydanticCustomError

MAX_STATES = 50
MAX_SIGNALS = 10
MAX_EPISODES = 1000
MAX_REPEATS = 50
MAX_SEED = 2**53  # exact in a JavaScript number
MAX_NAME = 100

#: Tags of the unions below; the 422 handler leaves them out of error locations.
UNION_TAGS = frozenset(
    {"plant-id", "plant-with-params", "state-space-model", "no-disturbance", "wave-disturbance",
     "step-disturbance", "no-controller", "pid-controller", "lqr-controller",
     "lqi-controller", "lqg-controller"}  # the last two: api/analysis_schema.py
)

SessionStatus = Literal["queued", "running", "converged", "max_episodes", "stopped", "diverged",
                        "failed"]


def _is_number(x: Any) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool)


def _finite(x: Any) -> bool:
    try:
        return math.isfinite(float(x))
    except OverflowError:  # an integer too large for a float
        return False


def _check_vector(value: Any, max_len: int, what: str) -> Any:
    if _is_number(value):
        if not _finite(value):
            raise PydanticCustomError("finite_number", "must be a finite number")
        return float(value)
    if not isinstance(value, list):
        raise PydanticCustomError(
            "vector", "must be a list of numbers ({what}) or one number for all", {"what": what}
        )
    if len(value) > max_len:
        raise PydanticCustomError(
            "too_long", "may have at most {n} entries ({what}), got {got}",
            {"n": max_len, "what": what, "got": len(value)},
        )
    for i, x in enumerate(value):
        if not _is_number(x):
            raise PydanticCustomError("vector", "entry {i} is not a number", {"i": i})
        if not _finite(x):
            raise PydanticCustomError("finite_number", "entry {i} must be a finite number",
                                      {"i": i})
    return [float(x) for x in value]


def _check_matrix(value: Any, max_rows: int, max_cols: int, what: str) -> Any:
    if not isinstance(value, list) or not all(isinstance(r, list) for r in value):
        raise PydanticCustomError(
            "matrix", "must be a matrix ({what}) given as a list of rows of numbers",
            {"what": what},
        )
    if len(value) > max_rows:
        raise PydanticCustomError("too_long", "may have at most {n} rows ({what}), got {got}",
                                  {"n": max_rows, "what": what, "got": len(value)})
    for i, row in enumerate(value):
        if len(row) > max_cols:
            raise PydanticCustomError(
                "too_long", "row {i} may have at most {n} columns ({what}), got {got}",
                {"i": i, "n": max_cols, "what": what, "got": len(row)},
            )
        for j, x in enumerate(row):
            if not _is_number(x):
                raise PydanticCustomError("matrix", "entry [{i}][{j}] is not a number",
                                          {"i": i, "j": j})
            if not _finite(x):
                raise PydanticCustomError("finite_number", "entry [{i}][{j}] must be a finite "
                                          "number", {"i": i, "j": j})
    return [[float(x) for x in row] for row in value]


def _check_weight(value: Any) -> Any:
    if isinstance(value, list) and value and all(isinstance(r, list) for r in value):
        return _check_matrix(value, MAX_SIGNALS, MAX_SIGNALS, "outputs × outputs, diagonal")
    return _check_vector(value, MAX_SIGNALS, "the diagonal, one per output")


def _check_json(value: Any, depth: int = 0) -> Any:
    if depth > 8:
        raise PydanticCustomError("too_deep", "is nested too deeply")
    if value is None or isinstance(value, bool):
        return value
    if isinstance(value, str):
        if len(value) > 1000:
            raise PydanticCustomError("too_long", "text may be at most 1000 characters")
        return value
    if _is_number(value):
        if not _finite(value):
            raise PydanticCustomError("finite_number", "must be a finite number")
        return value
    if isinstance(value, list):
        if len(value) > 2500:
            raise PydanticCustomError("too_long", "may have at most 2500 entries")
        return [_check_json(v, depth + 1) for v in value]
    if isinstance(value, dict):
        if len(value) > 50:
            raise PydanticCustomError("too_long", "may have at most 50 fields")
        return {str(k): _check_json(v, depth + 1) for k, v in value.items()}
    raise PydanticCustomError("json", "is not a JSON value")


_NUMBERS = {"type": "array", "items": {"type": "number"}}


def _vector_check(max_len: int, what: str) -> PlainValidator:
    return PlainValidator(partial(_check_vector, max_len=max_len, what=what))


def _vector_schema(max_len: int) -> _Schema:
    return _Schema({"oneOf": [{"type": "number"}, {**_NUMBERS, "maxItems": max_len}]})


def _matrix_check(max_rows: int, max_cols: int, what: str) -> PlainValidator:
    return PlainValidator(
        partial(_check_matrix, max_rows=max_rows, max_cols=max_cols, what=what)
    )


def _matrix_schema(max_rows: int, max_cols: int) -> _Schema:
    return _Schema(
        {"type": "array", "maxItems": max_rows, "items": {**_NUMBERS, "maxItems": max_cols}}
    )


Number = Annotated[float, Field(strict=True, allow_inf_nan=False)]
Seed = Annotated[int, Field(strict=True, ge=0, le=MAX_SEED)]
Name = Annotated[str, Field(min_length=1, max_length=MAX_NAME)]
InputVector = Annotated[Any, _vector_check(MAX_SIGNALS, "one per input"), _vector_schema(MAX_SIGNALS)]
OutputVector = Annotated[
    Any, _vector_check(MAX_SIGNALS, "one per output"), _vector_schema(MAX_SIGNALS)
]
StateVector = Annotated[Any, _vector_check(MAX_STATES, "one per state"), _vector_schema(MAX_STATES)]
GainMatrix = Annotated[
    Any, _matrix_check(MAX_SIGNALS, MAX_SIGNALS, "inputs × outputs"),
    _matrix_schema(MAX_SIGNALS, MAX_SIGNALS),
]
JacobianMatrix = Annotated[
    Any, _matrix_check(MAX_SIGNALS, MAX_SIGNALS, "outputs × inputs"),
    _matrix_schema(MAX_SIGNALS, MAX_SIGNALS),
]
SquareSignals = Annotated[
    Any, _matrix_check(MAX_SIGNALS, MAX_SIGNALS, "inputs × inputs"),
    _matrix_schema(MAX_SIGNALS, MAX_SIGNALS),
]
StateMatrix = Annotated[
    Any, _matrix_check(MAX_STATES, MAX_STATES, "states × states"),
    _matrix_schema(MAX_STATES, MAX_STATES),
]
InputMatrix = Annotated[
    Any, _matrix_check(MAX_STATES, MAX_SIGNALS, "states × inputs"),
    _matrix_schema(MAX_STATES, MAX_SIGNALS),
]
OutputMatrix = Annotated[
    Any, _matrix_check(MAX_SIGNALS, MAX_STATES, "outputs × states"),
    _matrix_schema(MAX_SIGNALS, MAX_STATES),
]
FeedbackMatrix = Annotated[
    Any, _matrix_check(MAX_SIGNALS, MAX_STATES, "inputs × states"),
    _matrix_schema(MAX_SIGNALS, MAX_STATES),
]
WeightSpec = Annotated[
    Any,
    PlainValidator(_check_weight),
    _Schema({"oneOf": [
        {"type": "number"},
        {**_NUMBERS, "maxItems": MAX_SIGNALS},
        {"type": "array", "maxItems": MAX_SIGNALS, "items": {**_NUMBERS, "maxItems": MAX_SIGNALS}},
    ]}),
]
JsonValue = Annotated[Any, PlainValidator(_check_json), _Schema({})]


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


class _Request(BaseModel):
    model_config = ConfigDict(extra="forbid", allow_inf_nan=False)


# -- plants --------------------------------------------------------------------------
class PlantRef(_Request):
    """A catalog plant with parameters, e.g. ``{"id": "quadruple-tank", "params": {...}}``."""

    id: Annotated[str, Field(min_length=1, max_length=64)]
    params: dict[Annotated[str, Field(max_length=64)], JsonValue] | None = Field(
        default=None, max_length=20
    )


class StateSpaceSpec(_Request):
    """A custom linear model x' = Ax + Bu, y = Cx (+ Du, which must be zero)."""

    type: Literal["state-space"]
    A: StateMatrix
    B: InputMatrix
    C: OutputMatrix
    D: OutputMatrix | None = None
    dt: Number
    domain: Literal["continuous", "discrete"] | None = None
    input_names: Annotated[list[Name], Field(max_length=MAX_SIGNALS)] | None = None
    output_names: Annotated[list[Name], Field(max_length=MAX_SIGNALS)] | None = None
    name: Name | None = None


def _plant_kind(value: Any) -> str | None:
    if isinstance(value, str):
        return "plant-id"
    if isinstance(value, dict):
        return "state-space-model" if value.get("type") == "state-space" else "plant-with-params"
    if isinstance(value, (PlantRef, StateSpaceSpec)):
        return "state-space-model" if isinstance(value, StateSpaceSpec) else "plant-with-params"
    return None


PlantSpec = Annotated[
    Annotated[Annotated[str, Field(min_length=1, max_length=64)], Tag("plant-id")]
    | Annotated[PlantRef, Tag("plant-with-params")]
    | Annotated[StateSpaceSpec, Tag("state-space-model")],
    Discriminator(
        _plant_kind,
        custom_error_type="plant",
        custom_error_message=(
            "must be a catalog id such as 'catamaran', {\"id\": ..., \"params\": {...}}, or "
            "{\"type\": \"state-space\", \"A\", \"B\", \"C\", \"dt\", ...}"
        ),
    ),
]


# -- scenario --------------------------------------------------------------------------
class NoDisturbance(_Request):
    type: Literal["none"] = "none"


class WaveDisturbance(_Request):
    type: Literal["wave"]
    amplitude: InputVector | None = None
    frequency: Number | None = None
    phase: InputVector | None = None


class StepDisturbance(_Request):
    type: Literal["step"]
    time: Number | None = None
    amplitude: InputVector | None = None


def _type_tag(prefix: dict[str, str]) -> Any:
    def kind(value: Any) -> str | None:
        raw = value.get("type", "none") if isinstance(value, dict) else getattr(value, "type", None)
        return prefix.get(raw) if isinstance(raw, str) else None

    return kind


Disturbance = Annotated[
    Annotated[NoDisturbance, Tag("no-disturbance")]
    | Annotated[WaveDisturbance, Tag("wave-disturbance")]
    | Annotated[StepDisturbance, Tag("step-disturbance")],
    Discriminator(
        _type_tag({"none": "no-disturbance", "wave": "wave-disturbance",
                   "step": "step-disturbance"}),
        custom_error_type="disturbance",
        custom_error_message="type must be 'none', 'wave' or 'step'",
    ),
]


class Scenario(_Request):
    """One episode's conditions; every field falls back to the plant's default scenario."""

    duration: Number | None = None
    control_start: Number | None = None
    x0: StateVector | None = None
    u0: InputVector | None = None
    reference: OutputVector | None = None
    disturbance: Disturbance | None = None
    noise_std: OutputVector | None = None
    seed: Seed | None = None
    name: Name | None = Field(
        default=None, description="informational (the default scenario's name); ignored"
    )


# -- controllers -----------------------------------------------------------------------
class _Saturation(_Request):
    u_min: InputVector | None = None
    u_max: InputVector | None = None
    anti_windup: bool | None = None


class NoController(_Saturation):
    type: Literal["none"]


class PidController(_Saturation):
    type: Literal["pid"]
    Kp: GainMatrix | None = None
    Ki: GainMatrix | None = None
    Kd: GainMatrix | None = None


class LqrController(_Saturation):
    type: Literal["lqr"]
    K: FeedbackMatrix | None = None
    Q: StateMatrix | None = None
    R: SquareSignals | None = None


Controller = Annotated[
    Annotated[NoController, Tag("no-controller")]
    | Annotated[PidController, Tag("pid-controller")]
    | Annotated[LqrController, Tag("lqr-controller")],
    Discriminator(
        _type_tag({"none": "no-controller", "pid": "pid-controller", "lqr": "lqr-controller"}),
        custom_error_type="controller",
        custom_error_message="type must be 'none', 'pid' or 'lqr'",
    ),
]


# -- request bodies --------------------------------------------------------------------
class ProbeFields(_Request):
    """The Jacobian experiment's settings (defaults: the plant's probe)."""

    u0: InputVector | None = None
    delta_u: InputVector | None = None
    settle_time: Number | None = None
    spacing: Number | None = None
    method: Literal["one-step", "least-squares"] | None = None
    repeats: Annotated[int, Field(strict=True, ge=1, le=MAX_REPEATS)] | None = None
    noise_std: OutputVector | None = None
    seed: Seed | None = None


class ProbeRequest(ProbeFields):
    """``POST /api/probes``."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False,
                              json_schema_extra={"examples": PROBE_EXAMPLES})

    plant: PlantSpec


class SimulationRequest(_Request):
    """``POST /api/simulations``."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False,
                              json_schema_extra={"examples": SIMULATION_EXAMPLES})

    plant: PlantSpec
    scenario: Scenario | None = None
    controller: Controller | None = None


class Weights(_Request):
    """Diagonal weights of eqs. 23-25; a vector is the diagonal."""

    W_P: WeightSpec | None = None
    W_I: WeightSpec | None = None
    W_D: WeightSpec | None = None


class InitialGains(_Request):
    Kp: GainMatrix | None = None
    Ki: GainMatrix | None = None
    Kd: GainMatrix | None = None


class SessionRequest(_Request):
    """``POST /api/sessions``: a learning session."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False,
                              json_schema_extra={"examples": SESSION_EXAMPLES})

    plant: PlantSpec
    scenario: Scenario | None = None
    weights: Weights | None = None
    eta: Number | None = None
    jacobian: JacobianMatrix | Literal["probe"] | None = None
    probe: ProbeFields | None = Field(
        default=None, description="the probe experiment used when jacobian is 'probe'"
    )
    max_episodes: Annotated[int, Field(strict=True, ge=1, le=MAX_EPISODES)] | None = None
    tolerance: Number | None = None
    patience: Annotated[int, Field(strict=True, ge=1, le=1000)] | None = None
    initial_gains: InitialGains | None = None
    baseline: Controller | None = None


class ConvergenceRequest(_Request):
    """``POST /api/convergence``: eq. 21 for a Jacobian estimate and a learning rate."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False,
                              json_schema_extra={"examples": CONVERGENCE_EXAMPLES})

    plant: PlantSpec
    jacobian: JacobianMatrix | Literal["probe"] | None = None
    probe: ProbeFields | None = None
    eta: Number | None = None
    scenario: Scenario | None = None


class DescribeRequest(_Request):
    """``POST /api/plants/describe``."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False,
                              json_schema_extra={"examples": DESCRIBE_EXAMPLES})

    plant: PlantSpec


class AccessRequest(_Request):
    """``POST /api/access``."""

    code: Annotated[str, Field(max_length=500)]
    role: Literal["student", "instructor"] = "student"


class NameRequest(_Request):
    """``PUT /api/me``: the display name (null clears it)."""

    name: Annotated[str, Field(max_length=60)] | None


# -- responses -----------------------------------------------------------------------
Matrix = list[list[float]]


class _Response(BaseModel):
    model_config = ConfigDict(extra="allow")


class Health(_Response):
    status: Literal["ok"]
    version: str
    running: int
    queued: int


class Signal(_Response):
    name: str
    unit: str


class PlantSummary(_Response):
    id: str
    name: str
    inputs: list[Signal]
    outputs: list[Signal]
    n_states: int
    dt: float
    linear: bool


class LinearModel(_Response):
    A: Matrix
    B: Matrix
    C: Matrix
    D: Matrix


class PlantDocument(PlantSummary):
    default_scenario: dict[str, Any]
    model: LinearModel | None = None
    jacobian: Matrix


class Trace(_Response):
    t: list[float]
    u: Matrix
    y: Matrix


class ProbeResult(_Response):
    jacobian: Matrix
    y0: list[float]
    y_after: Matrix
    true_jacobian: Matrix | None
    relative_error: float | None
    trace: Trace
    id: str | None = Field(default=None, description="present when saved with ?save=true")


class Metrics(_Response):
    iae: list[float]
    ise: list[float]
    itae: list[float]
    settling_time: list[float | None]
    max_abs_u: list[float]
    control_energy: list[float]


class SimulationResult(_Response):
    t: list[float]
    y: Matrix
    u: Matrix
    metrics: Metrics
    controller: dict[str, Any]
    status: Literal["ok", "diverged"]
    reason: str | None
    id: str | None = Field(default=None, description="present when saved with ?save=true")


class SavedItem(_Response):
    id: str
    plant: str
    plant_name: str
    created_at: str
    owner: str
    mine: bool


class Convergence(_Response):
    spectral_radius: float
    eta_max: float
    eta: float
    verdict: str
    eigenvalues: list[list[float]]


class Gains(_Response):
    Kp: Matrix
    Ki: Matrix
    Kd: Matrix


class Episode(_Response):
    index: int
    cost: float
    gains: Gains


class ComparedMetrics(Metrics):
    cost: float | None = None
    stable: bool | None = None


class Comparison(_Response):
    pid: ComparedMetrics
    baseline: ComparedMetrics


class SessionCreated(_Response):
    id: str
    status: SessionStatus


class SessionDocument(_Response):
    id: str
    status: SessionStatus
    reason: str | None
    episodes: list[Episode]
    gains: Gains
    convergence: Convergence
    comparison: Comparison | None
    plant: Any
    request: dict[str, Any]
    jacobian: Matrix
    best_episode: int | None
    created_at: str
    updated_at: str
    mine: bool
    owner: str


class SessionListItem(_Response):
    id: str
    status: SessionStatus
    reason: str | None
    plant: str
    plant_name: str
    created_at: str
    updated_at: str
    n_episodes: int
    best_cost: float | None
    owner: str
    mine: bool


class Me(_Response):
    label: str
    name: str | None
    access_required: bool
    authorized: bool
    instructor: bool


class Problem(_Response):
    """A refusal that is not about one field: 401, 403, 404, 409, 413, 429."""

    detail: str
