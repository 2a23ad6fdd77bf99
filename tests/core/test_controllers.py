"""Controllers: the eq. 36 LQR from eq. 35's weights, matrix PID specs, saturation, bad specs."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.linalg import solve_continuous_are

from pidlab.core import controllers, jobs
from pidlab.core.controllers import Gains, lqr_gain, make_controller
from pidlab.core.errors import PidlabError
from pidlab.core.plants import catalog

from .reference import CAT_A, CAT_B, K_EQ36, LQR_POLES, Q_EQ35, R_EQ35


@pytest.fixture(scope="module")
def plant():
    return catalog.get_plant("catamaran")


def _riccati_gain(a, b, q, r):
    """K = R⁻¹BᵀP from scipy's continuous algebraic Riccati solver (not python-control)."""
    p = solve_continuous_are(a, b, q, r)
    return np.linalg.solve(r, b.T @ p)


def test_lqr_gain_from_eq35_is_eq36(plant):
    K = lqr_gain(plant, Q_EQ35, R_EQ35)
    # docs/paper.md §6: the corrected model gives eq. 36 to within 0.01 (printed to 2 decimals).
    assert_allclose(K, K_EQ36, atol=0.02, rtol=0)
    assert_allclose(K, _riccati_gain(CAT_A, CAT_B, Q_EQ35, R_EQ35), rtol=1e-8, atol=1e-10)


def test_lqr_from_q_and_r_through_run_simulation(plant):
    body = {"plant": "catamaran",
            "controller": {"type": "lqr", "Q": Q_EQ35.tolist(), "R": R_EQ35.tolist()}}
    result = jobs.run_simulation(body)
    K = np.asarray(result["controller"]["K"])
    assert_allclose(K, K_EQ36, atol=0.02, rtol=0)
    assert result["controller"]["type"] == "lqr"
    assert_allclose(result["controller"]["Q"], Q_EQ35, rtol=0, atol=0)


def test_lqr_closed_loop_poles_are_papers():
    poles = np.sort_complex(np.linalg.eigvals(CAT_A - CAT_B @ K_EQ36))
    assert_allclose(poles, np.sort_complex(LQR_POLES), atol=0.1, rtol=0)


def test_default_controller_is_the_eq36_lqr(plant):
    ctrl = make_controller(plant, None)
    assert ctrl.type == "lqr"
    assert_allclose(ctrl.K, K_EQ36, rtol=0, atol=0)
    ctrl = make_controller(plant, {"type": "lqr"})
    assert_allclose(ctrl.K, K_EQ36, rtol=0, atol=0)


def test_pid_missing_matrices_are_zero(plant):
    ctrl = make_controller(plant, {"type": "pid", "Kp": [[1.0, 2.0], [3.0, 4.0]]})
    assert_allclose(ctrl.gains.Kp, [[1, 2], [3, 4]], rtol=0, atol=0)
    assert_allclose(ctrl.gains.Ki, np.zeros((2, 2)), rtol=0, atol=0)
    assert_allclose(ctrl.gains.Kd, np.zeros((2, 2)), rtol=0, atol=0)
    assert_allclose(ctrl.K, np.zeros((2, 4)), rtol=0, atol=0)
    assert ctrl.to_dict() == {"type": "pid", "Kp": [[1.0, 2.0], [3.0, 4.0]],
                              "Ki": [[0.0, 0.0], [0.0, 0.0]], "Kd": [[0.0, 0.0], [0.0, 0.0]]}


def test_gains_copy_is_independent():
    g = Gains.zeros(2, 3)
    h = g.copy()
    h.Kp[0, 0] = 1.0
    assert g.Kp[0, 0] == 0.0
    assert g.Kp.shape == (2, 3)


def test_saturation_clips_the_command_not_the_disturbance():
    # A big proportional gain on a 10 cm error would ask for far more than 0.5 deg.
    body = {
        "plant": "catamaran",
        "scenario": {"control_start": 0.0, "x0": [0.1, 0.0, 1.0, 0.0]},
        "controller": {"type": "pid", "Kp": [[100.0, 0.0], [0.0, 100.0]],
                       "u_min": [-0.5, -0.5], "u_max": [0.5, 0.5]},
    }
    result = jobs.run_simulation(body)
    t = np.asarray(result["t"])
    w = 5.0 * np.sin(2 * np.pi * 0.8 * t[:, None] + np.array([0.0, 1.0]))
    command = np.asarray(result["u"]) - w
    assert np.all(command <= 0.5 + 1e-12)
    assert np.all(command >= -0.5 - 1e-12)
    assert np.isclose(np.abs(command).max(), 0.5)  # it did saturate
    assert result["controller"]["u_max"] == [0.5, 0.5]


