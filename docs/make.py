"""Every figure of docs/ and every number block the README and docs/ quote, from fresh runs.

    python docs/make.py            rewrite the blocks and redraw the figures (needs matplotlib)
    python docs/make.py --check    recompute the blocks only; exit 1 naming any that is stale

A block is the text between ``<!-- make.py: NAME -->`` and ``<!-- /make.py -->`` in a page;
``BLOCKS`` says how each is made. ``tests/test_docs.py`` runs the check, so a change that moves
a quoted number fails the suite until this script is rerun. The real-time factor in the
``robobs run`` output is wall-clock time: it is written as measured and not compared.
Numbers in the prose around the blocks are asserted, with their margins, by the tests named
there (``tests/test_paper.py``, ``tests/test_robustness.py``, ``tests/test_panda.py``).
"""

from __future__ import annotations

import argparse
import contextlib
import io
import re
import sys
import tempfile
from pathlib import Path

import numpy as np

import robobs
from robobs import metrics

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"

#: the scenario table of docs/robustness.md: file -> what it changes from its base
CHANGES = {
    "paper": "none",
    "sine": "1 rad sine, period 5 s",
    "paper_noise": "1 mrad white noise per joint",
    "noise_high": "10 mrad noise, 60 s",
    "noise_high_projection": "the same, theta_hat projected onto [0.5, 5] kg",
    "quantization": "1024-count encoder (6.1 mrad steps)",
    "paper_delay": "measurements 2 periods (20 ms) late",
    "payload_step": "payload 1.5 -> 3 kg at 6 s, 3 -> 0.75 kg at 18 s, 30 s",
    "heavy_payload": "unknown 10 kg payload",
    "saturation": "motors limited to 50 Nm",
    "friction": "0.5 Nm Coulomb + 0.2 N m s/rad viscous friction per joint",
    "planar_3link": "three links (`mjcf/planar_3link`), the controller's model from MuJoCo",
    "planar_3link_payload_step": "the same, payload 1.5 -> 2.5 kg at 20 s, 40 s",
    "planar_3link_two_masses": "`planar_3link`, two unknown masses: tip2 (1 kg) and the "
                               "payload, from 0.5 and 0.7 kg",
    "panda": "the seven-joint Panda (`mjcf/panda`), unknown 2 kg payload, 0.3 rad square about "
             "home on every joint, Gamma 1, within the Panda's torque limits",
    "panda_payload_step": "the same, payload 2 -> 3 kg at 10 s",
}
#: figures: scenario -> the PNG drawn from its recording
FIGURES = {"paper": "paper.png", "noise_high": "noise_high.png",
           "noise_high_projection": "noise_high_projection.png",
           "payload_step": "payload_step.png", "planar_3link": "planar_3link.png",
           "panda": "panda.png"}
MARK = re.compile(r"(<!-- make\.py: (?P<name>[\w-]+) -->\n)(?P<body>.*?)(<!-- /make\.py -->)",
                  re.S)
RATE = re.compile(r"real-time factor \S+")


def _run(name: str, recording: Path | None = None) -> robobs.Result:
    return robobs.run(robobs.load_scenario(ROOT / "scenarios" / f"{name}.yaml"), recording)


def _joints(x, digits: int) -> str:
    """Per joint values, or their range for more than three joints."""
    x = np.asarray(x, dtype=float)
    if len(x) > 3:
        return f"{x.min():.{digits}f}-{x.max():.{digits}f}"
    return ", ".join(f"{v:.{digits}f}" for v in x)


def _seconds(t) -> str:
    return "never" if t is None else f"{t:.2f} s"


