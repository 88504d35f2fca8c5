"""The joint-position sensor between the plant and the controller.

Only positions leave the plant. At control step i the sensor takes the true q(i), adds gaussian
noise (per-joint standard deviation, drawn from its own generator seeded from the scenario seed)
and delivers the noisy sample of step i - d: y(i) = q(i - d) + n(i - d). Before d samples exist
it repeats the first one.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from .scenario import Sensor


class PositionSensor:
    """Noise, then an integer delay of ``spec.delay_steps`` control periods."""

    def __init__(self, spec: Sensor, seed: int):
        self._std = np.asarray(spec.noise_std, dtype=float)
        self._noisy = bool(np.any(self._std > 0))
        self._rng = np.random.default_rng([seed, 0])  # stream 0 of the scenario seed: noise
        self._ring: deque[np.ndarray] = deque(maxlen=spec.delay_steps + 1)  # oldest first

    def measure(self, q: np.ndarray) -> np.ndarray:
        """y(i) from the true q(i); call once per control step, in step order."""
        sample = np.array(q, dtype=float)
        if self._noisy:
            sample += self._std * self._rng.standard_normal(sample.shape)
        ring = self._ring
        if not ring:
            ring.extend([sample] * ring.maxlen)  # before d samples exist the first repeats
        else:
            ring.append(sample)                  # drops the oldest
        return ring[0]
