"""MuJoCo against the independent reference (robobs.ode_plant) on random paper-derived scenarios.

    python benchmarks/accuracy_random.py [--seeds 0:300 | 697,0:300] [--variants auto,fixed2] [--workers 2]

Each seed is a scenario from tests/random_scenarios.py (paper.yaml with only gains, payload,
estimates, events and the reference changed). Every variant runs it on the MuJoCo plant and
is compared, at every step, with the scipy DOP853 integration of eq. (38) (rtol 1e-12,
atol 1e-13) in q (rad) and theta_hat (kg), against the bar of 1e-6. A variant is ``auto``
(the defaults), ``fixedN`` (N substeps) or ``tolX`` (auto with ``plant.tolerance: X``).

How runs are judged:

* first the reference itself: it must be good to a tenth of the bar where it judges, i.e.
  move by less than 1e-7 when its tolerances are tightened tenfold (rtol 1e-13), and end the
  same way (``random_scenarios.conditioned``). If not, the loop amplifies errors so much that
  no reference answers it to the bar: such a run is ILL-CONDITIONED, counted apart (with its
  errors against the rtol-1e-12 reference, for the record), whether it completed or diverged.
  Measured (seeds 0:900): seed 690's references at rtol 1e-11, 1e-12, 1e-13 spread by 1.3e-6
  to 2.5e-6 kg, and MuJoCo at 32 and 128 fixed substeps by 7.5e-6 and 2.1e-5 from the
  tightest: more resolution does not converge, an error of 1e-12 grows to 1e-5 between 14 and
  18 s; seed 509's spread 6.3e-7 (rtol 1e-12 against 1e-13) and 2e-5 (1e-11); seed 64
  diverges at step 974 on every plant, and its rtol-1e-12 reference is 9e-6 from the tight one
  two steps before, where MuJoCo (auto) is within 4.5e-7 of the tight one; seeds 163 and 553
  likewise (their references 1.2e-5 and 1.3e-5 kg apart in theta_hat before the divergence).
* completed on both plants: the bar at every step.
* diverged on both (a divergence is a result, but it cannot be compared sample by sample):
  they AGREE if they diverge within 2 control steps of each other and every step up to 2 steps
  before the earlier divergence is within the bar (the last steps before a blow-up are steps of
  an unbounded solution, whose absolute error no integrator bounds); otherwise they PART WAYS,
  a miss.
* diverged on one plant only, or more than 2 steps apart: a miss (SPLIT).

(``random_scenarios.verdict``.)

Printed: one line per variant (physics counted in substeps over the completed runs, checking
included), its misses, and the paper scenario's cost.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

import robobs                                               # noqa: E402
from robobs.ode_plant import ODEPlant                       # noqa: E402
from robobs.plant import MujocoPlant                        # noqa: E402
from random_scenarios import BAR, conditioned, random_overrides, verdict  # noqa: E402

PAPER = ROOT / "scenarios" / "paper.yaml"


def _variant(name: str) -> dict:
    if name == "auto":
        return {}
    if name.startswith("fixed"):
        return {"physics_substeps": int(name[5:])}
    if name.startswith("tol"):
        return {"plant.tolerance": float(name[3:])}
    raise SystemExit(f"unknown variant {name!r}")


def one(job) -> list[dict]:
    seed, variants = job
    overrides = random_overrides(seed) if seed >= 0 else {}     # seed -1: the paper itself
    scenario = robobs.load_scenario(PAPER, overrides)
    ref = robobs.run(scenario, plant=ODEPlant(scenario, m1=1.0, l1=1.0, l2=1.0))
    tight = robobs.run(scenario, plant=ODEPlant(scenario, m1=1.0, l1=1.0, l2=1.0,
                                                rtol=1e-13, atol=1e-14))
    ok_reference = conditioned(ref, tight)
    rows = []
    for name in variants:
        s = robobs.load_scenario(PAPER, {**overrides, **_variant(name)})
        plant = MujocoPlant(s)
        run = robobs.run(s, plant=plant)
        info = plant.physics_properties()
        taken = info["physics_substeps_taken"] if info else (len(run.time) - 1) * s.physics_substeps
        rows.append({"seed": seed, "variant": name, **verdict(run, ref, ok_reference),
                     "substeps": taken, "checking": info.get("physics_substeps_checking", 0),
                     "check_cost": info.get("physics_check_cost", 0.0),
                     "estimate": info.get("physics_error_estimate")})
    return rows


def round_2(x: float) -> float:
    """``x`` to two significant digits (for printing)."""
    return float(f"{x:.1e}")


def _seeds(text: str) -> list[int]:
    """``first:last`` (last excluded), or seeds separated by commas, or both: ``697,0:300``
    (each seed once, in the order given)."""
    seeds: list[int] = []
    for part in text.split(","):
        lo, _, hi = part.partition(":")
        seeds += range(int(lo), int(hi)) if hi else [int(lo)]
    return list(dict.fromkeys(seeds))


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seeds", default="0:300",
                   help="first:last (last excluded), or seeds and ranges separated by commas")
    p.add_argument("--variants", default="auto,fixed2", help="comma-separated: auto, fixedN, tolX")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--json", help="also write every row to this JSON-lines file, as it comes")
    args = p.parse_args()
    seeds = _seeds(args.seeds)
    variants = args.variants.split(",")
    jobs = [(s, variants) for s in [-1, *seeds]]
    rows = []
    out = open(args.json, "w") if args.json else None    # row by row: a cut run keeps its rows
    with multiprocessing.Pool(args.workers) as pool:
        for rs in pool.imap(one, jobs):
            rows += rs
            if out:
                out.write("".join(json.dumps(r) + "\n" for r in rs))
                out.flush()
    if out:
        out.close()
    print(f"{len(seeds)} random scenarios (seeds {args.seeds}); bar {BAR:g} rad and kg at every step")
    for name in variants:
        mine = [r for r in rows if r["variant"] == name and r["seed"] >= 0]
        kinds = {k: [r for r in mine if r["kind"] == k]
                 for k in ("completed", "ill-conditioned", "diverged", "split")}
        done = kinds["completed"]
        worst = max(done, key=lambda r: max(r["q_err"], r["theta_err"]), default=None)
        missed = sorted(((max(r["q_err"], r["theta_err"]), r["seed"]) for r in done if not r["ok"]),
                        reverse=True)
        paper = next(r for r in rows if r["variant"] == name and r["seed"] == -1)
        print(f"{name:>9}: {len(done)} completed: {len(missed)} miss the bar "
              f"{[f'seed {s}: {e:.1e}' for e, s in missed[:8]]}, worst "
              f"{max(worst['q_err'], worst['theta_err']) if worst else 0:.1e} (seed "
              f"{worst['seed'] if worst else '-'}), physics {sum(r['substeps'] + r['checking'] for r in done)} "
              f"substeps, largest check cost {max((r['check_cost'] for r in done), default=0):.3f}; "
              f"{len(kinds['ill-conditioned'])} ill-conditioned "
              f"{[(r['seed'], r['ref_kind'], round_2(max(r['q_err'], r['theta_err']))) for r in kinds['ill-conditioned']]}; "
              f"{len(kinds['diverged'])} diverged on both ({sum(not r['ok'] for r in kinds['diverged'])} "
              f"part ways first); {len(kinds['split'])} on one plant only; paper: "
              f"{paper['substeps']} + {paper['checking']} substeps, error "
              f"{max(paper['q_err'], paper['theta_err']):.1e}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
