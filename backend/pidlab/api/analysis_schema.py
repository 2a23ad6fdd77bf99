"""Request and response models of ``POST /api/analysis``.

Its controller union adds ``lqi`` and ``lqg`` (tags listed in ``api.schemas.UNION_TAGS``,
so the 422 handler leaves them out of error locations) and ``design`` to ``lqr``.
"""

from __future__ import annotations

from typing import Annotated, Any, Literal

from pydantic import ConfigDict, Discriminator, Field, Tag

from pidlab.api.schemas import (
    FeedbackMatrix,
    NoController,
    PidController,
    PlantSpec,
    Scenario,
    SquareSignals,
    StateMatrix,
    _Request,
    _Response,
    _Saturation,
    _type_tag,
)


class LqrDesign(_Saturation):
    """LQR: a given K, or K designed from Q and R (``design``: continuous or discrete)."""

    type: Literal["lqr"]
    K: FeedbackMatrix | None = None
    Q: StateMatrix | None = None
    R: SquareSignals | None = None
    design: Literal["continuous", "discrete"] | None = None


class LqiController(_Saturation):
    """LQR with integral action: dlqr of the model augmented with the output-error integrals."""

    type: Literal["lqi"]
    Q: StateMatrix | None = None
    Q_I: SquareSignals | None = Field(default=None, description="outputs × outputs")
    R: SquareSignals | None = None


class LqgController(_Saturation):
    """dlqr state feedback on a Kalman estimate (dlqe) from the measured outputs."""

    type: Literal["lqg"]
    Q: StateMatrix | None = None
    R: SquareSignals | None = None
    Qn: SquareSignals | None = Field(default=None, description="input disturbance covariance, "
                                     "inputs × inputs")
    Rn: SquareSignals | None = Field(default=None, description="measurement noise covariance, "
                                     "outputs × outputs")


AnalysedController = Annotated[
    Annotated[NoController, Tag("no-controller")]
    | Annotated[PidController, Tag("pid-controller")]
    | Annotated[LqrDesign, Tag("lqr-controller")]
    | Annotated[LqiController, Tag("lqi-controller")]
    | Annotated[LqgController, Tag("lqg-controller")],
    Discriminator(
        _type_tag({"none": "no-controller", "pid": "pid-controller", "lqr": "lqr-controller",
                   "lqi": "lqi-controller", "lqg": "lqg-controller"}),
        custom_error_type="controller",
        custom_error_message="type must be 'none', 'pid', 'lqr', 'lqi' or 'lqg'",
    ),
]

ANALYSIS_EXAMPLES: Any = [
    {"plant": "catamaran"},
    {"plant": "catamaran", "controller": {"type": "pid", "Kp": [[94.47, -128.88], [73.48, 164.43]],
                                          "Kd": [[9.01, -11.94], [7.01, 15.23]]}},
    {"plant": "catamaran", "controller": {"type": "lqr", "design": "discrete"}},
    {"plant": "quadruple-tank", "controller": {"type": "lqg"}},
]


class AnalysisRequest(_Request):
    """``POST /api/analysis``: the closed loop of a plant and a controller."""

    model_config = ConfigDict(extra="forbid", allow_inf_nan=False,
                              json_schema_extra={"examples": ANALYSIS_EXAMPLES})

    plant: PlantSpec
    controller: AnalysedController | None = None
    scenario: Scenario | None = Field(
        default=None, description="operating point u0 (a nonlinear plant's linearisation) and "
        "noise_std (the LQG's default measurement covariance)")


class Analysis(_Response):
    plant: dict[str, Any]
    controller: dict[str, Any]
    eigenvalues: list[dict[str, Any]]
    spectral_radius: float
    stable: bool
    tolerance: float
    verdict: str
    margins: dict[str, Any]
    step: dict[str, Any] | None
    sensitivity: dict[str, Any] | None
