"""The default Rerun layout embedded in every recording, so ``rerun run.rrd`` opens on it.

Left: the 3D arm (with its ghost and the payload's trail over the last seconds) above the
``events`` log. Right, a grid of time series, one joint per view where a signal has one value
per joint: q vs q_d, true qdot vs ``observer/qdot_hat``, torque, z1 and z2; and
``observer/theta_hat`` vs ``truth/payload_mass`` (vs ``truth/theta``, a series per unknown body, when
there are several). Views pick one joint's series out of an entity
with a per-view ``visible_series`` override.
"""

from __future__ import annotations

import rerun as rr
import rerun.blueprint as rrb

#: seconds of the payload's path shown behind it in the 3D view
TRAIL_SECONDS = 3.0


#: one colour per signal, the same for every joint (each plot shows one joint): truth solid
#: blue, references grey, estimates red, as in the paper's figures
_COLORS = {"truth/q": [31, 119, 180], "truth/qdot": [31, 119, 180],
           "reference/q": [170, 170, 170], "reference/qdot": [170, 170, 170],
           "reference/qddot": [170, 170, 170], "sensor/q": [140, 86, 75],
           "observer/qdot_hat": [214, 39, 40], "observer/theta_hat": [214, 39, 40],
           "truth/payload_mass": [170, 170, 170], "control/tau": [44, 160, 44],
           "control/tau_applied": [23, 90, 23],
           "control/z1": [31, 119, 180], "control/z2": [255, 127, 14], "analysis/lyapunov": [148, 103, 189]}


def series_style(path: str, joints: tuple[str, ...], width: int | None,
                 bodies: tuple[str, ...] = ()) -> rr.SeriesLines:
    """Names and colours of one signal's series (``width`` None: one series per joint;
    ``bodies``: the unknown bodies, a series each for ``observer/theta_hat`` and
    ``truth/theta`` when there are several, e.g. ``theta_hat tip2``)."""
    names = series_names(path, joints) if width is None else [path.rsplit("/", 1)[1]]
    if len(bodies) > 1 and path in ("observer/theta_hat", "truth/theta"):
        names = [f"{names[0]} {b}" for b in bodies]
    return rr.SeriesLines(names=names, colors=[_COLORS.get(path, [200, 200, 200])] * len(names))


def series_names(path: str, joints: tuple[str, ...]) -> list[str]:
    """Legend names: the signal's symbol and the joint, e.g. ``qdot_hat shoulder``."""
    symbol = {"truth/q": "q", "truth/qdot": "qdot", "reference/q": "q_d",
              "reference/qdot": "qdot_d", "reference/qddot": "qddot_d", "sensor/q": "y",
              "observer/qdot_hat": "qdot_hat", "control/tau": "tau",
              "control/tau_applied": "tau_applied", "control/z1": "z1",
              "control/z2": "z2"}.get(path, path.rsplit("/", 1)[1])
    return [f"{symbol} {j}" for j in joints]


def _joint_view(title: str, paths: list[str], joint: int, joints: tuple[str, ...]):
    visible = [k == joint for k in range(len(joints))]
    return rrb.TimeSeriesView(
        name=f"{joints[joint]}: {title}", origin="/", contents=[f"/{p}" for p in paths],
        overrides={f"/{p}": rr.SeriesLines(names=series_names(p, joints), visible_series=visible,
                                           colors=[_COLORS.get(p, [200, 200, 200])] * len(joints))
                   for p in paths})


def default_blueprint(joints: tuple[str, ...], bodies: tuple[str, ...] = ()) -> rrb.Blueprint:
    per_joint = [
        ("q vs q_d (rad)", ["truth/q", "reference/q"]),
        ("qdot vs qdot_hat (rad/s)", ["truth/qdot", "observer/qdot_hat"]),
        ("tau commanded, applied (Nm)", ["control/tau", "control/tau_applied"]),
        ("z1 (rad), z2 (rad/s)", ["control/z1", "control/z2"]),
    ]
    plots = [_joint_view(title, paths, j, joints) for title, paths in per_joint
             for j in range(len(joints))]
    truth = "/truth/theta" if len(bodies) > 1 else "/truth/payload_mass"   # several masses
    plots.append(rrb.TimeSeriesView(name="payload: theta_hat vs true (kg)", origin="/",
                                    contents=["/observer/theta_hat", truth]))
    plots.append(rrb.TimeSeriesView(name="Lyapunov function V of (30)", origin="/",
                                    contents=["/analysis/lyapunov"]))
    trail = rrb.VisibleTimeRanges(
        timeline="time", start=rrb.TimeRangeBoundary.cursor_relative(seconds=-TRAIL_SECONDS),
        end=rrb.TimeRangeBoundary.cursor_relative())
    arm = rrb.Spatial3DView(name="arm", origin="/world",
                            overrides={"/world/trail": [trail, rr.Points3D.from_fields(radii=[0.008])]})
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(arm, rrb.TextLogView(name="events", origin="/events"),
                         row_shares=[3, 1]),
            rrb.Grid(*plots, grid_columns=len(joints)),
            column_shares=[2, 3]),
        rrb.TimePanel(timeline="time"),
        collapse_panels=True)
