"""The default Rerun layout (``robobs.blueprint``) checked as data: its views, what each
shows, its legends, aggregation and columns; and what the recorder adds for it (log10 V, the
scenario document, simulated time only, the 3D camera framing the workspace)."""

from pathlib import Path

import mujoco
import numpy as np
import pytest
import rerun as rr
import rerun.blueprint as rrb

import robobs
from robobs.blueprint import GRID_JOINTS, PER_JOINT, default_blueprint
from robobs.readback import read_recording
from robobs.world import _FOV_Y, ArmScene

ROOT = Path(__file__).resolve().parents[1]
PAPER_JOINTS = ("shoulder", "elbow")
PANDA_JOINTS = tuple(f"joint{k}" for k in range(1, 8))
UNITS = ("rad", "rad/s", "Nm", "kg", "decades")
MODELS = {"paper": ROOT / "mjcf/two_link_arm/two_link_arm.xml",
          "planar_3link": ROOT / "mjcf/planar_3link/planar_3link.xml",
          "panda": ROOT / "mjcf/panda/panda.xml"}


def _values(batch):
    return None if batch is None else batch.as_arrow_array().to_pylist()


def _walk(item, parents=()):
    """(view, its containers from the root) for every view below ``item``."""
    if isinstance(item, rrb.View):
        yield item, parents
        return
    for child in item.contents:
        yield from _walk(child, (*parents, item))


def _views(bp, kind=rrb.TimeSeriesView):
    return [v for v, _ in _walk(bp.root_container) if isinstance(v, kind)]


LAYOUTS = {"paper": (PAPER_JOINTS, ()), "panda": (PANDA_JOINTS, ()),
           "two masses": (("j1", "j2", "j3"), ("tip2", "payload"))}


@pytest.fixture(params=sorted(LAYOUTS))
def layout(request):
    joints, bodies = LAYOUTS[request.param]
    return joints, bodies, default_blueprint(joints, bodies)


def test_every_plot_hides_its_legend_and_names_series_colours_and_unit(layout):
    """Rerun's legend sits over the curves and lists hidden series: each title says instead."""
    joints, bodies, bp = layout
    for view in _views(bp):
        assert _values(view.properties["PlotLegend"].visible) == [False], view.name
        subject, _, rest = view.name.partition(": ")
        series, _, unit = rest.rpartition(", ")
        assert unit in UNITS, view.name
        paths = list(view.visualizer_overrides)
        assert len(series.split(" vs ")) == len(paths), view.name     # "q (blue) vs q_d (grey)"
        for part, path in zip(series.split(" vs "), paths):
            names = _values(view.visualizer_overrides[path].names)
            symbol, colour = part.rsplit(" (", 1)
            assert colour.endswith(")") and all(n.startswith(symbol) for n in names), view.name


def test_every_series_is_drawn_with_min_max_aggregation(layout):
    """Zoomed out, Rerun averages the samples a pixel covers: 314 Nm at t = 0 showed as -160."""
    _, _, bp = layout
    minmax = rr.components.AggregationPolicy.MinMax.value
    for view in _views(bp):
        assert view.visualizer_overrides, view.name
        for path, style in view.visualizer_overrides.items():
            assert _values(style.aggregation_policy) == [minmax], (view.name, path)


def test_each_per_joint_view_shows_its_own_joint_only(layout):
    joints, _, bp = layout
    per_joint = {p for _, _, paths in PER_JOINT for p in paths}
    seen = set()
    for view in _views(bp):
        subject = view.name.split(": ")[0]
        for path, style in view.visualizer_overrides.items():
            if path.lstrip("/") in per_joint:
                k = joints.index(subject)
                assert _values(style.visible_series) == [j == k for j in range(len(joints))]
                seen.add((path, subject))
    assert seen == {(f"/{p}", j) for p in per_joint for j in joints}


def test_z1_and_z2_have_separate_views_in_their_units(layout):
    joints, _, bp = layout
    z1 = [v for v in _views(bp) if "/control/z1" in v.contents]
    z2 = [v for v in _views(bp) if "/control/z2" in v.contents]
    assert len(z1) == len(z2) == len(joints)
    assert all(v.contents == ["/control/z1"] and v.name.endswith(", rad") for v in z1)
    assert all(v.contents == ["/control/z2"] and v.name.endswith(", rad/s") for v in z2)


