"""Self-tests of every stage of the measurement chain, and their independence."""

import math

import numpy as np
import pytest

from robobs.scenario import Sensor
from robobs.sensor import PositionSensor

N = 20000


def _run(spec: Sensor, qs, seed=0):
    s = PositionSensor(spec, seed)
    return np.array([s.measure(q) for q in qs])


def test_bias_is_exact():
    qs = np.random.default_rng(0).uniform(-3, 3, (100, 2))
    np.testing.assert_array_equal(_run(Sensor(bias=(0.01, -0.02)), qs), qs + [0.01, -0.02])


@pytest.mark.parametrize("spec", [Sensor(resolution=1e-3), Sensor(counts_per_rev=4096)])
def test_quantized_values_are_exact_multiples(spec):
    qs = np.random.default_rng(1).uniform(-3, 3, (1000, 2))
    y = _run(spec, qs)
    r = spec.quantum
    k = np.round(y / r)
    np.testing.assert_array_equal(y, r * k)                    # exact multiples
    assert np.all(np.abs(y - qs) <= r / 2 + 1e-15)              # round to the nearest
    assert r == (1e-3 if spec.resolution else 2 * math.pi / 4096)


def test_outliers_have_their_magnitude_and_rate():
    p, m = 0.02, 0.05
    y = _run(Sensor(outlier_probability=p, outlier_magnitude=m), np.zeros((N, 2)))
    hits = y != 0
    assert set(np.unique(np.abs(y[hits]))) == {m}
    sd = math.sqrt(p * (1 - p) / N)                             # binomial standard error
    assert np.all(np.abs(hits.mean(axis=0) - p) < 4 * sd)
    assert abs((y[hits] > 0).mean() - 0.5) < 4 * math.sqrt(0.25 / hits.sum())


def test_dropouts_hold_the_last_delivered_value_exactly():
    p = 0.3
    qs = np.arange(N, dtype=float)[:, None] * [1.0, -1.0]
    y = _run(Sensor(dropout_probability=p), qs)
    held = y[:, 0] != qs[:, 0]
    assert not held[0]                                          # the first sample arrives
    for i in np.nonzero(held)[0][:200]:
        np.testing.assert_array_equal(y[i], y[i - 1])           # the previous delivered value
    fresh = ~held
    np.testing.assert_array_equal(y[fresh], qs[fresh])
    assert abs(held[1:].mean() - p) < 4 * math.sqrt(p * (1 - p) / N)


def test_stage_order_and_delay_on_the_whole_chain():
    """bias -> noise -> quantization -> delay, step by step."""
    spec = Sensor(bias=(0.1, 0.0), noise_std=(1e-3, 1e-3), resolution=1e-2, delay_steps=3)
    qs = np.random.default_rng(2).uniform(-1, 1, (50, 2))
    y = _run(spec, qs, seed=5)
    noise_only = _run(Sensor(noise_std=(1e-3, 1e-3)), np.zeros((50, 2)), seed=5)
    expected = 1e-2 * np.round((qs + [0.1, 0.0] + noise_only) / 1e-2)
    for i in range(50):
        np.testing.assert_array_equal(y[i], expected[max(i - 3, 0)])


def test_each_random_stage_has_its_own_stream():
    """Switching outliers and dropouts on does not change the noise draws."""
    qs = np.zeros((500, 2))
    noise = _run(Sensor(noise_std=(1e-3, 1e-3)), qs, seed=9)
    with_outliers = _run(Sensor(noise_std=(1e-3, 1e-3), outlier_probability=0.1,
                                outlier_magnitude=1.0), qs, seed=9)
    clean = np.abs(with_outliers) < 0.5
    np.testing.assert_array_equal(with_outliers[clean], noise[clean])
    outliers_alone = _run(Sensor(outlier_probability=0.1, outlier_magnitude=1.0), qs, seed=9)
    np.testing.assert_array_equal(np.abs(outliers_alone) > 0.5, ~clean)
    # dropouts on: every sample that does arrive carries the same noise draw as without them
    with_dropouts = _run(Sensor(noise_std=(1e-3, 1e-3), dropout_probability=0.3), qs, seed=9)
    arrived = np.r_[True, np.any(with_dropouts[1:] != with_dropouts[:-1], axis=1)]
    assert 0.5 < arrived.mean() < 0.9
    np.testing.assert_array_equal(with_dropouts[arrived], noise[arrived])
