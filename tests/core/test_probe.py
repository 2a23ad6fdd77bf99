"""The Jacobian experiment (eq. 32) against the paper's printed probe and C·B_d."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pidlab.core import jobs
from pidlab.core.errors import PidlabError

from .reference import (
    CAT_A,
    CAT_B,
    CAT_C,
    CAT_DT,
    J_EQ33,
    PAPER_PROBE,
    PROBE_Y0,
    PROBE_Y_AFTER,
    STEADY_Y_10_10,
    zoh_expm,
)

CBD = CAT_C @ zoh_expm(CAT_A, CAT_B, CAT_DT)[1]


@pytest.fixture(scope="module")
def paper_probe():
    return jobs.run_probe({"plant": "catamaran", **PAPER_PROBE})


def test_paper_protocol_is_the_default():
    assert_allclose(jobs.run_probe({"plant": "catamaran"})["jacobian"],
                    jobs.run_probe({"plant": "catamaran", **PAPER_PROBE})["jacobian"], rtol=0, atol=0)


def test_paper_probe_settled_output(paper_probe):
    # y0 = y(4.00 s), 4 s after starting from rest at u0 = (10, 10): the slowest pole is
    # −2.5 s⁻¹, so it is within 1e-4 of the steady state (0.2674, 0.1055).
    assert_allclose(paper_probe["y0"], STEADY_Y_10_10, atol=1.5e-4, rtol=0)
    # The paper prints 0.2675 for the heave: that is within the paper's rounding of y0.
    assert_allclose(paper_probe["y0"], PROBE_Y0, atol=1.5e-4, rtol=0)


def test_paper_probe_outputs_after_each_pulse(paper_probe):
    y_after = np.asarray(paper_probe["y_after"])
    # The pitch after Δu1 matches the printed 0.0997 to its 4th decimal.
    assert_allclose(y_after[0, 1], 0.0997, atol=1e-4, rtol=0)
    # The other printed values are 1–2 units of the 4th decimal away: the heave after Δu1
    # comes out 0.26904 (printed 0.2692) and after Δu2 0.26926 (printed 0.2694), the same
    # +1.4e-4 offset as the printed y0 = 0.2675 against 0.26737 here, so the paper's heave
    # column is shifted by its own settling/rounding; the pitch after Δu2 is 0.11661
    # (printed 0.1165). Eq. 33, built from these differences, still matches to 4e-6.
    assert_allclose(y_after, PROBE_Y_AFTER, atol=2e-4, rtol=0)
    # The heave increments, which carry the Jacobian, agree much better than the levels.
    y0 = np.asarray(paper_probe["y0"])
    assert_allclose(y_after[0, 0] - y0[0], PROBE_Y_AFTER[0, 0] - PROBE_Y0[0], atol=5e-5, rtol=0)


def test_paper_probe_reproduces_eq33(paper_probe):
    # 4e-6 absolute is 0.0004 in the paper's 1e-2 units. Three entries agree to 7e-7
    # (eq. 33's 4-decimal rounding is 5e-7); Ĵ_22 is 0.03718e-2 here against the printed
    # 0.0369e-2 (2.8e-6 apart), the same ~1e-4 gap as in the printed pitch after Δu2
    # (0.1165 vs 0.11661 here) divided by Δu2 = 30°. 4e-6 keeps that with some margin.
    assert_allclose(paper_probe["jacobian"], J_EQ33, atol=4e-6, rtol=0)
    mask = np.array([[True, True], [True, False]])
    assert_allclose(np.asarray(paper_probe["jacobian"])[mask], J_EQ33[mask], atol=1e-6, rtol=0)
    assert_allclose(paper_probe["true_jacobian"], CBD, rtol=1e-10)
    rel = np.linalg.norm(np.asarray(paper_probe["jacobian"]) - CBD) / np.linalg.norm(CBD)
    assert_allclose(paper_probe["relative_error"], rel, rtol=1e-12)
    assert rel < 0.01


def test_paper_probe_trace(paper_probe):
    t, u, y = (np.asarray(paper_probe["trace"][k]) for k in ("t", "u", "y"))
    assert_allclose(paper_probe["pulse_times"], [4.0, 7.0], rtol=0, atol=1e-12)
    assert t.shape[0] == u.shape[0] == y.shape[0] == 1001  # 4 + 2·3 s at 0.01 s
    expected_u = np.full((1001, 2), 10.0)
    expected_u[400, 0] += 20.0
    expected_u[700, 1] += 30.0
    assert_allclose(u, expected_u, rtol=0, atol=0)
    assert_allclose(y[0], [0.0, 0.0], atol=0)  # from rest
    assert_allclose(paper_probe["y0"], y[400], rtol=0, atol=0)
    assert_allclose(paper_probe["y_after"], [y[401], y[701]], rtol=0, atol=0)
    assert_allclose(paper_probe["jacobian"],
                    np.column_stack([(y[401] - y[400]) / 20.0, (y[701] - y[700]) / 30.0]),
                    rtol=1e-12)


@pytest.mark.parametrize("method", ["one-step", "least-squares"])
@pytest.mark.parametrize("delta_u", [[1.0, 1.0], [20.0, -30.0]])
def test_probe_from_rest_returns_c_gamma(method, delta_u):
    # u0 = 0 from rest, so nothing drifts; pulses 20 s apart, so the previous one has
    # decayed (e^{-2.5·20} ≈ 2e-22).
    result = jobs.run_probe({"plant": "catamaran", "u0": [0.0, 0.0], "delta_u": delta_u,
                             "settle_time": 1.0, "spacing": 20.0, "method": method, "repeats": 2})
    assert_allclose(result["jacobian"], CBD, rtol=1e-10, atol=0)
    assert result["relative_error"] < 1e-10


def test_least_squares_alternates_pulse_signs():
    result = jobs.run_probe({"plant": "catamaran", "u0": [0.0, 0.0], "delta_u": [2.0, 3.0],
                             "settle_time": 1.0, "spacing": 5.0, "method": "least-squares",
                             "repeats": 3})
    u = np.asarray(result["trace"]["u"])
    k = np.rint(np.asarray(result["pulse_times"]) / CAT_DT).astype(int)
    assert_allclose(result["pulse_times"], 1.0 + 5.0 * np.arange(6), rtol=0, atol=1e-12)
    assert_allclose(u[k, [0, 1, 0, 1, 0, 1]], [2.0, 3.0, -2.0, -3.0, 2.0, 3.0], rtol=0, atol=0)
    assert np.count_nonzero(u) == 6


def test_noisy_probe_is_seeded():
    body = {"plant": "catamaran", "noise_std": [1e-4, 1e-3], "seed": 5}
    a, b = jobs.run_probe(body), jobs.run_probe(body)
    c = jobs.run_probe({**body, "seed": 6})
    assert np.array_equal(a["jacobian"], b["jacobian"])
    assert np.array_equal(a["trace"]["y"], b["trace"]["y"])
    assert not np.allclose(a["jacobian"], c["jacobian"])


def _expected_noise_error(sigma, delta_u, repeats, q=2):
    """RMS of ‖Ĵ − J‖_F from measurement noise alone.

    Each pulse's Δy is the difference of two independently noisy samples (variance 2σ²),
    and least squares over ``repeats`` pulses of ±Δu_j averages them: every entry of
    column j has variance 2σ²/(Δu_j² · repeats).
    """
    return np.sqrt(sum(q * 2 * sigma**2 / (du**2 * repeats) for du in delta_u))


def test_least_squares_with_noise_and_repeats_is_accurate():
    sigma, repeats = 1e-4, 40
    result = jobs.run_probe({"plant": "catamaran", "method": "least-squares", "repeats": repeats,
                             "noise_std": [sigma, sigma], "seed": 0})
    noiseless = jobs.run_probe({"plant": "catamaran", "method": "least-squares", "repeats": repeats})
    bias = noiseless["relative_error"]  # drift while settling: about 1e-3
    expected = _expected_noise_error(sigma, [20.0, 30.0], repeats) / np.linalg.norm(CBD)
    # Three times the expected noise error (≈ 0.4 %) on top of the noiseless bias.
    assert result["relative_error"] < bias + 3 * expected
    assert bias < 2e-3


def test_noise_error_scales_as_theory_says():
    # Over 16 seeds the mean squared error ‖Ĵ − Ĵ_noiseless‖² matches 2σ²/(Δu² R) per
    # entry; 16 samples of a 4-dof chi-square give a standard error of ~18 %.
    sigma, repeats = 1e-4, 10
    base = np.asarray(jobs.run_probe({"plant": "catamaran", "method": "least-squares",
                                      "repeats": repeats})["jacobian"])
    errors = [np.sum((np.asarray(jobs.run_probe({"plant": "catamaran", "method": "least-squares",
                                                 "repeats": repeats, "noise_std": [sigma, sigma],
                                                 "seed": seed})["jacobian"]) - base) ** 2)
              for seed in range(16)]
    ratio = np.mean(errors) / _expected_noise_error(sigma, [20.0, 30.0], repeats) ** 2
    assert 0.5 < ratio < 1.6


@pytest.mark.parametrize(
    ("fields", "loc"),
    [
        ({"delta_u": [20.0, 0.0]}, ("delta_u", 1)),
        ({"delta_u": [0.0, 0.0]}, ("delta_u", 0)),
        ({"delta_u": [1.0, 2.0, 3.0]}, ("delta_u",)),
        ({"u0": [10.0]}, ("u0",)),
        ({"u0": [float("nan"), 1.0]}, ("u0", 0)),
        ({"settle_time": -1.0}, ("settle_time",)),
        ({"spacing": 0.01}, ("spacing",)),  # needs at least two samples
        ({"spacing": float("inf")}, ("spacing",)),
        ({"method": "bisection"}, ("method",)),
        ({"repeats": 0}, ("repeats",)),
        ({"repeats": 51}, ("repeats",)),
        ({"repeats": True}, ("repeats",)),
        ({"repeats": 2.0}, ("repeats",)),
        ({"noise_std": [-1e-3, 0.0]}, ("noise_std", 0)),
        ({"noise_std": [1e-3]}, ("noise_std",)),
        ({"seed": -1}, ("seed",)),
        ({"spacing": 400.0, "repeats": 10}, ("spacing",)),  # 800 000 samples
    ],
)
def test_bad_probe_is_a_located_error(fields, loc):
    with pytest.raises(PidlabError) as info:
        jobs.run_probe({"plant": "catamaran", **fields})
    assert info.value.loc == loc


def test_probe_that_blows_up_is_an_error_not_a_crash():
    with pytest.raises(PidlabError) as info:
        jobs.run_probe({"plant": "catamaran", "delta_u": [1e7, 1.0]})
    assert info.value.loc == ("delta_u",)
