"""The quadruple tank against scipy's solve_ivp on docs/paper.md §8's equations, its zeros and levels."""

from __future__ import annotations

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp

from pidlab.core import jobs
from pidlab.core.errors import PidlabError
from pidlab.core.plants import catalog

from .reference import (
    TANK_HEIGHT,
    TANK_POINTS,
    numerical_jacobian,
    tank_rhs,
    tank_steady_state,
    zoh_expm,
)

POINTS = ["P-", "P+"]


def _plant(op):
    return catalog.get_plant("quadruple-tank", {"operating_point": op})


def _body(op, **scenario):
    return {"plant": {"id": "quadruple-tank", "params": {"operating_point": op}},
            "scenario": scenario, "controller": {"type": "none"}}


@pytest.mark.parametrize("op", POINTS)
def test_steady_state_is_where_the_equations_rest(op):
    v, k, gamma, _ = TANK_POINTS[op]
    h = _plant(op).steady_state(np.array(v))
    assert_allclose(h, tank_steady_state(v, k, gamma), rtol=1e-12)
    assert_allclose(tank_rhs(h, np.array(v), k, gamma), 0.0, atol=1e-12)


@pytest.mark.parametrize("op", POINTS)
def test_equations_settle_near_the_published_levels(op):
    # Johansson's levels are measurements; docs/paper.md §8 says the equations settle a few
    # percent away. The outputs h1, h2 are within 1.3 % (5 % asserted); the small upper
    # tanks are further off in relative terms (P−: h3 = 1.63 cm vs 1.8 cm published, 9 %).
    v, _, _, published = TANK_POINTS[op]
    h = _plant(op).steady_state(np.array(v))
    assert_allclose(h[:2], published[:2], rtol=0.05)
    assert_allclose(h[2:], published[2:], rtol=0.10)


@pytest.mark.parametrize("op", POINTS)
def test_step_in_pump_voltage_matches_solve_ivp(op):
    v_op, k, gamma, _ = TANK_POINTS[op]
    h0 = tank_steady_state(v_op, k, gamma)
    step = np.array([0.6, -0.4])
    result = jobs.run_simulation(_body(op, duration=300.0, control_start=299.0, x0=h0.tolist(),
                                       u0=list(v_op),
                                       disturbance={"type": "step", "time": 10.0,
                                                    "amplitude": step.tolist()}))
    t, y, u = (np.asarray(result[key]) for key in ("t", "y", "u"))
    assert t.shape == (301,)
    # The input is held over each sample, as the pump voltage would be by a D/A converter.
    h = h0.copy()
    expected = [h[:2]]
    for k_ in range(t.shape[0] - 1):
        v = np.asarray(v_op) + (step if t[k_] >= 10.0 else 0.0)
        assert_allclose(u[k_], v, rtol=0, atol=1e-12)
        sol = solve_ivp(lambda _t, x, v=v: tank_rhs(x, v, k, gamma), (0.0, 1.0), h,
                        method="DOP853", rtol=1e-11, atol=1e-11)
        h = sol.y[:, -1]
        expected.append(h[:2])
    # RK4 with 10 substeps per 1 s sample against an adaptive 8th-order reference.
    assert_allclose(y, np.array(expected), rtol=0, atol=1e-7)
    assert np.abs(y[-1] - y[0]).max() > 0.5  # the step did move the levels


@pytest.mark.parametrize("op", POINTS)
def test_long_run_converges_to_the_new_steady_state(op):
    v_op, k, gamma, _ = TANK_POINTS[op]
    h0 = tank_steady_state(v_op, k, gamma)
    v_new = np.asarray(v_op) + np.array([0.3, 0.2])
    result = jobs.run_simulation(_body(op, duration=4000.0, control_start=3999.0, x0=h0.tolist(),
                                       u0=v_new.tolist(), disturbance={"type": "none"}))
    y = np.asarray(result["y"])
    # Slowest time constant ≈ 70 s: after 4000 s the transient is e^-57 of its size.
    assert_allclose(y[-1], tank_steady_state(v_new, k, gamma)[:2], rtol=1e-9)


@pytest.mark.parametrize(("op", "volts", "level"),
                         [("P-", 100.0, TANK_HEIGHT), ("P+", 100.0, TANK_HEIGHT),
                          ("P-", -100.0, 0.0), ("P+", -100.0, 0.0)])
def test_levels_are_clamped_to_the_tank(op, volts, level):
    v_op, k, gamma, _ = TANK_POINTS[op]
    h0 = tank_steady_state(v_op, k, gamma)
    result = jobs.run_simulation(_body(op, duration=600.0, control_start=599.0, x0=h0.tolist(),
                                       u0=[volts, volts], disturbance={"type": "none"}))
    y = np.asarray(result["y"])
    assert result["status"] == "ok"
    assert np.all(y >= 0.0) and np.all(y <= TANK_HEIGHT)
    assert_allclose(y[-1], [level, level], rtol=0, atol=1e-12)


