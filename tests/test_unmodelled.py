"""What acts in the plant but not in the controller's model (the MJCF's joint limits, contacts
and equality constraints): the run says so in its events, at the step the recorded truth
shows it, alone and in a batch alike, and never for an arm without them."""

import numpy as np
import pytest

import robobs
from robobs import lockstep
from robobs.runner import UNMODELLED_HOLD

from conftest import PAPER, ROOT

ARM = ROOT / "mjcf" / "two_link_arm" / "two_link_arm.xml"
LO, HI = -0.5, 0.8               # the elbow's range in the limited arm; the paper's swings +-1
FLOOR = -1.5                     # m, the floor's height in the arm with contacts
DURATION = 12.0                  # s: the square's first period and a bit, both ends of it


def _arm(tmp_path, *edits, name="arm.xml"):
    text = ARM.read_text()
    for old, new in edits:
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / name
    path.write_text(text)
    # fixed substeps: one Batch takes the runs (``auto``, whose error control is each plant's,
    # would step them one by one, and takes many substeps in contact)
    return robobs.load_scenario(PAPER, {"plant.model": str(path), "physics_substeps": 2,
                                        "duration": DURATION})


def _limited(tmp_path):
    return _arm(tmp_path, ('<joint name="elbow_joint"/>',
                           f'<joint name="elbow_joint" range="{LO} {HI}"/>'))


def _floor(tmp_path):
    """The paper's arm with collisions on, a colliding payload and a floor at z = FLOOR, which
    the payload reaches when the square swings both joints down."""
    return _arm(tmp_path, ('<flag contact="disable"/>', ''),
                ('<geom name="payload_geom"/>',
                 '<geom name="payload_geom" contype="1" conaffinity="1"/>'),
                ('<light pos="0 -3 3" dir="0 1 -1"/>',
                 f'<light pos="0 -3 3" dir="0 1 -1"/><geom name="floor" type="plane" '
                 f'pos="0 0 {FLOOR}" size="3 3 .1" contype="1" conaffinity="1"/>'))


def _episodes(acting: np.ndarray, hold: int) -> list[tuple[int, int | None]]:
    """(first step, end-event step or None) of each episode of ``acting`` (per recorded row),
    an episode ending once ``hold`` rows have passed without it acting."""
    out, last = [], None
    for i, on in enumerate(acting):
        if on:
            if last is None:
                out.append([i, None])
            last = i
        elif last is not None and i - last >= hold:
            out[-1][1], last = i, None
    return [tuple(e) for e in out]


def _unmodelled(result, words):
    return [(e.step, e.level, e.text) for e in result.events if any(w in e.text for w in words)]


def test_a_joint_limit_is_reported_when_the_recorded_position_reaches_it(tmp_path):
    scenario = _limited(tmp_path)
    result = robobs.run(scenario)
    q2 = result["truth/q"][:, 1]
    # MuJoCo's limit test (margin 0): the limit acts where q is beyond the range
    hold = round(UNMODELLED_HOLD / scenario.control_period)
    expected = _episodes((q2 - LO < 0) | (HI - q2 < 0), hold)
    assert len(expected) >= 2                    # the square drives the elbow into both ends
    events = _unmodelled(result, ("range limit",))
    starts = [(s, text) for s, level, text in events if level == "WARN"]
    ends = [(s, text) for s, level, text in events if level == "INFO"]
    assert [s for s, _ in starts] == [a for a, _ in expected]
    assert [s for s, _ in ends] == [b for _, b in expected if b is not None]
    assert {HI if q2[s] > HI else LO for s, _ in starts} == {HI, LO}
    for (s, text) in starts:
        bound = HI if q2[s] > HI else LO
        assert text.startswith(f"elbow_joint at its range limit {bound:.4g} (q = {q2[s]:.4g})")
        assert "the controller's model has no limits" in text
    # the end names the first step after the last one at the limit
    for (s, text), (a, b) in zip(ends, [e for e in expected if e[1] is not None]):
        last = max(i for i in range(a, b) if q2[i] - LO < 0 or HI - q2[i] < 0)
        assert text == f"elbow_joint off its range limit since t = {(last + 1) * 0.01:g} s"
    assert result.outcome.value == "completed"


