"""Figures of merit, computed from the recorded signals (a run's result or a file read back).

``summarize`` gives the set that ``robobs inspect`` prints and ``--json`` emits; every key is
documented in docs/recording.md and docs/cli.md. All of them are recomputed from the per-step signals, never cached.
"""

from __future__ import annotations

from typing import Mapping

import numpy as np

#: theta_hat counts as settled inside this relative band around the true payload
SETTLE_BAND = 0.02


def _window(time: np.ndarray, after: float) -> np.ndarray:
    return time >= after - 1e-9


def tracking_rms(time: np.ndarray, signals: Mapping[str, np.ndarray], after: float = 2.0):
    """RMS of the true tracking error q - q_d per joint over t >= ``after`` (rad)."""
    return _rms(signals["truth/q"] - signals["reference/q"], _window(time, after))


def tracking_max(time: np.ndarray, signals: Mapping[str, np.ndarray], after: float = 2.0):
    """max |q - q_d| per joint over t >= ``after`` (rad)."""
    err = np.abs(signals["truth/q"] - signals["reference/q"])[_window(time, after)]
    return err.max(axis=0) if len(err) else np.full(err.shape[1], np.nan)


def velocity_estimate_rms(time, signals, after: float = 2.0):
    """RMS of qdot_hat - qdot per joint over t >= ``after`` (rad/s)."""
    return _rms(signals["observer/qdot_hat"] - signals["truth/qdot"], _window(time, after))


def peak_torque(time: np.ndarray, signals: Mapping[str, np.ndarray]):
    """(max |tau| per joint (Nm), the time of each peak (s))."""
    tau = np.abs(signals["control/tau"])
    if not len(tau):
        return np.full(tau.shape[1], np.nan), np.full(tau.shape[1], np.nan)
    k = np.argmax(tau, axis=0)
    return tau[k, np.arange(tau.shape[1])], time[k]


def settle_time(time, estimate, truth, band: float = SETTLE_BAND):
    """First time from which |estimate - truth| <= band |truth| holds to the end, or None."""
    outside = ~(np.abs(estimate - truth) <= band * np.abs(truth))   # NaN: not settled
    if not len(outside) or outside[-1]:
        return None
    last_out = np.nonzero(outside)[0]
    t = time[last_out[-1] + 1] if len(last_out) else time[0]
    return round(float(t), 9)            # t = i * Delta without its rounding noise


def summarize(time: np.ndarray, signals: Mapping[str, np.ndarray], after: float = 2.0) -> dict:
    """The metrics of ``robobs inspect`` as plain data (JSON keys documented in docs/cli.md)."""
    # the first unknown body (the payload by default; a recording without truth/theta has it)
    theta = signals["observer/theta_hat"][:, 0]
    true = signals.get("truth/theta", signals["truth/payload_mass"])[:, 0]
    peak, when = peak_torque(time, signals)
    final = _number(theta[-1]) if len(theta) else None      # None: no estimate (NaN)
    return {
        "after_s": after,
        "tracking_rms_rad": _list(tracking_rms(time, signals, after)),
        "tracking_max_rad": _list(tracking_max(time, signals, after)),
        "theta_hat_final_kg": final,
        "payload_true_kg": float(true[-1]) if len(true) else None,
        "theta_hat_error_kg": final - float(true[-1]) if final is not None else None,
        "theta_hat_settle_s": settle_time(time, theta, true),
        "qdot_hat_rms_error_rad_s": _list(velocity_estimate_rms(time, signals, after)),
        "tau_peak_nm": _list(peak),
        "tau_peak_time_s": _list(when),
        **per_body(time, signals),
    }


def per_body(time: np.ndarray, signals: Mapping[str, np.ndarray]) -> dict:
    """theta_hat against the truth for each unknown body (``truth/theta``; a recording without
    it has the payload alone), lists in ``controller.unknown_bodies`` order."""
    theta = signals["observer/theta_hat"]
    true = signals.get("truth/theta", signals["truth/payload_mass"])
    final = [_number(x) for x in theta[-1]] if len(theta) else [None] * theta.shape[1]
    last = [float(x) for x in true[-1]] if len(true) else [None] * true.shape[1]
    return {
        "theta_hat_final_per_body_kg": final,
        "theta_true_per_body_kg": last,
        "theta_hat_error_per_body_kg": [f - t if f is not None and t is not None else None
                                        for f, t in zip(final, last)],
        "theta_hat_settle_per_body_s": [settle_time(time, theta[:, k], true[:, k])
                                        for k in range(theta.shape[1])],
    }


def _rms(err: np.ndarray, keep: np.ndarray) -> np.ndarray:
    err = err[keep]
    return np.sqrt(np.mean(err * err, axis=0)) if len(err) else np.full(err.shape[1], np.nan)


def _list(x: np.ndarray) -> list:
    return [_number(v) for v in x]


def _number(v) -> float | None:
    return float(v) if np.isfinite(v) else None


def common_times(time_a: np.ndarray, time_b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(indices into a, indices into b) of the times both hold, matched to the nanosecond (the
    recordings' resolution): runs of different control periods meet where their grids do."""
    ns_a, ns_b = (np.round(np.asarray(t, dtype=float) * 1e9).astype(np.int64)
                  for t in (time_a, time_b))
    _, ia, ib = np.intersect1d(ns_a, ns_b, return_indices=True)
    return ia, ib


def largest_differences(time_a, signals_a, time_b, signals_b) -> dict[str, float | None]:
    """max |a - b| of every signal both recordings hold, at the times both hold (by time, not
    by step index: step i of a run every 10 ms is not step i of one every 5 ms)."""
    ia, ib = common_times(time_a, time_b)
    out = {}
    for path in signals_a:
        if path in signals_b and signals_a[path].shape[1] == signals_b[path].shape[1]:
            d = np.abs(signals_a[path][ia] - signals_b[path][ib])
            out[path] = float(d.max()) if d.size else None
    return out
