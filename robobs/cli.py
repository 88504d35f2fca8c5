"""robobs: run observer-backstepping scenarios against a MuJoCo plant, and read the recordings.

  robobs run SCENARIO.yaml [-o OUT.rrd] [--set dotted.key=value ...] [--after S]
             [--spawn | --connect [URL]] [--realtime]
  robobs inspect RUN.rrd [--json] [--after S]
  robobs export RUN.rrd -o OUT.csv
  robobs compare A.rrd B.rrd [--json] [--after S]
  robobs plot RUN.rrd [MORE.rrd ...] -o FIG.png
  robobs show RUN.rrd
  robobs sweep SWEEP.yaml [-o OUT.csv] [--workers N] [--save-recordings DIR] [--set k=v ...]
               [--executor ray [--address ADDR]]
  robobs sweep SWEEP_OR_SCENARIO.yaml --find-boundary FIELD [--metric M] [--threshold X]
               [--range LO HI] [--tol T] [--set k=v ...]
  robobs compare-controllers SCENARIO.yaml --controllers a,b,c [-o DIR] [--plot FIG.png]
               [--set k=v ...]
  robobs check SCENARIO.yaml [--omega-max W] [--margin F] [--set k=v ...]

Exit status: 0 success; 1 the run diverged (run; the recording up to then is written), a
sweep with runs that gave no result (outcome error or invalid), a boundary search that found
no boundary, or check's conditions not all holding; 2 bad input (one line on stderr; nothing
written); 3 an internal error (a bug); 130 interrupted by Ctrl-C (run: the recording is closed
and left at OUT.rrd.partial)."""

from __future__ import annotations

import argparse
import importlib.util
import json
import math
import os
import signal
import sys
import time
import traceback
from pathlib import Path

import numpy as np
import yaml

from . import metrics
from .export import write_csv
from .outputs import check_output, default_output, partial_path
from .plant import MujocoPlant, torque_motors_note
from .readback import RecordingData, RecordingError, read_recording, unit_for
from .recording import DEFAULT_VIEWER_URL, Live, check_viewer_url, live
from .runner import ORACLES, Outcome, RunInterrupted, episode_end, run
from .scenario import ScenarioError, excerpt, load_scenario, parse_yaml

EXIT_OK, EXIT_DIVERGED, EXIT_BAD_INPUT, EXIT_INTERNAL = 0, 1, 2, 3
EXIT_INTERRUPTED = 130                    # 128 + SIGINT, as a shell reports Ctrl-C

