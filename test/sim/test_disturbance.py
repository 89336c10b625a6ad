"""Disturbance torques and flange wrench: hand values, reproducible noise, named errors."""
import math

import numpy as np
import pytest

from arm_sim.disturbance import Disturbance, FlangeWrench, InputError


def test_none_is_zero():
    d = Disturbance(n=3)
    np.testing.assert_array_equal(d.torque(5.0), np.zeros(3))


def test_step_starts_at_its_time():
    d = Disturbance("step", [1.0, -2.0], start=0.5, n=2)
    np.testing.assert_array_equal(d.torque(0.499), [0.0, 0.0])
    np.testing.assert_array_equal(d.torque(0.5), [1.0, -2.0])
    np.testing.assert_array_equal(d.torque(9.0), [1.0, -2.0])


def test_sine_hand_values():
    d = Disturbance("sine", [2.0, 1.0], start=1.0, frequency=0.25, n=2)
    np.testing.assert_array_equal(d.torque(0.9), [0.0, 0.0])
    np.testing.assert_allclose(d.torque(2.0), [2.0, 1.0], atol=1e-15)   # quarter period
    np.testing.assert_allclose(d.torque(3.0), [0.0, 0.0], atol=1e-15)   # half period
    np.testing.assert_allclose(d.torque(1.5), [2.0 * math.sin(math.pi / 4), math.sin(math.pi / 4)])


def test_noise_is_reproducible_and_has_the_given_deviation():
    a = Disturbance("noise", [0.5, 2.0], seed=7, n=2)
    b = Disturbance("noise", [0.5, 2.0], seed=7, n=2)
    draws_a = np.array([a.torque(1.0) for _ in range(20000)])
    draws_b = np.array([b.torque(1.0) for _ in range(20000)])
    np.testing.assert_array_equal(draws_a, draws_b)
    # standard error of a standard deviation from 20000 samples is ~0.5 %
    np.testing.assert_allclose(draws_a.std(axis=0), [0.5, 2.0], rtol=0.03)
    np.testing.assert_allclose(draws_a.mean(axis=0), [0.0, 0.0], atol=0.05)
    other = Disturbance("noise", [0.5, 2.0], seed=8, n=2)
    assert not np.array_equal(other.torque(1.0), draws_a[0])


@pytest.mark.parametrize("kwargs, message", [
    ({"kind": "ramp"}, "disturbance_type: expected one of"),
    ({"kind": "step", "magnitude": [1.0]}, "disturbance_magnitude: expected 2 values"),
    ({"kind": "step", "magnitude": [1.0, np.nan]}, "disturbance_magnitude: expected finite"),
    ({"kind": "step", "start": -1.0}, "disturbance_start: expected a finite time >= 0"),
    ({"kind": "sine", "magnitude": [1.0, 1.0]}, "disturbance_frequency: expected a frequency > 0"),
    ({"kind": "noise", "magnitude": [1.0, -1.0]}, "disturbance_magnitude: expected standard dev"),
])
def test_bad_disturbance_names_the_field(kwargs, message):
    with pytest.raises(InputError, match=message):
        Disturbance(n=2, **kwargs)


def test_wrench_window():
    w = FlangeWrench([1, 2, 3, 4, 5, 6], start=1.0, stop=2.0)
    np.testing.assert_array_equal(w.at(0.5), np.zeros(6))
    np.testing.assert_array_equal(w.at(1.0), [1, 2, 3, 4, 5, 6])
    np.testing.assert_array_equal(w.at(2.0), np.zeros(6))
    forever = FlangeWrench([1, 2, 3, 4, 5, 6])
    np.testing.assert_array_equal(forever.at(1e6), [1, 2, 3, 4, 5, 6])
    assert forever.active and not FlangeWrench().active


@pytest.mark.parametrize("kwargs, message", [
    ({"wrench": [1.0, 2.0]}, "wrench: expected 6 values"),
    ({"wrench": [0, 0, np.inf, 0, 0, 0]}, "wrench: expected finite"),
    ({"start": 2.0, "stop": 1.0}, "wrench_stop: expected 0 \\(never\\) or a time after"),
])
def test_bad_wrench_names_the_field(kwargs, message):
    with pytest.raises(InputError, match=message):
        FlangeWrench(**kwargs)
