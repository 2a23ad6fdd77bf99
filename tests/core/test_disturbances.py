"""The disturbance registry: every type validates, builds, and survives a round trip."""

from __future__ import annotations

import numpy as np
import pytest
from numpy.testing import assert_allclose

from pidlab.contract.messages import validate_as
from pidlab.core import disturbances
from pidlab.core.errors import PidlabError

P = 2


@pytest.mark.parametrize("kind", sorted(disturbances.TYPES))
def test_every_type_round_trips_through_its_document(kind):
    # A type's document (every default filled in) is a valid spec that builds the same signal.
    spec = validate_as(disturbances.SPEC, {"type": kind})
    first = disturbances.build(spec, spec, P)
    again = disturbances.build(validate_as(disturbances.SPEC, first.to_dict()), spec, P)
    assert again.to_dict() == first.to_dict()
    t = np.arange(500) * 0.01
    w = first.samples(t, P)
    assert w.shape == (500, P) and np.isfinite(w).all()
    assert_allclose(again.samples(t, P), w, rtol=0, atol=0)


def test_wave_is_the_sine_of_its_fields():
    spec = validate_as(disturbances.SPEC, {"type": "wave", "amplitude": [2.0, 3.0],
                                           "frequency": 0.5, "phase": [0.0, 1.0]})
    t = np.linspace(0.0, 4.0, 41)
    w = disturbances.build(spec, spec, P).samples(t, P)
    assert_allclose(w[:, 1], 3.0 * np.sin(np.pi * t + 1.0), rtol=0, atol=1e-15)


def test_missing_fields_fall_back_to_the_plant_default_of_the_same_type():
    default = validate_as(disturbances.SPEC, {"type": "wave", "frequency": 0.8,
                                              "amplitude": [5.0, 5.0], "phase": [0.0, 1.0]})
    spec = validate_as(disturbances.SPEC, {"type": "wave", "amplitude": 1.0})
    assert disturbances.build(spec, default, P).to_dict() == {
        "type": "wave", "amplitude": [1.0, 1.0], "frequency": 0.8, "phase": [0.0, 1.0]}
    step = validate_as(disturbances.SPEC, {"type": "step"})
    assert disturbances.build(step, default, P).to_dict() == {
        "type": "step", "time": 0.0, "amplitude": [1.0, 1.0]}


def test_step_is_on_from_its_time():
    spec = validate_as(disturbances.SPEC, {"type": "step", "time": 0.3, "amplitude": [1.0, -2.0]})
    w = disturbances.build(spec, spec, P).samples(np.arange(6) * 0.1, P)
    assert_allclose(w[:, 1], [0, 0, 0, -2, -2, -2], rtol=0, atol=0)


@pytest.mark.parametrize(("raw", "loc"), [
    ({"type": "gust"}, ()),
    ({"type": "wave", "amplitude": [1.0, float("nan")]}, ("amplitude", 1)),
    ({"type": "wave", "frequency": -1.0}, ("frequency",)),
    ({"type": "step", "time": "soon"}, ("time",)),
    ({"type": "none", "amplitude": 1.0}, ("amplitude",)),
])
def test_bad_specs_are_located(raw, loc):
    with pytest.raises(PidlabError) as info:
        validate_as(disturbances.SPEC, raw)
    assert info.value.loc == loc


def test_lengths_are_checked_against_the_plant():
    spec = validate_as(disturbances.SPEC, {"type": "wave", "amplitude": [1.0, 2.0, 3.0]})
    with pytest.raises(PidlabError) as info:
        disturbances.build(spec, spec, P)
    assert info.value.loc == ("disturbance", "amplitude")
