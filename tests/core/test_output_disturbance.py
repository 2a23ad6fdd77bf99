"""The output-disturbance path against independent references.

* a step through a first-order lag with a fractional dead time: the closed form
  K a (1 − exp(−(t − t₀ − τ)/T)) at the sample times;
* a held sinusoid (and a biproper element) with fractional delays: scipy.signal.lsim of the
  continuous model on a grid twenty times finer, where the held, delayed signal is itself
  piecewise constant, so the ZOH simulation there is exact;
* the whole Wood–Berry scenario open loop through the compiled engine: the plant's step
  response built with python-control (tf → ss → c2d plus explicit shift states, in
  tests/core/test_transfer_function.py) plus the feed path's closed form.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from pidlab.core import jobs
from pidlab.core.errors import PidlabError
from pidlab.core.plants.catalog import get_plant, resolve
from pidlab.core.scenario import make_scenario

from .test_transfer_function import WOOD_BERRY, reference_step

FEED = {"num": [[[3.8]], [[4.9]]], "den": [[[14.9, 1.0]], [[13.2, 1.0]]],
        "delay": [[8.1], [3.4]]}


def _lag_step(t, gain, tc, start):
    return np.where(t >= start - 1e-12, gain * (1 - np.exp(-(t - start) / tc)), 0.0)


def _path(plant, spec, duration):
    sc = make_scenario(plant, {"duration": duration, "output_disturbance": spec})
    _, _, noise = sc.signals()
    return sc.times(), noise


def test_step_through_fractional_delays_is_the_closed_form():
    plant = resolve(WOOD_BERRY)
    t, yd = _path(plant, {**FEED, "signal": {"type": "step", "time": 10.0, "amplitude": [0.3]}},
                  120.0)
    np.testing.assert_allclose(yd[:, 0], _lag_step(t, 3.8 * 0.3, 14.9, 10.0 + 8.1), atol=1e-12)
    np.testing.assert_allclose(yd[:, 1], _lag_step(t, 4.9 * 0.3, 13.2, 10.0 + 3.4), atol=1e-12)
    # not rounded: at t = 18 min the 8.1-min path has not moved, at 19 it has moved 0.9 min
    assert yd[18, 0] == 0.0 and yd[19, 0] == pytest.approx(1.14 * (1 - np.exp(-0.9 / 14.9)))


def _fine_lsim(num, den, tau, dt, w_held, n_samples, sub=20):
    """y(t_k) of num/den·e^{−τs} driven by the held samples w_held, simulated at dt/sub (20)."""
    h = dt / sub
    t_fine = np.arange(n_samples * sub) * h
    shift = int(round(tau / h))
    assert abs(shift * h - tau) < 1e-12  # the delay is whole on the fine grid
    u_fine = np.repeat(w_held, sub)
    delayed = np.concatenate([np.zeros(shift), u_fine[:u_fine.shape[0] - shift]])
    _, y, _ = signal.lsim((num, den), delayed, t_fine, interp=False)
    return y[::sub]


@pytest.mark.parametrize("num,den,tau", [
    ([2.0, 1.0], [1.0, 3.0, 2.0], 0.35),  # second order with a zero
    ([0.5, 0.3], [1.0, 1.0], 0.27),  # biproper: a direct term behind the delay
    ([1.0], [4.0, 1.0], 0.0),  # no delay
    ([-2.0], [4.0, 1.0], 0.6),  # a whole number of samples
])
def test_held_wave_against_a_fine_zoh_simulation(num, den, tau):
    plant = resolve({"type": "state-space", "A": [[-1.0]], "B": [[1.0]], "C": [[1.0]],
                     "dt": 0.2})
    spec = {"num": [[num]], "den": [[den]], "delay": [[tau]],
            "signal": {"type": "wave", "amplitude": [1.5], "frequency": 0.3, "phase": [0.4]}}
    t, yd = _path(plant, spec, 20.0)
    w = 1.5 * np.sin(2 * np.pi * 0.3 * t + 0.4)
    ref = _fine_lsim(num, den, tau, 0.2, w, t.shape[0])
    np.testing.assert_allclose(yd[:, 0], ref, rtol=1e-9, atol=1e-9)


def test_wood_berry_scenario_open_loop_in_the_engine():
    # Reflux step of 1 lb/min at t = 0 (an input disturbance) and the default feed step.
    res = jobs.run_simulation({
        "plant": "wood-berry", "controller": {"type": "none"},
        "scenario": {"duration": 150.0, "reference": [0.0, 0.0],
                     "disturbance": {"type": "step", "time": 0.0, "amplitude": [1.0, 0.0]}}})
    t = np.arange(151.0)
    ref = reference_step(WOOD_BERRY, 0, 151)
    ref[:, 0] += _lag_step(t, 3.8 * 0.3, 14.9, 100.0 + 8.1)
    ref[:, 1] += _lag_step(t, 4.9 * 0.3, 13.2, 100.0 + 3.4)
    np.testing.assert_allclose(np.asarray(res["y"]), ref, rtol=1e-9, atol=1e-9)
    assert res["scenario"]["output_disturbance"]["delay"] == [[8.1], [3.4]]


def test_a_signal_alone_reuses_the_plants_model_and_none_turns_it_off():
    plant = get_plant("wood-berry")
    t, yd = _path(plant, {"signal": {"type": "step", "time": 0.0, "amplitude": [1.0]}}, 60.0)
    np.testing.assert_allclose(yd[:, 1], _lag_step(t, 4.9, 13.2, 3.4), atol=1e-12)
    _, off = _path(plant, {"signal": {"type": "none"}}, 60.0)
    assert not off.any()
    # step fields the request leaves out come from the plant's default feed step
    sc = make_scenario(plant, {"output_disturbance": {"signal": {"type": "step", "time": 5.0}}})
    assert sc.to_dict()["output_disturbance"]["signal"] == {
        "type": "step", "time": 5.0, "amplitude": [0.3]}


def _error(plant, spec):
    with pytest.raises(PidlabError) as info:
        make_scenario(plant, {"output_disturbance": spec})
    return info.value


def test_bad_output_disturbances_name_the_field():
    plain = resolve({"type": "state-space", "A": [[-1.0]], "B": [[1.0]], "C": [[1.0]], "dt": 1.0})
    err = _error(plain, {"signal": {"type": "step", "amplitude": [1.0]}})
    assert err.loc == ("output_disturbance", "num") and "no default" in err.msg
    wb = get_plant("wood-berry")
    err = _error(wb, {**FEED, "num": [[[1.0, 2.0, 3.0]], [[4.9]]]})
    assert err.loc == ("output_disturbance", "num", 0, 0) and "improper" in err.msg
    err = _error(wb, {**FEED, "num": [[[3.8]]]})
    assert err.loc == ("output_disturbance", "num") and "2 rows" in err.msg
    err = _error(wb, {**FEED, "delay": [[8.1, 1.0], [3.4]]})
    assert err.loc == ("output_disturbance", "delay", 0)
    err = _error(wb, {"signal": {"type": "step", "amplitude": [1.0, 2.0]}})
    assert err.loc == ("output_disturbance", "signal", "amplitude")
    err = _error(wb, {**FEED, "delay": [[-1.0], [3.4]]})
    assert err.loc[:3] == ("output_disturbance", "delay", 0) and "0" in err.msg
    err = _error(wb, {**FEED, "delay": [[1e6], [3.4]]})
    assert err.loc == ("output_disturbance", "delay", 0, 0)


def test_a_path_too_costly_for_the_episode_is_refused():
    plant = resolve({"type": "state-space", "A": (-np.eye(10)).tolist(), "B": np.eye(10).tolist(),
                     "C": np.eye(10).tolist(), "dt": 0.01})
    den = np.poly(-np.ones(20)).tolist()
    spec = {"num": [[[1.0]] * 10] * 10, "den": [[den] * 10] * 10,
            "signal": {"type": "step", "amplitude": [1.0] * 10}}
    with pytest.raises(PidlabError) as info:
        make_scenario(plant, {"duration": 999.0, "output_disturbance": spec})
    assert info.value.loc == ("output_disturbance", "den") and "too costly" in info.value.msg