@pytest.mark.parametrize("op", POINTS)
def test_linearization_is_the_derivative_of_the_equations(op):
    v_op, k, gamma, _ = TANK_POINTS[op]
    h0 = tank_steady_state(v_op, k, gamma)
    v = np.asarray(v_op)
    lin = _plant(op).linearization()
    a_num = numerical_jacobian(lambda h: tank_rhs(h, v, k, gamma), h0)
    b_num = numerical_jacobian(lambda vv: tank_rhs(h0, vv, k, gamma), v)
    assert_allclose(lin.A, a_num, rtol=1e-6, atol=1e-9)
    assert_allclose(lin.B, b_num, rtol=1e-6, atol=1e-9)
    assert_allclose(lin.C, np.eye(2, 4), rtol=0, atol=0)


@pytest.mark.parametrize(("op", "rhp_zeros"), [("P-", 0), ("P+", 1)])
def test_transmission_zeros_change_half_plane(op, rhp_zeros):
    lin = _plant(op).linearization()
    zeros = control.ss(lin.A, lin.B, lin.C, lin.D).zeros()
    assert zeros.shape == (2,)
    assert_allclose(zeros.imag, 0.0, atol=1e-12)
    assert int(np.sum(zeros.real > 0)) == rhp_zeros
    assert int(np.sum(zeros.real < 0)) == 2 - rhp_zeros


@pytest.mark.parametrize("op", POINTS)
def test_default_probe_approximates_the_linearised_c_gamma(op):
    plant = _plant(op)
    lin = plant.linearization()
    _, gamma_d = zoh_expm(lin.A, lin.B, plant.dt)
    result = jobs.run_probe({"plant": {"id": "quadruple-tank", "params": {"operating_point": op}}})
    assert_allclose(result["true_jacobian"], lin.C @ gamma_d, rtol=1e-9)
    # A 0.5 V pulse on a nonlinear plant: the one-step estimate is within 1 % (measured
    # 0.08 % for P−, 0.19 % for P+), the error being the curvature of √h.
    assert result["relative_error"] < 0.01
    assert_allclose(result["jacobian"], lin.C @ gamma_d, rtol=0.05, atol=1e-4)


@pytest.mark.parametrize(
    ("params", "loc"),
    [({"operating_point": "P0"}, ("plant", "params", "operating_point")),
     ({"operating_point": 3}, ("plant", "params", "operating_point")),
     ({"valves": [0.5, 0.5]}, ("plant", "params", "valves"))],
)
def test_bad_operating_point_is_a_located_error(params, loc):
    with pytest.raises(PidlabError) as info:
        jobs.run_simulation({"plant": {"id": "quadruple-tank", "params": params}})
    assert info.value.loc == loc


@pytest.mark.parametrize("alias", ["P−", "minimum-phase", "p-"])
def test_operating_point_aliases(alias):
    assert _plant(alias).params == {"operating_point": "P-"}


@pytest.mark.parametrize("op", POINTS)
def test_pumps_are_clipped_to_their_range_and_the_integral_does_not_wind_up(op):
    # Empty tanks and a 15 cm reference under pure integral action: the pump saturates at
    # 10 V while the tank fills. With conditional integration the integral holds while the
    # input is clipped, so the pump comes off 10 V by the time h1 crosses the reference; a
    # wound-up integral (it grows by Ki·e·dt every second of the fill) would keep it
    # pinned at 10 V well past the crossing.
    body = _body(op, duration=600.0, control_start=0.0, x0=[0.0, 0.0, 0.0, 0.0],
                 u0=[0.0, 0.0], disturbance={"type": "none"})
    body["scenario"]["reference"] = [15.0, 0.0]
    body["controller"] = {"type": "pid", "Ki": [[0.05, 0.0], [0.0, 0.0]]}
    result = jobs.run_simulation(body)
    u = np.asarray(result["u"])
    h1 = np.asarray(result["y"])[:, 0]
    assert np.all(u >= 0.0) and np.all(u <= 10.0)
    saturated = np.nonzero(np.isclose(u[:, 0], 10.0))[0]
    assert saturated.size > 10  # the pump did saturate during the fill
    crossing = int(np.nonzero(h1 >= 15.0)[0][0])
    assert saturated[-1] <= crossing  # off the limit by the crossing: no windup
    assert _plant(op).summary()["input_limits"] == {"min": [0.0, 0.0], "max": [10.0, 10.0]}
