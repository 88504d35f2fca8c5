"""What acts in the plant but not in the controller's model (the MJCF's joint limits, contacts
and equality constraints): the run says so in its events, at the step the recorded truth
shows it, alone and in a batch alike (each lane its own), and never where MuJoCo would not
act (limits or contacts switched off, contacts inside a geom's gap) or for the shipped arms."""

from pathlib import Path

import mujoco
import numpy as np
import pytest

import robobs
from robobs import lockstep
from robobs.cli import main
from robobs.outputs import partial_path
from robobs.runner import UNMODELLED_HOLD

from conftest import PAPER, ROOT

ARM = ROOT / "mjcf" / "two_link_arm" / "two_link_arm.xml"
LO, HI = -0.5, 0.8               # the elbow's range in the limited arm; the paper's swings +-1
FLOOR = -1.5                     # m, the floor's height in the arm with contacts
RADIUS = 0.06                    # m, the payload's sphere
DURATION = 12.0                  # s: the square's first period and a bit, both ends of it
ELBOW = '<joint name="elbow_joint"/>'
UNKNOWN = "unknown to the controller's model"


def _arm(tmp_path, *edits, name="arm.xml", **overrides):
    text = ARM.read_text()
    for old, new in edits:
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / name
    path.write_text(text)
    # fixed substeps: one Batch takes the runs (``auto``, whose error control is each plant's,
    # would step them one by one, and takes many substeps in contact)
    return robobs.load_scenario(PAPER, {"plant.model": str(path), "physics_substeps": 2,
                                        "duration": DURATION, **overrides})


def _limited(tmp_path, lo=LO, hi=HI, margin=0.0, name="arm.xml", **overrides):
    return _arm(tmp_path, (ELBOW, f'<joint name="elbow_joint" range="{lo} {hi}" '
                                  f'margin="{margin}"/>'), name=name, **overrides)


def _floor(tmp_path, payload='contype="1" conaffinity="1"', floor=FLOOR, name="floor.xml",
           edits=()):
    """The paper's arm with collisions on, a colliding payload and a floor at z = ``floor``,
    which the payload reaches when the square swings both joints down (and ``edits``)."""
    return _arm(tmp_path, *edits, ('<flag contact="disable"/>', ''),
                ('<geom name="payload_geom"/>', f'<geom name="payload_geom" {payload}/>'),
                ('<light pos="0 -3 3" dir="0 1 -1"/>',
                 f'<light pos="0 -3 3" dir="0 1 -1"/><geom name="floor" type="plane" '
                 f'pos="0 0 {floor}" size="3 3 .1" contype="1" conaffinity="1"/>'), name=name)


def _episodes(acting: np.ndarray, hold: int) -> list[tuple[int, int | None, int]]:
    """(first step, end-event step or None, last step acting) of each episode of ``acting``
    (per recorded row), an episode ending once ``hold`` rows have passed without it acting."""
    out, last = [], None
    for i, on in enumerate(acting):
        if on:
            if last is None:
                out.append([i, None, i])
            last = out[-1][2] = i
        elif last is not None and i - last >= hold:
            out[-1][1], last = i, None
    return [tuple(e) for e in out]


def _at_limit(q, lo=LO, hi=HI, margin=0.0):
    return (q - lo < margin) | (hi - q < margin)        # MuJoCo's test (mj_instantiateLimit)


def _unmodelled(result):
    return [(e.step, e.level, e.text) for e in result.events
            if any(w in e.text for w in ("range limit", "contact", "equality"))]


def _hold(scenario):
    return round(UNMODELLED_HOLD / scenario.control_period)


