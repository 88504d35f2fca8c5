"""Recordings worth opening: 3D arm, embedded layout, provenance, robust writing, and the
inspect / export / compare / plot commands checked against independent computations."""

import csv
import importlib.util
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import rerun as rr

import robobs
import robobs.cli
from robobs.recording import SIGNALS

from conftest import PAPER, ROOT


RERUN = shutil.which("rerun", path=os.path.dirname(sys.executable)) or shutil.which("rerun")


def _cli(*args, cwd, timeout=300):
    return subprocess.run([sys.executable, "-m", "robobs.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


@pytest.fixture(scope="module")
def paper_rrd(tmp_path_factory, paper_scenario):
    out = tmp_path_factory.mktemp("rec") / "paper.rrd"
    result = robobs.run(paper_scenario, recording=out)
    return out, result


def _entity_columns(path, entity, column):
    rows = []
    for chunk in rr.chunk.RrdReader(path).stream():
        if chunk.entity_path == entity:
            b = chunk.to_record_batch()
            if column in b.schema.names and "step" in b.schema.names:
                rows.append((b.column("step").to_numpy(),
                             np.array(b.column(column).to_pylist(), dtype=float)))
    step = np.concatenate([r[0] for r in rows])
    order = np.argsort(step)
    return step[order], np.concatenate([r[1] for r in rows])[order]


def test_the_3d_arm_follows_the_true_angles(paper_rrd):
    """Payload positions (MuJoCo kinematics) against the closed-form tip of eq. (38)."""
    path, result = paper_rrd
    q = result["truth/q"]
    expected = np.stack([np.cos(q[:, 0]) + np.cos(q[:, 0] + q[:, 1]), np.zeros(len(q)),
                         np.sin(q[:, 0]) + np.sin(q[:, 0] + q[:, 1])], axis=1)
    step, trail = _entity_columns(path, "/world/trail", "Points3D:positions")
    np.testing.assert_array_equal(step, np.arange(2001))
    np.testing.assert_allclose(trail.reshape(-1, 3), expected, atol=1e-6)   # float32 storage
    # link 2's frame: its x axis points along link 2, at angle q1 + q2 from the horizontal
    _, quat = _entity_columns(path, "/world/arm/link2", "Transform3D:quaternion")
    x, y, z, w = quat.reshape(-1, 4).T
    x_axis = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z), 2 * (x * z - w * y)], 1)
    a = q[:, 0] + q[:, 1]
    np.testing.assert_allclose(x_axis, np.stack([np.cos(a), 0 * a, np.sin(a)], 1), atol=1e-6)
    _, ghost = _entity_columns(path, "/world/ghost/link1", "Transform3D:quaternion")
    assert len(ghost) == 2001


def test_blueprint_and_provenance_are_in_the_file(paper_rrd):
    path, _ = paper_rrd
    assert rr.chunk.RrdReader(path).blueprints()
    data = robobs.read_recording(path)
    info = data.run_info
    for key in ("robobs_version", "mujoco_version", "rerun_version", "numpy_version",
                "numba_version", "seed", "integrator", "physics_timestep", "control_period",
                "outcome"):
        assert key in info, key
    import importlib.metadata
    assert info["numpy_version"] == np.__version__
    assert info["numba_version"] == importlib.metadata.version("numba")
    assert info["outcome"] == "completed" and info["integrator"] == "RK4"
    assert info["physics_timestep"] == 0.005 and info["seed"] == 0
    assert data.complete


def test_rerun_verifies_the_recording(paper_rrd):
    import shutil

    rerun_cli = shutil.which("rerun", path=os.path.dirname(sys.executable)) or "rerun"
    p = subprocess.run([rerun_cli, "rrd", "verify", str(paper_rrd[0])], capture_output=True,
                       text=True)
    assert p.returncode == 0, p.stderr


