"""Plug-ins for tests/test_plugins.py: broken ones of each kind, and a plain-dict one."""

import functools
import math


class DictPD:
    """A plug-in without declared settings: ``params`` is the block as a plain dict."""

    def __init__(self, params, dt):
        self.kp, self.kd, self.dt = float(params["kp"]), float(params["kd"]), dt
        self.last = None
        self.params = params

    def step(self, t, y, ref):
        v = [0.0] * len(y) if self.last is None else \
            [(a - b) / self.dt for a, b in zip(y, self.last)]
        self.last = y
        return [self.kp * (qd - q) + self.kd * (vd - vj) for qd, q, vd, vj in
                zip(ref.q, y, ref.qdot, v)]


class NoStep:
    def __init__(self, params, dt):
        pass


class TwoArgumentStep:
    """step without ref: the loop's step(t, y, ref) cannot call it."""

    def __init__(self, params, dt):
        pass

    def step(self, t, y):
        return [0.0] * len(y)


class StaticStep:
    """step(t, y, ref) as a static method and step's extra arguments with defaults: callable."""

    def __init__(self, params, dt):
        pass

    @staticmethod
    def step(t, y, ref, gain=1.0, *rest):
        return [0.0] * len(y)


class PartialStep:
    """step as a functools.partialmethod with a keyword bound."""

    def __init__(self, params, dt):
        pass

    def _step(self, t, y, ref, *, gain):
        return [0.0 * gain] * len(y)

    step = functools.partialmethod(_step, gain=1.0)


class DispatchStep:
    """step as a functools.singledispatchmethod (dispatching on t)."""

    def __init__(self, params, dt):
        pass

    @functools.singledispatchmethod
    def step(self, t, y, ref):
        return [0.0] * len(y)


class RaisesInInit:
    def __init__(self, params, dt):
        raise RuntimeError("no gains given")

    def step(self, t, y, ref):
        return [0.0] * len(y)


class WrongCount:
    def __init__(self, params, dt):
        pass

    def step(self, t, y, ref):
        return [0.0] * (len(y) + 1)


class RaisesInStep:
    def __init__(self, params, dt):
        pass

    def step(self, t, y, ref):
        if t >= 0.5:
            raise ValueError(f"lost the bus at t = {t:g} s")
        return [0.0] * len(y)


class BadTorqueFrom:
    """Zero torque, then from t = 0.5 s a NaN on the first joint and, on the second, as many
    newton-metres as the step's index (finite, within any bound)."""

    def __init__(self, params, dt):
        pass

    def step(self, t, y, ref):
        if t >= 0.5 - 1e-9:
            return [math.nan, round(t * 100)] + [0.0] * (len(y) - 2)
        return [0.0] * len(y)


class BadSignals:
    def __init__(self, params, dt):
        pass

    def step(self, t, y, ref):
        return [0.0] * len(y)

    def signals(self):
        raise ValueError("no signal yet")


class GrowingSignals:
    def __init__(self, params, dt):
        self.k = 0

    def step(self, t, y, ref):
        self.k += 1
        return [0.0] * len(y)

    def signals(self):
        return {"x": [math.nan] * (1 if self.k < 10 else 2)}


class NotNumbers:
    def __init__(self, params, dt):
        pass

    def step(self, t, y, ref):
        return "zero"


not_a_class = 3