def test_log10_of_the_lyapunov_function_has_its_own_view(layout):
    _, _, bp = layout
    [view] = [v for v in _views(bp) if "/analysis/log10_lyapunov" in v.contents]
    assert view.contents == ["/analysis/log10_lyapunov"] and "(30)" in view.name
    assert not [v for v in _views(bp) if "/analysis/lyapunov" in v.contents]


def test_every_unknown_body_has_its_theta_view(layout):
    _, bodies, bp = layout
    theta = [v for v in _views(bp) if "/observer/theta_hat" in v.contents]
    truth = "/truth/theta" if len(bodies) > 1 else "/truth/payload_mass"
    assert [v.contents for v in theta] == [["/observer/theta_hat", truth]] * max(len(bodies), 1)
    if len(bodies) > 1:
        for k, (view, body) in enumerate(zip(theta, bodies)):
            assert view.name.startswith(f"{body}: ")
            style = view.visualizer_overrides["/observer/theta_hat"]
            assert _values(style.visible_series) == [j == k for j in range(len(bodies))]


def test_few_joints_are_columns_and_seven_are_rows_in_a_tab_per_signal():
    """The Panda's 7 joints as 7 columns would be unreadable: a tab per signal, a row each."""
    paper = default_blueprint(PAPER_JOINTS)
    [grid] = [c for v, parents in _walk(paper.root_container) for c in parents
              if isinstance(c, rrb.Grid)][:1]
    assert grid.grid_columns == len(PAPER_JOINTS)
    panda = default_blueprint(PANDA_JOINTS)
    tabs = {id(c): c for v, parents in _walk(panda.root_container) for c in parents
            if isinstance(c, rrb.Tabs) and any(isinstance(x, rrb.Vertical) for x in c.contents)}
    [tabs] = tabs.values()
    assert [t.name for t in tabs.contents] == [f"{tab} ({unit})" for tab, unit, _ in PER_JOINT]
    for tab, (_, _, paths) in zip(tabs.contents, PER_JOINT):
        assert [v.name.split(": ")[0] for v in tab.contents] == list(PANDA_JOINTS)
        assert all(v.contents == [f"/{p}" for p in paths] for v in tab.contents)
    for _, parents in _walk(panda.root_container):
        for c in parents:
            if isinstance(c, rrb.Grid):
                assert c.grid_columns <= GRID_JOINTS


def test_events_view_shows_level_and_text_without_entity_or_cut_time_columns():
    [events] = _views(default_blueprint(PAPER_JOINTS), rrb.TextLogView)
    columns = events.properties["TextLogColumns"]
    shown = [c["kind"] for c in _values(columns.text_log_columns) if c["visible"]]
    assert shown == [2, 3]                               # LogLevel, Body
    assert not [c for c in _values(columns.timeline_columns) if c["visible"]]


def test_the_scenario_is_a_document_view():
    [doc] = _views(default_blueprint(PAPER_JOINTS), rrb.TextDocumentView)
    assert doc.origin == "/scenario"


def test_simulated_time_is_the_only_time_panel_and_the_3d_view_takes_the_camera():
    eye = rrb.EyeControls3D(position=[0, -5, 0], look_target=[0, 0, 0], eye_up=[0, 0, 1])
    bp = default_blueprint(PAPER_JOINTS, camera=eye)
    [arm] = _views(bp, rrb.Spatial3DView)
    assert arm.properties["EyeControls3D"] is eye
    assert bp.time_panel.timeline == "time"


# -- the recording ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def short_rrd(tmp_path_factory):
    scenario = robobs.load_scenario(ROOT / "scenarios" / "payload_step.yaml",
                                    {"duration": 7.0, "events": [{"time": 6.0, "payload_mass": 3.0}]})
    out = tmp_path_factory.mktemp("bp") / "run.rrd"
    result = robobs.run(scenario, recording=out)
    return out, result


def _chunks(path, entity=None):
    for chunk in rr.chunk.RrdReader(path).stream():
        if entity is None or chunk.entity_path == entity:
            yield chunk.to_record_batch()


