"""The default Rerun layout embedded in every recording, so ``rerun run.rrd`` opens on it.

Left: the 3D arm (with its ghost and the payload's trail over the last seconds; the camera
frames the whole reachable workspace, see ``world.ArmScene.camera``) above two tabs: the
``events`` log (level and text, which starts with the event's time: Rerun cuts its time
column to the first row's width; no entity column) and the resolved scenario as a
document. Right, the time series, one joint per view where a signal has one value per joint:
q vs q_d, true qdot vs ``observer/qdot_hat``, torque commanded and applied, z1 and z2 (each
in its own view: rad and rad/s); then ``observer/theta_hat`` vs the true mass (one view per
unknown body) and log10 V of (30) (``analysis/log10_lyapunov``: V spans decades).

Up to ``GRID_JOINTS`` joints the joints are columns and the signals rows; with more (the
Panda's 7) each signal is a tab holding one row per joint. Every view names its series, their
colours and the unit in its title and hides the legend (a legend in Rerun 0.41 sits inside
the plot, over the curves, and lists the series ``visible_series`` hides); every series is
drawn with min/max aggregation, so a peak (314 Nm at t = 0 in the paper run) survives
zooming out. Views pick one joint's series out of an entity with a per-view
``visible_series`` override.
"""

from __future__ import annotations

from . import lazy

rr = lazy.rerun
rrb = lazy.Module("rerun.blueprint")

#: seconds of the payload's path shown behind it in the 3D view
TRAIL_SECONDS = 3.0

#: at most this many joints are laid out as columns; more go in one tab per signal, a row each
GRID_JOINTS = 3

#: zoomed out, a pixel shows the min and max of its samples (the default averages them): the
#: name of a member of ``rr.components.AggregationPolicy`` (a name, so that importing this
#: module does not import Rerun)
AGGREGATION = "MinMax"


def _aggregation():
    return getattr(rr.components.AggregationPolicy, AGGREGATION)


#: the resolved scenario as a markdown document (static), shown beside the events
SCENARIO_DOCUMENT = "scenario"

#: one colour per signal, the same for every joint (each plot shows one joint): truth solid
#: blue, references grey, estimates red, as in the paper's figures
_COLORS = {"truth/q": [31, 119, 180], "truth/qdot": [31, 119, 180],
           "reference/q": [170, 170, 170], "reference/qdot": [170, 170, 170],
           "reference/qddot": [170, 170, 170], "sensor/q": [140, 86, 75],
           "observer/qdot_hat": [214, 39, 40], "observer/theta_hat": [214, 39, 40],
           "truth/payload_mass": [170, 170, 170], "truth/theta": [170, 170, 170],
           "control/tau": [44, 160, 44], "control/tau_applied": [23, 90, 23],
           "control/z1": [31, 119, 180], "control/z2": [255, 127, 14],
           "analysis/lyapunov": [148, 103, 189], "analysis/log10_lyapunov": [148, 103, 189]}

#: the colour's name in a view title (the legend is hidden)
_COLOR_NAMES = {(31, 119, 180): "blue", (170, 170, 170): "grey", (140, 86, 75): "brown",
                (214, 39, 40): "red", (44, 160, 44): "green", (23, 90, 23): "dark green",
                (255, 127, 14): "orange", (148, 103, 189): "purple"}

#: (tab name, title, paths) of the signals with one value per joint
PER_JOINT = (
    ("q", "rad", ("truth/q", "reference/q")),
    ("qdot", "rad/s", ("truth/qdot", "observer/qdot_hat")),
    ("tau", "Nm", ("control/tau", "control/tau_applied")),
    ("z1", "rad", ("control/z1",)),
    ("z2", "rad/s", ("control/z2",)),
)

_SYMBOLS = {"truth/q": "q", "truth/qdot": "qdot", "reference/q": "q_d",
            "reference/qdot": "qdot_d", "reference/qddot": "qddot_d", "sensor/q": "y",
            "observer/qdot_hat": "qdot_hat", "control/tau": "tau",
            "control/tau_applied": "tau_applied", "control/z1": "z1", "control/z2": "z2",
            "observer/theta_hat": "theta_hat", "truth/payload_mass": "true",
            "truth/theta": "true", "analysis/log10_lyapunov": "log10 V"}


def series_style(path: str, joints: tuple[str, ...], width: int | None,
                 bodies: tuple[str, ...] = ()) -> rr.SeriesLines:
    """Names and colours of one signal's series (``width`` None: one series per joint;
    ``bodies``: the unknown bodies, a series each for ``observer/theta_hat`` and
    ``truth/theta`` when there are several, e.g. ``theta_hat tip2``)."""
    names = series_names(path, joints) if width is None else [path.rsplit("/", 1)[1]]
    if len(bodies) > 1 and path in ("observer/theta_hat", "truth/theta"):
        names = [f"{names[0]} {b}" for b in bodies]
    return rr.SeriesLines(names=names, colors=[_color(path)] * len(names),
                          aggregation_policy=_aggregation())


