"""The paper scenario reproduces the claims of section 6 (figures 1-3)."""

import numpy as np

from robobs import metrics


def test_the_payload_estimate_converges(paper_run):
    assert abs(paper_run["observer/theta_hat"][-1, 0] - 1.5) < 1e-3


def test_the_largest_torques_are_in_the_first_second(paper_run):
    t, tau = paper_run.time, np.abs(paper_run["control/tau"])
    peak, when = metrics.peak_torque(t, paper_run.signals)
    assert np.all(when < 1.0)
    later = tau[t >= 1.0].max(axis=0)
    assert np.all(peak > 3 * later)      # about 314 / 71 Nm and 130 / 39 Nm


def test_tracking_error_is_bounded_after_the_transient(paper_run):
    t, s = paper_run.time, paper_run.signals
    assert np.all(metrics.tracking_max(t, s, after=2.0) < [0.15, 0.30])    # rad; 0.110, 0.215
    assert np.all(metrics.tracking_rms(t, s, after=2.0) < [0.05, 0.10])    # rad; 0.032, 0.068
    # once theta_hat has converged (about 6 s) tracking is tight: 0.009, 0.027 rad after 6 s,
    # and the error has decayed below 1e-3 rad in the last second before each later flip
    assert np.all(metrics.tracking_max(t, s, after=6.0) < [0.02, 0.05])
    for flip in (10.0, 15.0, 20.0):
        window = (t > flip - 1.0) & (t < flip)
        assert np.abs(s["truth/q"][window] - s["reference/q"][window]).max() < 1e-3


def test_theta_hat_dips_through_zero_and_the_run_survives(paper_run):
    """Known behaviour (NOTES.md): theta_hat crosses zero in the first steps; M_hat is briefly
    indefinite, which is an event, not a failure."""
    th = paper_run["observer/theta_hat"][:10, 0]
    assert th.min() < 0 < th[0]
    texts = [e.text for e in paper_run.events]
    assert any("not positive definite" in x for x in texts)
    assert any("positive definite again" in x for x in texts)


def test_the_run_has_2001_samples_on_the_integer_time_grid(paper_run):
    assert paper_run.time.shape == (2001,)
    # i / 100 is one correctly rounded division: the float nearest i * 10 ms, not i * 0.01
    np.testing.assert_array_equal(paper_run.time, np.arange(2001) / 100)
