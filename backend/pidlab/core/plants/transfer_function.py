"""A transfer-function-matrix plant with dead times, realised as one discrete linear plant.

Element (i, j), from input j to output i, is ``num/den · exp(−τ s)`` with τ = ``delay[i][j]``
(continuous, in the plant's ``time_unit``). The realisation, all with python-control:

1. each element ``control.tf(num, den)`` → ``control.ss`` → ZOH at Δt (``sample_system``);
2. each delay, a whole number d = τ/Δt of samples, is exact under the zero-order hold: the
   element sees u_j(k − d). It is a shift register of d states on the input side
   (s₁⁺ = u_j, s_m⁺ = s_{m−1}, the element driven by s_d); the elements of one input share
   that input's register (the longest delay of its column), which is the same as building
   every element as its discrete ss ⨉ z^{−d} and letting the reduction merge the copies;
3. the elements are stacked into one MIMO state space x⁺ = Φx + Γu, y = Hx (a biproper
   element's direct term reads the register's state, so it needs a delay of at least one
   sample: y = Hx has no direct term, the learning law needs one sample of lag);
4. ``control.minreal`` reduces it; the reduction is kept only if its first Markov
   parameters equal the unreduced ones (otherwise the unreduced realisation is used).

A delay that is not a whole number of samples is refused with the nearest Δt at which
every delay is whole. The result runs on the engine's linear kind (Φ, Γ, H).
"""

from __future__ import annotations

from fractions import Fraction
from functools import reduce
from math import gcd
from typing import Any

import control
import numpy as np

from pidlab.contract.limits import MAX_DELAY_SAMPLES, MAX_STATES, MAX_UNREDUCED_STATES
from pidlab.contract.messages import validate
from pidlab.contract.plants import TransferFunctionSpec
from pidlab.core.errors import ParameterError
from pidlab.core.plants.base import KernelModel, LinearModel, Plant, Signal
from pidlab.core.plants.state_space import MAX_ENTRY, linear_defaults

#: A delay within this many samples (relative) of a whole number counts as whole.
WHOLE_TOL = 1e-9


def _strip(coeffs: list[float]) -> np.ndarray:
    arr = np.asarray(coeffs, dtype=float)
    nz = np.flatnonzero(arr)
    return arr[nz[0]:] if nz.size else np.zeros(1)


def _grid(values: list[Any], name: str, q: int, p: int) -> None:
    if len(values) != q:
        raise ParameterError(f"{name} must have {q} rows (one per output), got {len(values)}", (name,))
    for i, row in enumerate(values):
        if len(row) != p:
            raise ParameterError(f"{name}[{i}] must have {p} entries (one per input), got "
                                 f"{len(row)}", (name, i))


