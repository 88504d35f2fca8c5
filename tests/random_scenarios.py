"""Random scenarios made from scenarios/paper.yaml by changing only what issue 10 (section 3)
lets a user change without touching the physics settings: the gains K, Gamma, C1, C2, d, the
payload and its events, the estimates theta_hat0 and qdot_hat0, and the reference (type,
amplitude, period, filter pole, offset, start). ``physics_substeps``, ``plant.tolerance``,
the integrator, the control period and the duration stay the paper's.

The ranges are those a demanding user would try: each gain 0.3x-3x the paper's per joint
(log-uniform), Gamma 0.1x-10x, payload 0.2-20 kg (log-uniform), theta_hat0 0-20 kg,
qdot_hat0 within 3 rad/s, up to two payload events, square or sine commands of up to 2 rad with
periods of 0.5-20 s, filter poles 0.5-10 1/s. Used by tests/test_accuracy.py and
benchmarks/accuracy_random.py, with ``verdict``: how a run on the MuJoCo plant is judged against
the reference run (``robobs.ode_plant``) of the same scenario.
"""

from __future__ import annotations

import numpy as np

import robobs

#: the paper's values (scenarios/paper.yaml) the gains are scaled from
PAPER_GAINS = {"K": 5.0, "C1": 2.0, "C2": 2.0, "d": 1.0}
PAPER_GAMMA = 0.1
DURATION = 20.0            # s, the paper's
CONTROL_PERIOD = 0.01      # s, the paper's
BAR = 1e-6                 # rad in q and kg in theta_hat, at every step
SLACK = 2                  # control steps: how far apart two divergences may be


def _log_uniform(rng: np.random.Generator, lo: float, hi: float, size=None):
    return np.exp(rng.uniform(np.log(lo), np.log(hi), size))


def _round(x, digits: int = 4):
    return [round(float(v), digits) for v in np.atleast_1d(x)]


def random_overrides(seed: int) -> dict:
    """The ``--set`` overrides of paper.yaml for random scenario ``seed`` (the same seed, the
    same scenario)."""
    rng = np.random.default_rng([10, 3, seed])
    o: dict = {}
    for gain, value in PAPER_GAINS.items():
        joints = 4 if gain == "d" else 2
        o[f"controller.{gain}"] = _round(value * _log_uniform(rng, 0.3, 3.0, joints))
    o["controller.Gamma"] = round(float(PAPER_GAMMA * _log_uniform(rng, 0.1, 10.0)), 5)
    o["plant.payload_mass"] = round(float(_log_uniform(rng, 0.2, 20.0)), 3)
    o["controller.theta_hat0"] = round(float(rng.uniform(0.0, 20.0)), 3)
    o["controller.qdot_hat0"] = _round(rng.uniform(-3.0, 3.0, 2), 3)
    events = []
    for _ in range(int(rng.integers(0, 3))):
        events.append({"time": round(float(rng.uniform(0.5, DURATION - 0.5)), 2),
                       "payload_mass": round(float(_log_uniform(rng, 0.2, 20.0)), 3)})
    o["events"] = sorted(events, key=lambda e: e["time"])
    o["reference.type"] = str(rng.choice(["square", "sine"]))
    o["reference.amplitude"] = _round(rng.uniform(-2.0, 2.0, 2), 3)
    o["reference.period"] = round(float(_log_uniform(rng, 0.5, 20.0)), 2)
    o["reference.filter_pole"] = round(float(_log_uniform(rng, 0.5, 10.0)), 3)
    o["reference.offset"] = _round(rng.uniform(-1.0, 1.0, 2), 3)
    o["reference.start"] = _round(rng.uniform(-1.0, 1.0, 2), 3)
    return o


def errors(run, ref, upto: int | None = None) -> tuple[float, float]:
    """Max |q - q_ref| (rad) and |theta_hat - theta_hat_ref| (kg) over the first ``upto`` steps
    (default: all the steps both runs have)."""
    n = min(len(run.time), len(ref.time)) if upto is None else upto
    if n <= 0:
        return 0.0, 0.0
    return (float(np.abs(run["truth/q"][:n] - ref["truth/q"][:n]).max()),
            float(np.abs(run["observer/theta_hat"][:n] - ref["observer/theta_hat"][:n]).max()))


def _judged(run, ref) -> tuple[str, float, float, int | None, int | None]:
    """(kind, q error, theta_hat error, run's steps, ref's steps) of ``run`` against ``ref``,
    ``kind`` one of ``completed``, ``diverged``, ``split`` (see ``verdict``); steps None for a
    completed run."""
    completed = robobs.Outcome.COMPLETED
    a, b = (None if r.outcome is completed else len(r.time) for r in (run, ref))
    if a is None and b is None:
        return ("completed", *errors(run, ref), a, b)
    kind = "diverged" if a is not None and b is not None and abs(a - b) <= SLACK else "split"
    return (kind, *errors(run, ref, min(len(run.time), len(ref.time)) - SLACK), a, b)


def conditioned(ref, tight) -> bool:
    """Whether the reference ``ref`` is good to a tenth of the bar where a run is judged
    against it: ``tight``, the same reference at tenfold tighter tolerances, ends as it does
    (completed, or diverged within ``SLACK`` steps) and stays within a tenth of the bar of it
    (up to ``SLACK`` steps before a divergence)."""
    kind, q_err, theta_err, _, _ = _judged(tight, ref)
    return kind != "split" and max(q_err, theta_err) < BAR / 10


def verdict(run, ref, conditioned: bool = True) -> dict:
    """How ``run`` fares against the reference run ``ref`` of the same scenario.

    ``kind``: ``completed`` (both completed: judged at every step), ``diverged`` (both
    diverged within ``SLACK`` steps of each other: judged up to ``SLACK`` steps before the
    earlier divergence, since the last steps of a blow-up follow an unbounded solution whose
    absolute error no integrator bounds), ``split`` (one diverged, the other not, or not within
    ``SLACK`` steps: a miss) or ``ill-conditioned`` (``conditioned`` is false: the reference
    itself is not good to a tenth of the bar, see ``conditioned``, so nothing is judged; the
    errors are kept for the record, and ``ref_kind`` says how the runs ended). ``ok``: within
    the bar where judged."""
    kind, q_err, theta_err, a, b = _judged(run, ref)
    out = {"kind": kind if conditioned else "ill-conditioned", "q_err": q_err,
           "theta_err": theta_err, "steps": a, "ref_steps": b}
    if not conditioned:
        return {**out, "ref_kind": kind, "ok": True}
    return {**out, "ok": kind != "split" and max(q_err, theta_err) < BAR}