def test_a_joint_limit_is_reported_when_the_recorded_position_reaches_it(tmp_path):
    scenario = _limited(tmp_path)
    result = robobs.run(scenario)
    q2 = result["truth/q"][:, 1]
    expected = _episodes(_at_limit(q2), _hold(scenario))
    assert len(expected) >= 2                    # the square drives the elbow into both ends
    events = _unmodelled(result)
    starts = [(s, text) for s, level, text in events if level == "WARN"]
    ends = [(s, text) for s, level, text in events if level == "INFO"]
    assert [s for s, _ in starts] == [a for a, _, _ in expected]
    assert [s for s, _ in ends] == [b for _, b, _ in expected if b is not None]
    assert {HI if q2[s] > HI else LO for s, _ in starts} == {HI, LO}
    for s, text in starts:
        bound = HI if q2[s] > HI else LO
        assert text == (f"elbow_joint at its range limit {bound:.6g} rad (q = {q2[s]:.6g} "
                        f"rad), {UNKNOWN}")
    # the end names the first step after the last one at the limit
    for (s, text), (_, _, last) in zip(ends, expected):
        assert text == f"elbow_joint off its range limit since t = {(last + 1) * 0.01:.10g} s"
    assert result.outcome.value == "completed"


def test_a_margin_moves_the_limit_in_and_a_q0_at_it_is_reported_at_step_0(tmp_path):
    margin = 0.05
    scenario = _limited(tmp_path, margin=margin, **{"plant.q0": [0.0, HI - margin / 2]})
    result = robobs.run(scenario)
    q2 = result["truth/q"][:, 1]
    expected = _episodes(_at_limit(q2, margin=margin), _hold(scenario))
    assert expected[0][0] == 0
    starts = [(s, text) for s, level, text in _unmodelled(result) if level == "WARN"]
    assert [s for s, _ in starts] == [a for a, _, _ in expected]
    for s, text in starts:                               # the bound within the margin
        bound = LO if q2[s] - LO < margin else HI
        assert text.startswith(f"elbow_joint at its range limit {bound:.6g} rad (q = "
                               f"{q2[s]:.6g} rad)"), text
    assert {LO, HI} == {LO if q2[s] - LO < margin else HI for s, _ in starts}


def test_an_episode_ending_within_its_hold_before_the_run_ends_is_closed(tmp_path, capsys):
    """The run ends less than UNMODELLED_HOLD after the elbow left its limit: the end event
    still comes (at the last step), and ``robobs run`` says when the episode ended."""
    full = robobs.run(_limited(tmp_path))
    first = _episodes(_at_limit(full["truth/q"][:, 1]), 10)[0]
    left = first[2] + 1                                   # the first step off the limit
    duration = (left + 5) * 0.01                          # 5 steps on: within the hold
    result = robobs.run(_limited(tmp_path, duration=duration))
    events = _unmodelled(result)
    # the last step of a run of n = left + 6 rows is n - 1
    assert events[-1] == (left + 5, "INFO", f"elbow_joint off its range limit since t = "
                                            f"{left * 0.01:.10g} s")
    start = next(text for _, level, text in events if level == "WARN")
    assert main(["run", str(PAPER), "--set", f"plant.model={tmp_path / 'arm.xml'}",
                 "--set", "physics_substeps=2", "--set", f"duration={duration}",
                 "-o", str(tmp_path / "a.rrd")]) == 0
    assert f"{start}, until t = {left * 0.01:.2f} s" in capsys.readouterr().out


def test_robobs_run_says_when_each_limit_episode_ends(tmp_path, capsys):
    """``robobs run``'s summary gives each warning of a joint at its limit with the time the
    joint left it, from the recorded q."""
    result = robobs.run(_limited(tmp_path))
    expected = _episodes(_at_limit(result["truth/q"][:, 1]), 10)
    assert main(["run", str(PAPER), "--set", f"plant.model={tmp_path / 'arm.xml'}",
                 "--set", "physics_substeps=2", "--set", f"duration={DURATION}",
                 "-o", str(tmp_path / "a.rrd")]) == 0
    out = capsys.readouterr().out
    starts = [e for e in result.events if e.level == "WARN" and "range limit" in e.text]
    for e, (first, end, last) in zip(starts, expected):
        until = f"until t = {(last + 1) * 0.01:.2f} s" if end is not None else \
            "to the end of the run"
        assert f"t = {first * 0.01:.2f} s: {e.text}, {until}" in out, out


