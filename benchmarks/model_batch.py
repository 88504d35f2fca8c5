"""Cost per run-step of the MuJoCo-model controller over a batch of runs, against the plants'.

    python benchmarks/model_batch.py [--runs 200] [--steps 300] [--repeat 5] [--json]

For the paper two-link arm (scenarios/paper.yaml on its MuJoCo model, ``known: null``) and the
Panda (scenarios/panda.yaml), 2 RK4 substeps of 5 ms: R runs (theta_hat0 and the true payload
differ per run) in closed loop, the plants in one ``mujoco.batch.Batch`` on 2 threads, the
controller ``model_controller.BatchModelObserverBackstepping`` (its nominal model a second
Batch, on 1 and on 2 threads). Per control step, the controller's time (``step`` and
``inertia_definite``, of which its Batch ``forward``) and the plants' ``step`` are timed apart; each figure is the median over
--repeat closed loops of --steps steps, divided by R: microseconds per run-step. The ratio
plant / (plant + controller) bounds what a loop with this controller can reach against raw
batched physics (the sweep target: at least 0.65x).

These are measurements, not tests: nothing here fails on a slow machine. The machine is shared;
the load average is printed with the figures.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from pathlib import Path

import mujoco
import numpy as np
from mujoco import batch

import robobs
from robobs import reference
from robobs.controllers import ReferenceSample
from robobs.model_controller import BatchModelObserverBackstepping
from robobs.plant import MujocoPlant

ROOT = Path(__file__).resolve().parents[1]
CASES = {"two_link": ("paper.yaml", {"controller.known": None}),
         "panda": ("panda.yaml", {})}


def _scenarios(case: str, runs: int, steps: int):
    name, overrides = CASES[case]
    base = {**overrides, "physics_substeps": 2, "duration": steps * 0.01}
    return [robobs.load_scenario(ROOT / "scenarios" / name, {
        **base, "controller.theta_hat0": 0.5 + 0.5 * k / runs,
        "plant.payload_mass": 1.0 + k / runs}) for k in range(runs)]


def closed_loop(scenarios, nthread_controller: int) -> dict:
    """One closed loop of every scenario at once; seconds spent per part, summed over steps."""
    steps = scenarios[0].steps
    plant = MujocoPlant(scenarios[0])             # the plant's compiled model and options
    plants = batch.Batch(plant.model, nsim=len(scenarios), nthread=2)
    plants.body(scenarios[0].plant.payload_body).mass = np.array(
        [[s.plant.payload_mass] for s in scenarios])
    plants.set_const()                            # overwrites qpos: the state is set after
    qpos, ctrl = plants.bind("qpos"), plants.bind("ctrl")
    qpos[:] = plant.data.qpos
    plants.forward()
    traj = [reference.trajectory(s.reference, s.control_period, steps) for s in scenarios]
    ref = np.stack([np.stack(t) for t in traj], axis=2)          # (3, steps, R, n)
    controller = BatchModelObserverBackstepping([s.controller for s in scenarios],
                                                [s.control_period for s in scenarios],
                                                nthread_controller)
    nominal = controller.model._batch
    forward = nominal.forward
    spent = {"forward": 0.0}

    def timed_forward(*args, **kwargs):
        start = time.perf_counter()
        forward(*args, **kwargs)
        spent["forward"] += time.perf_counter() - start

    nominal.forward = timed_forward               # the controller's MuJoCo share, timed apart
    t_ctrl = t_plant = 0.0
    for i in range(steps):
        start = time.perf_counter()
        tau = controller.step(None, qpos.copy(), ReferenceSample(*ref[:, i]))
        controller.inertia_definite()             # the loop asks every step
        mid = time.perf_counter()
        ctrl[:] = tau
        plants.step(nstep=2)
        end = time.perf_counter()
        t_ctrl += mid - start
        t_plant += end - mid
    assert np.isfinite(qpos).all() and not controller.singular.any()
    return {"controller": t_ctrl, "forward": spent["forward"], "plant": t_plant,
            "theta_hat_spread": float(np.ptp(controller.observer.theta_hat))}


def bench(case: str, runs: int, steps: int, repeat: int) -> dict:
    scenarios = _scenarios(case, runs, steps)
    out = {"runs": runs, "steps": steps, "n": len(scenarios[0].plant.q0 or ()) or None}
    per = runs * steps * 1e-6                     # seconds -> microseconds per run-step
    for nthread in (1, 2):
        parts = [closed_loop(scenarios, nthread) for _ in range(repeat)]
        med = {k: statistics.median(p[k] for p in parts) / per
               for k in ("controller", "forward", "plant")}
        med["plant_share"] = med["plant"] / (med["plant"] + med["controller"])
        out[f"controller_nthread_{nthread}"] = med
    return out


def machine() -> dict:
    return {"python": platform.python_version(), "mujoco": mujoco.__version__,
            "numpy": np.__version__, "cpus": os.cpu_count(), "machine": platform.machine(),
            "processor": platform.processor() or _cpu_model(), "load": os.getloadavg()}


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return ""


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=200)
    parser.add_argument("--steps", type=int, default=300)
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--case", choices=list(CASES), action="append")
    args = parser.parse_args()
    result = {"machine": machine()}
    for case in args.case or list(CASES):
        result[case] = bench(case, args.runs, args.steps, args.repeat)
    result["load_after"] = os.getloadavg()
    if args.json:
        print(json.dumps(result, indent=2))
        return 0
    print(json.dumps(result["machine"]))
    for case in args.case or list(CASES):
        r = result[case]
        print(f"{case}: R = {r['runs']}, {r['steps']} steps, us per run-step (median of "
              f"{args.repeat})")
        for nthread in (1, 2):
            m = r[f"controller_nthread_{nthread}"]
            print(f"  controller Batch nthread={nthread}: controller {m['controller']:.2f} "
                  f"(MuJoCo forward {m['forward']:.2f}, "
                  f"arithmetic {m['controller'] - m['forward']:.2f})"
                  f"  plants (2 threads) {m['plant']:.2f}  plant share {m['plant_share']:.2f}")
    print(f"load average after: {result['load_after']}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
