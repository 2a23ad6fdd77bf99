"""The catamaran plant against docs/paper.md §5–7: model, steady state, discretisation, eq. 40 poles."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pidlab.core.plants import catalog
from pidlab.core.plants.catamaran import JACOBIAN_EQ33, KD_EQ40, KP_EQ40, LQR_K_EQ36

from .reference import (
    CAT_A,
    CAT_B,
    CAT_C,
    CAT_DT,
    CBD_TIMES_100,
    J_EQ33,
    K_EQ36,
    PD_POLES_EQ40,
    STEADY_Y_10_10,
    continuous_pd_matrix,
    discrete_pd_matrix,
    zoh_expm,
)
from .reference import KD_EQ40 as PAPER_KD
from .reference import KP_EQ40 as PAPER_KP


@pytest.fixture(scope="module")
def plant():
    return catalog.get_plant("catamaran")


def test_model_is_the_corrected_eq34(plant):
    lin = plant.linearization()
    assert_allclose(lin.A, CAT_A, rtol=0, atol=0)
    assert_allclose(lin.B, CAT_B, rtol=0, atol=0)
    assert_allclose(lin.C, CAT_C, rtol=0, atol=0)
    assert_allclose(lin.D, np.zeros((2, 2)), rtol=0, atol=0)
    assert plant.dt == CAT_DT
    assert (plant.n_inputs, plant.n_outputs, plant.n_states) == (2, 2, 4)


def test_paper_constants_in_the_plant_module_match_the_paper():
    assert_allclose(LQR_K_EQ36, K_EQ36, rtol=0, atol=0)
    assert_allclose(JACOBIAN_EQ33, J_EQ33, rtol=0, atol=0)
    assert_allclose(KP_EQ40, PAPER_KP, rtol=0, atol=0)
    assert_allclose(KD_EQ40, PAPER_KD, rtol=0, atol=0)


def test_steady_state_for_u_10_10_is_papers(plant):
    x = plant.steady_state(np.array([10.0, 10.0]))
    # docs/paper.md §6 prints 4 decimals: half a unit of the last digit.
    assert_allclose(CAT_C @ x, STEADY_Y_10_10, atol=5e-5, rtol=0)
    # And it is an equilibrium of ẋ = Ax + Bu (a check that needs no printed number).
    assert_allclose(CAT_A @ x + CAT_B @ [10.0, 10.0], 0.0, atol=1e-12)
    assert_allclose(x[[1, 3]], 0.0, atol=1e-12)


def test_zoh_equals_scipy_expm(plant):
    phi_ref, gamma_ref = zoh_expm(CAT_A, CAT_B, CAT_DT)
    phi, gamma = plant.discrete_model()
    assert_allclose(phi, phi_ref, rtol=1e-12, atol=1e-14)
    assert_allclose(gamma, gamma_ref, rtol=1e-10, atol=1e-16)
    kernel = plant.kernel_model()
    assert_allclose(kernel.dynamics.Phi, phi_ref, rtol=1e-12, atol=1e-14)
    assert_allclose(kernel.H, CAT_C, rtol=0, atol=0)


def test_exact_jacobian_is_c_gamma_and_matches_section6(plant):
    _, gamma_ref = zoh_expm(CAT_A, CAT_B, CAT_DT)
    J = plant.exact_jacobian()
    assert_allclose(J, CAT_C @ gamma_ref, rtol=1e-10, atol=0)
    # §6 prints 100·C·B_d to 4 decimals.
    assert_allclose(100 * J, CBD_TIMES_100, atol=5e-5, rtol=0)


def test_input_reaches_output_only_after_one_sample():
    # The learning law relies on CB = 0 for this plant (J = CΓ is O(dt²)); also what makes
    # the continuous PD closed loop below A − B(Kp C + Kd C A).
    assert_allclose(CAT_C @ CAT_B, 0.0, atol=0)


def test_eq40_gains_close_a_stable_continuous_loop():
    a_cl = continuous_pd_matrix(CAT_A, CAT_B, CAT_C, PAPER_KP, PAPER_KD)
    poles = np.sort_complex(np.linalg.eigvals(a_cl))
    # docs/paper.md §7 prints them to 3 significant figures.
    assert_allclose(poles, np.sort_complex(PD_POLES_EQ40), atol=0.5, rtol=0)
    assert np.all(poles.real < 0)


def test_eq40_gains_close_a_stable_discrete_loop(plant):
    phi, gamma = zoh_expm(CAT_A, CAT_B, CAT_DT)
    a_aug = discrete_pd_matrix(phi, gamma, CAT_C, PAPER_KP, PAPER_KD, CAT_DT)
    radius = np.abs(np.linalg.eigvals(a_aug))
    assert radius.max() < 1.0


def test_defaults_are_the_papers(plant):
    d = plant.defaults()
    assert d["probe"] == {"u0": [10.0, 10.0], "delta_u": [20.0, 30.0], "settle_time": 4.0, "spacing": 3.0}
    assert d["session"]["weights"] == {"W_P": [100.0, 5000.0], "W_I": [0.0, 0.0], "W_D": [100.0, 1.0]}
    assert d["session"]["eta"] == 1.0
    assert d["session"]["max_episodes"] == 52
    scen = d["scenario"]
    assert (scen["duration"], scen["control_start"]) == (15.0, 5.0)
    assert scen["disturbance"] == {"type": "wave", "amplitude": [5.0, 5.0], "frequency": 0.8,
                                   "phase": [0.0, 1.0]}
    assert d["scenario_name"] == "paper-wave"
    assert_allclose(d["lqr"]["K"], K_EQ36, rtol=0, atol=0)