#: s, the default of --after (used when none is given; see ``check_after``)
AFTER = 2.0


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse's own default, minus usage)
        self.exit(EXIT_BAD_INPUT, f"robobs: error: {message}\n")

    def parse_args(self, args=None, namespace=None):
        if not (sys.argv[1:] if args is None else args):   # a bare `robobs`: the usage
            self.print_help(sys.stderr)
            self.exit(EXIT_BAD_INPUT)
        return super().parse_args(args, namespace)


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="robobs", description=__doc__,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    from . import __version__

    p.add_argument("--version", action="version", version=f"robobs {__version__}")
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="run a scenario and write its recording")
    r.add_argument("scenario", type=Path, help="scenario YAML file")
    r.add_argument("-o", "--output", type=Path, default=None,
                   help="recording to write (default: runs/<name>.rrd, with --set: "
                   "runs/<name>@<key>=<value>...rrd)")
    r.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="override a field, value in YAML "
                   "(e.g. --set sensor.delay_steps=2 --set sensor.noise_std=[0.001,0.001])")
    r.add_argument("--after", type=float, default=None, metavar="S",
                   help="settling time excluded from the RMS tracking error (default 2 s)")
    watch = r.add_mutually_exclusive_group()
    watch.add_argument("--spawn", action="store_true",
                       help="open a Rerun viewer and stream the run to it as it happens "
                       "(the recording is still written)")
    watch.add_argument("--connect", nargs="?", const=DEFAULT_VIEWER_URL, default=None,
                       metavar="URL", help="stream the run to a running Rerun viewer "
                       f"(default {DEFAULT_VIEWER_URL})")
    r.add_argument("--realtime", action="store_true",
                   help="pace the run at wall-clock speed, streaming 20 times per simulated "
                   "second (watch the arm move as on the robot)")
    i = sub.add_parser("inspect", help="summary, channels and metrics of a recording")
    i.add_argument("recording", type=Path, help="robobs recording (.rrd) to read")
    i.add_argument("--json", action="store_true", help="one JSON object on stdout")
    i.add_argument("--after", type=float, default=None, metavar="S",
                   help="settling time excluded from the error metrics (default 2 s)")
    e = sub.add_parser("export", help="a recording as CSV, one row per control step")
    e.add_argument("recording", type=Path, help="robobs recording (.rrd) to read")
    e.add_argument("-o", "--output", type=Path, required=True, help="CSV file to write")
    c = sub.add_parser("compare", help="two recordings' metrics side by side, and their "
                                       "largest signal differences")
    c.add_argument("a", type=Path, help="first recording (.rrd)")
    c.add_argument("b", type=Path, help="second recording (.rrd), compared with A at the "
                                        "times both hold")
    c.add_argument("--json", action="store_true", help="one JSON object on stdout")
    c.add_argument("--after", type=float, default=None, metavar="S",
                   help="settling time excluded from the error metrics (default 2 s)")
    f = sub.add_parser("plot", help="the paper's figures 1-3 as one PNG, or several runs "
                                    "overlaid (needs matplotlib)")
    f.add_argument("recording", type=Path, nargs="+",
                   help="robobs recording (.rrd) to plot; several: overlaid, one colour per run")
    f.add_argument("-o", "--output", type=Path, required=True, help="PNG file to write")
    from .sweep import BOUNDARY_METRICS, FILE_FORMAT

    sh = sub.add_parser("show", help="the resolved scenario of a recording as YAML, to save "
                                     "and re-run; warns when an MJCF file it used has changed")
    sh.add_argument("recording", type=Path, help="robobs recording (.rrd) to read")
    w = sub.add_parser("sweep", help="many runs over axes of fields, in parallel; or a "
                                     "boundary search on one field",
                       description="Run a sweep file: one CSV row per run (its axis values,"
                                   "\noutcome, reason and metrics); or search one field's "
                                   "boundary.\n\n" + FILE_FORMAT + _SWEEP_EXIT,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    w.add_argument("sweep", type=Path, help="sweep YAML (or a scenario, for --find-boundary)")
    w.add_argument("-o", "--output", type=Path, default=None,
                   help="CSV to write (default runs/<sweep name>.csv); rows go to "
                        "OUT.csv.partial until the sweep ends")
    w.add_argument("--workers", type=int, default=None, metavar="N",
                   help="worker processes (default: all cores)")
    w.add_argument("--save-recordings", type=Path, default=None, metavar="DIR",
                   help="also write every run's recording into DIR")
    w.add_argument("--executor", choices=("local", "ray"), default="local",
                   help="where the batches run: local, this machine's process pool (default); "
                        "ray, as Ray tasks (pip install 'robobs[ray]')")
    w.add_argument("--address", default=None, metavar="ADDR",
                   help="with --executor ray: a running Ray cluster (host:port, or auto); "
                        "default: a local Ray started for the sweep, --workers CPUs")
    w.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a field of every run (not one of the sweep's axes)")
    w.add_argument("--find-boundary", metavar="FIELD", default=None,
                   help="bisect the numeric FIELD for where runs stop meeting --metric <= "
                        "--threshold")
    w.add_argument("--metric", default="diverged",
                   help="with --find-boundary: an inspect metric (max over joints), or "
                        "'diverged': the run completes (default); one of "
                        + ", ".join(BOUNDARY_METRICS))
    w.add_argument("--threshold", type=float, default=None, metavar="X",
                   help="with --find-boundary: a run passes if its --metric is <= X "
                        "(required unless --metric diverged)")
    w.add_argument("--range", type=float, nargs=2, metavar=("LO", "HI"), default=None,
                   help="with --find-boundary: the bracket to search, passing at one end "
                        "and failing at the other (default: the sweep's axis for FIELD)")
    w.add_argument("--tol", type=float, default=None,
                   help="with --find-boundary: stop when the bracket is this narrow (default "
                        "1 for integers, range/1000 otherwise)")
    cc = sub.add_parser("compare-controllers", help="the same plant, sensor, reference and "
                                                   "events under several controllers")
    cc.add_argument("scenario", type=Path, help="scenario YAML file: its plant, sensor, "
                                                "reference and events")
    cc.add_argument("--controllers", required=True, metavar="A,B,...",
                    help="comma-separated controller types, among: "
                         + ", ".join(controller_choices()))
    cc.add_argument("-o", "--output", type=Path, default=None, metavar="DIR",
                    help="directory for one recording per controller (default runs/)")
    cc.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="override a field of the scenario, value in YAML (as for run)")
    cc.add_argument("--after", type=float, default=None, metavar="S",
                    help="settling time excluded from the error metrics (default 2 s)")
    cc.add_argument("--plot", type=Path, default=None, metavar="FIG.png",
                    help="the runs overlaid, one colour per controller (default: "
                         "DIR/<name>_controllers.png beside the recordings, when matplotlib "
                         "is installed)")
    ck = sub.add_parser("check", help="Theorem 1 and condition (37) for a scenario")
    ck.add_argument("scenario", type=Path, help="scenario YAML file (observer_backstepping)")
    ck.add_argument("--omega-max", type=float, default=None, metavar="W",
                    help="rad/s, the velocity bound of (2) (default: from the reference)")
    ck.add_argument("--margin", type=float, default=0.2,
                    help="margin on the reference's largest speed (default 0.2)")
    ck.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                    help="override a field of the scenario, value in YAML (as for run)")
    return p


def parse_overrides(items: list[str], label: str) -> dict:
    """``KEY=VALUE`` strings to a dict, each value parsed as YAML."""
    out = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ScenarioError(f"{label}: --set {excerpt(item, quoted=True)}: expected "
                                f"KEY=VALUE, e.g. sensor.delay_steps=2")
        try:
            out[key.strip()] = parse_yaml(text)
        except (yaml.YAMLError, ValueError, RecursionError):   # an int of > 4300 digits, or
                                                                # a value nested too deeply
            raise ScenarioError(f"{label}: --set {excerpt(key.strip())}: the value "
                                f"{excerpt(text, quoted=True)} is not valid YAML") from None
    return out


def check_after(after: float | None, duration, label: str) -> float:
    """The ``--after`` to use: ``AFTER`` when none was given; a given one must be a time in
    [0, duration) of the run, since from there on every windowed metric would have no sample
    (and print n/a). The default is not refused for a run of at most 2 s."""
    if after is None:
        return AFTER
    bounded = isinstance(duration, (int, float)) and not isinstance(duration, bool)
    if not (math.isfinite(after) and after >= 0 and (not bounded or after < duration)):
        end = f" and less than the run's duration ({duration:g} s)" if bounded else ""
        raise ScenarioError(f"{label}: --after: must be a number >= 0{end}, got {after:g}")
    return after + 0.0             # -0.0 as 0.0