def test_contacts_are_reported_when_the_payload_reaches_the_floor(tmp_path):
    result = robobs.run(_floor(tmp_path))
    q = result["truth/q"]
    z = np.sin(q[:, 0]) + np.sin(q[:, 0] + q[:, 1])      # the payload's height, l1 = l2 = 1 m
    first = int(np.argmax(z - RADIUS < FLOOR))
    assert first > 0
    events = _unmodelled(result)
    step, level, text = events[0]
    # MuJoCo finds the contacts of its last substep, half a period before the recorded state
    assert step in (first, first + 1) and level == "WARN"
    assert text == (f"contacts act on the arm (the MJCF's geoms collide: 'floor' with "
                    f"'payload_geom'), {UNKNOWN}")
    assert any(level == "INFO" and text.startswith("no contact acts on the arm since t = ")
               for _, level, text in events)
    # nothing is reported while the payload is clear of the floor by more than a period's travel
    clear = z - RADIUS > FLOOR + 0.05
    assert all(not clear[s] for s, level, _ in events if level == "WARN")


@pytest.mark.parametrize("edit", [
    ("flag", ('<flag contact="disable"/>', '<flag limit="disable"/>')),
    ("equality off", ('<flag contact="disable"/>', '<flag contact="disable" '
                      'equality="disable"/>')),
])
def test_nothing_is_reported_where_mujoco_switches_it_off(tmp_path, edit):
    _, change = edit
    scenario = _arm(tmp_path, (ELBOW, f'<joint name="elbow_joint" range="{LO} {HI}"/>'),
                    ('</actuator>', '</actuator><equality><joint joint1="elbow_joint"/>'
                                    '</equality>'), change)
    result = robobs.run(scenario)
    kinds = {text.split(" ")[-1] for _, _, text in _unmodelled(result)}
    if "limit" in change[1]:
        assert not any("range limit" in t for _, _, t in _unmodelled(result))
    else:
        assert not any("equality" in t for _, _, t in _unmodelled(result)), kinds
        assert np.ptp(result["truth/q"][:, 1]) > 0.5        # the elbow is free: it swings


def test_a_contact_warning_names_the_geoms_that_collide(tmp_path):
    """The warning names the pairs whose contacts act at the state it reports (MuJoCo's forward
    dynamics there): the floor and the payload's sphere, the only geoms that can touch; a geom
    without a name by its number and body. A run in a batch says what the run alone says."""
    named = _floor(tmp_path)
    unnamed_xml = tmp_path / "unnamed.xml"
    unnamed_xml.write_text(Path(named.plant.model).read_text().replace(
        'name="payload_geom" ', ''))
    unnamed = robobs.load_scenario(PAPER, {"plant.model": str(unnamed_xml),
                                           "physics_substeps": 2, "duration": DURATION})
    m = mujoco.MjModel.from_xml_path(str(unnamed_xml))
    sphere = int(np.flatnonzero(m.geom_bodyid == m.body("payload").id)[0])
    for scenario, payload in ((named, "'payload_geom'"),
                              (unnamed, f"geom {sphere} of body 'payload'")):
        alone = robobs.run(scenario)
        warnings = [e.text for e in alone.events if e.text.startswith("contacts act")]
        assert len(warnings) >= 1 and set(warnings) == {
            f"contacts act on the arm (the MJCF's geoms collide: 'floor' with {payload}), "
            f"{UNKNOWN}"}
        assert lockstep.run_batch([scenario, scenario])[1].events == alone.events


def test_contacts_mujoco_finds_but_excludes_are_not_reported(tmp_path):
    """With a margin and a gap on the payload, MuJoCo finds the floor's contact well before it
    acts, and marks it excluded (no constraint rows): nothing is reported."""
    import mujoco
    from robobs.plant import MujocoPlant

    scenario = _floor(tmp_path, 'contype="1" conaffinity="1" margin="0.5" gap="0.5"',
                      floor=-2.55)
    result = robobs.run(scenario)
    assert not _unmodelled(result)
    q = result["truth/q"]
    lowest = int(np.argmin(np.sin(q[:, 0]) + np.sin(q[:, 0] + q[:, 1])))
    plant = MujocoPlant(scenario)
    plant.data.qpos[:] = q[lowest]
    mujoco.mj_forward(plant.model, plant.data)
    assert plant.data.ncon == 1 and plant.data.contact[0].exclude == 1    # found, excluded