def test_inspect_json_equals_numpy_on_the_exported_csv(paper_rrd, tmp_path):
    path, _ = paper_rrd
    out = tmp_path / "p.csv"
    assert _cli("export", str(path), "-o", str(out), cwd=tmp_path).returncode == 0
    with open(out) as f:
        rows = list(csv.reader(f))
    header, body = rows[0], np.array(rows[1:], dtype=float)
    assert len(body) == 2001                                  # one row per control step
    np.testing.assert_array_equal(body[:, 0], np.arange(2001))
    col = {name: body[:, k] for k, name in enumerate(header)}
    p = _cli("inspect", str(path), "--json", "--after", "3", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    m = json.loads(p.stdout)["metrics"]
    t = col["time"]
    late = t >= 3.0
    for j in range(2):
        e = col[f"truth/q[{j}]"] - col[f"reference/q[{j}]"]
        assert m["tracking_rms_rad"][j] == pytest.approx(np.sqrt(np.mean(e[late] ** 2)), rel=1e-12)
        assert m["tracking_max_rad"][j] == pytest.approx(np.abs(e[late]).max(), rel=1e-12)
        ev = col[f"observer/qdot_hat[{j}]"] - col[f"truth/qdot[{j}]"]
        assert m["qdot_hat_rms_error_rad_s"][j] == pytest.approx(np.sqrt(np.mean(ev[late] ** 2)),
                                                                 rel=1e-12)
        tau = np.abs(col[f"control/tau[{j}]"])
        assert m["tau_peak_nm"][j] == tau.max()
        assert m["tau_peak_time_s"][j] == pytest.approx(t[np.argmax(tau)])
    th, true = col["observer/theta_hat[0]"], col["truth/payload_mass[0]"]
    assert m["theta_hat_final_kg"] == th[-1] and m["payload_true_kg"] == 1.5
    assert m["theta_hat_error_kg"] == pytest.approx(th[-1] - 1.5)
    inside = np.abs(th - true) <= 0.02 * true
    first_stay = next(i for i in range(len(th)) if inside[i:].all())
    assert m["theta_hat_settle_s"] == pytest.approx(t[first_stay])


def test_export_reads_back_exactly(paper_rrd, tmp_path):
    path, result = paper_rrd
    out = tmp_path / "p.csv"
    robobs.export.write_csv(robobs.read_recording(path), out)
    with open(out) as f:
        rows = list(csv.reader(f))
    body = np.array(rows[1:], dtype=float)
    k = rows[0].index("observer/qdot_hat[1]")
    assert np.array_equal(body[:, k], result["observer/qdot_hat"][:, 1])


def test_compare(paper_rrd, tmp_path):
    path, _ = paper_rrd
    other = tmp_path / "noisy.rrd"
    robobs.run(robobs.load_scenario(ROOT / "scenarios" / "paper_noise.yaml"), recording=other)
    p = _cli("compare", str(path), str(other), "--json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)
    diffs = d["largest_differences"]
    assert set(diffs) == {p for p, _ in SIGNALS}
    assert diffs["reference/q"] == 0.0 and diffs["truth/payload_mass"] == 0.0
    assert diffs["sensor/q"] > 1e-3
    assert d["a"]["name"] == "paper" and d["b"]["name"] == "paper_noise"
    same = json.loads(_cli("compare", str(path), str(path), "--json", cwd=tmp_path).stdout)
    assert all(v == 0.0 for v in same["largest_differences"].values())
    text = _cli("compare", str(path), str(other), cwd=tmp_path).stdout
    assert "largest |A - B| over 2001 common steps" in text
    assert d["not_compared"] == [] and "not compared" not in text


def test_compare_names_what_it_cannot_compare(paper_rrd, tmp_path):
    """A two-joint and a three-joint recording: the per-joint signals are named as not
    compared (they were left out without a word), the scalar ones compared."""
    path, _ = paper_rrd
    other = tmp_path / "three.rrd"
    robobs.run(robobs.load_scenario(ROOT / "scenarios" / "planar_3link.yaml", {"duration": 1}),
               recording=other)
    d = json.loads(_cli("compare", str(path), str(other), "--json", cwd=tmp_path).stdout)
    per_joint = [p for p, width in SIGNALS if width is None]
    assert d["not_compared"] == per_joint
    assert set(d["largest_differences"]) == {p for p, _ in SIGNALS} - set(per_joint)
    text = _cli("compare", str(path), str(other), cwd=tmp_path).stdout
    assert f"  not compared (A has 2 joints, B 3): {', '.join(per_joint)}\n" in text


def test_plot_writes_a_png(paper_rrd, tmp_path):
    pytest.importorskip("matplotlib")
    out = tmp_path / "fig.png"
    p = _cli("plot", str(paper_rrd[0]), "-o", str(out), cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 50_000


def _start_long_run(out, cwd):
    """A real ``robobs run`` of 1000 simulated s at 40 physics substeps per control step
    (100001 steps, half a minute of work even alone, in little memory), returned once
    its partial recording exists and has grown past its first chunks: demonstrably started,
    with no timed guess. SIGINT is given its default action (a shell without job control
    would have the child ignore it)."""
    partial = out.with_name(out.name + ".partial")
    proc = subprocess.Popen([sys.executable, "-m", "robobs.cli", "run", str(PAPER), "--set",
                             "duration=1000", "--set", "physics_substeps=40", "-o", str(out)],
                            cwd=cwd,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 300
    while proc.poll() is None and time.monotonic() < deadline and (
            not partial.exists() or partial.stat().st_size < 2e6):
        time.sleep(0.1)
    if proc.poll() is not None or not partial.exists() or partial.stat().st_size < 2e6:
        proc.kill()
        raise AssertionError(f"the run did not start writing: {proc.communicate()}")
    return proc, partial


def test_a_killed_run_leaves_a_readable_partial_file_and_a_second_writer_is_refused(tmp_path):
    out = tmp_path / "killed.rrd"
    proc, partial = _start_long_run(out, tmp_path)
    try:
        assert not out.exists()                   # the output path only holds finished runs
        second = _cli("run", str(PAPER), "--set", "duration=0.1", "-o", str(out), cwd=tmp_path)
        live = _cli("inspect", str(partial), cwd=tmp_path)       # while its writer runs
        assert proc.poll() is None, "the run ended before it could be killed"
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.communicate()
    assert second.returncode == 2, second.stderr
    assert second.stderr.splitlines() == [
        f"robobs: error: {out}: another robobs process is writing it now ({partial} is "
        f"locked); wait for it to end or give another output"]
    assert not out.exists()
    assert live.returncode == 0 and "the run was still being written;" in live.stdout
    p = _cli("inspect", str(partial), "--json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    d = json.loads(p.stdout)                      # the first run's, untouched by the second
    assert d["complete"] is False and d["outcome"] == "unfinished"
    assert d["duration_s"] == 1000 and 100 <= d["steps"] < 100001
    assert all(c["samples"] == d["steps"] for c in d["channels"].values())
    text = _cli("inspect", str(partial), cwd=tmp_path).stdout
    assert "the file has no footer: the run was cut short" in text
    missing = _cli("inspect", str(out), cwd=tmp_path)
    assert missing.returncode == 2
    assert missing.stderr.splitlines() == [
        f"robobs: error: {out}: no such file; its run left {partial} (it was killed or "
        f"interrupted, or is still running): read that file"]
    csv_out = tmp_path / "k.csv"
    e = _cli("export", str(partial), "-o", str(csv_out), cwd=tmp_path)
    assert e.returncode == 0 and "(the run was cut short)" in e.stdout, e.stderr
    with open(csv_out) as f:
        assert sum(1 for _ in f) == d["steps"] + 1
    if importlib.util.find_spec("matplotlib"):
        f = _cli("plot", str(partial), "-o", str(tmp_path / "k.png"), cwd=tmp_path)
        assert f.returncode == 0 and "(the run was cut short)" in f.stdout, f.stderr


def test_ctrl_c_closes_the_recording_at_the_partial_path_and_exits_130(tmp_path):
    out = tmp_path / "int.rrd"
    proc, partial = _start_long_run(out, tmp_path)
    proc.send_signal(signal.SIGINT)
    try:
        stdout, stderr = proc.communicate(timeout=300)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    assert proc.returncode == 130, stderr
    lines = stderr.splitlines()
    assert len(lines) == 1, stderr
    m = re.fullmatch(r"robobs: interrupted at t = (\d+\.\d\d) s; partial recording in (.+)",
                     lines[0])
    assert m and m.group(2) == str(partial), lines
    assert stdout == "" and not out.exists()      # only finished runs at the output path
    data = robobs.read_recording(partial)
    assert data.complete                          # closed cleanly: footer written
    assert data.run_info["outcome"] == "interrupted" and data.unfinished == "interrupted"
    assert f"{data.time[-1]:.2f}" == m.group(1)
    np.testing.assert_array_equal(data.step, np.arange(len(data.step)))
    assert len(data.step) >= 100 and all(len(v) == len(data.step) for v in data.signals.values())
    text = _cli("inspect", str(partial), cwd=tmp_path).stdout
    assert "WARNING: the run was interrupted (Ctrl-C); read up to step" in text
    assert "outcome: interrupted" in text
    if RERUN:
        assert subprocess.run([RERUN, "rrd", "verify", str(partial)],
                              capture_output=True).returncode == 0


@pytest.mark.parametrize("kind", ["missing", "not an rrd", "not robobs", "empty", "cut header"])
def test_bad_files_exit_2_with_one_line(kind, tmp_path, paper_rrd, capsys):
    f = tmp_path / "bad.rrd"
    if kind == "not an rrd":
        f.write_text("name: paper\n" * 100)
    elif kind == "not robobs":
        rec = rr.RecordingStream("someone_else")
        rec.save(f)
        rec.log("x", rr.Scalars(1.0))
        rec.disconnect()
    elif kind == "empty":
        f.write_bytes(b"")
    elif kind == "cut header":
        f.write_bytes(paper_rrd[0].read_bytes()[:40])
    for cmd in (["inspect", str(f)], ["export", str(f), "-o", str(tmp_path / "x.csv")],
                ["plot", str(f), "-o", str(tmp_path / "x.png")]):
        assert robobs.cli.main(cmd) == 2, (kind, cmd)     # in-process: the same code path
        err = capsys.readouterr().err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"robobs: error: {f}: "), err
    assert not (tmp_path / "x.csv").exists() and not (tmp_path / "x.png").exists()


def test_a_run_that_diverged_at_step_0_can_be_inspected(tmp_path, capsys):
    out = tmp_path / "d0.rrd"
    r = robobs.run(robobs.load_scenario(PAPER, {"controller.theta_hat0": 0.0}), recording=out)
    assert r.outcome is robobs.Outcome.DIVERGED and len(r.time) == 0
    for cmd in (["inspect", str(out)], ["inspect", str(out), "--json"]):
        assert robobs.cli.main(cmd) == 0, cmd
    assert "0 steps" in capsys.readouterr().out
    assert robobs.read_recording(out)["control/tau"].shape == (0, 2)


def test_plot_and_export_refuse_a_recording_with_no_step(tmp_path, capsys):
    out = tmp_path / "d0.rrd"
    r = robobs.run(robobs.load_scenario(PAPER, {"controller.theta_hat0": 0.0}), recording=out)
    for cmd, what in ((["export", str(out), "-o", str(tmp_path / "d0.csv")], "export"),
                      (["plot", str(out), "-o", str(tmp_path / "d0.png")], "plot")):
        assert robobs.cli.main(cmd) == 2, cmd
        assert capsys.readouterr().err.splitlines() == [
            f"robobs: error: {out}: no complete step to {what} (the run diverged at "
            f"t = 0.00 s: {r.reason})"]
    assert not (tmp_path / "d0.csv").exists() and not (tmp_path / "d0.png").exists()


def test_a_file_cut_anywhere_is_read_or_refused_in_one_line(paper_rrd, tmp_path, capsys):
    """Cuts at every 50 kB: either a robobs recording cut short (exit 0) or, before its first
    message, exit 2; never a crash. The properties are flushed first, so any cut that holds
    data is still recognisably a robobs recording."""
    data = paper_rrd[0].read_bytes()
    f = tmp_path / "cut.rrd"
    kinds = set()
    for size in range(50_000, len(data), 50_000):
        f.write_bytes(data[:size])
        code = robobs.cli.main(["inspect", str(f), "--json"])
        captured = capsys.readouterr()
        assert code in (0, 2), (size, captured.err)
        if code == 0:
            d = json.loads(captured.out)
            assert d["complete"] is False and d["name"] == "paper"
            kinds.add("cut short")
        else:
            assert len(captured.err.strip().splitlines()) == 1
            kinds.add("refused")
    assert "cut short" in kinds


def test_compare_json_is_strict_json(paper_rrd, tmp_path):
    other = tmp_path / "pd.rrd"
    robobs.run(robobs.load_scenario(PAPER, {"duration": 3.0, "controller": {
        "type": "pd_gravity", "known": {"m1": 1, "l1": 1, "l2": 1, "g": 9.81}, "Kp": [100, 50],
        "Kd": [20, 10], "velocity_filter": 50}}), recording=other)
    p = _cli("compare", str(paper_rrd[0]), str(other), "--json", cwd=tmp_path)
    assert p.returncode == 0, p.stderr

    def no_nan(token):
        raise ValueError(f"non-JSON constant {token}")

    d = json.loads(p.stdout, parse_constant=no_nan)
    assert d["largest_differences"]["control/z2"] is None


def test_3d_poses_equal_mujoco_kinematics(tmp_path):
    """The vectorised forward kinematics of ``world.ArmScene.poses`` against ``mj_kinematics``,
    on the arm and on a chain with rotated bodies, offset joint anchors and skew axes."""
    from robobs.world import ArmScene

    chain = tmp_path / "chain.xml"
    chain.write_text("""<mujoco><worldbody>
      <body name="a" pos="0.1 0.2 0.3" quat="0.9 0.1 -0.3 0.2">
        <joint type="hinge" axis="0.3 -1 0.2" pos="0.05 0 -0.1" ref="0.4"/>
        <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
        <body name="b" pos="0.5 -0.2 0.1" euler="0.3 0.2 0.1">
          <joint type="hinge" axis="1 0 0"/>
          <joint type="hinge" axis="0 0.6 0.8" pos="0 0.1 0"/>
          <inertial pos="0 0 0" mass="1" diaginertia="1 1 1"/>
          <body name="payload" pos="0.3 0 0"><geom type="sphere" size="0.05"/></body>
        </body>
      </body></worldbody></mujoco>""")
    rng = np.random.default_rng(3)
    for model in (ROOT / "mjcf" / "two_link_arm" / "two_link_arm.xml", chain):
        scene = ArmScene(model)
        q = rng.uniform(-7, 7, (500, scene.model.nq))
        pos, quat = scene.poses(q)
        ref_pos, ref_quat = scene._poses_by_mj_kinematics(q)
        np.testing.assert_allclose(pos, ref_pos, rtol=0, atol=1e-14)
        np.testing.assert_allclose(quat, ref_quat, rtol=0, atol=1e-14)


def test_a_payload_of_zero_mass_in_the_mjcf_is_drawn_and_recorded(tmp_path):
    """An MJCF whose payload body has mass 0 (the scenario gives the true mass): the run
    records, the payload drawn at the MJCF's size (there is no mass to scale it by)."""
    arm = tmp_path / "arm"
    shutil.copytree(ROOT / "mjcf" / "two_link_arm", arm)
    xml = arm / "two_link_arm.xml"
    text = xml.read_text()
    assert text.count('mass="1.5"') == 1
    xml.write_text(text.replace('mass="1.5"', 'mass="0"'))
    s = robobs.load_scenario(PAPER, {"duration": 0.2, "plant.model": str(xml)})
    out = tmp_path / "zero.rrd"
    r = robobs.run(s, recording=out)
    assert r.outcome is robobs.Outcome.COMPLETED
    data = robobs.read_recording(out)
    assert data.complete and data["truth/payload_mass"][-1, 0] == s.plant.payload_mass
