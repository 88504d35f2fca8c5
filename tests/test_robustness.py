"""The robustness claims of docs/robustness.md, one scenario each (run on their own: pytest -m robustness).

Each bound states the measured value and the margin it leaves; the measured values are those
of docs/robustness.md (MuJoCo 4.0.1, RK4 at 5 ms).
"""

import numpy as np
import pytest

import robobs
from robobs import metrics

from conftest import ROOT

pytestmark = pytest.mark.robustness


def _run(name, **overrides):
    return robobs.run(robobs.load_scenario(ROOT / "scenarios" / f"{name}.yaml", overrides))


@pytest.fixture(scope="module")
def paper():
    return _run("paper")


def _theta(r):
    return r["observer/theta_hat"][:, 0]


def _indefinite(r):
    return sum("not positive definite" in e.text for e in r.events)


def test_mild_noise_the_gradient_law_still_converges():
    th = _theta(_run("paper_noise"))
    assert abs(th[-1] - 1.5) < 0.045               # measured 0.029 (1.9 % low): 1.5x margin


def test_strong_noise_makes_the_gradient_law_drift():
    r = _run("noise_high")
    th = _theta(r)
    assert th.min() < -1.0 and th.max() > 2.5        # measured -2.53 and 3.68
    assert _indefinite(r) >= 10                      # measured 47 episodes of indefinite M_hat


def test_projection_holds_theta_hat_within_its_bounds_under_the_same_noise():
    drift, robust = _run("noise_high"), _run("noise_high_projection")
    th = _theta(robust)
    assert th.min() >= 0.5 and th.max() <= 5.0       # the bounds, exactly
    assert _indefinite(robust) == 0                  # M_hat stays positive definite
    rms_drift = metrics.tracking_rms(drift.time, drift.signals)
    rms_robust = metrics.tracking_rms(robust.time, robust.signals)
    assert np.all(rms_robust < 0.9 * rms_drift)      # measured 0.217/0.279 and 0.465/0.539


def test_a_payload_step_is_tracked():
    r = _run("payload_step")
    t, th, m = r.time, _theta(r), r["truth/payload_mass"][:, 0]
    up = (t >= 6.0) & (t < 18.0)
    settle_up = metrics.settle_time(t[up], th[up], m[up])
    assert settle_up is not None and settle_up - 6.0 < 6.0     # measured 4.8 s after the step
    assert abs(th[int(7.0 * 100)] - 3.0) < 0.6                 # halfway within 1 s: 2.46
    down = t >= 18.0
    settle_down = metrics.settle_time(t[down], th[down], m[down])
    assert settle_down is not None and settle_down - 18.0 < 8.5  # measured 6.6 s


def test_torque_saturation_degrades_tracking_but_theta_hat_converges(paper):
    r = _run("saturation")
    assert r.outcome is robobs.Outcome.COMPLETED
    assert np.abs(r["control/tau_applied"]).max() <= 50.0
    assert abs(_theta(r)[-1] - 1.5) < 0.015                    # measured 0.00017
    rms, rms_paper = (metrics.tracking_rms(x.time, x.signals) for x in (r, paper))
    assert np.all(rms > 5 * rms_paper)                         # measured 0.28/0.53 vs 0.03/0.07


def test_encoder_quantization_biases_the_estimate_not_the_tracking(paper):
    r = _run("quantization")
    assert 1.40 < _theta(r)[-1] < 1.49                         # measured 1.436
    rms, rms_paper = (metrics.tracking_rms(x.time, x.signals) for x in (r, paper))
    assert np.all(rms < 1.1 * rms_paper)                       # measured 0.031/0.063 vs 0.032/0.068


def test_a_heavy_unknown_payload_is_found(paper):
    r = _run("heavy_payload")
    assert abs(_theta(r)[-1] - 10.0) < 0.3                     # measured 10.19
    assert np.all(metrics.tracking_rms(r.time, r.signals) >
                  5 * metrics.tracking_rms(paper.time, paper.signals))   # 0.36/0.72


def test_unmodelled_friction_biases_theta_hat_high(paper):
    r = _run("friction")
    assert 1.52 < _theta(r)[-1] < 1.65                         # measured 1.558
    assert np.all(metrics.tracking_rms(r.time, r.signals) >
                  metrics.tracking_rms(paper.time, paper.signals))       # 0.046/0.104


def test_two_periods_of_delay_slow_the_adaptation_down():
    r = _run("paper_delay")
    settle = metrics.settle_time(r.time, _theta(r), r["truth/payload_mass"][:, 0])
    assert settle is not None and 12.0 < settle < 18.0         # measured 16.3 s (paper: 5.8 s)