def warning_lines(events, most: int = 5, last: str = "the run") -> list[str]:
    """A run's warnings as ``robobs run`` and ``inspect`` print them: the first ``most``, each
    with its time and, for an episode (M_hat not definite, a joint limit, contacts), its end
    (or "to the end of ``last``": of a recording cut short, what it holds)."""
    warnings = [k for k, e in enumerate(events) if e.level != "INFO"]
    lines = []
    for k in warnings[:most]:
        end = episode_end(events, k)
        until = "" if end is False else f", until t = {end:.2f} s" if end is not None else \
            f", to the end of {last}"
        lines.append(f"t = {events[k].time:.2f} s: {events[k].text}{until}")
    if len(warnings) > most:
        lines.append(f"... and {len(warnings) - most} more events in the recording")
    return lines


def cmd_run(args) -> int:
    overrides = parse_overrides(args.overrides, str(args.scenario))
    scenario = load_scenario(args.scenario, overrides)
    args.after = check_after(args.after, scenario.duration, str(args.scenario))
    out = args.output or default_output(Path("runs"), scenario.name, overrides, ".rrd")
    check_output(out, ".rrd", "the recording", (args.scenario, scenario.plant.model))
    watch = Live(url=check_viewer_url(args.connect), spawn=args.spawn, realtime=args.realtime)
    with live(watch):
        result = run(scenario, recording=out, overrides=overrides)   # Ctrl-C: see _command
    t, s = result.time, result.signals
    if scenario.controller.type in ORACLES:
        print(f"ORACLE baseline: {scenario.controller.type} is given the true velocity and "
              f"payload")
    print(f"{scenario.name}: {result.outcome.value}, {len(t)} steps, "
          f"{t[-1] if len(t) else 0:.2f} s simulated, real-time factor "
          f"{result.realtime_factor:.0f}x")
    if scenario.plant.torque_motors:                 # what the plant did to the model
        print(f"  {torque_motors_note(scenario.plant.model)}")
    if len(t):
        rms = metrics.tracking_rms(t, s, args.after)
        peak, when = metrics.peak_torque(t, s)
        units = MujocoPlant(scenario).joint_units           # rad or m, per joint
        shown = _vec(rms, 'rad', units=units) if len(t[metrics.window(t, args.after)]) else \
            f"n/a (the run ends at {t[-1]:.2f} s: --after S starts the window earlier)"
        print(f"  RMS tracking error after {args.after:g} s: {shown}")
        theta_hat = s["observer/theta_hat"][-1]     # all NaN: no estimate (a plug-in, a PD)
        if len(theta_hat) == 1 and np.isfinite(theta_hat[0]):
            print(f"  final theta_hat: {theta_hat[0]:.6f} kg "
                  f"(true payload {s['truth/payload_mass'][-1, 0]:g} kg)")
        elif np.isfinite(theta_hat).any():           # one per unknown body
            print(f"  final theta_hat: {_vec(theta_hat, 'kg', '.6f')} "
                  f"(true {_vec(s['truth/theta'][-1], 'kg', 'g')})")
        print(f"  peak |tau|: {_vec(peak, 'Nm', units=units)} at t = "
              f"{_vec(when, 's', '.2f')}")
    for line in warning_lines(result.events):
        print("  " + line)
    print(f"  recording: {out}")
    if result.outcome is Outcome.DIVERGED:
        print(f"robobs: run diverged at t = {result.diverged_at:.2f} s: {result.reason}",
              file=sys.stderr)
        return EXIT_DIVERGED
    return EXIT_OK


def _scenario_of(data: RecordingData) -> dict:
    """The resolved scenario a recording holds, as plain data."""
    return data.scenario


def _duration(data: RecordingData):
    """s, the scenario duration a recording was made with (None if it does not say)."""
    return _scenario_of(data).get("duration")


def describe(data: RecordingData, after: float) -> dict:
    """What ``inspect --json`` prints: provenance, outcome, channels, recomputed metrics."""
    info = data.run_info
    scenario = _scenario_of(data)
    outcome = info.get("outcome") or "unfinished"
    ends = [episode_end(data.events, k) for k in range(len(data.events))]
    return {
        "file": str(data.path),
        "name": scenario.get("name"),
        "complete": data.complete,
        "outcome": outcome,
        "diverged_at_s": info.get("diverged_at") if outcome == "diverged" else None,
        "reason": info.get("reason") or None,
        # diverged because the controller failed (a plug-in's step raised or broke its contract)
        "controller_failed": bool(info.get("controller_failed", False)),
        # the plant's joints in column order and their units (rad, m); null in older recordings
        "joint_names": data.joint_names,
        "joint_units": data.joint_units,
        "steps": int(len(data.step)),
        "last_time_s": float(data.time[-1]) if len(data.time) else None,
        "duration_s": scenario.get("duration"),
        "seed": info.get("seed"),
        "controller": info.get("controller"),
        "oracle": bool(info.get("oracle", False)),
        "integrator": info.get("integrator"),
        "physics_timestep_s": info.get("physics_timestep"),
        "control_period_s": info.get("control_period"),
        # physics_substeps: auto (robobs.error_control): what it chose, found and spent
        "physics_error_control": info.get("physics_error_control"),
        "physics_substeps": info.get("physics_substeps"),
        "physics_tolerance_rad": info.get("physics_tolerance"),
        "physics_substeps_final": info.get("physics_substeps_final"),
        "physics_substeps_max": info.get("physics_substeps_max"),
        "physics_error_estimate_rad": info.get("physics_error_estimate"),
        "physics_check_cost": info.get("physics_check_cost"),
        "overrides": json.loads(info.get("overrides") or "{}"),
        "versions": {k.removesuffix("_version"): v for k, v in info.items()
                     if k.endswith("_version")},
        "channels": {path: {"samples": int(v.shape[0]), "width": int(v.shape[1])}
                     for path, v in data.signals.items()},
        "metrics": metrics.summarize(data.time, data.signals, after, scenario.get("reference")),
        # the run's events: text, level, step and time (s); an episode's warning with its end
        "events": [{"step": e.step, "time_s": e.time, "level": e.level, "text": e.text,
                    **({"until_s": end} if end is not False else {})}
                   for e, end in zip(data.events, ends)],
    }