@pytest.mark.parametrize(
    ("controller", "loc"),
    [
        ({"type": "mpc"}, ("controller",)),
        ({"type": "pid", "Kp": [[float("nan"), 0.0], [0.0, 0.0]]}, ("controller", "Kp", 0, 0)),
        ({"type": "pid", "Kd": [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]}, ("controller", "Kd", 0)),
        ({"type": "pid", "Ki": [[float("inf"), 0.0], [0.0, 0.0]]}, ("controller", "Ki", 0, 0)),
        ({"type": "lqr", "K": [[1.0, 2.0], [3.0, 4.0]]}, ("controller", "K", 0)),
        ({"type": "lqr", "Q": Q_EQ35.tolist(), "R": [[1.0, 0.0], [0.0, -1.0]]}, ("controller", "R")),
        ({"type": "lqr", "Q": Q_EQ35.tolist(), "R": [[0.0, 0.0], [0.0, 0.0]]}, ("controller", "R")),
        ({"type": "lqr", "Q": (-np.eye(4)).tolist(), "R": R_EQ35.tolist()}, ("controller", "Q")),
        ({"type": "lqr", "Q": np.eye(3).tolist(), "R": R_EQ35.tolist()}, ("controller", "Q")),
        ({"type": "pid", "u_min": [1.0, 1.0], "u_max": [0.0, 2.0]}, ("controller", "u_min", 0)),
        ({"type": "pid", "u_max": [1.0]}, ("controller", "u_max")),
    ],
)
def test_bad_controller_is_a_located_error(controller, loc):
    with pytest.raises(PidlabError) as info:
        jobs.run_simulation({"plant": "catamaran", "controller": controller})
    assert info.value.loc == loc
    assert isinstance(info.value, ValueError)
    assert info.value.msg


def test_lqr_without_a_stabilising_solution_is_a_located_error():
    # x2 is unstable (discrete eigenvalue 1.1) and no input reaches it.
    plant = {"type": "state-space", "A": [[0.5, 0.0], [0.0, 1.1]], "B": [[1.0], [0.0]],
             "C": [[1.0, 1.0]], "dt": 0.1, "domain": "discrete"}
    with pytest.raises(PidlabError) as info:
        jobs.run_simulation({"plant": plant,
                             "controller": {"type": "lqr", "Q": np.eye(2).tolist(), "R": [[1.0]]}})
    assert info.value.loc == ("controller", "Q")


@pytest.mark.parametrize("anti_windup", [True, False])
def test_anti_windup_holds_the_integral_while_saturated(anti_windup):
    # First-order lag y⁺ = 0.99 y + 0.01 u, a unit reference and an integral gain large
    # enough to hit the ±1.5 limit while y rises. Conditional integration leaves the limit
    # by the time y reaches the reference; a wound-up integral stays on it well past that,
    # and overshoots more.
    body = {
        "plant": {"type": "state-space", "A": [[0.99]], "B": [[0.01]], "C": [[1.0]], "dt": 1.0,
                  "domain": "discrete"},
        "scenario": {"duration": 600.0, "control_start": 0.0, "reference": [1.0]},
        "controller": {"type": "pid", "Ki": [[0.02]], "u_min": [-1.5], "u_max": [1.5],
                       "anti_windup": anti_windup},
    }
    result = jobs.run_simulation(body)
    y = np.asarray(result["y"])[:, 0]
    u = np.asarray(result["u"])[:, 0]
    saturated = np.nonzero(np.isclose(u, 1.5))[0]
    crossing = int(np.nonzero(y >= 1.0)[0][0])
    assert saturated.size > 10
    if anti_windup:
        assert saturated[-1] <= crossing
    else:
        assert saturated[-1] > crossing + 5


def test_anti_windup_reduces_overshoot():
    def overshoot(flag):
        body = {
            "plant": {"type": "state-space", "A": [[0.99]], "B": [[0.01]], "C": [[1.0]], "dt": 1.0,
                      "domain": "discrete"},
            "scenario": {"duration": 600.0, "control_start": 0.0, "reference": [1.0]},
            "controller": {"type": "pid", "Ki": [[0.02]], "u_min": [-1.5], "u_max": [1.5],
                           "anti_windup": flag},
        }
        return float(np.asarray(jobs.run_simulation(body)["y"]).max() - 1.0)

    assert overshoot(True) < overshoot(False)


@pytest.mark.parametrize("kind", sorted(controllers.TYPES))
def test_every_controller_type_round_trips_through_its_document(plant, kind):
    first = make_controller(plant, {"type": kind})
    again = make_controller(plant, first.to_dict())
    assert again.to_dict() == first.to_dict()
    assert again.type == kind
    assert_allclose(again.K, first.K, rtol=0, atol=0)


@pytest.mark.parametrize("scale", [9e307, 1.7e308])
@pytest.mark.parametrize("where", ["controller", "baseline"])
def test_lqr_weights_near_the_float_limit_are_a_located_refusal(scale, where):
    # The definiteness check used to overflow (Q + Qᵀ = inf) into a LinAlgError, a 500.
    q = (scale * np.eye(4)).tolist()
    body = {"plant": "catamaran", where: {"type": "lqr", "Q": q, "R": np.eye(2).tolist()}}
    call = jobs.run_simulation if where == "controller" else jobs.prepare_session
    if where == "baseline":
        body["jacobian"] = [[1.0, 0.0], [0.0, 1.0]]
    with pytest.raises(PidlabError) as info:
        call(body)
    assert info.value.loc == (where, "Q")
    assert "0x" not in info.value.msg and "<" not in info.value.msg
