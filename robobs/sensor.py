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

#: Noise is drawn this many steps at a time; the sequence is the same as one draw per step.
_BLOCK = 512


class PositionSensor:
    """Noise, then an integer delay of ``spec.delay_steps`` control periods."""

    def __init__(self, spec: Sensor, seed: int):
        self._std = np.asarray(spec.noise_std, dtype=float)
        self._noisy = bool(np.any(self._std > 0))
        self._rng = np.random.default_rng([seed, 0])  # stream 0 of the scenario seed: noise
        self._noise: list = []
        self._ring: deque = deque(maxlen=spec.delay_steps + 1)  # noisy samples, oldest first

    def measure(self, q) -> tuple[float, ...]:
        """y(i) from the true q(i); call once per control step, in step order."""
        if self._noisy:
            if not self._noise:
                draws = self._std * self._rng.standard_normal((_BLOCK, len(self._std)))
                self._noise = draws.tolist()[::-1]     # pop() from the end, in draw order
            sample = tuple(x + n for x, n in zip(q, self._noise.pop()))
        else:
            sample = tuple(q)
        ring = self._ring
        if not ring:
            ring.extend([sample] * ring.maxlen)  # before d samples exist the first repeats
        else:
            ring.append(sample)                  # drops the oldest
        return ring[0]