def cmd_inspect(args) -> int:
    data = read_recording(args.recording)
    d = describe(data, check_after(args.after, _duration(data), str(data.path)))
    if args.json:
        print(json.dumps(d, indent=2))
        return EXIT_OK
    m = d["metrics"]
    outcome = d["outcome"] + (" (the controller failed)" if d["controller_failed"] else "") + (
        f" at t = {d['diverged_at_s']:.2f} s: {d['reason']}" if d["outcome"] == "diverged" else "")
    print(f"{d['file']}: robobs recording of scenario {d['name']!r}")
    upto = (f"read up to step {d['steps'] - 1} (t = {d['last_time_s']:.2f} s) of "
            f"{d['duration_s']} s" if d["steps"] else "no complete step was written")
    if not d["complete"]:
        print(f"  WARNING: the file has no footer: the run was {data.unfinished}; " + upto)
    elif d["outcome"] == "interrupted":
        print("  WARNING: the run was interrupted (Ctrl-C); " + upto)
    partial = partial_path(args.recording)
    if partial.is_file():
        print(f"  note: {partial} also exists: another run to this output was killed or "
              f"interrupted, or is still running")
    print(f"  outcome: {outcome}")
    if d["overrides"]:
        print("  overrides: " + " ".join(f"--set {k}={json.dumps(v)}"
                                         for k, v in d["overrides"].items()))
    print(f"  controller: {d['controller']}" + ("  (ORACLE baseline: given the true velocity "
                                                "and payload)" if d["oracle"] else ""))
    print(f"  {d['steps']} steps, t = 0 .. {_num(d['last_time_s'], '.2f')} s; integrator "
          f"{d['integrator']}, physics timestep {_num(d['physics_timestep_s'], '.6g')} s"
          f"{' at the start' if d['physics_error_control'] == 'auto' else ''}, control period "
          f"{d['control_period_s']} s, seed {d['seed']}")
    if d["physics_error_control"] == "auto":
        print(f"  physics_substeps: auto, tolerance {_num(d['physics_tolerance_rad'], 'g')} rad: "
              f"{_num(d['physics_substeps_final'], 'd')} substeps at the end (at most "
              f"{_num(d['physics_substeps_max'], 'd')}), largest error estimate "
              f"{_num(d['physics_error_estimate_rad'], '.2g')} rad, checks cost "
              f"{_num(d['physics_check_cost'], '.1%')} of the substeps taken")
    elif d["physics_error_control"] == "off":
        print(f"  physics_substeps: {d['physics_substeps']} per control period (no error control)")
    print("  versions: " + ", ".join(f"{k} {v}" for k, v in d["versions"].items()))
    print("  channels: " + ", ".join(f"{p} ({c['samples']} x {c['width']})"
                                     for p, c in d["channels"].items()))
    for line in _metric_lines(m, data.joint_units):
        print("  " + line)
    cut = not d["complete"] or d["outcome"] == "interrupted"
    for line in warning_lines(data.events, last="the recording" if cut else "the run"):
        print("  " + line)
    return EXIT_OK


def _metric_lines(m: dict, units=None) -> list[str]:
    """``inspect``'s metric lines; ``units``: each joint's, rad or m (``_vec``)."""
    settle = m["theta_hat_settle_s"]
    return [
        f"RMS tracking error (t >= {m['after_s']:g} s): "
        f"{_vec(m['tracking_rms_rad'], 'rad', units=units)}",
        f"max tracking error (t >= {m['after_s']:g} s): "
        f"{_vec(m['tracking_max_rad'], 'rad', units=units)}",
        f"final theta_hat: {_num(m['theta_hat_final_kg'], '.6f')} kg (true "
        f"{_num(m['payload_true_kg'], 'g')} kg, error {_num(m['theta_hat_error_kg'], '+.3g')} kg)",
        f"theta_hat within {metrics.SETTLE_BAND:.0%} of the true payload from: "
        + (f"{settle:.2f} s" if settle is not None else
           "n/a (no final estimate)" if m["theta_hat_final_kg"] is None else "never"),
        *([f"per unknown body: final theta_hat "
           f"{_vec(m['theta_hat_final_per_body_kg'], 'kg', '.6f')} (true "
           f"{_vec(m['theta_true_per_body_kg'], 'kg', 'g')}), within "
           f"{metrics.SETTLE_BAND:.0%} from {_vec(m['theta_hat_settle_per_body_s'], 's', '.2f')}"]
          if len(m.get("theta_true_per_body_kg", ())) > 1 else []),
        f"RMS velocity-estimate error (t >= {m['after_s']:g} s): "
        f"{_vec(m['qdot_hat_rms_error_rad_s'], 'rad/s', units=units)}",
        f"peak |tau|: {_vec(m['tau_peak_nm'], 'Nm', units=units)} at t = "
        f"{_vec(m['tau_peak_time_s'], 's', '.2f')}",
        f"RMS tau: {_vec(m['tau_rms_nm'], 'Nm', units=units)}, total variation "
        f"{_vec(m['tau_total_variation_nm'], 'Nm', units=units)}",
        *_step_lines(m),
    ]


def _step_lines(m: dict) -> list[str]:
    """The step response of ``_metric_lines``: worst over the command's steps, per joint."""
    if not m["step_flips"]:
        return ["step response: n/a (no command step in the recording: a sine or file "
                "command, or a run that ended before its first step)"]
    settle = ", ".join(format(v, ".2f") if v is not None else "n/a" if o is None else "never"
                       for v, o in zip(m["step_settling_s"], m["step_overshoot_pct"]))
    steps = f"{m['step_flips']} command step{'s' * (m['step_flips'] != 1)}"
    return [f"step response (worst of {steps}): overshoot "
            f"{_vec(m['step_overshoot_pct'], '%', '.3g')}, settling time "
            f"({metrics.STEP_BAND:.0%} band) [{settle}] s"]