def test_a_mixed_batch_reports_for_each_run_what_it_does_alone(tmp_path):
    """Runs with other ranges, a margin, another control period and none at all, side by side:
    each lane's events are the run's own (a bound, a hold, a joint of another lane would show),
    with a few joints in the batch (lists) and many (numpy)."""
    runs = [_limited(tmp_path),
            _arm(tmp_path, name="plain.xml"),
            _limited(tmp_path, -0.3, 0.6, name="narrow.xml"),
            _limited(tmp_path, margin=0.05, name="margin.xml"),
            _limited(tmp_path, -0.7, 0.9, name="fine.xml", control_period=0.005)]
    alone = [robobs.run(s) for s in runs]
    assert len({tuple(_unmodelled(r)) for r in alone}) == len(runs)
    for batch in (runs, runs * 3):                         # 10 and 30 joints
        for result, expected in zip(lockstep.run_batch(batch), alone * 3):
            assert result.events == expected.events
            np.testing.assert_array_equal(result["truth/q"], expected["truth/q"])


def test_a_batch_of_arms_that_collide_and_arms_that_cannot(tmp_path):
    """Arms of different layouts (a floor geom more) run in one batch, each as alone; one
    reaches both its elbow's limit and the floor."""
    both = _floor(tmp_path, name="both.xml", edits=[(ELBOW, f'<joint name="elbow_joint" '
                                                            f'range="{LO} {HI}"/>')])
    runs = [_floor(tmp_path), _arm(tmp_path, name="plain.xml"), both, _floor(tmp_path)]
    alone = [robobs.run(s) for s in runs]
    texts = " ".join(e.text for e in alone[2].events)
    assert "range limit" in texts and "contacts act" in texts
    for result, expected in zip(lockstep.run_batch(runs), alone):
        assert result.events == expected.events


def test_an_equality_constraint_is_named_at_the_start(tmp_path):
    scenario = _arm(tmp_path, ('</actuator>', '</actuator><equality><joint name="lock" '
                               'joint1="elbow_joint"/><joint joint1="shoulder_joint" '
                               'active="false"/></equality>'))
    result = robobs.run(scenario)
    assert (result.events[1].step, result.events[1].level) == (0, "WARN")
    assert result.events[1].text == f"the MJCF's equality constraint 'lock' acts in the plant, " \
                                    f"{UNKNOWN}"
    # it acts: the elbow stays at its q0 within the soft constraint's give
    assert np.abs(result["truth/q"][:, 1]).max() < 0.05


def test_a_tendons_range_limit_is_named_at_the_start(tmp_path):
    """A fixed tendon coupling the joints, its length shoulder + elbow limited to +-0.3:
    named at the start (the run watches joints' ranges, not tendons'), and it acts: the
    recorded q keep the length to 0.62 (the soft limit gives under the controller's torques)
    where the run without it reaches 2; nothing is named where limits are off."""
    tendon = ('</mujoco>', '<tendon><fixed name="coupler" range="-0.3 0.3"><joint '
                           'joint="shoulder_joint" coef="1"/><joint joint="elbow_joint" '
                           'coef="1"/></fixed></tendon></mujoco>')
    limited = robobs.run(_arm(tmp_path, tendon))
    assert (0, "WARN", "the MJCF's tendon range limit (coupler [-0.3, 0.3]) acts in the "
                       f"plant, {UNKNOWN} (the run does not say when)") in \
        [(e.step, e.level, e.text) for e in limited.events]
    length = limited["truth/q"] @ [1.0, 1.0]
    free = robobs.run(_arm(tmp_path, name="free.xml"))["truth/q"] @ [1.0, 1.0]
    assert np.abs(length).max() < 0.7 and np.abs(free).max() > 1.9
    off = robobs.run(_arm(tmp_path, tendon, ('<flag contact="disable"/>',
                                             '<flag contact="disable" limit="disable"/>'),
                          name="off.xml"))
    assert not any("tendon range" in e.text for e in off.events)


