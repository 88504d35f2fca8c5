"""robobs: run observer-backstepping scenarios against a MuJoCo plant.

  robobs run SCENARIO.yaml [-o OUT.rrd] [--set dotted.key=value ...]

Exit status: 0 the run completed, 1 it diverged (the recording up to then is written),
2 bad input (one line on stderr; nothing written).
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import numpy as np
import yaml

from . import metrics
from .runner import Outcome, run
from .scenario import ScenarioError, load_scenario

EXIT_OK, EXIT_DIVERGED, EXIT_BAD_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse's own default, minus usage)
        self.exit(EXIT_BAD_INPUT, f"robobs: error: {message}\n")


def _parser() -> argparse.ArgumentParser:
    p = _Parser(prog="robobs", description=__doc__,
                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True, parser_class=_Parser)
    r = sub.add_parser("run", help="run a scenario and write its recording")
    r.add_argument("scenario", type=Path, help="scenario YAML file")
    r.add_argument("-o", "--output", type=Path, default=None,
                   help="recording to write (default: runs/<name>.rrd)")
    r.add_argument("--set", dest="overrides", action="append", default=[],
                   metavar="KEY=VALUE", help="override a field, value in YAML "
                   "(e.g. --set sensor.delay_steps=2 --set sensor.noise_std=[0.001,0.001])")
    r.add_argument("--after", type=float, default=2.0, metavar="S",
                   help="settling time excluded from the RMS tracking error (default 2 s)")
    return p


def parse_overrides(items: list[str], label: str) -> dict:
    """``KEY=VALUE`` strings to a dict, each value parsed as YAML."""
    out = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            raise ScenarioError(f"{label}: --set {item!r}: expected KEY=VALUE, "
                                f"e.g. sensor.delay_steps=2")
        try:
            out[key.strip()] = yaml.safe_load(text)
        except yaml.YAMLError:
            raise ScenarioError(f"{label}: --set {key.strip()}: the value {text!r} is not "
                                f"valid YAML") from None
    return out


def cmd_run(args) -> int:
    scenario = load_scenario(args.scenario, parse_overrides(args.overrides, str(args.scenario)))
    out = args.output or Path("runs") / f"{scenario.name}.rrd"
    if out.is_dir() or (out.parent.exists() and not os.access(out.parent, os.W_OK)):
        raise ScenarioError(f"{out}: cannot write the recording there")
    result = run(scenario, recording=out)
    t, s = result.time, result.signals
    print(f"{scenario.name}: {result.outcome.value}, {len(t)} steps, "
          f"{t[-1] if len(t) else 0:.2f} s simulated, real-time factor "
          f"{result.realtime_factor:.0f}x")
    if len(t):
        rms = metrics.tracking_rms(t, s, args.after)
        peak, when = metrics.peak_torque(t, s)
        print(f"  RMS tracking error after {args.after:g} s: {_vec(rms, 'rad')}")
        print(f"  final theta_hat: {s['observer/theta_hat'][-1, 0]:.6f} kg "
              f"(true payload {s['truth/payload_mass'][-1, 0]:g} kg)")
        print(f"  peak |tau|: {_vec(peak, 'Nm')} at t = {_vec(when, 's', '.2f')}")
    warnings = [e for e in result.events if e.level != "INFO"]
    for e in warnings[:5]:
        print(f"  t = {e.time:.2f} s: {e.text}")
    if len(warnings) > 5:
        print(f"  ... and {len(warnings) - 5} more events in the recording")
    print(f"  recording: {out}")
    if result.outcome is Outcome.DIVERGED:
        print(f"robobs: run diverged at t = {result.diverged_at:.2f} s: {result.reason}",
              file=sys.stderr)
        return EXIT_DIVERGED
    return EXIT_OK


def _vec(x: np.ndarray, unit: str, fmt: str = ".4g") -> str:
    return "[" + ", ".join(format(v, fmt) for v in x) + f"] {unit}"


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    try:
        return {"run": cmd_run}[args.command](args)
    except ScenarioError as exc:
        print(f"robobs: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT


if __name__ == "__main__":
    sys.exit(main())
