"""The paper's figures 1-3 from a recording, or several runs overlaid, as one PNG (needs
matplotlib, the ``plot`` extra).

One row per joint (link 1 is figure 1, link 2 figure 2, ...; the Panda has 7 rows), four
panels a row: position (the true q, the measured, noisy q the controller received, the
reference q_d), tracking error q - q_d, velocity (true and the observer's estimate) and
torque (commanded, and applied where a limit cut it). Bottom row (figure 3): theta_hat of each
unknown body against its true mass, with the projection bounds ``adaptation.theta_bounds``
when projection is on. Events: a payload change is a vertical line in every panel, the
stretches where a joint's torque is saturated or the joint is at its range limit are shaded in
its row, and those where contacts act on the arm in every row. A row is labelled by its link
and the plant's joint. The title says "diverged at t = ..." for a run that diverged. The legend
is outside the axes, below them, so it never covers a curve.

Overlaid runs (``figure`` with several recordings): one colour per run, labelled by its name
and overrides; each panel holds one line per run (the true q, the error, the true velocity,
the commanded torque, theta_hat: one line per unknown body, the first labelled as the run),
and the q panels q_d dashed, once per distinct command (``references``); no events.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
from .outputs import RecordingError, write_replacing
from .readback import RecordingData, unit_for

#: the panels of a joint's row: (y label, (path, label, colour, style) of a single run's
#: curves); the first curve of each is the one an overlay draws per run
PANELS = (
    ("q (rad)", (("truth/q", "q (true)", "C0", "-"), ("sensor/q", "q (measured)", "C7", "-"),
                 ("reference/q", "q_d", "k", "--"))),
    ("q - q_d (rad)", (("error", "tracking error q - q_d", "C3", "-"),)),
    ("qdot (rad/s)", (("truth/qdot", "qdot (true)", "C0", "-"),
                      ("observer/qdot_hat", "qdot_hat (observer)", "C3", "--"))),
    ("tau (Nm)", (("control/tau", "tau (commanded)", "C2", "-"),
                  ("control/tau_applied", "tau (applied)", "k", ":"))),
)


def _pyplot():
    try:
        import matplotlib
    except ImportError:
        raise ImportError("robobs plot needs matplotlib: pip install 'robobs[plot]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def run_label(data: RecordingData) -> str:
    """A run's name and its ``--set`` overrides, e.g. ``paper sensor.delay_steps=2``."""
    name = data.scenario.get("name") or data.path.stem
    overrides = json.loads(data.run_info.get("overrides") or "{}")
    return " ".join([name, *(f"{k}={json.dumps(v)}" for k, v in overrides.items())])


def title_of(data: RecordingData) -> str:
    """``name (file)``, with ``diverged at t = ... s`` for a run that diverged."""
    info = data.run_info
    text = f"{data.scenario.get('name')} ({data.path})"
    if info.get("outcome") == "diverged":
        text += f": diverged at t = {info.get('diverged_at', 0):.2f} s ({info.get('reason')})"
    return text


def figure(runs: list[RecordingData], labels: list[str] | None = None, title: str | None = None):
    """The matplotlib figure of one run (``runs`` of one) or of several overlaid."""
    plt = _pyplot()
    joints = runs[0].signals["truth/q"].shape[1]
    for data in runs[1:]:
        if data.signals["truth/q"].shape[1] != joints:
            raise RecordingError(f"{data.path}: has {data.signals['truth/q'].shape[1]} joints, "
                                 f"{runs[0].path} has {joints}: runs overlaid must have the same "
                                 f"number of joints")
    labels = labels or _distinct([run_label(d) for d in runs], runs)
    commands = references(runs)
    fig = plt.figure(figsize=(16, 2.3 * (joints + 1) + 1.2), layout="constrained")
    grid = fig.add_gridspec(joints + 1, len(PANELS))
    axes = [[fig.add_subplot(grid[j, c]) for c in range(len(PANELS))] for j in range(joints)]
    theta_ax = fig.add_subplot(grid[joints, :])
    # the rows' joints, where every run names the same, and each row's unit where they agree
    names = runs[0].joint_names if all(d.joint_names == runs[0].joint_names for d in runs) \
        else None
    per_run = [d.joint_units or ["rad"] * joints for d in runs]   # (older recordings: hinges)
    units = [u.pop() if len(u := {r[j] for r in per_run}) == 1 else None for j in range(joints)]
    for j, row in enumerate(axes):
        for c, (ylabel, curves) in enumerate(PANELS):
            ax = row[c]
            if len(runs) == 1:
                _single(ax, runs[0], curves, j)
            else:
                path = curves[0][0]
                for k, data in enumerate(runs):
                    ax.plot(data.time, _signal(data, path)[:, j], color=f"C{k}", lw=1.1,
                            label=labels[k])
                for k in commands if c == 0 else ():         # q_d, dashed
                    data = runs[k]
                    ax.plot(data.time, data.signals["reference/q"][:, j], "--", lw=0.9,
                            color="k" if len(commands) == 1 else f"C{k}", zorder=3,
                            label="q_d" if len(commands) == 1 else f"q_d ({labels[k]})")
            ax.set_ylabel(_label(ylabel, units[j]))
            ax.grid(alpha=0.3)
            if j == 0:
                ax.set_title(ylabel.split(" (")[0])
        row[0].annotate(f"link {j + 1}" + (f" ({names[j]})" if names else ""), (-0.32, 0.5),
                        xycoords="axes fraction",
                        rotation=90, va="center", fontsize=11)
        if len(runs) == 1:
            _events(row, runs[0], j)
    _theta(theta_ax, runs, labels)
    for ax in (*axes[-1], theta_ax):
        ax.set_xlabel("time (s)")
    _legend(fig, [*[ax for row in axes for ax in row], theta_ax], 5 if len(runs) == 1 else 1)
    fig.suptitle(title or (title_of(runs[0]) if len(runs) == 1 else
                           "overlay: " + ", ".join(str(d.path.name) for d in runs)))
    return fig