@pytest.mark.parametrize("path", [ROOT / "scenarios" / "panda.yaml",
                                  ROOT / "examples" / "own_arm" / "servo_arm.yaml"])
def test_the_shipped_arms_with_ranges_report_nothing_unmodelled(path):
    """The Panda's and the own-arm example's joints have ranges (the watch is on): their runs
    stay within them."""
    scenario = robobs.load_scenario(path, {"duration": 5.0})
    result = robobs.run(scenario)
    assert not _unmodelled(result)


def test_the_mjcfs_own_passive_forces_are_named_at_the_start(tmp_path):
    """Joint damping, stiffness, friction loss and gravity compensation in the MJCF act in the
    plant and not in MuJoCo's bias (the controller's model): one warning at step 0 names them,
    per joint; the scenario's own joint_damping and joint_friction are not the MJCF's."""
    scenario = _arm(tmp_path, ('<joint name="elbow_joint"/>',
                               '<joint name="elbow_joint" damping="0.5" stiffness="2"/>'),
                    ('<joint name="shoulder_joint"/>',
                     '<joint name="shoulder_joint" frictionloss="0.25"/>'),
                    ('<body name="link2" pos="1 0 0">', '<body name="link2" pos="1 0 0" '
                                                        'gravcomp="1">'),
                    **{"plant.joint_damping": [3.0, 3.0]})
    result = robobs.run(scenario)
    start = [(e.level, e.text) for e in result.events if e.step == 0][1:]
    assert ("WARN", "the MJCF's joint damping (elbow_joint 0.5); joint stiffness "
                    "(elbow_joint 2); joint friction loss (shoulder_joint 0.25); gravity "
                    "compensation of link2 act in the plant, unknown to the controller's "
                    "model (MuJoCo's bias holds no passive forces)") in start
    # the same arm with passive forces off: nothing to name
    off = _arm(tmp_path, ('<joint name="elbow_joint"/>', '<joint name="elbow_joint" '
                                                         'damping="0.5"/>'),
               ('<flag contact="disable"/>', '<flag contact="disable" damper="disable"/>'),
               name="off.xml")
    assert not any("MJCF's joint" in e.text for e in robobs.run(off).events)


def test_the_own_arm_example_names_its_joint_damping():
    result = robobs.run(robobs.load_scenario(ROOT / "examples" / "own_arm" / "servo_arm.yaml",
                                             {"duration": 0.1}))
    assert [e.text for e in result.events if e.level == "WARN" and e.step == 0] == [
        "the MJCF's joint damping (shoulder 0.1, elbow 0.1) acts in the plant, unknown to the "
        "controller's model (MuJoCo's bias holds no passive forces)"]


def test_a_sweeps_rows_count_each_runs_limit_and_contact_episodes(tmp_path):
    """The CSV's limit_episodes and contact_episodes: the episodes the recorded truth shows
    (limits), the run's own warnings (contacts), 0 for the arm without either."""
    import csv

    from robobs import sweep as sw

    limited, floor = _limited(tmp_path), _floor(tmp_path)
    plain = ARM
    expected_limits = len(_episodes(_at_limit(robobs.run(limited)["truth/q"][:, 1]), 10))
    contacts = sum(e.level == "WARN" and e.text.startswith("contacts act")
                   for e in robobs.run(floor).events)
    spec = sw.Sweep(PAPER, PAPER, {"physics_substeps": 2, "duration": DURATION}, "grid",
                    {"plant.model": [str(tmp_path / "arm.xml"), str(tmp_path / "floor.xml"),
                                     str(plain)]}, name="episodes")
    sw.run_sweep(spec, tmp_path / "e.csv", 1)
    with open(tmp_path / "e.csv") as f:
        rows = list(csv.DictReader(f))
    got = [(int(r["limit_episodes"]), int(r["contact_episodes"])) for r in rows]
    assert got == [(expected_limits, 0), (0, contacts), (0, 0)]
    assert expected_limits >= 2 and contacts >= 1