def series_names(path: str, joints: tuple[str, ...]) -> list[str]:
    """Legend names: the signal's symbol and the joint, e.g. ``qdot_hat shoulder``."""
    return [f"{_symbol(path)} {j}" for j in joints]


def _symbol(path: str) -> str:
    return _SYMBOLS.get(path, path.rsplit("/", 1)[1])


def _color(path: str) -> list[int]:
    return _COLORS.get(path, [200, 200, 200])


def _title(subject: str, paths, unit: str) -> str:
    """e.g. ``shoulder: q (blue) vs q_d (grey), rad``."""
    series = " vs ".join(f"{_symbol(p)} ({_COLOR_NAMES[tuple(_color(p))]})" for p in paths)
    return f"{subject}: {series}, {unit}"


def _view(subject: str, unit: str, paths, names: dict[str, list[str]], column: int | None):
    """A time series view of ``paths`` showing only series ``column`` of each (None: all),
    legend hidden, min/max aggregation."""
    overrides = {}
    for p in paths:
        n = len(names[p])
        visible = None if column is None else [k == column for k in range(n)]
        overrides[f"/{p}"] = rr.SeriesLines(names=names[p], colors=[_color(p)] * n,
                                            visible_series=visible,
                                            aggregation_policy=_aggregation())
    return rrb.TimeSeriesView(name=_title(subject, paths, unit), origin="/",
                              contents=[f"/{p}" for p in paths], overrides=overrides,
                              plot_legend=rrb.PlotLegend(visible=False))


def _plots(joints: tuple[str, ...], bodies: tuple[str, ...]):
    names = {p: series_names(p, joints) for _, _, paths in PER_JOINT for p in paths}
    grid = [[_view(j, unit, paths, names, k) for k, j in enumerate(joints)]
            for _, unit, paths in PER_JOINT]
    if len(bodies) > 1:                   # several unknown masses: a view per body
        truth = "truth/theta"
        names["observer/theta_hat"] = [f"theta_hat {b}" for b in bodies]
        names[truth] = [f"true {b}" for b in bodies]
        shared = [_view(b, "kg", ("observer/theta_hat", truth), names, k)
                  for k, b in enumerate(bodies)]
    else:
        names["observer/theta_hat"], names["truth/payload_mass"] = ["theta_hat"], ["true"]
        shared = [_view(bodies[0] if bodies else "payload", "kg",
                        ("observer/theta_hat", "truth/payload_mass"), names, None)]
    names["analysis/log10_lyapunov"] = ["log10 V"]
    shared.append(_view("V of (30)", "decades",
                        ("analysis/log10_lyapunov",), names, None))
    if len(joints) <= GRID_JOINTS:
        return rrb.Grid(*(v for row in grid for v in row), *shared, grid_columns=len(joints))
    tabs = [rrb.Vertical(*row, name=f"{tab} ({unit})")
            for (tab, unit, _), row in zip(PER_JOINT, grid)]
    return rrb.Vertical(rrb.Tabs(*tabs), rrb.Grid(*shared, grid_columns=len(shared)),
                        row_shares=[4, 1])


def default_blueprint(joints: tuple[str, ...], bodies: tuple[str, ...] = (),
                      camera: rrb.EyeControls3D | None = None,
                      own: bool = False) -> rrb.Blueprint:
    """The layout for an arm with ``joints`` (names) and unknown ``bodies``; ``camera``: the
    3D view's initial eye (``world.ArmScene.camera``), else Rerun's own; ``own``: a user
    controller records signals of its own (``controller/``), shown in a tab beside the
    events."""
    trail = rrb.VisibleTimeRanges(
        timeline="time", start=rrb.TimeRangeBoundary.cursor_relative(seconds=-TRAIL_SECONDS),
        end=rrb.TimeRangeBoundary.cursor_relative())
    arm = rrb.Spatial3DView(name="arm", origin="/world", eye_controls=camera,
                            overrides={"/world/trail": [trail, rr.Points3D.from_fields(radii=[0.008])]})
    events = rrb.TextLogView(
        name="events", origin="/events",
        columns=rrb.TextLogColumns(
            timeline_columns=[rrb.encodings.TimelineColumn("time", visible=False),
                              rrb.encodings.TimelineColumn("step", visible=False)],
            text_log_columns=[rrb.encodings.TextLogColumn("LogLevel"),
                              rrb.encodings.TextLogColumn("Body"),
                              rrb.encodings.TextLogColumn("EntityPath", visible=False)]))
    scenario = rrb.TextDocumentView(name="scenario", origin=f"/{SCENARIO_DOCUMENT}")
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Vertical(arm, rrb.Tabs(events, scenario, *(
                [rrb.TimeSeriesView(name="controller", origin="/controller")] if own else [])),
                row_shares=[3, 2]),
            _plots(joints, bodies),
            column_shares=[2, 3]),
        rrb.TimePanel(timeline="time", state="collapsed"),
        collapse_panels=True)