def plot_runs(runs: list[RecordingData], out: str | Path, *, labels: list[str] | None = None,
              title: str | None = None) -> None:
    """Draw ``figure(runs)`` into ``out`` (its suffix names the format), written beside it and
    renamed onto it when whole (``outputs.write_replacing``)."""
    plt = _pyplot()
    fig = figure(runs, labels, title)
    fmt = Path(out).suffix.lstrip(".").lower() or "png"
    try:
        write_replacing(out, "the figure", lambda path: fig.savefig(path, dpi=100, format=fmt))
    finally:
        plt.close(fig)


def plot_run(data: RecordingData, out: str | Path, *, title: str | None = None) -> None:
    """The figures of one run into ``out`` (``plot_runs`` of one)."""
    plot_runs([data], out, title=title)


def _single(ax, data: RecordingData, curves, j: int) -> None:
    s = data.signals
    for path, name, color, style in curves:
        if path == "control/tau_applied" and (s[path] == s["control/tau"]).all():
            continue                      # no torque limit reached: nothing to tell apart
        if path == "sensor/q" and (s[path] == s["truth/q"]).all():
            continue                      # a perfect sensor: the same curve
        ax.plot(data.time, _signal(data, path)[:, j], style, color=color,
                lw=0.7 if path == "sensor/q" else 1.2, label=name,
                zorder=1 if path == "sensor/q" else 2)


def references(runs: list[RecordingData]) -> list[int]:
    """The runs whose q_d an overlay draws: one per distinct command, its longest run (a run
    whose q_d, times included, is the start of another's, one that diverged say, shares it)."""
    kept: list[int] = []
    for k, data in enumerate(runs):
        for m, other in enumerate(kept):
            a, b = runs[other], data
            n = min(len(a.time), len(b.time))
            if np.array_equal(a.time[:n], b.time[:n]) and np.array_equal(
                    a.signals["reference/q"][:n], b.signals["reference/q"][:n]):
                kept[m] = k if len(b.time) > len(a.time) else other
                break
        else:
            kept.append(k)
    return kept


def _label(label: str, joint_unit: str | None) -> str:
    """A panel's y label, "q (rad)", for a joint of ``joint_unit`` ("q (m)" for a slide; "q
    (rad or m)" for None: overlaid runs whose joints differ)."""
    name, _, unit = label.rpartition(" (")
    unit = unit[:-1]
    both = f"{unit} or {unit_for(unit, 'm')}"
    return f"{name} ({unit_for(unit, joint_unit) if joint_unit else both})"


def _signal(data: RecordingData, path: str) -> np.ndarray:
    if path == "error":
        return data.signals["truth/q"] - data.signals["reference/q"]
    return data.signals[path]


def _events(row, data: RecordingData, j: int) -> None:
    """Payload changes (vertical lines in every panel), where joint j's torque is saturated
    (shaded; stretches less than ``SATURATION_GAP`` steps apart drawn as one), where it is at
    its range limit and where contacts act on the arm (shaded, from the run's events)."""
    changes = payload_changes(data)
    names = data.joint_names
    limits = episode_spans(data, "limit", names[j]) if names else []
    contacts = episode_spans(data, "contact")
    for ax in row:
        for x in changes:
            ax.axvline(x, color="C4", ls="--", lw=1.0, label="payload change")
        for lo, hi in saturated_spans(data, j):
            ax.axvspan(lo, hi, color="C3", alpha=0.15, lw=0, label="torque saturated")
        for lo, hi in limits:
            ax.axvspan(lo, hi, color="C1", alpha=0.2, lw=0, label="joint at its range limit")
        for lo, hi in contacts:
            ax.axvspan(lo, hi, color="C5", alpha=0.2, lw=0, label="contacts on the arm")


