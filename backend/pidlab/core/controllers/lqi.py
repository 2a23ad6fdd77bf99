"""LQR with integral action: dlqr of the model augmented with the output-error integrals.

z(t_{n+1}) = z + Δt (r − y); u = u* − K_x (x − x*) − K_z z, K = [K_x K_z] from ``control.dlqr``
of [[Φ, 0], [−Δt H, I]], [[Γ], [0]] with weights diag(Q, Q_I) and R (core.baselines.lqi).
The engine runs it in its own form: its e_I(t_n) includes the current error, so
−K_z z = −K_z e_I + Δt K_z e, i.e. K_P = Δt K_z, K_I = −K_z beside the state feedback K_x.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from pydantic import Field

from pidlab.contract.types import OutputMatrix, SignalMatrix, StateMatrix
from pidlab.core.controllers.base import Controller, ControllerSpec, Gains, saturation
from pidlab.core.errors import ParameterError
from pidlab.core.plants.base import Plant
from pidlab.core.shapes import matrix

TYPE = "lqi"


class Spec(ControllerSpec):
    type: Literal["lqi"]
    Q: StateMatrix | None = None
    Q_I: SignalMatrix | None = Field(default=None, description="outputs × outputs")
    R: SignalMatrix | None = None
    K_x: OutputMatrix | None = Field(default=None, description="inputs × states; with K_z, "
                                     "used as given instead of a design")
    K_z: SignalMatrix | None = Field(default=None, description="inputs × outputs")


@dataclass(frozen=True)
class Lqi(Controller):
    """An LQI in the engine's form (gains and K as above) with its K_x, K_z and weights."""

    info: dict[str, Any] = field(default_factory=dict)

    def design(self) -> dict[str, Any]:
        return dict(self.info)


def build(plant: Plant, spec: Spec) -> Lqi:
    """K_x, K_z as given, or the design of :func:`pidlab.core.baselines.lqi` (weights default
    to the plant's LQR weights)."""
    from pidlab.core import baselines  # baselines reads this package: import it when used
    from pidlab.core.loop import sampled_plant

    p, q, n = plant.n_inputs, plant.n_outputs, plant.n_states
    sp = sampled_plant(plant)
    if spec.K_x is not None or spec.K_z is not None:
        if spec.K_x is None or spec.K_z is None:
            missing = "K_z" if spec.K_z is None else "K_x"
            raise ParameterError("give both K_x and K_z, or neither (to design them)", (missing,))
        kx, kz = matrix(spec.K_x, "K_x", (p, n)), matrix(spec.K_z, "K_z", (p, q))
        info = {k: v for k, v in spec.model_dump(include={"Q", "Q_I", "R"}).items()
                if v is not None}
    else:
        law = baselines.lqi(plant, sp, spec.model_dump(exclude_none=True))
        kx, kz = law.K_x, -law.C_c
        info = {k: law.design[k] for k in ("Q", "Q_I", "R")}
    gains = Gains(sp.dt * kz, -kz, np.zeros((p, q)))
    info.update(K_x=kx.tolist(), K_z=kz.tolist())
    return Lqi(TYPE, gains, kx, saturation(plant, spec), info)
