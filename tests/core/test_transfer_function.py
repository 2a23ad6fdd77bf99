"""The transfer-function-matrix plant with dead times against python-control built independently.

The reference realises each element on its own: ``control.tf`` → ``ss`` → ``c2d`` (ZOH),
then its delay as d explicit shift states in front of it (built here by hand, one register
per element, not shared), and sums the elements' outputs. The plant's discrete step
responses, and the engine's open-loop run, must equal that reference's.
"""

from __future__ import annotations

import control
import numpy as np
import pytest

from pidlab.contract.limits import MAX_STATES
from pidlab.core import jobs
from pidlab.core.errors import PidlabError
from pidlab.core.plants.catalog import resolve
from pidlab.core.plants.transfer_function import nearest_dt

WOOD_BERRY = {
    "type": "transfer-function",
    "num": [[[12.8], [-18.9]], [[6.6], [-19.4]]],
    "den": [[[16.7, 1], [21.0, 1]], [[10.9, 1], [14.4, 1]]],
    "delay": [[1.0, 3.0], [7.0, 3.0]],
    "time_unit": "min",
    "dt": 1.0,
}
#: Second order, a biproper element behind a delay, a zero delay on a strictly proper one.
MIXED = {
    "type": "transfer-function",
    "num": [[[1.0, 2.0], [0.5, 0.3]], [[-2.0], [3.0, 0.0, 1.0]]],
    "den": [[[1.0, 3.0, 2.0], [1.0, 1.0]], [[4.0, 1.0], [1.0, 2.0, 2.0]]],
    "delay": [[0.0, 0.4], [0.6, 0.2]],
    "dt": 0.2,
}


def element_with_shift_states(num, den, delay_samples, dt):
    """ZOH element z^{-d}·G(z) as one SISO discrete ss with d explicit shift states."""
    g = control.c2d(control.ss(control.tf(num, den)), dt, method="zoh")
    a, b, c, d0 = (np.atleast_2d(np.asarray(m, dtype=float)) for m in (g.A, g.B, g.C, g.D))
    o, d = a.shape[0], delay_samples
    if d == 0:
        return control.ss(a, b, c, d0, dt)
    # states: [shift_1 .. shift_d, element]; shift_1⁺ = u, shift_m⁺ = shift_{m-1}
    big_a = np.zeros((d + o, d + o))
    big_b = np.zeros((d + o, 1))
    big_c = np.zeros((1, d + o))
    big_b[0, 0] = 1.0
    for m in range(1, d):
        big_a[m, m - 1] = 1.0
    big_a[d:, d:] = a
    big_a[d:, d - 1] = b[:, 0]
    big_c[0, d:] = c[0]
    big_c[0, d - 1] = d0[0, 0]
    return control.ss(big_a, big_b, big_c, np.zeros((1, 1)), dt)


def reference_step(spec, j, n_samples):
    """Outputs (N, q) of the independent realisation for a unit step on input j at k = 0."""
    dt = spec["dt"]
    q = len(spec["num"])
    y = np.zeros((n_samples, q))
    u = np.ones(n_samples)
    t = np.arange(n_samples) * dt
    for i in range(q):
        d = int(round(spec["delay"][i][j] / dt))
        sys = element_with_shift_states(spec["num"][i][j], spec["den"][i][j], d, dt)
        y[:, i] += control.forced_response(sys, T=t, U=u).outputs.reshape(-1)
    return y


def plant_step(plant, j, n_samples):
    phi, gamma = plant.discrete_model()
    h = plant.kernel_model().H
    x = np.zeros(phi.shape[0])
    u = np.zeros(plant.n_inputs)
    u[j] = 1.0
    y = np.zeros((n_samples, plant.n_outputs))
    for k in range(n_samples):
        y[k] = h @ x
        x = phi @ x + gamma @ u
    return y


@pytest.mark.parametrize("spec", [WOOD_BERRY, MIXED], ids=["wood-berry", "mixed"])
def test_step_responses_equal_tf_ss_c2d_with_explicit_shift_states(spec):
    plant = resolve(spec)
    for j in range(plant.n_inputs):
        ref = reference_step(spec, j, 120)
        got = plant_step(plant, j, 120)
        np.testing.assert_allclose(got, ref, rtol=1e-9, atol=1e-9 * np.abs(ref).max())