def cmd_export(args) -> int:
    check_output(args.output, ".csv", "the CSV", (args.recording,))
    data = read_recording(args.recording)
    data.require_steps("export")
    try:
        rows = write_csv(data, args.output)
    except OSError as exc:
        raise RecordingError(f"{args.output}: cannot write the CSV ({exc.strerror})") from None
    print(f"{args.output}: {rows} rows x {sum(v.shape[1] for v in data.signals.values()) + 2} "
          f"columns" + (f" (the run was {data.unfinished})" if data.unfinished else ""))
    return EXIT_OK


def cmd_compare(args) -> int:
    a, b = read_recording(args.a), read_recording(args.b)
    for data in (a, b):
        check_after(args.after, _duration(data), str(data.path))
    args.after = check_after(args.after, None, "")
    da, db = describe(a, args.after), describe(b, args.after)
    diffs = metrics.largest_differences(a.time, a.signals, b.time, b.signals)
    skipped = [path for path in {**a.signals, **b.signals} if path not in diffs]
    common = len(metrics.common_times(a.time, b.time)[0])
    if args.json:
        diffs_json = {k: (v if v is None or math.isfinite(v) else None) for k, v in diffs.items()}
        print(json.dumps({"a": da, "b": db, "largest_differences": diffs_json,
                          "not_compared": skipped, "common_times": common}, indent=2))
        return EXIT_OK
    print(f"A: {da['file']} ({da['name']}, {da['outcome']}, {da['steps']} steps)")
    print(f"B: {db['file']} ({db['name']}, {db['outcome']}, {db['steps']} steps)")
    lines_a = _metric_lines(da["metrics"], a.joint_units)
    lines_b = _metric_lines(db["metrics"], b.joint_units)
    for la, lb in zip(lines_a, lines_b):
        key, _, va = la.partition(": ")
        print(f"  {key}:\n    A {va}\n    B {lb.partition(': ')[2]}")
    periods = (da["control_period_s"], db["control_period_s"])
    print(f"  largest |A - B| over {common} common steps:" if periods[0] == periods[1] else
          f"  largest |A - B| at the {common} times both hold (control periods {periods[0]} s "
          f"and {periods[1]} s: compared by time, not by step):")
    for path, d in diffs.items():
        print(f"    {path:22s} {_num(d, '.3g')}")
    if skipped:
        joints = [data.signals["truth/q"].shape[1] for data in (a, b)]
        why = (f"A has {joints[0]} joints, B {joints[1]}" if joints[0] != joints[1] else
               "in one recording only, or of different widths")
        print(f"  not compared ({why}): {', '.join(skipped)}")
    return EXIT_OK


def cmd_plot(args) -> int:
    check_output(args.output, ".png", "the figure", tuple(args.recording))
    runs = [read_recording(path) for path in args.recording]
    for data in runs:
        data.require_steps("plot")
    _write_plot(runs, args.output)
    what = (f"figures 1-3 of {runs[0].path}" if len(runs) == 1 else
            f"{len(runs)} runs overlaid ({', '.join(str(d.path) for d in runs)})")
    unfinished = [(f"the run was {d.unfinished}" if len(runs) == 1 else
                   f"{d.path}: the run was {d.unfinished}") for d in runs if d.unfinished]
    print(f"{args.output}: {what}" + (f" ({'; '.join(unfinished)})" if unfinished else ""))
    return EXIT_OK


def _write_plot(runs: list[RecordingData], out: Path, labels: list[str] | None = None) -> None:
    """``plot.plot_runs`` with its failures as one-line ``RecordingError``."""
    from .plot import plot_runs

    try:
        plot_runs(runs, out, labels=labels)
    except ImportError as exc:
        raise RecordingError(str(exc)) from None
    except RecordingError:
        raise
    except (OSError, ValueError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc).splitlines()[0]
        raise RecordingError(f"{out}: cannot write the figure ({reason})") from None


def cmd_show(args) -> int:
    from . import show

    data = read_recording(args.recording)
    print(show.scenario_text(data), end="")
    for line in show.warnings(data):
        print(f"robobs: warning: {line}", file=sys.stderr)
    return EXIT_OK


_SWEEP_EXIT = """
Exit status: 0 every run completed or diverged (a divergence is a result); 1 some run ended
as `error` or `invalid` (every row is still written; see its reason), or no boundary lies in
the range; 2 bad input (nothing run); 130 interrupted (the finished rows, sorted, are left in
OUT.csv.partial).
"""


