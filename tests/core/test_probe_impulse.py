"""The impulse probe (method "impulse"): M_1…M_L by least squares from one seeded random
binary experiment. References built here: C A^{j−1} B of a discrete plant whose impulse
response ends after n samples (so the FIR model is exact), and the least-squares error
covariance σ² (XᵀX)⁻¹ from the experiment's own inputs, with scipy's χ² quantiles."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy import stats

from pidlab.core import jobs
from pidlab.core.errors import PidlabError

# A discrete plant with a finite impulse response: A is a shift (nilpotent, A⁴ = 0), so
# M_j = C A^{j−1} B vanishes for j > 4 and an FIR model with L ≥ 4 is the plant itself.
A = np.array([[0.0, 0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0],
              [0.0, 0.0, 1.0, 0.0]])
B = np.array([[1.0, -0.5], [0.3, 0.0], [0.0, 0.8], [-0.2, 0.1]])
C = np.array([[1.0, 0.5, -0.7, 0.2], [0.0, 1.2, 0.4, -0.9]])
FIR = {"type": "state-space", "A": A.tolist(), "B": B.tolist(), "C": C.tolist(), "dt": 0.5,
       "domain": "discrete"}
L = 8
EXPERIMENT = {"u0": [0.0, 0.0], "delta_u": [0.7, 1.3], "settle_time": 2.0, "spacing": 30.0,
              "method": "impulse", "L": L, "seed": 11}


def markov(j):
    return C @ np.linalg.matrix_power(A, j - 1) @ B


def regressors(u, u0, k_start, L):
    """Rows k = k_start … N−1 of [1, u(t_{k−1}) − u0, …, u(t_{k−L}) − u0] (zero before t_0)."""
    du = np.asarray(u) - u0
    rows = []
    for k in range(k_start, du.shape[0]):
        row = [1.0]
        for j in range(1, L + 1):
            row.extend(du[k - j] if k - j >= 0 else np.zeros(du.shape[1]))
        rows.append(row)
    return np.array(rows)


def test_from_rest_the_impulse_probe_recovers_every_markov_parameter_exactly():
    res = jobs.run_probe({"plant": FIR, **EXPERIMENT})
    est = np.asarray(res["markov"])
    assert est.shape == (L, 2, 2) and res["L"] == L
    for j in range(1, L + 1):
        ref = markov(j)
        assert_allclose(est[j - 1], ref, atol=1e-12)
        assert_allclose(np.asarray(res["true_markov"])[j - 1], ref, atol=1e-12)
    assert_allclose(res["jacobian"], markov(1), atol=1e-12)
    assert res["relative_error"] < 1e-12
    u = np.asarray(res["trace"]["u"])
    k_start = 4  # settle_time / dt
    assert np.all(u[:k_start] == 0.0)
    assert set(np.unique(np.abs(u[k_start:-1]), axis=0).ravel().tolist()) <= {0.7, 1.3}


def test_under_noise_the_errors_follow_the_least_squares_covariance():
    """With white measurement noise σ_i the estimate is unbiased with covariance
    σ_i² (XᵀX)⁻¹ (X: the experiment's regressors, rebuilt here from the recorded inputs).
    The standardized errors of all q·p·L parameters give a χ² statistic that must lie
    within scipy's 0.1 %…99.9 % quantiles, and no single one beyond 4.5σ (for 32
    parameters that happens with probability < 2·10⁻⁴; the seed is fixed, so the test is
    deterministic)."""
    sigma = np.array([0.05, 0.02])
    res = jobs.run_probe({"plant": FIR, **EXPERIMENT, "noise_std": sigma.tolist(), "repeats": 3})
    x = regressors(res["trace"]["u"], np.zeros(2), 4, L)
    cov = np.linalg.inv(x.T @ x)
    est = np.asarray(res["markov"])
    z = []
    for j in range(1, L + 1):
        for a in range(2):
            var = cov[1 + (j - 1) * 2 + a, 1 + (j - 1) * 2 + a]
            for i in range(2):
                z.append((est[j - 1, i, a] - markov(j)[i, a]) / (sigma[i] * np.sqrt(var)))
    z = np.array(z)
    dof = z.size
    assert stats.chi2.ppf(0.001, dof) < np.sum(z**2) < stats.chi2.ppf(0.999, dof)
    assert np.abs(z).max() < 4.5


def test_a_longer_experiment_shrinks_the_error_as_the_covariance_says():
    """More repeats: the error's RMS follows σ √(trace (XᵀX)⁻¹ / n) within a factor 2."""
    sigma = 0.05
    for repeats in (1, 8):
        res = jobs.run_probe({"plant": FIR, **EXPERIMENT, "noise_std": [sigma, sigma],
                              "repeats": repeats})
        x = regressors(res["trace"]["u"], np.zeros(2), 4, L)
        cov = np.linalg.inv(x.T @ x)[1:, 1:]
        expected = sigma * np.sqrt(np.trace(cov) / cov.shape[0])
        err = np.asarray(res["markov"]) - np.stack([markov(j) for j in range(1, L + 1)])
        rms = np.sqrt(np.mean(err**2))
        assert expected / 2 < rms < 2 * expected


def test_the_experiment_is_reproducible_per_seed_and_differs_between_seeds():
    a = jobs.run_probe({"plant": FIR, **EXPERIMENT, "noise_std": [0.05, 0.05]})
    b = jobs.run_probe({"plant": FIR, **EXPERIMENT, "noise_std": [0.05, 0.05]})
    c = jobs.run_probe({"plant": FIR, **EXPERIMENT, "noise_std": [0.05, 0.05], "seed": 12})
    assert np.array_equal(a["markov"], b["markov"])
    assert not np.array_equal(a["trace"]["u"], c["trace"]["u"])


def test_wood_berry_markov_parameters_start_after_each_dead_time():
    from .test_transfer_function import WOOD_BERRY

    res = jobs.run_probe({"plant": WOOD_BERRY, "u0": [0.0, 0.0], "delta_u": [1.0, 1.0],
                          "settle_time": 0.0, "spacing": 200.0, "method": "impulse", "L": 60})
    est, ref = np.asarray(res["markov"]), np.asarray(res["true_markov"])
    delay = np.asarray(WOOD_BERRY["delay"], dtype=int)
    for i in range(2):
        for j in range(2):
            assert np.all(ref[:delay[i, j], i, j] == pytest.approx(0.0, abs=1e-12))
            assert abs(ref[delay[i, j], i, j]) > 1e-3
            # the fit sees the dead time too: its leading entries are near zero
            assert np.abs(est[:delay[i, j], i, j]).max() < 0.05 * np.abs(ref[:, i, j]).max()
    # the responses have decayed to a few per cent by 60 min: the fit is close, not exact
    assert res["relative_error"] < 0.05


@pytest.mark.parametrize(("fields", "loc", "words"), [
    ({"L": 201}, ("L",), "at most 200"),
    ({"L": 61}, ("L",), "window of 60 samples"),
    ({"method": "one-step"}, ("L",), "method to 'impulse'"),
    ({"horizon": 2}, ("horizon",), "impulse probe"),
    ({"L": 0}, ("L",), "at least 1"),
])
def test_bad_impulse_fields_are_refused_at_the_field(fields, loc, words):
    with pytest.raises(PidlabError) as info:
        jobs.run_probe({"plant": FIR, **EXPERIMENT, **fields})
    assert info.value.loc == loc
    assert words in info.value.msg