def test_contacts_are_reported_when_the_payload_reaches_the_floor(tmp_path):
    radius = 0.06                                        # the payload's sphere
    scenario = _floor(tmp_path)
    result = robobs.run(scenario)
    q = result["truth/q"]
    z = np.sin(q[:, 0]) + np.sin(q[:, 0] + q[:, 1])      # the payload's height, l1 = l2 = 1 m
    first = int(np.argmax(z - radius < FLOOR))
    assert first > 0
    events = _unmodelled(result, ("contact",))
    step, level, text = events[0]
    # MuJoCo counts the contacts of its last substep, half a period before the recorded state
    assert step in (first, first + 1) and level == "WARN"
    assert text == "1 contact acts on the arm (the MJCF's geoms collide); the controller's " \
        "model has none"
    assert any(level == "INFO" and text.startswith("no contact on the arm since t = ")
               for _, level, text in events)
    # nothing is reported while the payload is clear of the floor by more than a period's travel
    clear = z - radius > FLOOR + 0.05
    assert all(not clear[s] for s, level, _ in events if level == "WARN")


@pytest.mark.parametrize("make", [_limited, lambda tmp_path: _floor(tmp_path)])
def test_a_batch_reports_what_each_run_alone_does(tmp_path, make):
    scenario = make(tmp_path)
    alone = robobs.run(scenario)
    assert _unmodelled(alone, ("range limit", "contact"))
    # one Batch (BatchPlant) for 20 runs, and the runs one by one through the same loop
    for result in lockstep.run_batch([scenario] * 20):
        assert result.events == alone.events
        np.testing.assert_array_equal(result["truth/q"], alone["truth/q"])


def test_an_equality_constraint_is_named_at_the_start(tmp_path):
    scenario = _arm(tmp_path, ('</actuator>', '</actuator><equality><joint name="lock" '
                               'joint1="elbow_joint"/></equality>'))
    result = robobs.run(scenario)
    assert result.events[1].step == 0
    assert result.events[1].text == ("the MJCF's 1 equality constraint (lock) act in the plant; "
                                     "the controller's model has none")
    # it acts: the elbow stays at its q0 within the soft constraint's give
    assert np.abs(result["truth/q"][:, 1]).max() < 0.05


@pytest.mark.parametrize("name", ["paper.yaml", "panda.yaml", "planar_3link.yaml"])
def test_the_shipped_arms_report_nothing_unmodelled(name):
    result = robobs.run(robobs.load_scenario(ROOT / "scenarios" / name))
    assert not _unmodelled(result, ("range limit", "contact", "equality"))


def test_robobs_run_says_when_each_limit_episode_ends(tmp_path, capsys):
    """``robobs run``'s summary gives each warning of a joint at its limit with the time the
    joint left it: the first step after its last one at the limit, from the recorded q."""
    from robobs.cli import main

    scenario = _limited(tmp_path)
    result = robobs.run(scenario)
    q2 = result["truth/q"][:, 1]
    at = (q2 - LO < 0) | (HI - q2 < 0)
    first = int(np.argmax(at))
    left = first + int(np.argmax(~at[first:]))          # the first step off the limit
    assert main(["run", str(PAPER), "--set", f"plant.model={tmp_path / 'arm.xml'}",
                 "--set", "physics_substeps=2", "--set", f"duration={DURATION}",
                 "-o", str(tmp_path / "a.rrd")]) == 0
    start = next(e for e in result.events if "range limit" in e.text)
    assert f"t = {first * 0.01:.2f} s: {start.text}, until t = {left * 0.01:.2f} s" \
        in capsys.readouterr().out
