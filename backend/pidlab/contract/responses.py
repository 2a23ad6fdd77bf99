"""Every response document of the API, for the OpenAPI page and response checks.

The documents themselves are built by the core and the service as plain dicts; these
models describe them (``extra="allow"``: the documented fields are the minimum).
"""

from __future__ import annotations

from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from pidlab.core.status import SessionStatus

Matrix = list[list[float]]


class ResponseModel(BaseModel):
    """A response document: the documented fields are the minimum (``extra="allow"``)."""

    model_config = ConfigDict(extra="allow")


_Response = ResponseModel


class Health(_Response):
    status: Literal["ok"]
    version: str
    running: int
    queued: int


class Signal(_Response):
    name: str
    unit: str


class Choice(_Response):
    value: str
    label: str


class Parameter(_Response):
    """One parameter a catalog plant takes in ``{"id", "params"}``, for the page's form."""

    name: str
    label: str
    type: Literal["choice"]
    choices: list[Choice]
    default: str


class PlantSummary(_Response):
    id: str
    name: str
    inputs: list[Signal]
    outputs: list[Signal]
    n_states: int
    dt: float
    linear: bool
    parameters: list[Parameter]
    uncertain_parameters: dict[str, float] = Field(
        default_factory=dict, description="physical parameters a robustness study may perturb "
        "(uncertainty.params), with their nominal values")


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
    label: str | None = Field(default=None, description="what eq. 21 does and does not promise")
    measured: dict[str, Any] | None = Field(default=None, description=(
        "the measured η boundary (a session with measure_boundary, or "
        "POST /api/convergence/boundary)"))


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
    stable: bool | None = Field(default=None, description=(
        "the closed loop is stable: every eigenvalue z of the sampled loop has |z| < 1 − 1e-6"))
    spectral_radius: float | None = None
    blew_up: bool | None = Field(default=None, description="the episode guard cut the run")
    blew_up_reason: str | None = None


class Comparison(_Response):
    pid: ComparedMetrics
    baseline: ComparedMetrics
    analysis: dict[str, Any] | None = Field(default=None, description=(
        "closed-loop eigenvalues, spectral radius and stable of the best and final gains and "
        "of the baseline (core.analysis)"))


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
    queue_position: int | None = Field(
        None, description="while queued: 1-based place in the fair queue's current order")
    name: str | None = Field(None, description="the name its owner gave it (PATCH), or null")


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
    name: str | None = Field(None, description="the name its owner gave it, or null")
    eta: float | None = None
    weights: dict[str, Any] | None = Field(None, description="W_P, W_I, W_D as requested")
    jacobian_source: Literal["probe", "given"] | None = Field(
        None, description="probe: the server ran the Jacobian experiment; given: Ĵ was sent")
    gradient: str | None = Field(
        None, description="the gradient the learner used: 'one-step', 'horizon h = 2…8' "
                          "(the range of the per-pair horizons) or 'impulse, L = 40'")


class ClassStudent(_Response):
    """``GET /api/class``: one student of the class (an identity with sessions or a name)."""

    student: str = Field(description="the student's short label (guest-xxxxxx): stable, not secret")
    name: str | None = Field(description="the display name the student chose, or null")
    sessions: int
    active: int = Field(description="sessions queued or running now")
    best_cost: float | None
    best_session: str | None = Field(description="id of the session with the best cost")
    last_activity: str | None = Field(description="the latest session change or name change")
    recent: list[SessionListItem] = Field(description="the student's newest sessions (up to 20)")


class ClassDeleted(_Response):
    """``DELETE /api/class`` and ``POST /api/class/delete``."""

    sessions: int = Field(description="sessions deleted")
    names: int = Field(description="display names forgotten")


class Me(_Response):
    label: str
    name: str | None
    access_required: bool
    authorized: bool
    instructor: bool


class Problem(_Response):
    """A refusal that is not about one field: 401, 403, 404, 409, 413, 429."""

    detail: str