def test_a_recording_gives_its_events_back_and_inspect_lists_the_warnings(tmp_path, capsys):
    """read_recording's events are the run's, to the bit; ``inspect`` prints the warnings as
    ``robobs run`` does, each episode with its end, and ``--json`` gives every event."""
    import json

    from robobs.readback import read_recording

    scenario = _limited(tmp_path)
    out = tmp_path / "limited.rrd"
    result = robobs.run(scenario, recording=out)
    data = read_recording(out)
    assert data.events == result.events and len(data.events) > 4
    assert main(["inspect", str(out)]) == 0
    text = capsys.readouterr().out
    expected = _episodes(_at_limit(result["truth/q"][:, 1]), 10)
    starts = [e for e in result.events if e.level == "WARN" and "range limit" in e.text]
    for e, (first, end, last) in zip(starts, expected):
        until = f"until t = {(last + 1) * 0.01:.2f} s" if end is not None else \
            "to the end of the run"
        assert f"  t = {first * 0.01:.2f} s: {e.text}, {until}\n" in text
    assert main(["inspect", str(out), "--json"]) == 0
    events = json.loads(capsys.readouterr().out)["events"]
    assert [(e["step"], e["level"], e["text"]) for e in events] == \
        [(e.step, e.level, e.text) for e in result.events]
    assert [e.get("until_s") for e in events if "range limit" in e["text"]
            and e["level"] == "WARN"][0] == pytest.approx((expected[0][2] + 1) * 0.01)
    # a diverged run's recording holds its divergence event too
    diverged = robobs.run(_limited(tmp_path, **{"divergence.max_velocity": 0.5}),
                          recording=tmp_path / "d.rrd")
    assert diverged.outcome.value == "diverged"
    assert read_recording(tmp_path / "d.rrd").events == diverged.events


#: each passive force of the MJCF, the edit of the paper's arm that adds it alone, and the
#: MuJoCo force (at a moving state off every rest length) that shows whether it acts
PASSIVE = {
    "joint damping": ((ELBOW, '<joint name="elbow_joint" damping="0 1"/>'),
                      lambda d: d.qfrc_damper),                   # a polynomial term only
    "joint stiffness": ((ELBOW, '<joint name="elbow_joint" stiffness="0 1"/>'),
                        lambda d: d.qfrc_spring),
    "joint friction loss": ((ELBOW, '<joint name="elbow_joint" frictionloss="0.1"/>'),
                            lambda d: [d.nf]),
    "tendon damping": (('</mujoco>', '<tendon><fixed name="coupling" damping="0.3"><joint '
                        'joint="shoulder_joint" coef="1"/><joint joint="elbow_joint" '
                        'coef="-1"/></fixed></tendon></mujoco>'), lambda d: d.qfrc_damper),
    "tendon stiffness": (('</mujoco>', '<tendon><fixed name="coupling" stiffness="1"><joint '
                          'joint="shoulder_joint" coef="1"/><joint joint="elbow_joint" '
                          'coef="-1"/></fixed></tendon></mujoco>'), lambda d: d.qfrc_spring),
    "tendon friction loss": (('</mujoco>', '<tendon><fixed name="coupling" frictionloss="0.1">'
                              '<joint joint="shoulder_joint" coef="1"/><joint '
                              'joint="elbow_joint" coef="-1"/></fixed></tendon></mujoco>'),
                             lambda d: [d.nf]),
    "motor damping": (('<motor name="elbow" joint="elbow_joint" class="arm"/>',
                       '<motor name="elbow" joint="elbow_joint" class="arm" damping="2"/>'),
                      lambda d: d.qfrc_damper),
    "gravity compensation": (('<body name="link2" pos="1 0 0">',
                              '<body name="link2" pos="1 0 0" gravcomp="1">'),
                             lambda d: d.qfrc_gravcomp),
    "fluid forces": (('<option timestep="0.001"', '<option density="1.2" viscosity="1.8e-5" '
                                                  'timestep="0.001"'), lambda d: d.qfrc_fluid),
}
FLAGS = ['', 'damper="disable"', 'spring="disable"', 'damper="disable" spring="disable"',
         'frictionloss="disable"', 'constraint="disable"', 'gravity="disable"']