def scenario_table() -> str:
    """docs/robustness.md's table: real runs, RMS and max of q - q_d over t >= 2 s, theta_hat
    at the end against the truth, when it enters and stays within 2 % of it (per body)."""
    rows = ["| scenario | change | RMS error (rad) | max error (rad) | theta_hat at the end (kg) "
            "| within 2 % from |", "|---|---|---|---|---|---|"]
    for name, change in CHANGES.items():
        r = _run(name)
        m = metrics.summarize(r.time, r.signals)
        final = ", ".join(f"{v:.5f}" for v in m["theta_hat_final_per_body_kg"])
        true = ", ".join(f"{v:g}" for v in m["theta_true_per_body_kg"])
        settle = ", ".join(map(_seconds, m["theta_hat_settle_per_body_s"]))
        rows.append(f"| `{name}.yaml` | {change} | {_joints(m['tracking_rms_rad'], 3)} | "
                    f"{_joints(m['tracking_max_rad'], 3)} | {final} (true {true}) | {settle} |")
    return "\n".join(rows) + "\n"


def _cli(*args: str) -> str:
    """What ``robobs ARGS`` prints on stdout (outputs into a scratch directory, shown as runs/)."""
    from robobs import cli

    with tempfile.TemporaryDirectory() as tmp, contextlib.redirect_stdout(io.StringIO()) as out:
        cli.main([a.replace("TMP", tmp) for a in args])
    return out.getvalue().replace(tmp, "runs")


def paper_run() -> str:
    """What ``robobs run scenarios/paper.yaml`` prints (the recording written to a scratch
    directory; shown as runs/paper.rrd)."""
    text = _cli("run", str(ROOT / "scenarios" / "paper.yaml"), "-o", "TMP/paper.rrd")
    return f"```\n$ robobs run scenarios/paper.yaml\n{text}```\n"


def arm_numbers() -> str:
    """docs/arms.md's results: the two main arm scenarios, per joint."""
    lines = []
    for name in ("planar_3link", "panda"):
        r = _run(name)
        m = metrics.summarize(r.time, r.signals)
        s = r.signals
        fmt = lambda x, f="{:.4f}": ", ".join(f.format(v) for v in x)   # noqa: E731
        saturated = bool((s["control/tau"] != s["control/tau_applied"]).any())
        lines += [f"{name}: {s['truth/q'].shape[1]} joints, {r.outcome.value}, "
                  f"{len(r.time)} steps",
                  f"  theta_hat at {r.time[-1]:g} s: {m['theta_hat_final_kg']:.5f} kg (true "
                  f"{m['payload_true_kg']:g} kg); within 2 % from "
                  f"{_seconds(m['theta_hat_settle_s'])}",
                  f"  q - q_d over t >= 2 s, RMS (rad): {fmt(m['tracking_rms_rad'])}",
                  f"  q - q_d over t >= 2 s, max (rad): {fmt(m['tracking_max_rad'])}",
                  f"  peak |tau| (Nm): {fmt(m['tau_peak_nm'], '{:.2f}')}; saturated: "
                  f"{'yes' if saturated else 'no'}"]
    return "```\n" + "\n".join(lines) + "\n```\n"


