"""An irregular sea: a seeded sum of sines drawn from a Pierson–Moskowitz spectrum, per input.

The Pierson–Moskowitz spectrum of a fully developed sea with significant wave height
H_s and peak period T_p (peak frequency ω_p = 2π/T_p), in angular frequency, is

    S(ω) = (5/16) H_s² ω_p⁴ ω⁻⁵ exp(−(5/4) (ω_p/ω)⁴),        ω > 0,

whose maximum is at ω = ω_p and whose area is the signal's variance,
∫₀^∞ S(ω) dω = H_s²/16 (so H_s = 4 σ, the usual definition). Input j sees

    w_j(t) = Σ_k  a_jk sin(ω_jk t + φ_jk),    a_jk = √(2 S_j(ω_jk) Δω_j),

with K components at the midpoints ω_jk = ω_p,j (r_lo + (k + ½) Δr), k = 0..K−1,
Δr = (r_hi − r_lo)/K, Δω_j = ω_p,j Δr, over [r_lo, r_hi] = [0.5, 5] ω_p (which holds
99.8 % of the spectrum's energy), and phases φ_jk drawn uniformly in [0, 2π) from
``numpy.random.default_rng(seed)``: the same seed gives the same sea. Σ a²/2 is the
midpoint rule for H_s²/16. H_s is in the input's units; components above the plant's
Nyquist frequency π/dt alias, so choose T_p of several samples.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Annotated, Any, Literal, TypeAlias

import numpy as np
from pydantic import Field

from pidlab.contract.limits import MAX_SIGNALS
from pidlab.contract.types import NonNegative, Positive, Seed, Vector
from pidlab.core.disturbances.base import Disturbance, DisturbanceSpec, pick
from pidlab.core.shapes import Vec, vector

TYPE = "irregular-sea"
#: Components per input at most (the cost of a sample is linear in them).
MAX_COMPONENTS = 1000
#: The band of frequencies drawn, relative to the peak frequency.
BAND = (0.5, 5.0)
_BLOCK = 4096  # samples computed at once (bounds the memory of t × components)


#: Peak periods and heights beyond these are a units mistake (and overflow the spectrum).
PERIOD_RANGE = (1e-3, 1e6)
MAX_HEIGHT = 1e6

if TYPE_CHECKING:
    Heights: TypeAlias = Vec
    Periods: TypeAlias = Vec
else:
    Heights = Vector(MAX_SIGNALS, "one per input",
                     Annotated[NonNegative, Field(le=MAX_HEIGHT)])
    Periods = Vector(MAX_SIGNALS, "one per input, s",
                     Annotated[Positive, Field(ge=PERIOD_RANGE[0], le=PERIOD_RANGE[1])])


class Spec(DisturbanceSpec):
    type: Literal["irregular-sea"]
    significant_wave_height: Heights | None = None
    peak_period: Periods | None = None
    components: Annotated[int, Field(strict=True, ge=1, le=MAX_COMPONENTS)] | None = None
    seed: Seed | None = None


def spectrum(omega: np.ndarray, hs: float, tp: float) -> np.ndarray:
    """S(ω) of the module docstring for H_s = ``hs`` and T_p = ``tp``."""
    wp = 2 * np.pi / tp
    return 5.0 / 16.0 * hs**2 * wp**4 * omega**-5.0 * np.exp(-1.25 * (wp / omega) ** 4)


@dataclass(frozen=True)
class IrregularSea(Disturbance):
    """H_s (p,), T_p (p,) in s, K components per input, the phases' seed."""

    significant_wave_height: np.ndarray
    peak_period: np.ndarray
    components: int
    seed: int

    def lines(self, p: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Frequencies ω, amplitudes a and phases φ of every component, each (p, K)."""
        k = self.components
        ratio = BAND[0] + (np.arange(k) + 0.5) * (BAND[1] - BAND[0]) / k
        wp = 2 * np.pi / self.peak_period[:p, None]
        omega = wp * ratio[None, :]
        d_omega = wp * (BAND[1] - BAND[0]) / k
        amp = np.sqrt(2 * np.stack([
            spectrum(omega[j], float(self.significant_wave_height[j]),
                     float(self.peak_period[j])) for j in range(p)]) * d_omega)
        phase = np.random.default_rng(self.seed).uniform(0.0, 2 * np.pi, (p, k))
        return omega, amp, phase

    def samples(self, t: np.ndarray, p: int) -> np.ndarray:
        omega, amp, phase = self.lines(p)
        out = np.empty((t.shape[0], p))
        for start in range(0, t.shape[0], _BLOCK):
            tb = t[start:start + _BLOCK, None]
            for j in range(p):
                out[start:start + _BLOCK, j] = np.sin(tb * omega[j] + phase[j]) @ amp[j]
        return out

    def to_dict(self) -> dict[str, Any]:
        return {"type": TYPE, "significant_wave_height": self.significant_wave_height.tolist(),
                "peak_period": self.peak_period.tolist(), "components": self.components,
                "seed": self.seed}


def build(spec: Spec, default: Spec | None, p: int) -> IrregularSea:
    return IrregularSea(
        significant_wave_height=vector(pick(spec, default, "significant_wave_height", 1.0),
                                       "significant_wave_height", p, "one per input"),
        peak_period=vector(pick(spec, default, "peak_period", 8.0), "peak_period", p,
                           "one per input, s"),
        components=int(pick(spec, default, "components", 200)),
        seed=int(pick(spec, default, "seed", 0)),
    )
