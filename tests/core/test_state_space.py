"""Custom state-space plants: discretisation, one-step Jacobian, probe, and bad models."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pidlab.core import jobs
from pidlab.core.errors import PidlabError
from pidlab.core.plants.catalog import resolve

from .reference import zoh_expm

# A lightly damped two-mass system, two inputs, two outputs (positions).
A2 = np.array([[0.0, 1.0, 0.0, 0.0], [-2.0, -0.3, 1.0, 0.0],
               [0.0, 0.0, 0.0, 1.0], [1.0, 0.0, -1.5, -0.2]])
B2 = np.array([[0.0, 0.0], [1.0, 0.2], [0.0, 0.0], [0.1, 0.8]])
C2 = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]])


def _spec(**overrides):
    spec = {"type": "state-space", "A": A2.tolist(), "B": B2.tolist(), "C": C2.tolist(),
            "dt": 0.05, "domain": "continuous"}
    spec.update(overrides)
    return spec


@pytest.mark.parametrize("dt", [0.001, 0.05, 0.5])
def test_continuous_model_is_discretised_like_scipy_expm(dt):
    plant = resolve(_spec(dt=dt))
    phi, gamma = plant.discrete_model()
    phi_ref, gamma_ref = zoh_expm(A2, B2, dt)
    assert_allclose(phi, phi_ref, rtol=1e-11, atol=1e-13)
    assert_allclose(gamma, gamma_ref, rtol=1e-10, atol=1e-14)
    assert_allclose(plant.exact_jacobian(), C2 @ gamma_ref, rtol=1e-10, atol=1e-15)


def test_discrete_model_is_used_as_given():
    a = np.array([[0.9, 0.1], [0.0, 0.8]])
    b = np.array([[1.0, 0.0], [0.5, 2.0]])
    plant = resolve({"type": "state-space", "A": a.tolist(), "B": b.tolist(),
                     "C": [[1.0, 0.0], [0.0, 1.0]], "dt": 0.1, "domain": "discrete"})
    phi, gamma = plant.discrete_model()
    assert_allclose(phi, a, rtol=0, atol=0)
    assert_allclose(gamma, b, rtol=0, atol=0)
    assert_allclose(plant.exact_jacobian(), b, rtol=0, atol=0)
    # Probed from rest with pulses far apart, Ĵ is C·B exactly (up to rounding).
    result = jobs.run_probe({"plant": {"type": "state-space", "A": a.tolist(), "B": b.tolist(),
                                       "C": [[1.0, 0.0], [0.0, 1.0]], "dt": 0.1,
                                       "domain": "discrete"},
                             "u0": [0.0, 0.0], "delta_u": [1.0, -2.0], "settle_time": 0.5,
                             "spacing": 40.0})
    assert_allclose(result["jacobian"], b, rtol=1e-12, atol=1e-14)


def test_steady_state_solves_the_discrete_equilibrium():
    plant = resolve(_spec())
    u = np.array([1.0, -0.5])
    x = plant.steady_state(u)
    assert_allclose(A2 @ x + B2 @ u, 0.0, atol=1e-10)  # continuous equilibrium too


def test_names_and_summary():
    plant = resolve(_spec(input_names=["left", "right"], output_names=["x1", "x2"]))
    summary = plant.summary()
    assert [s["name"] for s in summary["inputs"]] == ["left", "right"]
    assert summary["n_states"] == 4 and summary["dt"] == 0.05 and summary["linear"] is True


@pytest.mark.parametrize(
    ("overrides", "loc"),
    [
        ({"A": [[0.0, 1.0, 0.0], [1.0, 0.0, 0.0]]}, ("plant", "A")),  # not square
        ({"A": [[0.0, float("nan")], [0.0, 0.0]]}, ("plant", "A", 0, 1)),
        ({"A": "not a matrix"}, ("plant", "A")),
        ({"B": [[1.0], [0.0]]}, ("plant", "B")),  # 2 rows for 4 states
        ({"C": [[1.0, 0.0]]}, ("plant", "C", 0)),
        ({"D": [[0.0, 0.0], [0.0, 0.1]]}, ("plant", "D", 1, 1)),
        ({"D": [[0.0]]}, ("plant", "D")),
        ({"dt": 0.0}, ("plant", "dt")),
        ({"dt": -0.1}, ("plant", "dt")),
        ({"dt": float("nan")}, ("plant", "dt")),
        ({"dt": None}, ("plant", "dt")),
        ({"domain": "laplace"}, ("plant", "domain")),
        ({"input_names": ["only one"]}, ("plant", "input_names")),
        # C reads a state that no input reaches, however long the sample
        ({"A": [[0.0, 0.0], [0.0, -1.0]], "B": [[0.0], [1.0]], "C": [[1.0, 0.0]]}, ("plant", "C")),
        # discrete with C·B = 0: the input needs two samples to reach the output
        ({"A": [[0.0, 1.0], [0.0, 0.5]], "B": [[0.0], [1.0]], "C": [[1.0, 0.0]],
          "domain": "discrete"}, ("plant", "C")),
    ],
)
def test_bad_model_is_a_located_error(overrides, loc):
    with pytest.raises(PidlabError) as info:
        jobs.run_simulation({"plant": _spec(**overrides)})
    assert info.value.loc == loc
    assert info.value.msg


def test_continuous_cb_zero_is_fine_when_the_discrete_c_gamma_is_not():
    # The catamaran has CB = 0 too: ZOH gives CΓ ≈ CAB dt²/2 ≠ 0, which is all the law needs.
    plant = resolve(_spec(A=[[0.0, 1.0], [0.0, -1.0]], B=[[0.0], [1.0]], C=[[1.0, 0.0]], dt=0.1))
    _, gamma = zoh_expm(np.array([[0.0, 1.0], [0.0, -1.0]]), np.array([[0.0], [1.0]]), 0.1)
    assert_allclose(plant.exact_jacobian(), [[gamma[0, 0]]], rtol=1e-10)
    # hand calculation: ∫₀^dt (1 − e^{−s}) ds = dt − 1 + e^{−dt}
    assert_allclose(gamma[0, 0], 0.1 - 1 + np.exp(-0.1), rtol=1e-10)