def field_tables(root) -> str:
    """The field tables of the settings dataclass ``root`` and of every section below it, from
    the fields' own metadata (``robobs.schema.setting``): each field's type, default and unit."""
    import dataclasses
    import typing

    from robobs import schema

    def kind(hint, meta) -> str:
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        if typing.get_origin(hint) is typing.Literal:
            return " \\| ".join(f"`{a}`" for a in typing.get_args(hint))
        if typing.get_origin(hint) is typing.Union and len(args) == 1:
            return kind(args[0], meta) + " or null"
        if typing.get_origin(hint) is typing.Union:
            return " or ".join(kind(a, meta) for a in args)
        if typing.get_origin(hint) is dict:
            return f"mapping (name -> {kind(args[1], meta)})"
        if dataclasses.is_dataclass(hint):
            return "mapping, below"
        if meta.get("per_joint"):
            per = "per joint" if meta["length"] == schema.JOINTS else \
                f"{meta['length'] // schema.JOINTS} per joint"
            return f"numbers, {per} (one number: all)"
        if meta.get("per_body"):                   # one value, or one per unknown body
            if typing.get_origin(hint) is tuple and meta.get("length"):
                return f"{meta['length']} numbers, or {meta['length']} per unknown body"
            return "number, or one per unknown body"
        if typing.get_origin(hint) is tuple and meta.get("length"):
            return f"{meta['length']} numbers"
        if typing.get_origin(hint) is tuple or hint is list:
            return "list"
        return {float: "number", int: "integer", bool: "true/false", str: "text",
                schema.Path: "file path", typing.Any: "any value"}.get(
                    hint, getattr(hint, "__name__", str(hint)))

    def default(f) -> str:
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING:
            return "required"
        value = f.default if f.default is not dataclasses.MISSING else f.default_factory()
        if dataclasses.is_dataclass(value):
            return "(section)"
        if isinstance(value, tuple) and f.metadata.get("per_joint") and len(set(value)) == 1:
            return f"`{value[0]:g}` every joint"
        if isinstance(value, tuple):
            return f"`{list(value)}`"
        if isinstance(value, (bool, type(None))):
            return {None: "`null`", False: "`false`", True: "`true`"}[value]
        return f"`{value:g}`" if isinstance(value, float) else f"`{value}`"

    def cell(text: str) -> str:
        return text.replace("|", "\\|")

    def table(cls, prefix: str) -> list[str]:
        hints = typing.get_type_hints(cls)
        kinds = typing.get_args(hints.get("type")) if "type" in hints else ()
        title = (f"`{prefix.rstrip('.')}`" if prefix else "the top level") + \
            (f", type `{kinds[0]}`" if len(kinds) == 1 else "")
        rows = [f"### {title}",
                "", " ".join((cls.__doc__ or "").split("\n\n")[0].split()), "",
                "| field | value | default | unit and meaning |", "|---|---|---|---|"]
        nested = []
        for f in dataclasses.fields(cls):
            if f.name == "source":
                continue
            hint = hints[f.name]
            inner = [a for a in typing.get_args(hint) if a is not type(None)] or [hint]
            if f.name == "type" and typing.get_origin(hint) is typing.Literal:
                rows.append(f"| `type` | {kind(hint, f.metadata)} | required | "
                            f"{f.metadata.get('unit', '')} |")
                continue
            if all(dataclasses.is_dataclass(a) for a in inner) and typing.get_origin(hint) \
                    is not tuple:
                nested += [(a, f"{prefix}{f.name}") for a in inner]
                rows.append(f"| `{f.name}` | section, below | {default(f)} | "
                            f"{f.metadata.get('unit', '')} |")
                continue
            if typing.get_origin(hint) is tuple and dataclasses.is_dataclass(typing.get_args(hint)[0]):
                nested.append((typing.get_args(hint)[0], f"{prefix}{f.name}[]"))
                rows.append(f"| `{f.name}` | list of mappings, below | {default(f)} | "
                            f"{f.metadata.get('unit', '')} |")
                continue
            if typing.get_origin(hint) is dict:         # name -> value, or -> a mapping below
                values = typing.get_args(typing.get_args(hint)[1]) or (typing.get_args(hint)[1],)
                nested += [(a, f"{prefix}{f.name}.NAME") for a in values
                           if dataclasses.is_dataclass(a)]
            rows.append(f"| `{f.name}` | {kind(hint, f.metadata)} | {default(f)} | "
                        f"{cell(f.metadata.get('unit', ''))} |")
        out = rows + [""]
        for sub, name in nested:
            if sub not in seen:               # a section several types share: once
                seen.add(sub)
                out += table(sub, name + ".")
        return out

    seen: set = set()
    return "\n".join(table(root, "")).rstrip() + "\n"


def scenario_reference() -> str:
    """docs/scenarios.md's field tables: every field of every section and controller type."""
    from robobs import scenario

    return field_tables(scenario.Scenario)


def sweep_reference() -> str:
    """docs/sweeps.md's field tables: every field of a sweep file and of a random axis."""
    from robobs import sweep

    return field_tables(sweep.SweepFile)


def own_arm_run() -> str:
    """docs/arms.md's walkthrough: what ``robobs run examples/own_arm/servo_arm.yaml`` prints."""
    text = _cli("run", str(ROOT / "examples" / "own_arm" / "servo_arm.yaml"), "-o",
                "TMP/servo_arm.rrd")
    return f"```\n$ robobs run examples/own_arm/servo_arm.yaml\n{text}```\n"


