"""The tank's compiled step against RK4 written out in numpy on docs/paper.md §8's equations,
and the engine's plug-in rule: a plant's dynamics are a NamedTuple plus a registered step."""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np
import pytest
from numba import njit
from numpy.testing import assert_allclose

from pidlab.core import engine
from pidlab.core.engine.loop import _source_key
from pidlab.core.plants import catalog
from pidlab.core.plants.quadruple_tank_dynamics import TankParameters, step

from ..reference import TANK_HEIGHT, TANK_POINTS, tank_rhs, tank_steady_state


def _numpy_rk4(h, v, k, gamma, dt=1.0, substeps=10):
    """Classical RK4 on tank_rhs, levels clamped to [0, height] after every substep."""
    s = dt / substeps
    for _ in range(substeps):
        k1 = tank_rhs(h, v, k, gamma)
        k2 = tank_rhs(h + 0.5 * s * k1, v, k, gamma)
        k3 = tank_rhs(h + 0.5 * s * k2, v, k, gamma)
        k4 = tank_rhs(h + s * k3, v, k, gamma)
        h = np.clip(h + s / 6 * (k1 + 2 * k2 + 2 * k3 + k4), 0.0, TANK_HEIGHT)
    return h


@pytest.mark.parametrize("op", ["P-", "P+"])
@pytest.mark.parametrize("levels", ["steady", "low", "overflowing"])
def test_step_equals_rk4_on_the_papers_equations(op, levels):
    v_op, k, gamma, _ = TANK_POINTS[op]
    h0 = {"steady": tank_steady_state(v_op, k, gamma),
          "low": np.array([0.2, 0.0, 0.05, 0.3]),
          "overflowing": np.array([19.9, 19.95, 19.8, 19.99])}[levels]
    v = np.array(v_op) + np.array([0.7, -0.4]) if levels != "overflowing" else np.array([10.0, 10.0])
    dynamics = catalog.get_plant("quadruple-tank", {"operating_point": op}).kernel_model().dynamics
    assert isinstance(dynamics, TankParameters)
    out = np.empty(4)
    step(dynamics, h0.copy(), v, 1.0, out)
    assert_allclose(out, _numpy_rk4(h0, v, k, gamma), rtol=1e-13, atol=1e-13)
    assert np.all(out >= 0.0) and np.all(out <= TANK_HEIGHT)


def test_parameters_are_named_fields_with_the_papers_values():
    p = catalog.get_plant("quadruple-tank", {"operating_point": "P+"}).kernel_model().dynamics
    _, k, gamma, _ = TANK_POINTS["P+"]
    assert (p.k1, p.k2, p.gamma1, p.gamma2) == (*k, *gamma)
    assert (p.A1, p.A3, p.a1, p.a2, p.g, p.height) == (28.0, 28.0, 0.071, 0.057, 981.0, 20.0)


# -- a new nonlinear plant is one NamedTuple and one registered step -------------------------

class Pendulum(NamedTuple):
    """θ'' = −(g/ℓ) sin θ − c θ' + u, explicit Euler substeps (a plant the engine never saw)."""

    g_over_l: float
    damping: float
    substeps: int


@engine.register_dynamics(Pendulum)
@njit(cache=True)
def pendulum_step(p, x, u, dt, x_next):  # pragma: no cover - compiled
    th, om = x[0], x[1]
    h = dt / p.substeps
    for _ in range(p.substeps):
        th, om = th + h * om, om + h * (-p.g_over_l * np.sin(th) - p.damping * om + u[0])
    x_next[0] = th
    x_next[1] = om


def test_a_registered_dynamics_runs_in_the_generic_loop():
    dyn = Pendulum(9.81, 0.3, 5)
    n_samples, dt, x0 = 400, 0.02, np.array([0.8, 0.0])
    plant = engine.PlantArrays(dyn, np.array([[1.0, 0.0]]), np.full(1, -np.inf),
                               np.full(1, np.inf), dt)
    signals = engine.Signals(x0, np.zeros(1), np.zeros((n_samples, 1)), np.zeros((n_samples, 1)),
                             np.zeros((n_samples, 1)), n_samples)  # never switches control on
    law = engine.ControlLaw(np.zeros((1, 2)), np.zeros(2), np.zeros(1), np.zeros(1), np.zeros(1),
                            False, False)
    learning = engine.Learning(np.zeros((1, 1)), np.zeros(1), np.zeros(1), np.zeros(1), 0.0, False)
    record = engine.Record(np.zeros((n_samples, 1)), np.zeros((n_samples, 1)))
    status, k_end, _ = engine.run_episode(plant, signals, law, learning, engine.Conventions(),
                                          engine.Limits(1e6, 1e300),
                                          engine.WorkingGains.copy_of(*np.zeros((3, 1, 1))), record)
    assert status == engine.EpisodeStatus.OK and k_end == n_samples
    th, om, want = 0.8, 0.0, []
    for _ in range(n_samples):
        want.append(th)
        for _ in range(5):
            th, om = th + dt / 5 * om, om + dt / 5 * (-9.81 * np.sin(th) - 0.3 * om)
    assert_allclose(record.Y[:, 0], want, rtol=1e-12, atol=1e-14)


def test_unregistered_dynamics_are_refused_by_name():
    class Unknown(NamedTuple):
        a: float

    with pytest.raises(LookupError, match="Unknown"):
        engine.run_episode(engine.PlantArrays(Unknown(1.0), np.eye(1), np.zeros(1), np.zeros(1), 1.0),
                           *([None] * 7))


def test_the_cache_key_covers_the_plants_dynamics_file(tmp_path, monkeypatch):
    # numba only checks the entry function's own file; the loop's key hashes every file
    # compiled into it, so editing a plant's dynamics module recompiles its loop.
    import pidlab.core.engine.loop as loop

    key = _source_key(TankParameters)
    assert key == _source_key(TankParameters)
    copy = tmp_path / "tank_dynamics_copy.py"
    copy.write_text(Path(loop.step_source(TankParameters)).read_text() + "\n# edited\n")
    monkeypatch.setattr(loop, "step_source", lambda kind: str(copy))
    assert _source_key(TankParameters) != key
