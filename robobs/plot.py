"""The paper's figures 1-3 from a recording, as one PNG (needs matplotlib, the ``plot`` extra).

Columns: link 1 (figure 1), link 2 (figure 2), ... one per joint: position q and reference
q_d, true velocity and the observer's estimate, torque. Bottom row (figure 3): theta_hat
against the true payload.
"""

from __future__ import annotations

from pathlib import Path

from .outputs import write_replacing
from .readback import RecordingData


def plot_run(data: RecordingData, out: str | Path, *, title: str | None = None) -> None:
    """Draw the figures into ``out`` (its suffix names the format), written beside it and
    renamed onto it when whole (``outputs.write_replacing``)."""
    try:
        import matplotlib
    except ImportError:
        raise ImportError("robobs plot needs matplotlib: pip install 'robobs[plot]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t, s = data.time, data.signals
    joints = s["truth/q"].shape[1]
    fig = plt.figure(figsize=(max(11.0, 3.6 * joints), 11), layout="constrained")
    grid = fig.add_gridspec(4, joints)
    rows = [
        ("q (rad)", [("truth/q", "q", "C0", "-"), ("reference/q", "q_d", "k", "--")]),
        ("qdot (rad/s)", [("truth/qdot", "qdot (true)", "C0", "-"),
                          ("observer/qdot_hat", "qdot_hat (observer)", "C3", "--")]),
        ("tau (Nm)", [("control/tau", "tau (commanded)", "C2", "-"),
                      ("control/tau_applied", "tau (applied)", "k", ":")]),
    ]
    for j in range(joints):
        for r, (label, series) in enumerate(rows):
            ax = fig.add_subplot(grid[r, j])
            for path, name, color, style in series:
                if path == "control/tau_applied" and (path not in s or
                                                      (s[path] == s["control/tau"]).all()):
                    continue                  # no torque limit reached: nothing to tell apart
                ax.plot(t, s[path][:, j], style, color=color, lw=1.2, label=name)
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
            if r == 0:
                ax.set_title(f"link {j + 1}")
            ax.legend(loc="upper right", fontsize=8)
    ax = fig.add_subplot(grid[3, :])
    ax.plot(t, s["observer/theta_hat"][:, 0], color="C1", lw=1.5, label="theta_hat")
    ax.plot(t, s["truth/payload_mass"][:, 0], "k--", lw=1.2, label="true payload m2")
    ax.set_ylabel("payload (kg)")
    ax.set_xlabel("time (s)")
    ax.set_title("parameter estimate")
    ax.grid(alpha=0.3)
    ax.legend(loc="lower right", fontsize=8)
    fig.suptitle(title or data.path.name)
    fmt = Path(out).suffix.lstrip(".").lower() or "png"
    try:
        write_replacing(out, "the figure", lambda path: fig.savefig(path, dpi=110, format=fmt))
    finally:
        plt.close(fig)
