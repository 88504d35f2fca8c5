"""The paper's stability conditions, evaluated for a scenario: Theorem 1, (33), (37).

Calugi, Robertsson, Johansson, IROS 2002, sections 4-5. For the two-link arm of eq. (38) with
the scenario's true payload m2 (the theorem is about the plant):

- sigma of (8): min over the workspace of lambda_min(K M(q) + M(q) K) / 2. M depends on q2 only,
  so the minimum is over q2 in [-pi, pi] (a dense grid, then a golden-section refinement);
- C_M of Property 3, ||C(q, qdot)|| <= C_M ||qdot||, for the Christoffel factorisation
  C(q, qdot) = h [[-qdot2, -(qdot1 + qdot2)], [qdot1, 0]], h = m2 l1 l2 sin q2 (derived in the
  docs/stability.md; Mdot - 2C is skew for it): C_M = m2 l1 l2 max_{|v| = 1} ||A(v)||_2 with
  A(v) = [[-v2, -(v1 + v2)], [v1, 0]];
- omega_max of (2): the reference's largest speed ||qdot_d|| over the run times (1 + margin),
  or given;
- p of (33): the sum of 1/d_i over all 2n damping gains;
- P = diag(M(q), Gamma^-1) of Theorem 1: p_l, p_u its extreme eigenvalues over the workspace;
- the ball B_e: ||e(0)|| < sqrt(p_l / p_u) ((sigma - beta) / C_M - omega_max), with
  e(0) = (qdot(0) - qdot_hat0, m2 - theta_hat0) for the observer (beta -> 0); for the closed
  loop, whose V (30) also holds z^T z, beta = p / 4 of (37), P = diag(I, M(q), Gamma^-1) and
  e(0) = (z1(0), z2(0), x1_tilde(0), theta_tilde(0)). With Gamma = 0 theta_hat is fixed and
  the parameter block is left out.

Payload events are covered by taking the worst case over every payload of the run (sigma and
p_l at the lightest, C_M and p_u at the heaviest). Assumption (2), ||qdot(t)|| <= omega_max,
is checked on an actual run of the scenario; a run that diverges before breaking the bound
leaves (2) not evaluated (never reported as holding).

For an arm of n joints (``controller.model``, no ``known``) sigma, C_M and p_l, p_u come from
the controller's MuJoCo model with the true payload, as workspace estimates (``workspace``:
sampling overestimates sigma and p_l and underestimates C_M and p_u, so the conditions err
toward holding); the output says so, and gives each condition that holds the margin its verdict
needs. The two-link closed forms above are those estimates' tests.

Plus discrete-time sanity checks the continuous proof does not cover: Delta K < 1 (the factor
I - Delta K of (64)), the step gains Delta (C1 + D1) and Delta (C2 + D2) of the error dynamics
(19), (22) below 1, and no measurement or actuation delay.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from . import reference
from .arm import Trig, TwoLinkArm
from .backstepping import BacksteppingGains
from .controllers.observer_backstepping import Controller
from .scenario import Scenario, ScenarioError

_GRID = 4001   # grid points before the golden-section refinement


def _golden_min(f, a: float, b: float, iters: int = 80) -> tuple[float, float]:
    g = (math.sqrt(5) - 1) / 2
    c, d = b - g * (b - a), a + g * (b - a)
    for _ in range(iters):
        if f(c) < f(d):
            b, d = d, c
            c = b - g * (b - a)
        else:
            a, c = c, d
            d = a + g * (b - a)
    x = (a + b) / 2
    return x, f(x)


def _grid_min(f, lo: float, hi: float) -> tuple[float, float]:
    xs = np.linspace(lo, hi, _GRID)
    vals = np.array([f(x) for x in xs])
    k = int(np.argmin(vals))
    step = xs[1] - xs[0]
    return _golden_min(f, max(lo, xs[k] - step), min(hi, xs[k] + step))


def sym2_eigs(a: float, b: float, d: float) -> tuple[float, float]:
    """Eigenvalues (min, max) of [[a, b], [b, d]]."""
    mean, rad = (a + d) / 2, math.hypot((a - d) / 2, b)
    return mean - rad, mean + rad


def sigma(arm: TwoLinkArm, m2: float, K) -> tuple[float, float]:
    """(sigma of (8), the q2 where it is attained)."""
    k1, k2 = K

    def half_lmin(q2: float) -> float:
        m11, m12, m22 = arm.mass_matrix(Trig.of(0.0, q2), m2)
        return sym2_eigs(2 * k1 * m11, (k1 + k2) * m12, 2 * k2 * m22)[0] / 2

    q2, value = _grid_min(half_lmin, -math.pi, math.pi)
    return value, q2


def c_m(arm: TwoLinkArm, m2: float) -> float:
    """C_M of Property 3 for the Christoffel factorisation (see the module docstring)."""
    def neg_norm(phi: float) -> float:     # largest singular value of A(v), v = (cos, sin)
        v1, v2 = math.cos(phi), math.sin(phi)
        frob2, det = v2 * v2 + (v1 + v2) ** 2 + v1 * v1, (v1 + v2) * v1
        return -math.sqrt((frob2 + math.sqrt(max(frob2 * frob2 - 4 * det * det, 0.0))) / 2)

    _, value = _grid_min(neg_norm, 0.0, math.pi)
    return m2 * arm.l1 * arm.l2 * -value


def christoffel_c(arm: TwoLinkArm, m2: float, q, qdot) -> np.ndarray:
    """C(q, qdot) of the Christoffel factorisation: C qdot is the vector of eq. (38)."""
    h = m2 * arm.l1 * arm.l2 * math.sin(q[1])
    return h * np.array([[-qdot[1], -(qdot[0] + qdot[1])], [qdot[0], 0.0]])


def inertia_bounds(arm: TwoLinkArm, m2: float) -> tuple[float, float]:
    """min over q of lambda_min(M(q)), max over q of lambda_max(M(q))."""
    lo = _grid_min(lambda q2: sym2_eigs(*arm.mass_matrix(Trig.of(0.0, q2), m2))[0],
                   -math.pi, math.pi)[1]
    hi = -_grid_min(lambda q2: -sym2_eigs(*arm.mass_matrix(Trig.of(0.0, q2), m2))[1],
                    -math.pi, math.pi)[1]
    return lo, hi


@dataclass(frozen=True)
class Check:
    name: str
    value: str
    holds: bool | None       # None: information only, or not evaluated
    meaning: str
    evaluated: bool = True   # False: a condition that could not be checked (see meaning)


def evaluate(scenario: Scenario, omega_max: float | None = None,
             margin: float = 0.2) -> list[Check]:
    """Every quantity and condition, in the order ``robobs check`` prints them."""
    from .runner import run, truth_theta

    spec = scenario.controller
    label = str(scenario.source)
    if not isinstance(spec, Controller):
        raise ScenarioError(f"{label}: controller.type: robobs check applies to "
                            f"observer_backstepping, got {spec.type}")
    if omega_max is not None and not (math.isfinite(omega_max) and omega_max > 0):
        raise ScenarioError(f"--omega-max: must be a finite number > 0, got {omega_max}")
    if not (math.isfinite(margin) and margin >= 0):
        raise ScenarioError(f"--margin: must be a finite number >= 0, got {margin}")
    m2 = scenario.plant.payload_mass
    payloads = [m2] + [e.payload_mass for e in scenario.events]
    dt = scenario.control_period
    gains = BacksteppingGains.from_design(spec.C1, spec.C2, spec.d, spec.K)
    sampled = spec.known is None
    if sampled:                      # n joints: the controller's MuJoCo model, estimates
        sig, sig_at, cm, m_lo, m_hi, count = _sampled(spec, payloads)
    else:                            # the two-link closed form of eq. (38)
        k = spec.known
        arm = TwoLinkArm(m1=k.m1, l1=k.l1, l2=k.l2, g=k.g)
        sig, q2_min = min((sigma(arm, m, spec.K) for m in payloads), key=lambda x: x[0])
        cm = max(c_m(arm, m) for m in payloads)
        bounds = [inertia_bounds(arm, m) for m in payloads]
        m_lo, m_hi = min(b[0] for b in bounds), max(b[1] for b in bounds)
        sig_at = f"q2 = {q2_min:.4f} rad"
    qd, qdot_d, _ = reference.trajectory(scenario.reference, dt, scenario.steps)
    if omega_max is None:
        fastest = max(float(np.max(np.linalg.norm(qdot_d, axis=1))),
                      float(np.linalg.norm(scenario.plant.qdot0)))
        omega_max = fastest * (1 + margin)
        omega_note = f"max(||qdot_d||, ||qdot(0)||) x {1 + margin:g}"
    else:
        omega_note = "given"
    p = float(np.sum(1.0 / np.asarray(spec.d)))
    # theta: one mass per unknown body (the payload's m2, the others' the plant MJCF's); Gamma
    # diagonal, and an entry with Gamma_k = 0 is fixed: left out of P and e(0)
    true = np.array([m2 if t is None else t for t in truth_theta(scenario)])
    gammas = np.broadcast_to(np.asarray(spec.Gamma, dtype=float), true.shape)
    adapting = gammas > 0
    adaptive = bool(adapting.any())
    blocks = [m_lo, m_hi] + (1.0 / gammas[adapting]).tolist()
    p_l, p_u = min(blocks), max(blocks)
    x_tilde0 = np.asarray(scenario.plant.qdot0) - np.asarray(spec.qdot_hat0)
    theta_tilde0 = true - np.broadcast_to(np.asarray(spec.theta_hat0, dtype=float), true.shape)
    theta_part = float(np.sum(theta_tilde0[adapting] ** 2))
    e0 = math.sqrt(float(x_tilde0 @ x_tilde0) + theta_part)
    z1 = np.asarray(scenario.plant.q0) - qd[0]
    z2 = np.asarray(spec.qdot_hat0) - (-(gains.C1 + gains.D1) * z1 + qdot_d[0])
    e0_cl = math.sqrt(float(z1 @ z1 + z2 @ z2) + e0 * e0)
    p_l_cl, p_u_cl = min(1.0, p_l), max(1.0, p_u)
    r_obs = math.sqrt(p_l / p_u) * (sig / cm - omega_max)
    r_cl = math.sqrt(p_l_cl / p_u_cl) * ((sig - p / 4) / cm - omega_max)
    need37 = cm * omega_max + cm * float(np.linalg.norm(x_tilde0)) + p / 4
    delay, latency = scenario.sensor.delay_steps, scenario.plant.actuation_delay_steps
    result = run(scenario)
    qdot_run = result["truth/qdot"]
    v_run = float(np.max(np.linalg.norm(qdot_run, axis=1))) if len(qdot_run) else math.nan
    payload_note = (f"true payload {m2:g} kg" if len(payloads) == 1 else
                    f"worst over the payloads {', '.join(f'{m:g}' for m in payloads)} kg")
    tilde = ", ".join(f"{x:g}" for x in theta_tilde0[adapting])
    theta_note = ("Gamma = 0: theta_hat fixed, left out" if not adaptive else
                  f"theta_tilde(0) = {tilde} kg" if len(true) == 1 else
                  f"theta_tilde(0) = [{tilde}] kg (the unknown bodies with Gamma > 0)")
    checks = [
        Check("sigma (8)", f"{sig:.6g}", None, f"min over q of lambda_min(KM + MK)/2, at "
                                              f"{sig_at} ({payload_note})"),
        Check("C_M (Property 3)", f"{cm:.6g}", None, "||C(q, qdot)|| <= C_M ||qdot||, "
                                                     "Christoffel factorisation"),
        Check("omega_max (2)", f"{omega_max:.6g} rad/s", None, omega_note),
        _in_a_run(result, v_run, omega_max),
        Check("p (33)", f"{p:.6g}", None, "sum of 1/d_i over all 2n damping gains"),
        Check("p_l, p_u (10)", f"{p_l:.6g}, {p_u:.6g}", None,
              "extreme eigenvalues of diag(M(q), 1/Gamma)" if adaptive else
              "extreme eigenvalues of M(q)"),
        Check("||e(0)|| (9)", f"{e0:.6g}", None, f"x1_tilde(0) = {x_tilde0.tolist()}, "
                                                 + theta_note),
        Check("(11) sigma > C_M omega_max", f"{sig:.6g} vs {cm * omega_max:.6g}",
              sig > cm * omega_max, "Theorem 1 (beta -> 0): the observer's region is not empty"),
        Check("B_e radius, Theorem 1", f"{r_obs:.6g}", r_obs > e0,
              f"||e(0)|| = {e0:.4g} must be below it (beta -> 0)"),
        Check("(37) at t = 0", f"{sig:.6g} vs {need37:.6g}", sig > need37,
              "sigma > C_M omega_max + C_M ||x1_tilde(0)|| + p/4 (closed loop: Vdot <= 0)"),
        Check("B_e radius, closed loop", f"{r_cl:.6g}", r_cl > e0_cl,
              f"beta = p/4, P = diag(I, M, 1/Gamma); ||(z(0), e(0))|| = {e0_cl:.4g} must be "
              f"below it"),
        # with K = k I, sigma = k min_q lambda_min(M): (37) at t = 0 holds for k > need37 / m_lo
        Check("K = k I needed for (37)", f"k > {need37 / m_lo:.4g} 1/s", None, f"the smallest uniform observer gain meeting (37) at t = 0 "
                             f"(scenario: K = {list(spec.K)})"),
        Check("Delta K < 1", f"{_fmt(dt * np.asarray(spec.K))}",
              bool(np.all(dt * np.asarray(spec.K) < 1)), "the factor I - Delta K of (64) "
                                                         "stays in (0, 1)"),
        Check("Delta (C1 + D1) < 1", f"{_fmt(dt * (gains.C1 + gains.D1))}",
              bool(np.all(dt * (gains.C1 + gains.D1) < 1)), "step gain of the z1 dynamics (19)"),
        Check("Delta (C2 + D2) < 1", f"{_fmt(dt * (gains.C2 + gains.D2))}",
              bool(np.all(dt * (gains.C2 + gains.D2) < 1)), "step gain of the z2 dynamics (22)"),
        Check("measurement delay", f"{delay} steps ({delay * dt:g} s)", delay == 0,
              "the proof assumes none (and none of what 'not checked' names)"),
        Check("actuation delay", f"{latency} steps ({latency * dt:g} s)", latency == 0,
              "the proof assumes the torque acts when it is computed"),
    ]
    if not sampled:
        return checks
    sides = {"(11) sigma > C_M omega_max": (sig, cm * omega_max), "B_e radius, Theorem 1":
             (r_obs, e0), "(37) at t = 0": (sig, need37), "B_e radius, closed loop": (r_cl, e0_cl)}
    return [_as_estimate(c, sides.get(c.name), count) for c in checks]


def _sampled(spec: Controller, payloads) -> tuple:
    """(sigma, where, C_M, p_l of M, p_u of M, states sampled): ``workspace``'s estimates on
    the controller's model with its payload body at the run's payloads."""
    from . import workspace
    from .nominal import NominalModel
    from .plant import compiled_mjcf

    where = f"controller.model {spec.model}"
    model = NominalModel(spec.model, (spec.payload_body,), where=where)
    m = compiled_mjcf(spec.model, where)
    box = workspace.workspace(model, m)
    sig = workspace.sigma(model, payloads, spec.K, box)
    low, high = workspace.inertia_bounds(model, payloads, box)
    cm = workspace.c_m(model, payloads, box)
    free = workspace.unranged_slides(m)
    at = f"q = {_fmt(sig.q)} rad" + (
        f"; the slide joint{'s' * (len(free) > 1)} {', '.join(free)} without a range sampled "
        f"over [-pi, pi] m: give {'them' if len(free) > 1 else 'it'} a range in the MJCF"
        if free else "")
    return (float(sig.value), at, float(cm.value), float(low.value), float(high.value),
            (sig.samples, cm.samples))


#: the checks whose values are workspace estimates, and what sampling does to them
_ESTIMATED = {"sigma (8)": "an estimate, sampling overestimates it",
              "C_M (Property 3)": "an estimate, sampling underestimates it",
              "p_l, p_u (10)": "estimates, sampling over- / underestimates them",
              "K = k I needed for (37)": "from the estimate of min lambda_min(M)"}


def _as_estimate(c: Check, sides: tuple[float, float] | None, count: tuple[int, int]) -> Check:
    """``c`` with the n-joint estimates said: which values are sampled and, for a condition
    lhs > rhs (``sides``), the margin its verdict needs. Sampling errs toward the conditions
    holding (sigma and p_l high, C_M and p_u low: the left sides high, the right sides low): a
    condition that fails on the estimates fails on the true values; one that holds does so
    for the true values if their sampling errors together move the sides by less than the
    margin (lhs - rhs) / lhs."""
    if c.name in _ESTIMATED:
        n_sig, n_cm = count
        states = (f"{n_cm} states" if c.name.startswith("C_M") else f"{n_sig} states")
        return Check(c.name, c.value, c.holds, f"{c.meaning}; {_ESTIMATED[c.name]} "
                                               f"(best of {states} sampled, refined)")
    if sides is None or c.holds is None:
        return c
    if c.holds:
        lhs, rhs = sides
        note = (f"on estimates: holds by a margin of {100 * (lhs - rhs) / lhs:.3g} % of its "
                f"left side; the sampling errors of both sides together must stay below it")
    else:
        note = "on estimates that err toward holding: fails for the true values too"
    return Check(c.name, c.value, c.holds, f"{c.meaning}; {note}")


def _in_a_run(result, v_run: float, omega_max: float) -> Check:
    """Assumption (2) on a run: holds or fails on a completed run; fails on a diverged one if
    the bound broke before the divergence, is not evaluated otherwise (the run stopped)."""
    name, value = "(2) in a run", f"max ||qdot|| = {v_run:.4g} rad/s"
    if result.diverged_at is None or v_run > omega_max:
        return Check(name, value, v_run <= omega_max, f"the velocity bound assumed, on a run "
                                                      f"of the scenario ({result.outcome.value})")
    before = f"up to then {value}" if math.isfinite(v_run) else "no step before it"
    return Check(name, "not evaluated", None, f"the run diverged at t = "
                                              f"{result.diverged_at:.2f} s ({result.reason}); "
                                              f"{before}", evaluated=False)


def _fmt(x) -> str:
    return "[" + ", ".join(f"{v:.4g}" for v in x) + "]"