def stability_check() -> str:
    """docs/stability.md: what ``robobs check scenarios/paper.yaml`` prints."""
    text = _cli("check", str(ROOT / "scenarios" / "paper.yaml"))
    return f"```\n$ robobs check scenarios/paper.yaml\n{text}```\n"


BASELINES = ("computed_torque_true_velocity", "observer_backstepping", "erlic_lu_pd",
             "pd_gravity", "observer_backstepping_nonadaptive")


def baselines_table() -> str:
    """docs/baselines.md: RMS of q - q_d over t >= 2 s per joint, per controller, from
    ``robobs compare-controllers`` on the paper scenario, with 3 mrad of noise, and with the
    payload steps."""
    cases = (("paper", ()), ("paper, 3 mrad noise", ("--set", "sensor.noise_std=0.003")),
             ("payload step", ()))
    files = ("paper", "paper", "payload_step")
    columns = []
    for (title, extra), name in zip(cases, files):
        text = _cli("compare-controllers", str(ROOT / "scenarios" / f"{name}.yaml"),
                    "--controllers", ",".join(BASELINES), "-o", "TMP", *extra)
        rms = {}
        for line in text.splitlines()[2:2 + len(BASELINES)]:
            cells = re.split(r"\s{2,}", line.strip())
            rms[cells[0].replace(" (ORACLE)", "")] = cells[2]
        columns.append(rms)
    rows = ["| controller | " + " | ".join(t for t, _ in cases) + " |",
            "|---|" + "---|" * len(cases)]
    for kind in BASELINES:
        label = kind + (" (ORACLE)" if kind == "computed_torque_true_velocity" else "")
        rows.append(f"| {label} | " + " | ".join(c[kind] for c in columns) + " |")
    return "\n".join(rows) + "\n"


#: block name -> (the pages that hold it, how it is made)
BLOCKS = {
    "paper-run": (("README.md", "docs/paper.md"), paper_run),
    "scenario-table": (("docs/robustness.md",), scenario_table),
    "arm-numbers": (("docs/arms.md",), arm_numbers),
    "own-arm-run": (("docs/arms.md",), own_arm_run),
    "scenario-reference": (("docs/scenarios.md",), scenario_reference),
    "sweep-reference": (("docs/sweeps.md",), sweep_reference),
    "stability-check": (("docs/stability.md",), stability_check),
    "baselines-table": (("docs/baselines.md",), baselines_table),
}


def stale(names=None) -> list[str]:
    """The (page, block) pairs whose text differs from a fresh computation (the real-time
    factor aside)."""
    out = []
    for name, (pages, make) in BLOCKS.items():
        if names and name not in names:
            continue
        fresh = make()
        for page in pages:
            held = {m["name"]: m["body"] for m in MARK.finditer((ROOT / page).read_text())}
            if name not in held:
                out.append(f"{page}: no block {name}")
            elif RATE.sub("", held[name]) != RATE.sub("", fresh):
                out.append(f"{page}: block {name} is stale")
    return out


def write_blocks() -> None:
    fresh = {name: make() for name, (_, make) in BLOCKS.items()}
    for page in sorted({p for pages, _ in BLOCKS.values() for p in pages}):
        path = ROOT / page
        text = MARK.sub(lambda m: m[1] + fresh[m["name"]] + m[4], path.read_text())
        path.write_text(text)


def draw_figures() -> None:
    from robobs.plot import plot_run

    with tempfile.TemporaryDirectory() as tmp:
        for name, png in FIGURES.items():
            rec = Path(tmp) / f"{name}.rrd"
            _run(name, rec)
            plot_run(robobs.read_recording(rec), DOCS / png,
                     title=f"{name} (scenarios/{name}.yaml)")
            print(f"docs/{png}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--check", action="store_true", help="recompute the blocks only; exit 1 "
                    "naming each stale one")
    args = ap.parse_args(argv)
    if args.check:
        problems = stale()
        print("\n".join(problems) or "every block is current")
        return 1 if problems else 0
    write_blocks()
    draw_figures()
    return 0


if __name__ == "__main__":
    sys.exit(main())
