"""The position sensor: exact delay, seeded noise with the right statistics."""

import numpy as np
import pytest

from robobs.scenario import Sensor
from robobs.sensor import PositionSensor


@pytest.mark.parametrize("delay", [0, 1, 3, 10])
def test_delay_is_exact_and_repeats_the_first_sample(delay):
    s = PositionSensor(Sensor(delay_steps=delay), seed=0)
    qs = [np.array([i, -2.0 * i]) for i in range(30)]
    ys = [np.array(s.measure(q)) for q in qs]
    for i, y in enumerate(ys):
        np.testing.assert_array_equal(y, qs[max(i - delay, 0)])


def test_noise_is_seeded_and_applied_before_the_delay():
    q = np.array([0.5, -0.5])
    a = [PositionSensor(Sensor(noise_std=(1e-3, 2e-3)), seed=7).measure(q) for _ in range(2)]
    np.testing.assert_array_equal(a[0], a[1])
    plain = PositionSensor(Sensor(noise_std=(1e-3, 2e-3)), seed=7)
    late = PositionSensor(Sensor(noise_std=(1e-3, 2e-3), delay_steps=2), seed=7)
    qs = [q + i for i in range(10)]
    y0 = [np.array(plain.measure(x)) for x in qs]
    y2 = [np.array(late.measure(x)) for x in qs]
    for i in range(2, 10):
        np.testing.assert_array_equal(y2[i], y0[i - 2])
    other = PositionSensor(Sensor(noise_std=(1e-3, 2e-3)), seed=8).measure(q)
    assert not np.array_equal(other, a[0])


def test_noise_statistics():
    """Mean and standard deviation within 4 standard errors (n = 20000 per joint)."""
    n, std = 20000, np.array([1e-3, 5e-3])
    s = PositionSensor(Sensor(noise_std=tuple(std)), seed=3)
    e = np.array([s.measure(np.zeros(2)) for _ in range(n)])
    assert np.all(np.abs(e.mean(axis=0)) < 4 * std / np.sqrt(n))
    assert np.all(np.abs(e.std(axis=0) - std) < 4 * std / np.sqrt(2 * n))
    assert abs(np.corrcoef(e.T)[0, 1]) < 4 / np.sqrt(n)


def test_no_noise_is_exact():
    s = PositionSensor(Sensor(), seed=0)
    q = np.array([0.123456789, 2.0])
    np.testing.assert_array_equal(s.measure(q), q)
