"""The output-disturbance path: an exogenous signal that reaches the outputs through a model.

A scenario's ``output_disturbance`` is a q × m transfer-function matrix with dead times
G_d(s) (element (i, k) ``num/den · exp(−τ s)``, τ = ``delay[i][k]`` in the plant's time
unit) driven by m disturbance signals w_d(t) (``signal``: any disturbance object of the
input registry, ``none``/``step``/``wave``/``irregular-sea``, with one entry per
disturbance signal). The plant's outputs become

    y(t_k) = H x(t_k) + y_d(t_k) (+ measurement noise),     y_d = G_d(s) w_d,

so the disturbance is in what the controller measures, in the recorded y and in the cost,
and not in the plant's state (an LQR on the true state does not see it). The classic case
is the Wood–Berry column's feed flow: G_d = [3.8 e^{−8.1s}/(14.9s+1); 4.9 e^{−3.4s}/(13.2s+1)].

**Sampling and fractional delays (exact, not rounded).** w_d is sampled at every t_k and
held over the sample (the convention of every disturbance here). Each element is realised
with ``control.ss(control.tf(num, den))`` = (A, B, C, D) and its delay τ = dΔt + θ,
d whole and 0 ≤ θ < Δt, is taken exactly for the held signal by the modified z-transform:
over [t_k, t_{k+1}) the delayed signal is w_{k−d−1} until t_k + θ and w_{k−d} after, so

    x_{k+1} = Φ x_k + Γ₀ w_{k−d} + Γ₁ w_{k−d−1},      y_d(t_k) = C x_k + D w(t_k − τ),

with Φ = e^{AΔt}, Γ₀ = ∫₀^{Δt−θ} e^{As} ds B, Γ₁ = e^{A(Δt−θ)} ∫₀^θ e^{As} ds B and
w(t_k − τ) = w_{k−d} when θ = 0, else w_{k−d−1} (w = 0 before t = 0; the model starts at
rest). For a whole-sample delay (θ = 0) this is the ZOH model behind d shift states. So
8.1 min at Δt = 1 min is 8 samples plus a 0.1-min fraction, not 8 samples: nothing is
rounded. The path does not depend on the control input, so it is computed once per
scenario, outside the compiled loop.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import control
import numpy as np
from numba import njit
from pydantic import Field
from scipy.linalg import expm

from pidlab.contract.limits import MAX_DELAY_SAMPLES
from pidlab.contract.plants import DelayMatrix, TfMatrix
from pidlab.contract.types import ContractModel, Names
from pidlab.core import disturbances
from pidlab.core.disturbances.base import Disturbance
from pidlab.core.errors import PidlabError

#: Largest |coefficient| relative to the denominator's leading one (a units mistake beyond).
MAX_COEFFICIENT = 1e9
#: Multiply-adds of one scenario's output path at most (Σ over elements of order² per
#: sample × samples; about a second of a core): 2 × 2 first-order elements over 10⁵
#: samples are 4·10⁵.
MAX_WORK = 10**9


class Spec(ContractModel):
    """``scenario.output_disturbance``: the model (``num``, ``den``, ``delay``: q × m, like a
    transfer-function plant's) and its driving ``signal``; a field left out falls back to
    the plant's default output disturbance (so ``{"signal": {...}}`` reuses its model)."""

    num: TfMatrix | None = None
    den: TfMatrix | None = None
    delay: DelayMatrix | None = None
    signal: disturbances.Spec | None = Field(
        default=None, description="w_d(t): a disturbance object with one entry per "
        "disturbance signal (m = the model's columns)")
    names: Names | None = Field(default=None, description="the disturbance signals' names "
                                "(informational)")
    type: Literal["transfer-function"] | None = Field(
        default=None, description="informational: the model is a transfer-function matrix")


@dataclass(frozen=True)
class Element:
    """One element's sampled model with its fractional delay: d whole samples plus θ."""

    phi: np.ndarray
    gamma0: np.ndarray
    gamma1: np.ndarray
    c: np.ndarray
    d0: float
    whole: int
    frac: float


@dataclass(frozen=True)
class OutputDisturbance:
    """G_d (q × m elements) and the signal w_d driving it."""

    num: list[list[list[float]]]
    den: list[list[list[float]]]
    delay: np.ndarray
    signal: Disturbance
    names: list[str] | None
    dt: float
    elements: tuple[tuple[Element, ...], ...]

    @property
    def shape(self) -> tuple[int, int]:
        return self.delay.shape[0], self.delay.shape[1]

    def samples(self, t: np.ndarray) -> np.ndarray:
        """y_d(t_k) for every sample time: (N,) → (N, q)."""
        q, m = self.shape
        w = np.asarray(self.signal.samples(t, m), dtype=float)
        out = np.zeros((t.shape[0], q))
        for i in range(q):
            for k in range(m):
                out[:, i] += _response(self.elements[i][k], w[:, k])
        return out

    def to_dict(self) -> dict[str, Any]:
        doc: dict[str, Any] = {"type": "transfer-function", "num": self.num, "den": self.den,
                               "delay": self.delay.tolist(), "signal": self.signal.to_dict()}
        if self.names is not None:
            doc["names"] = list(self.names)
        return doc


def _response(el: Element, w: np.ndarray) -> np.ndarray:
    """The element's sampled output for the held input w (N,), by the recursion above."""
    n_samples = w.shape[0]
    d = el.whole
    lag0 = np.zeros(n_samples)  # w_{k−d}
    lag1 = np.zeros(n_samples)  # w_{k−d−1}
    if d < n_samples:
        lag0[d:] = w[:n_samples - d]
    if d + 1 < n_samples:
        lag1[d + 1:] = w[:n_samples - d - 1]
    y = el.d0 * (lag1 if el.frac > 0 else lag0)
    if el.phi.shape[0] == 0:
        return y
    out = np.empty(n_samples)
    _recursion(el.phi, el.gamma0, el.gamma1, el.c, lag0, lag1, out)
    return np.asarray(y + out, dtype=float)


@njit(cache=True, nogil=True)
def _recursion(phi, g0, g1, c, lag0, lag1, out):  # pragma: no cover - compiled
    """out_k = c x_k, x_{k+1} = Φ x_k + Γ₀ lag0_k + Γ₁ lag1_k, from x_0 = 0."""
    n = phi.shape[0]
    x = np.zeros(n)
    nxt = np.empty(n)
    for k in range(out.shape[0]):
        acc = 0.0
        for i in range(n):
            acc += c[i] * x[i]
        out[k] = acc
        for i in range(n):
            v = g0[i] * lag0[k] + g1[i] * lag1[k]
            for j in range(n):
                v += phi[i, j] * x[j]
            nxt[i] = v
        for i in range(n):
            x[i] = nxt[i]


def _held_integral(a: np.ndarray, b: np.ndarray, tau: float) -> tuple[np.ndarray, np.ndarray]:
    """(e^{Aτ}, ∫₀^τ e^{As} ds B) from one matrix exponential."""
    n = a.shape[0]
    big = np.zeros((n + 1, n + 1))
    big[:n, :n] = a
    big[:n, n] = b
    e = expm(big * tau)
    return e[:n, :n], e[:n, n]


def _strip(coeffs: list[float]) -> np.ndarray:
    arr = np.asarray(coeffs, dtype=float)
    nz = np.flatnonzero(arr)
    return arr[nz[0]:] if nz.size else np.zeros(1)


def element(num_raw: list[float], den_raw: list[float], tau: float, dt: float,
            loc: tuple[Any, ...]) -> Element:
    """The sampled model of ``num/den · exp(−τ s)`` at ``dt`` (errors located at ``loc``)."""
    num, den = _strip(num_raw), _strip(den_raw)
    where = "[" + "][".join(str(v) for v in loc) + "]"
    if not np.any(den):
        raise PidlabError(f"den{where} is all zeros", ("den", *loc))
    if len(num) > len(den):
        raise PidlabError(
            f"num{where} has degree {len(num) - 1} above den{where}'s {len(den) - 1}: the "
            "element is improper (not realisable); the numerator's degree must not exceed "
            "the denominator's", ("num", *loc))
    for name, arr in (("num", num), ("den", den)):
        if np.abs(arr).max() / abs(den[0]) > MAX_COEFFICIENT:
            raise PidlabError(f"{name}{where} has coefficients beyond ±{MAX_COEFFICIENT:g} of "
                              "den's leading one: rescale the model's units", (name, *loc))
    samples = tau / dt
    whole = int(np.floor(samples + 1e-9))
    frac = max(0.0, (samples - whole) * dt)
    if frac < 1e-9 * dt:
        frac = 0.0
    if whole > MAX_DELAY_SAMPLES:
        raise PidlabError(f"delay{where} is {samples:g} samples: at most {MAX_DELAY_SAMPLES}",
                          ("delay", *loc))
    if not np.any(num):  # a zero element: no path
        return Element(np.zeros((0, 0)), np.zeros(0), np.zeros(0), np.zeros(0), 0.0, whole, frac)
    sys = control.ss(control.tf(num, den))
    n = sys.nstates
    a = np.asarray(sys.A, dtype=float).reshape(n, n)
    b = np.asarray(sys.B, dtype=float).reshape(n)
    c = np.asarray(sys.C, dtype=float).reshape(n)
    d0 = float(np.asarray(sys.D, dtype=float).reshape(()))
    e_rest, gamma0 = _held_integral(a, b, dt - frac)
    if frac > 0:
        e_frac, g_frac = _held_integral(a, b, frac)
        phi, gamma1 = e_rest @ e_frac, e_rest @ g_frac
    else:
        phi, gamma1 = e_rest, np.zeros(n)
    if not all(np.isfinite(v).all() for v in (phi, gamma0, gamma1)):
        raise PidlabError(f"den{where} could not be sampled at this dt", ("den", *loc))
    return Element(phi, gamma0, gamma1, c, d0, whole, frac)


def _grid(values: list[Any], name: str, q: int, m: int | None) -> int:
    if len(values) != q:
        raise PidlabError(f"{name} must have {q} rows (one per output), got {len(values)}",
                          (name,))
    width = len(values[0]) if m is None else m
    if width == 0:
        raise PidlabError(f"{name}[0] must have at least one entry (one per disturbance "
                          "signal)", (name, 0))
    for i, row in enumerate(values):
        if len(row) != width:
            raise PidlabError(f"{name}[{i}] must have {width} entries (one per disturbance "
                              f"signal), got {len(row)}", (name, i))
    return width


def build(spec: Spec, default: Spec | None, q: int, dt: float, n_samples: int = 0
          ) -> OutputDisturbance:
    """The output path of a validated spec, the plant's default filling the gaps.

    Errors are located relative to the ``output_disturbance`` object; ``n_samples`` (the
    episode's length) bounds the work of the path (:data:`MAX_WORK`).
    """
    def pick(name: str) -> Any:
        value = getattr(spec, name)
        if value is None and default is not None:
            value = getattr(default, name)
        return value

    num, den, delay_raw = pick("num"), pick("den"), pick("delay")
    for name, value in (("num", num), ("den", den)):
        if value is None:
            raise PidlabError(f"{name} is required: this plant has no default output-disturbance "
                              "model (give num, den and optionally delay, q × m)", (name,))
    m = _grid(num, "num", q, None)
    _grid(den, "den", q, m)
    if delay_raw is None:
        delay = np.zeros((q, m))
    else:
        _grid(delay_raw, "delay", q, m)
        delay = np.asarray(delay_raw, dtype=float).reshape(q, m)
    signal_spec = pick("signal")
    if signal_spec is None:
        signal_spec = disturbances.SPEC.validate_python({"type": "none"})
    default_signal = default.signal if default is not None and default.signal is not None else (
        signal_spec)
    try:
        signal = disturbances.TYPES[signal_spec.type].build(
            signal_spec, default_signal if default_signal.type == signal_spec.type else None, m)
    except PidlabError as err:
        raise err.at("signal") from None
    names = pick("names")
    if names is not None and len(names) != m:
        raise PidlabError(f"names must be a list of {m} names (one per disturbance signal), got "
                          f"{len(names)}", ("names",))
    work = n_samples * sum(max(1, len(_strip(c)) - 1) ** 2 for row in den for c in row)
    if work > MAX_WORK:
        raise PidlabError(
            f"the output-disturbance model is too costly for this episode: {work:.3g} "
            f"multiply-adds (Σ order² × samples), at most {MAX_WORK:.0e}; use lower orders, "
            "fewer elements or a shorter duration", ("den",))
    elements = tuple(tuple(element(num[i][k], den[i][k], float(delay[i, k]), dt, (i, k))
                           for k in range(m)) for i in range(q))
    return OutputDisturbance(
        num=[[list(map(float, c)) for c in row] for row in num],
        den=[[list(map(float, c)) for c in row] for row in den],
        delay=delay, signal=signal, names=None if names is None else list(names), dt=dt,
        elements=elements)


__all__ = ["OutputDisturbance", "Spec", "build", "element"]
