"""The Wood–Berry distillation column (Wood & Berry 1973), time in minutes.

A methanol–water column, linearised around its operating point, as the transfer-function
matrix with dead times every multivariable-control text quotes:

    [x_D]   [12.8 e^{−s}/(16.7s+1)   −18.9 e^{−3s}/(21s+1)  ] [R]   [3.8 e^{−8.1s}/(14.9s+1)]
    [x_B] = [6.6 e^{−7s}/(10.9s+1)   −19.4 e^{−3s}/(14.4s+1)] [S] + [4.9 e^{−3.4s}/(13.2s+1)] F

x_D, x_B the distillate and bottoms methanol compositions (mol %), R and S the reflux and
steam flows (lb/min), F the feed flow (lb/min), all deviations from the operating point.
At Δt = 1 min the plant's delays (1, 3, 7, 3 min) are whole samples, realised exactly as
shift registers (:mod:`.transfer_function`); the feed path's 8.1 and 3.4 min are not,
and the output-disturbance path takes them exactly for the held feed signal (fractional
delay by the modified z-transform, :mod:`pidlab.core.disturbances.output`), not rounded.

The default scenario is a setpoint change of +1 mol % on x_D at t = 0 and a feed-flow step
of +0.3 lb/min at t = 100 min. One-step learning has no gradient here: every element has
a dead time of at least one sample, so ∂y(t+Δt)/∂u(t) = 0 (the probe's horizon ``"auto"``
reads each pair at its dead time plus one sample instead).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from pidlab.core.plants.base import Signal
from pidlab.core.plants.state_space import linear_defaults
from pidlab.core.plants.transfer_function import TransferFunctionPlant

DT = 1.0
NUM = [[[12.8], [-18.9]], [[6.6], [-19.4]]]
DEN = [[[16.7, 1.0], [21.0, 1.0]], [[10.9, 1.0], [14.4, 1.0]]]
DELAY = [[1.0, 3.0], [7.0, 3.0]]
#: The feed-flow disturbance model (a column: both outputs, one disturbance signal).
FEED_NUM = [[[3.8]], [[4.9]]]
FEED_DEN = [[[14.9, 1.0]], [[13.2, 1.0]]]
FEED_DELAY = [[8.1], [3.4]]

SPEC: dict[str, Any] = {
    "type": "transfer-function", "num": NUM, "den": DEN, "delay": DELAY, "time_unit": "min",
    "dt": DT, "name": "Wood–Berry distillation column (1973)",
    "input_names": ["reflux", "steam"],
    "output_names": ["distillate composition", "bottoms composition"],
}


class WoodBerry(TransferFunctionPlant):
    """The Wood–Berry column: reflux and steam (lb/min) → x_D and x_B (mol %)."""

    id = "wood-berry"

    def __init__(self) -> None:
        super().__init__(SPEC)
        self.inputs = (Signal("reflux", "lb/min"), Signal("steam", "lb/min"))
        self.outputs = (Signal("distillate composition", "mol %"),
                        Signal("bottoms composition", "mol %"))

    def defaults(self) -> dict[str, Any]:
        d = linear_defaults(self.n_states, self.n_inputs, self.n_outputs, self.dt, self._h,
                            lqr_design="discrete")
        d["scenario"].update({
            "duration": 200.0,
            "control_start": 0.0,
            "reference": [1.0, 0.0],
            "disturbance": {"type": "none"},
            "output_disturbance": {
                "type": "transfer-function", "num": FEED_NUM, "den": FEED_DEN,
                "delay": FEED_DELAY, "names": ["feed flow"],
                "signal": {"type": "step", "time": 100.0, "amplitude": [0.3]},
            },
        })
        d["scenario_name"] = "setpoint-and-feed-step"
        d["probe"] = {"u0": [0.0, 0.0], "delta_u": [1.0, 1.0], "settle_time": 0.0,
                      "spacing": 320.0, "horizon": "auto"}
        # Measured with the horizon gradient (the probe's "auto" horizon): η = 0.003 and a
        # small integral weight converge in about 45 episodes (docs/paper.md §11).
        d["session"] = {
            "weights": {"W_P": [1.0, 1.0], "W_I": [1e-4, 1e-4], "W_D": [0.0, 0.0]},
            "eta": 0.003,
            "max_episodes": 60,
        }
        return d

    def delay_model(self) -> dict[str, Any]:
        """The published model, for documents: num, den, delay and the feed path."""
        return {"num": NUM, "den": DEN, "delay": DELAY,
                "feed": {"num": FEED_NUM, "den": FEED_DEN, "delay": FEED_DELAY}}


def steady_gain() -> np.ndarray:
    """G(0) of the plant, (2, 2): the numerators over the denominators' constant terms."""
    return np.array([[NUM[i][j][-1] / DEN[i][j][-1] for j in range(2)] for i in range(2)])