def episode_spans(data: RecordingData, kind: str, joint: str | None = None
                  ) -> list[tuple[float, float]]:
    """(start, end) times, s, of the run's episodes of ``kind`` (``runner.episode_kind``:
    "limit", of the joint named ``joint``, or "contact"); one still going when the recording
    ends ends at its last time."""
    from .runner import AT_LIMIT, episode_end, episode_kind

    last = float(data.time[-1]) if len(data.time) else 0.0
    spans = []
    for k, e in enumerate(data.events):
        if episode_kind(e) == kind and (joint is None or e.text.startswith(joint + AT_LIMIT)):
            end = episode_end(data.events, k)
            spans.append((e.time, last if end is None else end))
    return spans


#: control steps between two saturated stretches of a joint below which they are shaded as one
SATURATION_GAP = 10


def payload_changes(data: RecordingData) -> list[float]:
    """s, the times at which some unknown body's true mass changes."""
    theta = data.signals["truth/theta"]
    return [float(x) for x in data.time[1:][(theta[1:] != theta[:-1]).any(axis=1)]]


def saturated_spans(data: RecordingData, j: int) -> list[tuple[float, float]]:
    """(first, last) time of each stretch where joint j's applied torque is not the
    commanded one (a torque limit cut it)."""
    s, t = data.signals, data.time
    steps = np.nonzero(s["control/tau_applied"][:, j] != s["control/tau"][:, j])[0]
    if not len(steps):
        return []
    breaks = np.nonzero(np.diff(steps) > SATURATION_GAP)[0]
    firsts, lasts = np.r_[steps[0], steps[breaks + 1]], np.r_[steps[breaks], steps[-1]]
    return [(float(t[a]), float(t[b])) for a, b in zip(firsts, lasts)]


def _theta(ax, runs: list[RecordingData], labels: list[str]) -> None:
    bodies = runs[0].signals["observer/theta_hat"].shape[1]
    for k, data in enumerate(runs):
        s = data.signals
        for b in range(s["observer/theta_hat"].shape[1]):
            name = "theta_hat" + (f"[{b}]" if bodies > 1 else "")
            if len(runs) > 1:             # the run's label: one legend entry per run
                name = labels[k] if b == 0 else f"{labels[k]}: {name}"
            ax.plot(data.time, s["observer/theta_hat"][:, b],
                    color=f"C{(1 + b) if len(runs) == 1 else k}", lw=1.4,
                    ls=("-", "--", ":", "-.")[b % 4] if len(runs) > 1 else "-", label=name)
    if len(runs) == 1:
        data = runs[0]
        true = data.signals["truth/theta"]
        for b in range(true.shape[1]):
            ax.plot(data.time, true[:, b], "k--", lw=1.1,
                    label="true mass" + (f"[{b}]" if true.shape[1] > 1 else ""))
        for x in payload_changes(data):
            ax.axvline(x, color="C4", ls="--", lw=1.0, label="payload change")
        for lo, hi in theta_bounds(data):
            for v in (lo, hi):
                ax.axhline(v, color="C5", ls="-.", lw=1.0, label="theta_hat bounds (projection)")
    ax.set_ylabel("theta (kg)")
    ax.set_title("parameter estimate")
    ax.grid(alpha=0.3)


def theta_bounds(data: RecordingData) -> list[tuple[float, float]]:
    """The [lo, hi] of each unknown body when projection is on (``adaptation.theta_bounds``
    of the recorded scenario), else []."""
    adaptation = (data.scenario.get("controller") or {}).get("adaptation") or {}
    bounds = adaptation.get("theta_bounds")
    if not bounds:
        return []
    pairs = bounds if isinstance(bounds[0], (list, tuple)) else [bounds]
    return [(float(lo), float(hi)) for lo, hi in pairs]


def _legend(fig, axes, columns: int) -> None:
    """One legend for the figure, below the axes (never over a curve), each label once, in
    at most ``columns`` columns (an overlay: one run a line, its label may be long)."""
    seen = {}
    for ax in axes:
        for handle, label in zip(*ax.get_legend_handles_labels()):
            seen.setdefault(label, handle)
    fig.legend(list(seen.values()), list(seen), loc="outside lower center",
               ncols=min(len(seen), columns), fontsize=9)


def _distinct(labels: list[str], runs: list[RecordingData]) -> list[str]:
    """``labels``, with the file name added to those that two runs share."""
    return [f"{lab} ({d.path.name})" if labels.count(lab) > 1 else lab
            for lab, d in zip(labels, runs)]
