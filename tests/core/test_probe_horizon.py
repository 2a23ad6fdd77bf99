"""Horizon Jacobians: the probe read h samples after each pulse recovers the h-th Markov
parameter H Φ^{h−1} Γ of a linear plant exactly (Φ, Γ by the test's own matrix exponential)."""

from __future__ import annotations

import control
import numpy as np
import pytest
from numpy.testing import assert_allclose

from pidlab.core import jobs
from pidlab.core.errors import PidlabError

from .reference import zoh_expm
from .test_transfer_function import WOOD_BERRY, element_with_shift_states

A = np.array([[0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [-1.0, -3.0, -3.0]])
B = np.array([[0.0, 1.0], [0.0, 0.0], [1.0, 0.5]])
C = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]])
DT = 0.1
SS = {"type": "state-space", "A": A.tolist(), "B": B.tolist(), "C": C.tolist(), "dt": DT}
FROM_REST = {"u0": [0.0, 0.0], "delta_u": [0.7, -1.3], "settle_time": 0.0, "spacing": 60.0}
# (60 s: the first pulse's response has decayed to e^-60 before the second, so both start from rest)


def markov(h):
    phi, gamma = zoh_expm(A, B, DT)
    return C @ np.linalg.matrix_power(phi, h - 1) @ gamma


@pytest.mark.parametrize("h", [1, 2, 5, 30])
def test_probe_from_rest_recovers_the_hth_markov_parameter(h):
    res = jobs.run_probe({"plant": SS, **FROM_REST, "horizon": h})
    ref = markov(h)
    assert_allclose(res["jacobian"], ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
    assert_allclose(res["true_jacobian"], ref, rtol=1e-9, atol=1e-12 * np.abs(ref).max())
    assert np.all(np.asarray(res["horizon"]) == h)


def test_horizon_one_is_the_one_step_probe_bit_for_bit():
    for plant in ("catamaran", SS):
        a = jobs.run_probe({"plant": plant})
        b = jobs.run_probe({"plant": plant, "horizon": 1})
        assert np.array_equal(a["jacobian"], b["jacobian"])
        assert np.array_equal(a["y_after"], b["y_after"])


def test_auto_horizon_is_dead_time_plus_one_on_wood_berry():
    res = jobs.run_probe({"plant": WOOD_BERRY, "u0": [0.0, 0.0], "delta_u": [1.0, 1.0],
                          "settle_time": 0.0, "spacing": 500.0, "horizon": "auto"})
    delays = np.asarray(WOOD_BERRY["delay"], dtype=int)
    assert np.array_equal(np.asarray(res["horizon"]), delays + 1)
    # Ĵ[i, j] is the pair's first non-zero impulse-response sample, from the reference
    # realisation (tf → ss → c2d, explicit shift states).
    for i in range(2):
        for j in range(2):
            sys = element_with_shift_states(WOOD_BERRY["num"][i][j], WOOD_BERRY["den"][i][j],
                                            int(delays[i, j]), 1.0)
            t = np.arange(40.0)
            imp = control.forced_response(sys, T=t, U=(t == 0).astype(float)).outputs.reshape(-1)
            assert res["jacobian"][i][j] == pytest.approx(imp[delays[i, j] + 1], rel=1e-9)


def test_auto_horizon_under_noise_stays_above_the_floor():
    res = jobs.run_probe({"plant": WOOD_BERRY, "u0": [0.0, 0.0], "delta_u": [1.0, 1.0],
                          "settle_time": 0.0, "spacing": 500.0, "horizon": "auto",
                          "noise_std": [0.01, 0.01], "seed": 3})
    assert np.array_equal(np.asarray(res["horizon"]), np.asarray(WOOD_BERRY["delay"], int) + 1)


def test_horizon_beyond_the_window_is_refused():
    with pytest.raises(PidlabError) as info:
        jobs.run_probe({"plant": SS, **FROM_REST, "horizon": 601})
    assert info.value.loc == ("horizon",)
    assert "window of 600 samples" in info.value.msg


def test_auto_horizon_allows_for_the_previous_pulses_tail():
    # 60 min apart the response to input 0's pulse is still decaying (τ up to 21 min) when
    # input 1 is pulsed: without noise, a tail change far above rounding precedes the
    # response by its dead time; the horizon is still the dead time + 1.
    res = jobs.run_probe({"plant": WOOD_BERRY, "u0": [0.0, 0.0], "delta_u": [1.0, 1.0],
                          "settle_time": 0.0, "spacing": 60.0, "horizon": "auto"})
    assert np.array_equal(np.asarray(res["horizon"]), np.asarray(WOOD_BERRY["delay"], int) + 1)


def test_one_step_probe_of_a_dead_time_plant_says_so():
    with pytest.raises(PidlabError) as info:
        jobs.run_probe({"plant": WOOD_BERRY, "u0": [0.0, 0.0], "delta_u": [1.0, 1.0],
                        "settle_time": 0.0, "spacing": 100.0})
    assert info.value.loc == ("horizon",)
    # Input 0's first response is y_D's, dead time 1 min: sample 2.
    assert info.value.msg.startswith("input 0 reaches no output within one sample: it has a "
                                     "dead time (its first response is 2 samples")
    assert 'horizon "auto"' in info.value.msg