def test_each_passive_force_is_named_exactly_where_mujoco_applies_it(tmp_path):
    """Each of the MJCF's passive forces alone, under every switch that could turn it off (and
    gravity compensation in zero gravity): the warning names it exactly when MuJoCo's own
    force of that kind is nonzero at a moving state, with the value as the MJCF writes it."""
    import mujoco

    from robobs.plant import passive_note

    for label, (edit, force) in PASSIVE.items():
        for flags in FLAGS + (['gravity="0 0 0"'] if label == "gravity compensation" else []):
            where = ('gravity="0 0 -9.81"', flags) if flags == 'gravity="0 0 0"' else \
                ('<flag contact="disable"/>', f'<flag contact="disable" {flags}/>')
            name = f"{label.replace(' ', '_')}_{len(flags)}.xml"
            path = _arm(tmp_path, edit, where, name=name).plant.model
            m = mujoco.MjModel.from_xml_path(str(path))
            d = mujoco.MjData(m)
            d.qpos[:], d.qvel[:] = [0.4, -0.3], [1.0, 2.0]
            mujoco.mj_forward(m, d)
            note = passive_note(m)
            acts = bool(np.any(force(d)))
            assert (note is not None and f"MJCF's {label}" in note) == acts, (label, flags)
            assert acts or note is None, (label, flags, note)
            if label == "joint damping" and acts:
                assert "joint damping (elbow_joint 0 1) acts in the plant" in note
            if label == "fluid forces" and acts:
                assert "viscosity 1.8e-05 Pa s) act in the plant" in note     # plural


def test_several_passive_forces_are_named_in_one_warning_at_the_start(tmp_path):
    edits = [PASSIVE[k][0] for k in ("tendon damping", "fluid forces", "motor damping")]
    result = robobs.run(_arm(tmp_path, *edits))
    assert ("WARN", "the MJCF's tendon damping (coupling 0.3); motor damping (elbow 2); fluid "
                    "forces (density 1.2 kg/m^3, viscosity 1.8e-05 Pa s) act in the plant, "
                    f"{UNKNOWN} (MuJoCo's bias holds no passive forces)") in \
        [(e.level, e.text) for e in result.events if e.step == 0]


def _interrupted(scenario, steps: int, out):
    """The ``RunInterrupted`` of ``scenario`` recorded to ``out``, a real SIGINT arriving
    during the plant step that makes ``steps`` steps."""
    import signal

    from robobs.plant import MujocoPlant
    from robobs.runner import RunInterrupted

    class CtrlC(MujocoPlant):
        def step(self, tau):
            super().step(tau)
            self.steps = getattr(self, "steps", 0) + 1
            if self.steps == steps:
                signal.raise_signal(signal.SIGINT)

    with pytest.raises(RunInterrupted) as caught:
        robobs.run(scenario, recording=out, plant=CtrlC(scenario))
    assert caught.value.steps == steps
    return caught.value


def test_ctrl_c_within_the_hold_closes_the_episode_at_the_last_recorded_step(tmp_path):
    """Ctrl-C a few steps after the elbow left its limit: the end event lands on the run's
    last recorded row (the recording has rows 0..steps-1), not at the step that never ran."""
    scenario = _limited(tmp_path)
    full = robobs.run(scenario)
    left = _episodes(_at_limit(full["truth/q"][:, 1]), 10)[0][2] + 1   # first step off it
    stop_at = left + 3                                 # steps made: the periods 0..left+2
    steps = _interrupted(scenario, stop_at, tmp_path / "c.rrd").steps
    assert steps == stop_at
    events = robobs.read_recording(partial_path(tmp_path / "c.rrd")).events
    end = [e for e in events if "off its range limit" in e.text]
    assert [e.step for e in end] == [steps - 1]
    assert end[0].text.endswith(f"since t = {left * 0.01:.10g} s")
    # Ctrl-C just as the elbow reaches its limit: the state of that step is never a row, and
    # neither is its warning; every event lies on a row of the recording
    first = _episodes(_at_limit(full["truth/q"][:, 1]), 10)[0][0]
    for made in (first, first + 1):
        _interrupted(scenario, made, tmp_path / f"c{made}.rrd")
        data = robobs.read_recording(partial_path(tmp_path / f"c{made}.rrd"))
        assert len(data.time) == made and all(e.step < made for e in data.events)
        assert [e.step for e in data.events if "at its range limit" in e.text] == \
            [first] * (made > first)