def test_engine_open_loop_step_matches_the_reference():
    # The same step through the compiled engine (an input step disturbance, no controller).
    res = jobs.run_simulation({
        "plant": WOOD_BERRY, "controller": {"type": "none"},
        "scenario": {"duration": 100.0, "u0": [0.0, 0.0], "x0": 0.0, "reference": [0.0, 0.0],
                     "disturbance": {"type": "step", "time": 0.0, "amplitude": [0.0, 1.0]}}})
    ref = reference_step(WOOD_BERRY, 1, 101)
    np.testing.assert_allclose(np.asarray(res["y"]), ref, rtol=1e-9, atol=1e-9)


def test_realisation_is_minimal_and_reports_its_time_unit():
    plant = resolve(WOOD_BERRY)
    # Four first-order elements; input 1 needs 7 shift states, input 2 (delays 3, 3) needs 3.
    assert plant.n_states == 4 + 7 + 3
    summary = plant.summary()
    assert summary["time_unit"] == "min"
    assert summary["delay_samples"] == [[1, 3], [7, 3]]
    # Every pair has at least one sample of dead time: the one-step Jacobian is zero.
    assert not np.any(plant.exact_jacobian())


def test_minreal_merges_repeated_dynamics():
    # Two outputs with the same element on one input: one shared register and minreal
    # leaves a single first-order state plus the register (python-control's own count).
    spec = {"type": "transfer-function", "num": [[[2.0]], [[2.0]]], "den": [[[5.0, 1.0]], [[5.0, 1.0]]],
            "delay": [[2.0], [2.0]], "dt": 1.0}
    plant = resolve(spec)
    tfs = [element_with_shift_states([2.0], [5.0, 1.0], 2, 1.0)] * 2
    big = control.append(*tfs)
    stacked = big * control.ss([], [], [], [[1.0], [1.0]], 1.0)
    assert plant.n_states == control.minreal(stacked, verbose=False).nstates == 3


def test_nearest_dt_makes_every_delay_whole():
    best = nearest_dt(np.array([[0.35, 0.7]]), 0.1)
    assert best == pytest.approx(0.0875)
    for tau in (0.35, 0.7):
        assert tau / best == pytest.approx(round(tau / best))


def _error(spec):
    with pytest.raises(PidlabError) as info:
        resolve(spec)
    return info.value


@pytest.mark.parametrize(("change", "loc", "words"), [
    ({"delay": [[1.5]]}, ("delay", 0, 0), "nearest dt at which every delay is whole is 0.75 s"),
    ({"num": [[[1.0, 2.0, 3.0]]]}, ("num", 0, 0), "improper"),
    ({"num": [[[0.0, 0.0]]]}, ("num", 0, 0), "all zeros"),
    ({"num": [[[1.0, 2.0]]], "delay": [[0.0]]}, ("num", 0, 0), "one sample of lag"),
    ({"den": [[[0.0]]]}, ("den", 0, 0), "all zeros"),
    ({"delay": [[60.0]]}, ("delay", 0, 0), "at most"),
    ({"num": [[[1.0], [1.0]]], "den": [[[1.0, 1.0]]]}, ("den", 0), "2 entries"),
])
def test_bad_input_is_located(change, loc, words):
    spec = {"type": "transfer-function", "num": [[[1.0]]], "den": [[[2.0, 1.0]]], "delay": [[1.0]],
            "dt": 1.0, **change}
    if loc == ("den", 0):
        spec["delay"] = [[0.0, 0.0]]
    err = _error(spec)
    assert err.loc == loc
    assert words in err.msg


def test_realisation_above_the_state_cap_is_refused():
    # A full-rank 2×2 behind 30 samples of dead time: at least 2·30 states in any realisation.
    spec = {"type": "transfer-function", "num": [[[1.0], [1.0]], [[1.0], [-1.0]]],
            "den": [[[2.0, 1.0], [3.0, 1.0]], [[4.0, 1.0], [5.0, 1.0]]],
            "delay": [[30.0, 30.0], [30.0, 30.0]], "dt": 1.0}
    err = _error(spec)
    assert err.loc == ("delay",)
    assert f"at most {MAX_STATES}" in err.msg


def test_minutes_appear_in_messages():
    err = _error({**WOOD_BERRY, "delay": [[1.0, 3.0], [7.0, 3.5]]})
    assert err.loc == ("delay", 1, 1)
    assert "3.5 min" in err.msg and "dt = 1 min" in err.msg and "0.5 min" in err.msg


def test_a_type_that_is_not_a_string_is_a_located_422():
    with pytest.raises(PidlabError) as info:
        resolve({"type": {}, "num": [], "den": [], "dt": 0.05})
    assert info.value.loc  # refused by the contract, not a crash