def cmd_sweep(args) -> int:
    from . import sweep as sw

    label = str(args.sweep)
    spec = sw.load_sweep(args.sweep, parse_overrides(args.overrides, label))
    if args.workers is not None and args.workers < 1:
        raise ScenarioError(f"--workers: must be >= 1, got {args.workers}")
    if args.address is not None and args.executor != "ray":
        raise ScenarioError("--address: only with --executor ray")
    if args.find_boundary:
        if args.executor != "local":
            raise ScenarioError("--executor ray: not for --find-boundary (its rounds are a few "
                                "runs each; it runs on the local pool)")
        return _boundary(args, spec)
    if not spec.axes:
        raise ScenarioError(f"{label}: axes: required for a sweep (a scenario file is only "
                            f"accepted with --find-boundary)")
    out = args.output or Path("runs") / f"{spec.name}.csv"
    check_output(out, ".csv", "the sweep's CSV", (args.sweep, spec.base))
    if args.executor == "ray":
        from . import ray_executor
        ray_executor.require()
        if args.address:
            ray_executor._reachable(args.address)      # before the header and any directory
    runs = spec.runs()
    progress = sw.Progress(len(runs))
    workers = args.workers or os.cpu_count() or 1
    for target, what in ((out.parent, "the CSV"), (args.save_recordings, "the recordings")):
        if target is None:
            continue
        try:
            target.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise RecordingError(f"{target}: cannot write {what} there ({exc.strerror})") \
                from None
    partial = partial_path(out)
    print(f"{spec.name}: {len(runs)} run{'s' * (len(runs) != 1)} of {spec.base.name} on "
          f"{workers} worker{'s' * (workers != 1)} -> {out} "
          f"(rows in {partial.name} until the end)", file=sys.stderr)
    try:
        rows = sw.run_sweep(spec, out, workers, args.save_recordings, progress,
                            executor=args.executor, address=args.address)
    except BrokenPipeError:        # our reader left (`| head`): main ends quietly
        raise
    except OSError as exc:
        raise RecordingError(f"{out}: cannot write the sweep ({exc.strerror})") from None
    except KeyboardInterrupt:
        kept = (f"the runs finished so far are in {partial} ({progress.done} of {len(runs)} "
                f"runs, sorted by run)" if partial.exists() else "before any run was written")
        print(f"\nrobobs: interrupted: {kept}; {out} is unchanged", file=sys.stderr)
        return 130
    outcomes: dict[str, int] = {}
    for row in rows:
        outcomes[row["outcome"]] = outcomes.get(row["outcome"], 0) + 1
    elapsed = time.monotonic() - progress.start
    print(f"{out}: {len(rows)} row{'s' * (len(rows) != 1)} "
          f"({', '.join(f'{n} {k}' for k, n in outcomes.items())}) in "
          f"{elapsed:.1f} s, {len(rows) / elapsed:.1f} runs/s")
    failed = outcomes.get("error", 0) + outcomes.get("invalid", 0)
    if failed:
        print(f"robobs: {failed} of {len(rows)} runs gave no result (outcome error or invalid; "
              f"the reason column says why)", file=sys.stderr)
        return EXIT_DIVERGED        # 1: not every run gave a result
    return EXIT_OK


def _boundary(args, spec) -> int:
    from . import sweep as sw

    name = args.find_boundary
    sw.boundary_field(name)
    if args.range is not None:
        lo, hi = args.range
    elif name in spec.axes:
        axis = spec.axes[name]
        values = axis if isinstance(axis, list) else axis.get("choices") or \
            [axis.get("low"), axis.get("high")]
        if not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            raise ScenarioError(f"--find-boundary {name}: the sweep's axis for it is not a "
                                f"list of numbers; give --range LO HI")
        lo, hi = min(values), max(values)
    else:
        raise ScenarioError(f"--find-boundary {name}: give --range LO HI (the sweep has no "
                            f"axis for it)")
    if args.metric != "diverged" and args.threshold is None:
        raise ScenarioError(f"--metric {args.metric}: needs --threshold")
    if args.metric == "diverged" and args.threshold is not None:
        raise ScenarioError("--threshold: needs --metric (with the default, diverged, a run "
                            "passes when it completes)")
    known = set(sw.BOUNDARY_METRICS)
    if args.metric not in known:
        raise ScenarioError(f"--metric {args.metric}: must be one of {', '.join(sorted(known))}")
    criterion = ("completes (does not diverge)" if args.metric == "diverged" else
                 f"completes with {args.metric} <= {args.threshold:g}")
    header = (f"searching {name} in [{lo:g}, {hi:g}] for where a run of {spec.base.name} "
              f"starts or stops passing: it passes if it {criterion}")

    def show(p):
        if show.header:                     # printed once the search has really started
            print(show.header, file=sys.stderr)
            show.header = None
        print(f"  {name} = {p['value']:.6g}: {sw.probe_result(p, args.metric)}"
              + (" -> passes" if p["passes"] else " -> fails"), file=sys.stderr)
        show.runs += 1

    show.header, show.runs = header, 0
    try:
        b = sw.find_boundary(spec, name, lo, hi, args.metric, args.threshold, args.workers,
                             args.tol, on_probe=show)
    except KeyboardInterrupt:
        print(f"robobs: interrupted: the search stopped after {show.runs} runs, before it "
              f"found a boundary", file=sys.stderr)
        return 130
    if not b.found:
        print(f"{name}: {b.message}")
    else:
        print(f"{name}: passes at {b.passing:.6g}, fails at {b.failing:.6g} "
              f"({len(b.probes)} runs)")
    errors = [p for p in b.probes if p["outcome"] == "error"]
    if errors:                  # the boundary may be where the controller broke, not the loop
        print(f"robobs: {len(errors)} of {len(b.probes)} runs gave no result (outcome error: "
              f"{errors[0]['reason']})", file=sys.stderr)
    return EXIT_OK if b.found and not errors else EXIT_DIVERGED


