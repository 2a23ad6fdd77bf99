"""The irregular-sea disturbance against the Pierson–Moskowitz spectrum it is drawn from.

The reference spectrum is written out here from the textbook form in wave period,
S(f) = 5 H_s² / (16 T_p⁴ f⁵) exp(−5 / (4 T_p⁴ f⁴)) per Hz (so S(ω) = S(f)/2π), and
integrated with scipy, independently of the module's code.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad
from scipy.signal import welch

from pidlab.contract.messages import validate_as
from pidlab.core import disturbances, jobs
from pidlab.core.errors import PidlabError

HS = np.array([2.0, 0.5])
TP = np.array([8.0, 3.0])


def pm_per_hz(f: float, hs: float, tp: float) -> float:
    return 5 * hs**2 / (16 * tp**4 * f**5) * np.exp(-5 / (4 * tp**4 * f**4))


def sea(**fields):
    spec = validate_as(disturbances.SPEC, {"type": "irregular-sea",
                                           "significant_wave_height": HS.tolist(),
                                           "peak_period": TP.tolist(), **fields})
    return disturbances.build(spec, spec, 2)


DT = 0.25


@pytest.fixture(scope="module")
def long_sea() -> np.ndarray:
    """Three hours of sea at 4 Hz, both inputs."""
    return sea(components=150, seed=3).samples(np.arange(0.0, 10_800.0, DT), 2)


def test_variance_is_the_area_of_the_spectrum(long_sea):
    w = long_sea
    for j in range(2):
        area, _ = quad(pm_per_hz, 1e-3, np.inf, args=(HS[j], TP[j]), limit=200)
        assert area == pytest.approx(HS[j] ** 2 / 16, rel=1e-6)  # the spectrum's m0
        assert np.var(w[:, j]) == pytest.approx(area, rel=0.05)
        assert 4 * np.std(w[:, j]) == pytest.approx(HS[j], rel=0.03)  # H_s = 4σ


def test_the_realized_spectrum_peaks_at_the_peak_period(long_sea):
    w = long_sea
    for j in range(2):
        f, pxx = welch(w[:, j], fs=1 / DT, nperseg=4096)
        assert f[np.argmax(pxx)] == pytest.approx(1 / TP[j], rel=0.1)
        # and the estimated density follows the reference around the peak
        band = (f > 0.7 / TP[j]) & (f < 2.0 / TP[j])
        ref = np.array([pm_per_hz(x, HS[j], TP[j]) for x in f[band]])
        assert np.trapezoid(pxx[band], f[band]) == pytest.approx(np.trapezoid(ref, f[band]),
                                                                  rel=0.1)


def test_a_seed_is_a_sea():
    t = np.arange(0.0, 60.0, 0.05)
    a, b, c = (sea(seed=s).samples(t, 2) for s in (7, 7, 8))
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)
    assert not np.allclose(a[:, 0] / HS[0], a[:, 1] / HS[1])  # inputs are independent


def test_it_runs_in_a_simulation_and_its_document_round_trips():
    body = {"plant": "catamaran", "controller": {"type": "none"},
            "scenario": {"disturbance": {"type": "irregular-sea", "significant_wave_height": 1.0,
                                         "peak_period": 1.25, "seed": 2}}}
    result = jobs.run_simulation(body)
    doc = result["scenario"]["disturbance"]
    assert doc == {"type": "irregular-sea", "significant_wave_height": [1.0, 1.0],
                   "peak_period": [1.25, 1.25], "components": 200, "seed": 2}
    again = jobs.run_simulation({**body, "scenario": {"disturbance": doc}})
    assert np.array_equal(np.asarray(result["y"]), np.asarray(again["y"]))


@pytest.mark.parametrize(("fields", "loc"), [
    ({"significant_wave_height": [-1.0, 1.0]}, ("significant_wave_height", 0)),
    ({"peak_period": 0.0}, ("peak_period",)),
    ({"peak_period": [8.0, 5e-324]}, ("peak_period", 1)),  # would overflow 2π/T_p
    ({"significant_wave_height": 1e300}, ("significant_wave_height",)),
    ({"components": 0}, ("components",)),
    ({"components": 1001}, ("components",)),
    ({"seed": -1}, ("seed",)),
])
def test_bad_fields_are_located(fields, loc):
    with pytest.raises(PidlabError) as info:
        validate_as(disturbances.SPEC, {"type": "irregular-sea", **fields})
    assert info.value.loc == loc
