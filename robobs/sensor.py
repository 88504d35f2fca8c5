"""The measurement chain between the plant and the controller.

Only joint positions leave the plant. At each control step the true q(i) passes, in this order,
through the stages the scenario's ``sensor`` block switches on:

1. ``Bias``: y = q + b (rad, per joint);
2. ``Noise``: y += n, n gaussian with the per-joint standard deviation;
3. ``Outliers``: with probability p per sample and joint, y += +-magnitude (random sign);
4. ``Quantization``: y = r round(y / r), r the resolution (or 2 pi / counts_per_rev);
5. ``Dropout``: with probability p per sample no new sample arrives and the last delivered
   value is held (never at the first sample);
6. ``Delay``: the controller receives the sample of step i - d; before d samples exist the
   first one repeats.

Every random stage draws from its own generator, seeded from the scenario seed and the stage
(``numpy.random.default_rng([seed, stream])``), so switching one stage on does not change
another's draws. Draws are made in blocks; the sequence is the same as one draw per step.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Optional

import numpy as np

from .schema import JOINTS, Parser, Vector, setting


@dataclass(frozen=True)
class Sensor:
    """The measurement chain, applied at the control rate in this order:
    bias, gaussian noise, outliers, quantization, dropouts, delay."""

    bias: Vector = setting("rad per joint, constant offset", length=JOINTS, per_joint=True,
                          default=(0.0, 0.0))
    noise_std: Vector = setting("rad, per-joint standard deviation", check="nonnegative",
                               length=JOINTS, per_joint=True, default=(0.0, 0.0))
    outlier_probability: float = setting("per sample and joint, chance of an outlier",
                                        check="probability", default=0.0)
    outlier_magnitude: float = setting("rad, an outlier adds +-this (random sign)",
                                      check="nonnegative", default=0.0)
    resolution: Optional[float] = setting("rad, quantization step (y = resolution * round(x / "
                                         "resolution)); none: no quantization",
                                         check="positive", default=None)
    counts_per_rev: Optional[int] = setting("encoder counts per revolution: resolution = "
                                           "2 pi / counts_per_rev (instead of resolution)",
                                           check="at least 1", default=None)
    dropout_probability: float = setting("per sample, chance that no new sample arrives (the "
                                        "last delivered value is held)", check="probability",
                                        default=0.0)
    delay_steps: int = setting("control periods", check="nonnegative", default=0)

    @property
    def quantum(self) -> float | None:
        """rad, the quantization step from ``resolution`` or ``counts_per_rev``."""
        if self.counts_per_rev is not None:
            return 2.0 * math.pi / self.counts_per_rev
        return self.resolution

    def check(self, parser: Parser) -> None:
        """What this block's fields rule out together: two quantization steps."""
        if self.resolution is not None and self.counts_per_rev is not None:
            parser.fail("sensor.counts_per_rev", "give either sensor.resolution or "
                                                 "sensor.counts_per_rev, not both")


#: generator stream of each random stage (part of the seed: do not renumber)
NOISE_STREAM, OUTLIER_STREAM, DROPOUT_STREAM = 0, 1, 2
_BLOCK = 512


class _Draws:
    """Per-step rows of random numbers from one generator, drawn ``_BLOCK`` steps at a time."""

    def __init__(self, seed: int, stream: int, draw):
        self._rng, self._draw, self._rows = np.random.default_rng([seed, stream]), draw, []

    def next(self):
        if not self._rows:
            self._rows = self._draw(self._rng, _BLOCK).tolist()[::-1]
        return self._rows.pop()


class Bias:
    def __init__(self, bias):
        self.bias = tuple(float(b) for b in bias)

    def __call__(self, y):
        return tuple(x + b for x, b in zip(y, self.bias))


class Noise:
    def __init__(self, std, seed: int):
        std = np.asarray(std, dtype=float)
        self._draws = _Draws(seed, NOISE_STREAM, lambda g, n: std * g.standard_normal((n, std.size)))

    def __call__(self, y):
        return tuple(x + n for x, n in zip(y, self._draws.next()))


class Outliers:
    def __init__(self, probability: float, magnitude: float, joints: int, seed: int):
        def draw(g, n):   # per joint: +m, -m or 0
            hit = g.random((n, joints)) < probability
            sign = np.where(g.random((n, joints)) < 0.5, -1.0, 1.0)
            return np.where(hit, sign * magnitude, 0.0)
        self._draws = _Draws(seed, OUTLIER_STREAM, draw)

    def __call__(self, y):
        return tuple(x + o for x, o in zip(y, self._draws.next()))


class Quantization:
    def __init__(self, step: float):
        self.step = float(step)

    def __call__(self, y):
        r = self.step
        return tuple(r * round(x / r) if math.isfinite(x) else x for x in y)


class Dropout:
    def __init__(self, probability: float, seed: int):
        self._draws = _Draws(seed, DROPOUT_STREAM, lambda g, n: g.random((n, 1)) < probability)
        self._held = None

    def __call__(self, y):
        dropped = self._draws.next()[0]
        if self._held is None or not dropped:
            self._held = y
        return self._held


class Delay:
    def __init__(self, steps: int):
        self._ring: deque = deque(maxlen=steps + 1)  # samples, oldest first

    def __call__(self, y):
        ring = self._ring
        if not ring:
            ring.extend([y] * ring.maxlen)  # before d samples exist the first repeats
        else:
            ring.append(y)                  # drops the oldest
        return ring[0]


class PositionSensor:
    """The chain of the scenario's ``sensor`` block: only the stages it switches on."""

    def __init__(self, spec: Sensor, seed: int):
        joints = len(spec.noise_std)
        self.stages = []
        if any(spec.bias):
            self.stages.append(Bias(spec.bias))
        if any(s > 0 for s in spec.noise_std):
            self.stages.append(Noise(spec.noise_std, seed))
        if spec.outlier_probability > 0 and spec.outlier_magnitude > 0:
            self.stages.append(Outliers(spec.outlier_probability, spec.outlier_magnitude,
                                        joints, seed))
        if spec.quantum is not None:
            self.stages.append(Quantization(spec.quantum))
        if spec.dropout_probability > 0:
            self.stages.append(Dropout(spec.dropout_probability, seed))
        if spec.delay_steps > 0:
            self.stages.append(Delay(spec.delay_steps))

    def measure(self, q) -> tuple[float, ...]:
        """y(i) from the true q(i); call once per control step, in step order."""
        y = tuple(map(float, q))
        for stage in self.stages:
            y = stage(y)
        return y