def test_the_recording_holds_log10_v_beside_v(short_rrd):
    path, result = short_rrd
    v = result["analysis/lyapunov"][:, 0]
    rows = [(b.column("step").to_numpy(), np.stack(b.column("Scalars:scalars").to_numpy(
        zero_copy_only=False))) for b in _chunks(path, "/analysis/log10_lyapunov")
        if "step" in b.schema.names]
    step = np.concatenate([r[0] for r in rows])
    log10 = np.concatenate([r[1] for r in rows])[:, 0]
    np.testing.assert_array_equal(step, np.arange(len(v)))
    assert (v > 0).all()
    np.testing.assert_allclose(10.0 ** log10, v, rtol=1e-12)
    # a reader of SIGNALS is unaffected: the derived signal is not one of them
    assert "analysis/log10_lyapunov" not in read_recording(path).signals


def test_the_recording_has_no_wall_clock_timeline(short_rrd):
    """The viewer said "Duration 0.05 s" (the wall-clock ``log_time``): simulated time only."""
    path, _ = short_rrd
    for batch in _chunks(path):
        assert "log_time" not in batch.schema.names


def test_the_scenario_is_a_readable_markdown_document(short_rrd):
    path, result = short_rrd
    [batch] = list(_chunks(path, "/scenario"))
    [text] = batch.column("TextDocument:text").to_pylist()[0]
    assert text == f"```yaml\n{result.scenario.to_yaml().rstrip()}\n```"
    assert "\n" in text and "\\n" not in text
    assert batch.column("TextDocument:media_type").to_pylist()[0] == ["text/markdown"]


def test_every_event_says_its_time_in_full(short_rrd):
    path, result = short_rrd
    texts = [t for b in _chunks(path, "/events") for row in b.column("TextLog:text").to_pylist()
             for t in row]
    assert texts == [f"t = {e.time:g} s: {e.text}" for e in result.events]
    assert any(t.startswith("t = 6 s: payload") for t in texts)


def test_the_recorded_layout_carries_the_workspace_camera(short_rrd):
    path, _ = short_rrd
    reader = rr.chunk.RrdReader(path)
    positions = [b.column("EyeControls3D:position").to_pylist()
                 for b in (c.to_record_batch() for c in reader.stream(store=reader.blueprints()[0]))
                 if "EyeControls3D:position" in b.schema.names]
    expected = ArmScene(MODELS["paper"]).camera()["position"]
    assert positions and np.allclose(positions[0][0], expected)


@pytest.mark.parametrize("model", sorted(MODELS))
def test_the_workspace_sphere_holds_every_geom_at_any_angles(model):
    """MuJoCo's own kinematics at random joint angles: each drawn geom's bounding sphere is
    inside ``reach``; the camera sees the whole sphere in its vertical field of view."""
    scene = ArmScene(MODELS[model])
    centre, radius = scene.reach()
    m = mujoco.MjModel.from_xml_path(str(MODELS[model]))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    drawn = [g for g in range(m.ngeom) if m.geom_bodyid[g] > 0
             and m.geom_type[g] != mujoco.mjtGeom.mjGEOM_PLANE]
    farthest = 0.0
    for _ in range(200):
        d.qpos[:] = rng.uniform(-np.pi, np.pi, m.nq)
        mujoco.mj_kinematics(m, d)
        extent = np.linalg.norm(d.geom_xpos[drawn] - centre, axis=1) + m.geom_rbound[drawn]
        farthest = max(farthest, extent.max())
    assert farthest <= radius
    assert farthest > 0.7 * radius                # not a uselessly loose bound
    eye = scene.camera()
    distance = np.linalg.norm(np.subtract(eye["position"], eye["look_target"]))
    assert radius <= distance * np.sin(_FOV_Y / 2)
    np.testing.assert_allclose(eye["look_target"], centre)


def test_a_planar_arm_is_seen_along_its_hinges_with_x_to_the_right():
    eye = ArmScene(MODELS["paper"]).camera()
    look = np.subtract(eye["position"], eye["look_target"])
    look /= np.linalg.norm(look)
    np.testing.assert_allclose(look, [0, -1, 0], atol=1e-12)     # hinges about -y: from -y
    right = np.cross(-look, eye["eye_up"])
    assert right @ [1, 0, 0] > 0.99