def cmd_compare_controllers(args) -> int:
    from . import controllers

    label = str(args.scenario)
    overrides = parse_overrides(args.overrides, label)
    base = load_scenario(args.scenario, overrides)
    args.after = check_after(args.after, base.duration, label)
    kinds = [k.strip() for k in args.controllers.split(",") if k.strip()]
    choices = controller_choices()
    if base.controller.type not in choices:          # a user's, as the scenario has it
        choices.append(base.controller.type)
    for k in kinds:
        if k not in choices:
            raise ScenarioError(f"--controllers {k}: must be among {', '.join(choices)}")
    if not kinds or len(set(kinds)) != len(kinds):
        raise ScenarioError(f"--controllers {args.controllers!r}: give each controller type "
                            f"once, separated by commas")
    out_dir = args.output or Path("runs")
    figure = args.plot or default_output(out_dir, f"{base.name}_controllers", overrides, ".png")
    check_output(figure, ".png", "the figure", (args.scenario,))
    if args.plot is not None and importlib.util.find_spec("matplotlib") is None:
        raise RecordingError(f"--plot {args.plot}: needs matplotlib: pip install 'robobs[plot]'")
    own = base.to_dict()["controller"]
    shared = {key: own[key] for key in ("known", "model", "payload_body", "K", "Gamma",
                                        "qdot_hat0", "theta_hat0", "adaptation") if key in own}
    scenarios, notes = [], []          # every one validated before anything is written
    for kind in kinds:
        if kind == NON_ADAPTIVE:       # a setting of the paper's controller, not a copy
            if own["type"] != "observer_backstepping":
                raise ScenarioError(f"--controllers {kind}: needs an observer_backstepping "
                                    f"controller in the scenario")
            block = {**own, "Gamma": 0.0}
        elif own["type"] == kind:
            block = own
        elif controllers.kind(kind).compare is None:
            raise ScenarioError(f"--controllers {kind}: the scenario's controller is "
                                f"{own['type']}; {kind} needs its own gains (use a "
                                f"scenario whose controller is {kind})")
        else:
            block = {"type": kind, **controllers.kind(kind).compare(shared, len(base.plant.q0))}
            if "gravity_payload" in block and block["gravity_payload"] is None:
                notes.append(f"{kind} ran without gravity compensation: the scenario's "
                             f"controller has no theta_hat0 to lend it as its gravity_payload")
        try:
            scenario = load_scenario(args.scenario, {**overrides, "controller": block})
        except ScenarioError as exc:
            if block is own:
                raise
            why = str(exc).split(": ", 1)[-1].replace(" (from --set)", "")
            raise ScenarioError(f"--controllers {kind}: cannot borrow its settings from the "
                                f"scenario's {own['type']} controller ({why}); use a scenario "
                                f"whose controller is observer_backstepping") from None
        # its provenance: the --set fields it holds (another kind's block replaces the
        # scenario's controller fields; the recorded scenario says what it ran)
        held = overrides if block is own else \
            {k: v for k, v in overrides.items() if k.split("[")[0].split(".")[0] != "controller"}
        scenarios.append((kind, held, scenario))
    rows = []
    for kind, held, scenario in scenarios:
        out = default_output(out_dir, f"{base.name}_{kind}", overrides, ".rrd")
        result = run(scenario, recording=out, overrides=held)
        m = metrics.summarize(result.time, result.signals, args.after, scenario.reference)
        rows.append((kind, result, m, out))
    rows.sort(key=lambda r: max(r[2]["tracking_rms_rad"]) if r[1].outcome is Outcome.COMPLETED
              and None not in r[2]["tracking_rms_rad"] else math.inf)
    print(f"{base.name}: {len(rows)} controllers, same plant, sensor, reference and events; "
          f"sorted by RMS tracking error over t >= {args.after:g} s")
    table = [("controller", "outcome", "RMS error (rad)", "max error (rad)", "theta_hat end",
              "peak |tau| (Nm)")]
    for kind, result, m, out in rows:
        table.append((kind + (" (ORACLE)" if kind in ORACLES else ""),
                      "error" if result.controller_failed else result.outcome.value,
                      _pair(m['tracking_rms_rad']), _pair(m['tracking_max_rad']),
                      _num(m['theta_hat_final_kg'], '.4f'), _pair(m['tau_peak_nm'], '.1f')))
    widths = [max(len(row[c]) for row in table) for c in range(len(table[0]))]  # any n joints
    for row in table:
        print("  " + "  ".join(cell.ljust(w) for cell, w in zip(row, widths)).rstrip())
    for kind, result, m, out in rows:
        if result.outcome is Outcome.DIVERGED:
            print(f"  {kind} {'failed' if result.controller_failed else 'diverged'} at t = "
                  f"{result.diverged_at:.2f} s: {result.reason}")
    print("  recordings: " + ", ".join(str(r[3]) for r in rows))
    for note in notes:
        print(f"  note: {note}")
    if args.plot is None and importlib.util.find_spec("matplotlib") is None:
        print("  overlay: not drawn (no matplotlib: pip install 'robobs[plot]', or give --plot)")
    else:
        _write_plot([read_recording(r[3]) for r in rows], figure, [r[0] for r in rows])
        print(f"  overlay: {figure}")
    if any(k in ORACLES for k in kinds):
        print("  ORACLE: given the true velocity and payload; a bound, not a competitor")
    failed = [kind for kind, result, _, _ in rows if result.controller_failed]
    if failed:                  # a broken controller gave no result (as a sweep's error row)
        print(f"robobs: {', '.join(failed)}: the controller failed; no result",
              file=sys.stderr)
        return EXIT_DIVERGED
    return EXIT_OK


#: in compare-controllers: the scenario's observer_backstepping controller with Gamma = 0, the
#: non-adaptive scheme of Lim, Dawson and Anderson (1996) that the paper extends
NON_ADAPTIVE = "observer_backstepping_nonadaptive"


def controller_choices() -> list[str]:
    """What ``--controllers`` accepts (its help lists the same): every built-in controller
    type (``robobs.controllers``), and NON_ADAPTIVE."""
    from .controllers import BUILT_IN

    return [*BUILT_IN, NON_ADAPTIVE]


def _pair(x, fmt: str = ".4f") -> str:
    return ", ".join(_num(v, fmt) for v in x)