def nearest_dt(delays: np.ndarray, dt: float) -> float:
    """The Δt nearest ``dt`` at which every delay is a whole number of samples.

    Valid Δt are g/k (k = 1, 2, ...) for g the greatest common divisor of the non-zero
    delays (each read as a fraction with denominator at most 10⁶).
    """
    fracs = [Fraction(float(v)).limit_denominator(10**6) for v in delays.ravel() if v > 0]
    if not fracs:
        return dt
    den = reduce(lambda a, b: a * b // gcd(a, b), (f.denominator for f in fracs))
    g = Fraction(reduce(gcd, (int(f * den) for f in fracs)), den)
    k = max(1, round(float(g) / dt))
    return float(min((g / m for m in (k - 1, k, k + 1) if m >= 1), key=lambda c: abs(float(c) - dt)))


class TransferFunctionPlant(Plant):
    """A continuous transfer-function matrix with dead times, sampled with ZOH at ``dt``."""

    id = "transfer-function"
    linear = True

    def __init__(self, spec: TransferFunctionSpec | dict[str, Any]) -> None:
        spec = validate(TransferFunctionSpec, spec)
        q = len(spec.num)
        if q == 0:
            raise ParameterError("num must have at least one row (one per output)", ("num",))
        p = len(spec.num[0])
        if p == 0:
            raise ParameterError("num[0] must have at least one entry (one per input)", ("num", 0))
        _grid(spec.num, "num", q, p)
        _grid(spec.den, "den", q, p)
        delay = np.zeros((q, p)) if spec.delay is None else None
        if spec.delay is not None:
            _grid(spec.delay, "delay", q, p)
            delay = np.asarray(spec.delay, dtype=float).reshape(q, p)
        assert delay is not None
        dt, unit = spec.dt, spec.time_unit
        self.dt = dt
        self.time_unit = unit
        samples = delay / dt
        whole = np.rint(samples)
        off = np.abs(samples - whole) > WHOLE_TOL * np.maximum(1.0, samples)
        if np.any(off):
            i, j = (int(v) for v in np.argwhere(off)[0])
            raise ParameterError(
                f"delay[{i}][{j}] = {delay[i, j]:g} {unit} is not a whole number of samples of "
                f"dt = {dt:g} {unit}; the nearest dt at which every delay is whole is "
                f"{nearest_dt(delay, dt):.6g} {unit}", ("delay", i, j))
        d = whole.astype(int)
        if d.max() > MAX_DELAY_SAMPLES:
            i, j = (int(v) for v in np.argwhere(d == d.max())[0])
            raise ParameterError(
                f"delay[{i}][{j}] is {d[i, j]} samples of {dt:g} {unit}: at most "
                f"{MAX_DELAY_SAMPLES} samples (each is a state); use a larger dt", ("delay", i, j))
        elements = [[self._element(spec.num[i][j], spec.den[i][j], d[i, j], i, j)
                     for j in range(p)] for i in range(q)]
        phi, gamma, h = _stack(elements, d, q, p)
        if phi.shape[0] > MAX_UNREDUCED_STATES:
            raise ParameterError(
                f"the realization has {phi.shape[0]} states before reduction: at most "
                f"{MAX_UNREDUCED_STATES} (delays in samples plus element orders); use a larger "
                "dt or lower orders", ("delay",) if d.any() else ("den",))
        phi, gamma, h = _reduce(phi, gamma, h, dt)
        n = phi.shape[0]
        if n > MAX_STATES:
            raise ParameterError(
                f"the minimal realization has {n} states: at most {MAX_STATES}; use a larger dt "
                "(fewer delay samples) or lower orders", ("delay",) if d.any() else ("den",))
        if not all(np.isfinite(m).all() for m in (phi, gamma, h)):
            raise ParameterError("the model could not be discretised at this dt", ("den",))
        self._discrete = (phi, gamma)
        self._h = h
        self.delay_samples = d
        self.spec = spec  # what it was built from (a robustness study shifts its delays)
        self.name = spec.name or f"Custom transfer function ({q}×{p}, {n} states)"
        self.inputs = _signals(spec.input_names, p, "u", "input_names")
        self.outputs = _signals(spec.output_names, q, "y", "output_names")
        self.states = tuple(Signal(f"x{k + 1}", "") for k in range(n))
        self.params = {}

    def _element(self, num_raw: list[float], den_raw: list[float], d: int, i: int, j: int
                 ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The element's ZOH model (a, b, c, dd), from the continuous num/den."""
        num, den = _strip(num_raw), _strip(den_raw)
        if not np.any(den):
            raise ParameterError(f"den[{i}][{j}] is all zeros", ("den", i, j))
        if not np.any(num):
            raise ParameterError(
                f"num[{i}][{j}] is all zeros: every element needs a non-zero numerator (for a "
                "path that is nearly absent write a small gain)", ("num", i, j))
        if len(num) > len(den):
            raise ParameterError(
                f"num[{i}][{j}] has degree {len(num) - 1} above den[{i}][{j}]'s {len(den) - 1}: "
                "the element is improper (not realisable); the numerator's degree must not "
                "exceed the denominator's", ("num", i, j))
        if len(num) == len(den) and d == 0:
            raise ParameterError(
                f"num[{i}][{j}] has the degree of den[{i}][{j}] and no delay: the element "
                "passes its input straight to the output, and the PID learning law needs at "
                "least one sample of lag (lower the numerator's degree or add a delay)",
                ("num", i, j))
        for name, arr in (("num", num), ("den", den)):
            if np.abs(arr).max() / np.abs(den[0]) > MAX_ENTRY:
                raise ParameterError(f"{name}[{i}][{j}] has coefficients beyond ±{MAX_ENTRY:g} "
                                     "of den's leading one: rescale the model's units",
                                     (name, i, j))
        sysc = control.ss(control.tf(num, den))
        sysd = control.sample_system(sysc, self.dt, method="zoh")
        return (np.asarray(sysd.A, dtype=float).reshape(sysd.nstates, sysd.nstates),
                np.asarray(sysd.B, dtype=float).reshape(sysd.nstates, 1),
                np.asarray(sysd.C, dtype=float).reshape(1, sysd.nstates),
                np.asarray(sysd.D, dtype=float).reshape(1, 1))

    def summary(self) -> dict[str, Any]:
        doc = super().summary()
        doc["delay_samples"] = self.delay_samples.tolist()
        return doc

    def linearization(self, u0: np.ndarray | None = None) -> LinearModel:
        phi, gamma = self._discrete
        return LinearModel(phi, gamma, self._h, np.zeros((self._h.shape[0], gamma.shape[1])),
                           self.dt)

    def discrete_model(self, u0: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        return self._discrete

    def kernel_model(self) -> KernelModel:
        phi, gamma = self._discrete
        return KernelModel.linear(phi, gamma, self._h)

    def steady_state(self, u0: np.ndarray) -> np.ndarray:
        phi, gamma = self._discrete
        x, *_ = np.linalg.lstsq(np.eye(phi.shape[0]) - phi, gamma @ u0, rcond=None)
        return np.asarray(x, dtype=float)

    def defaults(self) -> dict[str, Any]:
        return linear_defaults(self.n_states, self.n_inputs, self.n_outputs, self.dt, self._h,
                               span=int(self.delay_samples.max()), lqr_design="discrete")


Element = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _stack(elements: list[list[Element]], d: np.ndarray, q: int, p: int
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One MIMO (Φ, Γ, H): per input a shift register of its column's longest delay, then
    every element's states, driven by u_j itself (d = 0) or by register state d."""
    reg = d.max(axis=0)  # (p,) register length per input
    orders = [[e[0].shape[0] for e in row] for row in elements]
    n = int(reg.sum()) + sum(map(sum, orders))
    phi, gamma, h = np.zeros((n, n)), np.zeros((n, p)), np.zeros((q, n))
    start = np.concatenate([[0], np.cumsum(reg)[:-1]]).astype(int)
    for j in range(p):
        for m in range(int(reg[j])):
            if m == 0:
                gamma[start[j], j] = 1.0
            else:
                phi[start[j] + m, start[j] + m - 1] = 1.0
    k = int(reg.sum())
    for i in range(q):
        for j in range(p):
            a, b, c, dd = elements[i][j]
            o = a.shape[0]
            sl = slice(k, k + o)
            phi[sl, sl] = a
            if d[i, j] == 0:
                gamma[sl, j] = b[:, 0]
            else:
                tap = start[j] + int(d[i, j]) - 1
                phi[sl, tap] = b[:, 0]
                h[i, tap] += dd[0, 0]
            h[i, sl] = c[0]
            k += o
    return phi, gamma, h


def markov(phi: np.ndarray, gamma: np.ndarray, h: np.ndarray, count: int) -> np.ndarray:
    """H Φ^{k−1} Γ for k = 1..count, (count, q, p)."""
    out = np.empty((count, h.shape[0], gamma.shape[1]))
    g = gamma
    for k in range(count):
        out[k] = h @ g
        g = phi @ g
    return out


def _reduce(phi: np.ndarray, gamma: np.ndarray, h: np.ndarray, dt: float
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``control.minreal`` of the stacked model, kept only if it has the same impulse response."""
    n = phi.shape[0]
    try:
        red = control.minreal(control.ss(phi, gamma, h, np.zeros((h.shape[0], gamma.shape[1])), dt),
                              verbose=False)
    except Exception:  # noqa: BLE001 - a failed reduction leaves the exact unreduced model
        return phi, gamma, h
    m = red.nstates
    if m == n or m == 0:
        return phi, gamma, h
    rphi = np.asarray(red.A, dtype=float).reshape(m, m)
    rgamma = np.asarray(red.B, dtype=float).reshape(m, -1)
    rh = np.asarray(red.C, dtype=float).reshape(-1, m)
    count = 2 * n + 2
    ref, got = markov(phi, gamma, h, count), markov(rphi, rgamma, rh, count)
    scale = max(1.0, float(np.abs(ref).max()))
    if np.abs(ref - got).max() > 1e-9 * scale or np.max(np.abs(np.linalg.eigvals(rphi))) > max(
            1.0, np.max(np.abs(np.linalg.eigvals(phi)))) + 1e-9:
        return phi, gamma, h
    return rphi, rgamma, rh


def _signals(names: list[str] | None, count: int, prefix: str, field: str) -> tuple[Signal, ...]:
    if names is None:
        return tuple(Signal(f"{prefix}{i + 1}", "") for i in range(count))
    if len(names) != count:
        raise ParameterError(f"{field} must be a list of {count} names, got {len(names)}", (field,))
    return tuple(Signal(s, "") for s in names)