def test_an_episode_going_on_when_the_run_ends_lasts_to_its_end(tmp_path, capsys):
    """The run ends (or Ctrl-C stops it) with the elbow at its limit: no end event; ``robobs
    run`` says the episode lasts to the end of the run, ``inspect`` of the interrupted
    recording to the end of the recording (what it holds)."""
    full = robobs.run(_limited(tmp_path))
    first = _episodes(_at_limit(full["truth/q"][:, 1]), 10)[0]
    steps = first[0] + 3
    assert first[2] >= steps                             # still at the limit at the end
    ended = _limited(tmp_path, duration=(steps - 1) * 0.01)
    assert ended.steps == steps
    result = robobs.run(ended)
    start = [e for e in _unmodelled(result) if e[1] == "WARN"]
    assert _unmodelled(result)[-1] == start[-1] and start[-1][0] == first[0]
    assert main(["run", str(PAPER), "--set", f"plant.model={tmp_path / 'arm.xml'}",
                 "--set", "physics_substeps=2", "--set", f"duration={(steps - 1) * 0.01}",
                 "-o", str(tmp_path / "a.rrd")]) == 0
    assert f"{start[-1][2]}, to the end of the run\n" in capsys.readouterr().out
    _interrupted(_limited(tmp_path), steps, tmp_path / "i.rrd")
    assert main(["inspect", str(partial_path(tmp_path / "i.rrd"))]) == 0
    out = capsys.readouterr().out
    assert f"{start[-1][2]}, to the end of the recording\n" in out, out


def test_check_says_the_mjcfs_geoms_may_collide(tmp_path, capsys):
    scenario = _floor(tmp_path)
    main(["check", str(PAPER), "--set", f"plant.model={scenario.plant.model}"])
    assert "  not checked: the MJCF's geoms may collide (a run says when contacts act)\n" in \
        capsys.readouterr().out


def test_plot_shades_a_joints_limit_episodes_in_its_row_and_contacts_in_every_row(tmp_path):
    """The episodes of the run's events, shaded: the elbow's limit episodes in the elbow's
    row only (from when the recorded q reached the limit to when it left, the one still going
    to the recording's end), contact episodes in every row; rows name their joint."""
    pytest.importorskip("matplotlib")
    from robobs import plot
    from robobs.readback import read_recording

    robobs.run(_limited(tmp_path), recording=tmp_path / "l.rrd")
    data = read_recording(tmp_path / "l.rrd")
    assert data.joint_names == ["shoulder_joint", "elbow_joint"]
    expected = [(first * 0.01, (last + 1) * 0.01 if end is not None else data.time[-1])
                for first, end, last in _episodes(_at_limit(data["truth/q"][:, 1]), 10)]
    spans = plot.episode_spans(data, "limit", "elbow_joint")
    assert np.allclose(spans, expected, rtol=0, atol=1e-9) and len(spans) >= 2
    assert plot.episode_spans(data, "limit", "shoulder_joint") == []
    fig = plot.figure([data])
    shaded = [[p for p in ax.patches if p.get_label() == "joint at its range limit"]
              for ax in fig.axes[:8]]
    assert [len(s) for s in shaded] == [0] * 4 + [len(spans)] * 4
    assert sorted(p.get_x() for p in shaded[4]) == pytest.approx([lo for lo, _ in spans])
    assert [t.get_text() for t in fig.axes[0].texts + fig.axes[4].texts] == \
        ["link 1 (shoulder_joint)", "link 2 (elbow_joint)"]
    robobs.run(_floor(tmp_path), recording=tmp_path / "f.rrd")
    floor = read_recording(tmp_path / "f.rrd")
    contacts = plot.episode_spans(floor, "contact")
    assert contacts and all(lo < hi for lo, hi in contacts)
    fig = plot.figure([floor])
    assert all(len([p for p in ax.patches if p.get_label() == "contacts on the arm"]) ==
               len(contacts) for ax in fig.axes[:8])
