"""Speed of the testbench, as ratios against raw MuJoCo stepping measured in the same process.

    python benchmarks/bench.py loop  [--json] [--repeat N]
    python benchmarks/bench.py cli   [--json] [--repeat N]
    python benchmarks/bench.py sweep [--json] [--runs N]
    python benchmarks/bench.py all   [--json]

loop:  the paper scenario (20 s) in one process, in --repeat rounds: raw MuJoCo physics
       alone (same model, integrator and substeps, the run's torques replayed with mj_step),
       the full loop without recording, the full loop with recording; the same for the Panda
       scenario (without recording), and the Panda's loop around a plug-in that replays its
       torques (the loop's own cost at 7 joints, no controller arithmetic); then a 200 s
       paper run with recording against the same run without. Each round runs every measure
       once, in turn; a ratio is the median over the rounds of the ratio within a round.
cli:   the whole `robobs run scenarios/paper.yaml` process against a bare
       `python -c "import mujoco, numpy, rerun, yaml"`, in alternating runs; the ratio.
sweep: runs per second of a sweep of --runs paper-scenario runs without recordings, at 1 and
       2 workers (lockstep batches, see robobs.lockstep), and at 2 workers one run at a time,
       against the raw floor of issue 11: one mujoco.batch.Batch with nthread=2 stepping the
       same runs with a held control (ratios sweep/floor); the same sweep with the controller
       whose model is MuJoCo's (controller.known removed) at 2 workers. The floor is measured
       before each sweep and after the last; each sweep is compared with the mean of the two
       floors beside it.
Each reports the trajectory error against the scipy reference integration of eq. (38)
(robobs.ode_plant), so a speed-up that costs accuracy shows at once.

These are measurements, not tests: nothing here fails on a slow machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import mujoco
import numpy as np

import robobs
from robobs import sweep as sw
from robobs.ode_plant import ODEPlant
from robobs.plant import MujocoPlant

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper.yaml"
PANDA = ROOT / "scenarios" / "panda.yaml"
#: the benchmarks keep the physics fixed (the shipped scenario chooses its substeps, auto), so
#: their ratios stay comparable with earlier measurements
FIXED = {"physics_substeps": 2}


def _clock(fn):
    """``fn`` as a measure: a call runs it once and returns its wall time (s)."""
    def measure() -> float:
        start = time.perf_counter()
        fn()
        return time.perf_counter() - start
    return measure


def _interleaved(measures: dict, rounds: int) -> dict[str, list[float]]:
    """The times of every measure (name: a call that returns its time) over ``rounds``
    rounds, each round one of each in turn: a machine whose speed drifts (shared, noisy)
    slows the measures of one round alike, so ratios are taken within a round."""
    times: dict[str, list[float]] = {name: [] for name in measures}
    for _ in range(rounds):
        for name, measure in measures.items():
            times[name].append(measure())
    return times


def _ratio(times: dict, over: str, under: str) -> float:
    """The median over the rounds of time[over] / time[under] within each round."""
    return statistics.median(a / b for a, b in zip(times[over], times[under]))


def reference_error(result) -> dict:
    """Max |q - q_ref| (rad) and |theta_hat - ref| (kg) against the scipy reference."""
    s = result.scenario
    ref = robobs.run(s, plant=ODEPlant(s, m1=1.0, l1=1.0, l2=1.0))
    return {"max_q_err": float(np.max(np.abs(result["truth/q"] - ref["truth/q"]))),
            "max_theta_hat_err": float(np.max(np.abs(result["observer/theta_hat"]
                                                     - ref["observer/theta_hat"])))}


def _physics(scenario, result):
    """Raw MuJoCo physics of ``result``'s run as a measure: its torques replayed with mj_step
    on a fresh plant (same model, integrator, timestep, substeps; built before the clock
    starts)."""
    torques = result["control/tau"][:-1].tolist()

    def measure() -> float:
        plant = MujocoPlant(scenario)
        m, d, n = plant.model, plant.data, plant.substeps
        ctrl = d.ctrl
        start = time.perf_counter()
        for tau in torques:
            ctrl[:] = tau
            mujoco.mj_step(m, d, n)
        return time.perf_counter() - start

    return measure


class Replay:
    """A plug-in controller that returns a finished run's torques, step by step: the loop
    around it costs what the loop costs without any controller arithmetic."""

    def __init__(self, torques):
        self._torques, self._i = torques.tolist(), 0

    def step(self, t, y, ref):
        self._i += 1
        return self._torques[self._i - 1]


def bench_loop(repeat: int) -> dict:
    scenario = robobs.load_scenario(PAPER, FIXED)
    result = robobs.run(scenario)
    panda = robobs.load_scenario(PANDA, FIXED)
    panda_result = robobs.run(panda)
    long = robobs.load_scenario(PAPER, {**FIXED, "duration": 200.0})
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "paper.rrd"
        t = _interleaved({
            "physics": _physics(scenario, result),
            "loop": _clock(lambda: robobs.run(scenario)),
            "loop_recording": _clock(lambda: robobs.run(scenario, recording=out)),
            "panda_physics": _physics(panda, panda_result),
            "panda_loop": _clock(lambda: robobs.run(panda)),
            "panda_replay": _clock(lambda: robobs.run(
                panda, controller=Replay(panda_result["control/tau"])))}, repeat)
        long_rounds = max(3, repeat // 2)
        t_long = _interleaved({"long": _clock(lambda: robobs.run(long)),
                               "long_recording": _clock(lambda: robobs.run(long, recording=out))},
                              long_rounds)
    med = {name: statistics.median(v) for name, v in {**t, **t_long}.items()}
    return {"benchmark": "loop", "scenario": str(PAPER.relative_to(ROOT)), "repeat": repeat,
            "steps": scenario.steps, "integrator": MujocoPlant(scenario).integrator,
            "physics_substeps": scenario.physics_substeps,
            "physics_s": med["physics"], "loop_s": med["loop"],
            "loop_recording_s": med["loop_recording"],
            "loop_over_physics": _ratio(t, "loop", "physics"),
            "loop_recording_over_physics": _ratio(t, "loop_recording", "physics"),
            "panda_physics_s": med["panda_physics"], "panda_loop_s": med["panda_loop"],
            "panda_loop_over_physics": _ratio(t, "panda_loop", "panda_physics"),
            "panda_replay_s": med["panda_replay"],
            "panda_replay_over_physics": _ratio(t, "panda_replay", "panda_physics"),
            "paper_200s_s": med["long"], "paper_200s_recording_s": med["long_recording"],
            "paper_200s_rounds": long_rounds,
            "paper_200s_recording_over_without": _ratio(t_long, "long_recording", "long"),
            **reference_error(result)}


def bench_cli(repeat: int) -> dict:
    bare_cmd = [sys.executable, "-c", "import mujoco, numpy, rerun, yaml"]
    robobs_cmd = [sys.executable, "-m", "robobs.cli", "run", str(PAPER),
                  *(f"--set={k}={v}" for k, v in FIXED.items())]
    with tempfile.TemporaryDirectory() as tmp:
        cmd = robobs_cmd + ["-o", str(Path(tmp) / "paper.rrd")]
        t = _interleaved({name: _clock(lambda c=c: subprocess.run(c, check=True,
                                                                    capture_output=True, cwd=tmp))
                          for name, c in (("bare", bare_cmd), ("full", cmd))}, repeat)
        data = robobs.read_recording(Path(tmp) / "paper.rrd")
    bare, full = t["bare"], t["full"]
    scenario = robobs.load_scenario(PAPER, FIXED)
    ref = robobs.run(scenario, plant=ODEPlant(scenario, m1=1.0, l1=1.0, l2=1.0))
    return {"benchmark": "cli", "repeat": repeat, "bare_import_s": statistics.median(bare),
            "robobs_run_s": statistics.median(full),
            "ratio": statistics.median(full) / statistics.median(bare),
            "max_q_err": float(np.max(np.abs(data["truth/q"] - ref["truth/q"])))}


def physics_floor(runs: int) -> float:
    """Runs per second of raw batched MuJoCo physics for ``runs`` paper runs: one
    ``mujoco.batch.Batch`` with nthread=2 stepping them, a control held (the floor of issue 11)."""
    from mujoco import batch

    scenario = robobs.load_scenario(PAPER, FIXED)
    plant = MujocoPlant(scenario)
    b = batch.Batch(plant.model, nsim=runs, nthread=2)
    b.bind("qpos")[:] = plant.data.qpos
    b.bind("qvel")[:] = plant.data.qvel
    b.bind("ctrl")[:] = robobs.run(scenario)["control/tau"][0]
    start = time.perf_counter()
    for _ in range(scenario.steps - 1):
        b.step(nstep=plant.substeps)
    return runs / (time.perf_counter() - start)


def _sweep_runs_per_s(spec, path: Path, workers: int, runs: int) -> tuple[float, list]:
    start = time.perf_counter()
    rows = sw.run_sweep(spec, path, workers)
    return runs / (time.perf_counter() - start), rows


def bench_sweep(runs: int, model_runs: int) -> dict:
    spec = sw.Sweep(PAPER, PAPER, FIXED, "grid", {"seed": list(range(runs))}, name="bench")
    out: dict = {"benchmark": "sweep", "runs": runs}
    single = sw.run_job(sw.Job(0, str(PAPER), FIXED, {"seed": 0}))   # runner.run, one run
    # the floor is measured before every sweep and after the last: each sweep is compared
    # with the mean of the two beside it in time (the machine's speed drifts)
    floors = [physics_floor(runs)]

    def against_floor(rate: float) -> float:
        floors.append(physics_floor(runs))
        return rate / statistics.mean(floors[-2:])

    with tempfile.TemporaryDirectory() as tmp:
        for workers, lockstep in ((1, True), (2, True), (2, False)):
            label = f"{workers}_workers" + ("" if lockstep else "_one_by_one")
            saved = sw.BATCH
            sw.BATCH = saved if lockstep else 1          # batches of one: no lockstep
            try:
                out[f"batches_{label}"] = len(sw._batches(list(range(runs)), workers))
                rate, rows = _sweep_runs_per_s(spec, Path(tmp) / f"{label}.csv", workers, runs)
            finally:
                sw.BATCH = saved
            out[f"runs_per_s_{label}"] = rate
            out[f"over_floor_{label}"] = against_floor(rate)
            # every run is the paper scenario (no noise: the seed changes nothing): each row's
            # metrics must equal the single run's, bit for bit
            same = all(r.get(k) == single.get(k) for r in rows for k in single
                       if k not in ("run", "seed", "wall_s"))
            out[f"rows_equal_single_run_{label}"] = same
        if model_runs:
            model = {**FIXED, "controller.known": None}   # the controller's model from MuJoCo
            spec = sw.Sweep(PAPER, PAPER, model, "grid", {"seed": list(range(model_runs))},
                            name="model")
            rate, rows = _sweep_runs_per_s(spec, Path(tmp) / "model.csv", 2, model_runs)
            out["model_controller_runs"] = model_runs
            out["model_controller_runs_per_s_2_workers"] = rate
            out["model_controller_over_floor_2_workers"] = against_floor(rate)
            out["model_controller_outcomes"] = sorted({r["outcome"] for r in rows})
    out["floor_runs_per_s"] = statistics.median(floors)     # for the record: each ratio has its own
    out["floors_runs_per_s"] = floors
    result = robobs.run(robobs.load_scenario(PAPER, FIXED))
    out.update(reference_error(result))
    return out


def machine() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
    except (OSError, StopIteration):
        pass
    return {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
            "mujoco": mujoco.__version__, "robobs": robobs.__version__}


def _table(result: dict) -> str:
    width = max(len(k) for k in result)
    lines = []
    for k, v in result.items():
        if isinstance(v, float):
            v = f"{v:.3e}" if "err" in k else f"{v:.3f}"
        lines.append(f"{k:<{width}}  {v}")
    return "\n".join(lines)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("which", choices=["loop", "cli", "sweep", "all"])
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--repeat", type=int, default=5, help="runs per measurement (median)")
    p.add_argument("--runs", type=int, default=200, help="runs in the sweep benchmark")
    p.add_argument("--model-runs", type=int, default=200,
                   help="runs of the sweep with the MuJoCo-model controller (0: none)")
    args = p.parse_args()
    todo = ["loop", "cli", "sweep"] if args.which == "all" else [args.which]
    results = {}
    for name in todo:
        results[name] = {"loop": lambda: bench_loop(args.repeat), "cli": lambda: bench_cli(args.repeat),
                         "sweep": lambda: bench_sweep(args.runs, args.model_runs)}[name]()
    if args.json:
        obj = results[todo[0]] if len(todo) == 1 else results
        print(json.dumps({**obj, "machine": machine()} if len(todo) == 1 else
                         {**obj, "machine": machine()}, indent=2))
    else:
        print("machine: " + ", ".join(f"{k} {v}" for k, v in machine().items()))
        for name, result in results.items():
            print(f"\n[{name}]\n{_table(result)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
