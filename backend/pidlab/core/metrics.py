"""Performance metrics over the control-on window: IAE, ISE, ITAE, settling time, effort."""

from __future__ import annotations

from typing import Any

import numpy as np

#: An output has settled once its error stays within this fraction of its peak error.
SETTLING_BAND = 0.02


def metrics(
    t: np.ndarray,
    y: np.ndarray,
    u: np.ndarray,
    ref: np.ndarray,
    w: np.ndarray,
    u0: np.ndarray,
    k_on: int,
    dt: float,
) -> dict[str, Any]:
    """Metrics of one trajectory over the window t ≥ t_on.

    Parameters
    ----------
    t : (N,) array; y, ref : (N, q) arrays; u, w : (N, p) arrays (w: disturbance)
    u0 : (p,) operating-point input
    k_on : index of the first control sample

    Returns
    -------
    dict
        ``iae``, ``ise``, ``itae``, ``settling_time`` per output (seconds after control
        start; ``None`` when the error never stays within 2 % of its peak), and
        ``max_abs_u``, ``control_energy`` per input, for the controller's own command
        u − u0 − w (the operating point and the disturbance removed).
    """
    q, p = y.shape[1], u.shape[1]
    if t.shape[0] <= k_on:
        zeros_q, zeros_p = [0.0] * q, [0.0] * p
        return {"iae": zeros_q, "ise": zeros_q, "itae": zeros_q, "settling_time": [None] * q,
                "max_abs_u": zeros_p, "control_energy": zeros_p}
    e = (ref - y)[k_on:]
    tw = t[k_on:] - t[k_on]
    abs_e = np.abs(e)
    effort = (u - u0 - w)[k_on:]
    return {
        "iae": (abs_e.sum(axis=0) * dt).tolist(),
        "ise": ((e**2).sum(axis=0) * dt).tolist(),
        "itae": ((tw[:, None] * abs_e).sum(axis=0) * dt).tolist(),
        "settling_time": [_settling(tw, abs_e[:, i]) for i in range(q)],
        "max_abs_u": np.abs(effort).max(axis=0).tolist(),
        "control_energy": ((effort**2).sum(axis=0) * dt).tolist(),
    }


def _settling(tw: np.ndarray, abs_e: np.ndarray) -> float | None:
    peak = abs_e.max()
    if peak == 0:
        return 0.0
    outside = np.nonzero(abs_e > SETTLING_BAND * peak)[0]
    last = outside[-1]
    if last >= abs_e.shape[0] - 1:
        return None
    return float(tw[last + 1])