def cmd_check(args) -> int:
    from . import stability

    scenario = load_scenario(args.scenario, parse_overrides(args.overrides, str(args.scenario)))
    checks = stability.evaluate(scenario, args.omega_max, args.margin)
    print(f"{scenario.name}: the stability conditions of Calugi, Robertsson, Johansson (2002)")
    width = max(len(c.name) for c in checks)
    for c in checks:
        mark = {True: "holds", False: "FAILS", None: ""}[c.holds]
        print(f"  {c.name:<{width}}  {c.value:<30s} {mark:6s} {c.meaning}")
    unchecked = _unmodelled(scenario)
    for text in unchecked:
        print(f"  not checked: {text}")
    failed = [c.name for c in checks if c.holds is False]
    if failed:
        print(f"verdict: the sufficient conditions do NOT hold ({'; '.join(failed)}); the "
              f"proof does not cover this scenario (it may still work: see a run)")
        return EXIT_DIVERGED
    unknown = [c.name for c in checks if not c.evaluated]
    without = " (for the scenario without what is not checked)" if unchecked else ""
    if unknown:
        print(f"verdict: the conditions evaluated hold{without}, but not every one could be "
              f"evaluated ({'; '.join(unknown)})")
        return EXIT_DIVERGED
    print(f"verdict: every condition holds{without}")
    return EXIT_OK


def _unmodelled(scenario) -> list[str]:
    """What the scenario has that the proof assumes away and ``check`` does not evaluate: in
    the plant but not in the controller's model, the plant's warnings at the start, the MJCF's
    joint ranges and contacts, the scenario's own damping, friction and torque limits; the
    sensor's imperfections but its delay (a check of its own); payload changes."""
    plant, spec, sensor = MujocoPlant(scenario), scenario.plant, scenario.sensor
    out = [text for text, level in plant.notes if level == "WARN"]
    if plant.limits is not None:
        out.append("the MJCF's joint ranges act in the plant (a run says when a joint reaches "
                   "one)")
    if plant.collides:
        out.append("the MJCF's geoms may collide (a run says when contacts act)")
    out += [f"plant.{name} = {list(value)}" for name, value in (
        ("joint_damping", spec.joint_damping), ("joint_friction", spec.joint_friction),
        ("torque_limit", spec.torque_limit or ())) if any(value)]
    imperfect = [name for name, on in (
        ("bias", any(sensor.bias)), ("noise", any(sensor.noise_std)),
        ("outliers", sensor.outlier_probability > 0), ("quantization", sensor.quantum is not None),
        ("dropouts", sensor.dropout_probability > 0)) if on]
    if imperfect:
        out.append(f"the sensor's {', '.join(imperfect)} (sensor)")
    if scenario.events:
        out.append(f"{len(scenario.events)} payload change{'s' * (len(scenario.events) > 1)} "
                   f"(events): the proof takes the unknown mass constant (the bounds above are the "
                   f"heaviest's)")
    return out


def _vec(x, unit: str, fmt: str = ".4g", units=None) -> str:
    """Per-joint values and their unit; ``units``: each joint's ("rad" for a hinge, "m" for
    a slide): where some joint slides, each value with its own (rad -> m, Nm -> N)."""
    if units and "m" in units and len(units) == len(x):
        return "[" + ", ".join(f"{_num(v, fmt)} {unit_for(unit, u)}"
                               for v, u in zip(x, units)) + "]"
    return "[" + ", ".join(_num(v, fmt) for v in x) + f"] {unit}"


def _num(v, fmt: str) -> str:
    return "n/a" if v is None or not np.isfinite(v) else format(v, fmt)


def main(argv: list[str] | None = None) -> int:
    try:
        try:
            return _command(argv)
        finally:
            sys.stdout.flush()     # a reader that left shows here, not at the exit
    except BrokenPipeError:        # `robobs inspect --json | head`: end quietly, the Python
        for stream in (sys.stdout, sys.stderr):   # docs' recipe (SIGPIPE stays ignored:
            try:                                  # a dead pipe is an error, not a death)
                os.dup2(os.open(os.devnull, os.O_WRONLY), stream.fileno())
            except (OSError, ValueError):
                pass
        return 128 + getattr(signal, "SIGPIPE", 13)   # as if killed by SIGPIPE
    except KeyboardInterrupt as exc:   # outside a command's own handling (while the arguments
        print(f"robobs: {_interrupted_text(exc)}", file=sys.stderr)   # are parsed, say)
        return EXIT_INTERRUPTED


def _interrupted_text(exc: KeyboardInterrupt) -> str:
    """What Ctrl-C stopped: a run (``RunInterrupted``: when, and where its recording is)."""
    if not isinstance(exc, RunInterrupted):
        return "interrupted"
    where = "before the first step" if exc.time is None else f"at t = {exc.time:.2f} s"
    return f"interrupted {where}" + (f"; partial recording in {exc.recording}"
                                     if exc.recording else "")


def _command(argv: list[str] | None) -> int:
    args = _parser().parse_args(argv)
    commands = {"run": cmd_run, "inspect": cmd_inspect, "export": cmd_export,
                "compare": cmd_compare, "plot": cmd_plot, "sweep": cmd_sweep,
                "compare-controllers": cmd_compare_controllers, "check": cmd_check,
                "show": cmd_show}
    try:
        return commands[args.command](args)
    except (ScenarioError, RecordingError) as exc:
        print(f"robobs: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except BrokenPipeError:        # not a bug: main ends quietly
        raise
    except KeyboardInterrupt as exc:   # Ctrl-C, in any command: one line, exit 130
        print(f"robobs: {_interrupted_text(exc)}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except OSError as exc:         # the file system refused (a name too long, a full disk, no
        name = f"{excerpt(exc.filename)}: " if exc.filename else ""      # permission): input
        print(f"robobs: error: {name}{exc.strerror or exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except Exception:  # a bug, not bad input and not a divergence: say so, with the traceback
        traceback.print_exc()
        print("robobs: internal error (please report it with the traceback above)",
              file=sys.stderr)
        return EXIT_INTERNAL


if __name__ == "__main__":
    sys.exit(main())
