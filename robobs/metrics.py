"""Figures of merit computed from recorded signals (a run's result or a recording read back)."""

from __future__ import annotations

from typing import Mapping

import numpy as np


def tracking_rms(time: np.ndarray, signals: Mapping[str, np.ndarray], after: float = 2.0):
    """RMS of the true tracking error q - q_d per joint over t >= ``after`` (rad)."""
    keep = time >= after - 1e-12
    err = signals["truth/q"][keep] - signals["reference/q"][keep]
    return np.sqrt(np.mean(err * err, axis=0)) if keep.any() else np.full(err.shape[1], np.nan)


def tracking_max(time: np.ndarray, signals: Mapping[str, np.ndarray], after: float = 2.0):
    """max |q - q_d| per joint over t >= ``after`` (rad)."""
    keep = time >= after - 1e-12
    err = signals["truth/q"][keep] - signals["reference/q"][keep]
    return np.max(np.abs(err), axis=0) if keep.any() else np.full(err.shape[1], np.nan)


def peak_torque(time: np.ndarray, signals: Mapping[str, np.ndarray]):
    """(max |tau| per joint (Nm), the time of each peak (s))."""
    tau = np.abs(signals["control/tau"])
    k = np.argmax(tau, axis=0)
    return tau[k, np.arange(tau.shape[1])], time[k]
