"""Live viewing: ``robobs run --connect/--spawn/--realtime`` streams the run to a Rerun viewer
while it happens (here a receiver, ``rerun --save``, stands in for the viewer) and still
writes the recording; a realtime run is paced at wall-clock speed (counted on a fake clock,
never timed) and streamed 20 times per simulated second."""

import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rerun as rr

import robobs
from robobs import recording
from robobs.cli import main
from robobs.readback import RecordingError, read_recording
from robobs.recording import Live, live

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper.yaml"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def receiver(tmp_path):
    """A Rerun gRPC receiver on a free port of 127.0.0.1 saving what it gets: (port, file)."""
    port, out = _free_port(), tmp_path / "received.rrd"
    proc = subprocess.Popen([str(Path(sys.executable).with_name("rerun")), "--save", str(out),
                             "--port", str(port), "--bind", "127.0.0.1"],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        for _ in range(300):                      # until it listens (at most 30 s)
            with socket.socket() as s:
                if s.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.1)
        else:
            pytest.fail("the rerun receiver did not start")
        yield port, out
    finally:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def _received(out: Path, steps: int):
    """The receiver's file once it holds ``steps`` steps (it writes as data arrives)."""
    for _ in range(300):
        try:
            data = read_recording(out)
            if len(data.step) == steps:
                return data
        except RecordingError:
            pass
        time.sleep(0.1)
    pytest.fail(f"{out} did not receive {steps} steps")


def _chunk_steps(path: Path, entity: str = "/truth/q") -> list[np.ndarray]:
    return [c.to_record_batch().column("step").to_numpy()
            for c in rr.chunk.RrdReader(path).stream()
            if c.entity_path == entity and "step" in c.to_record_batch().schema.names]


def test_connect_streams_the_run_to_a_viewer_and_still_writes_the_file(receiver, tmp_path,
                                                                        capsys):
    port, received = receiver
    out = tmp_path / "run.rrd"
    code = main(["run", str(PAPER), "--set", "duration=1", "-o", str(out),
                 "--connect", f"rerun+http://127.0.0.1:{port}/proxy"])
    assert code == 0, capsys.readouterr().err
    written = read_recording(out)
    assert written.complete and len(written.step) == 101
    streamed = _received(received, 101)
    for path, values in written.signals.items():
        np.testing.assert_array_equal(streamed.signals[path], values, err_msg=path)
    assert streamed.properties["scenario"] == written.properties["scenario"]


def test_spawn_starts_a_viewer_and_streams_to_it(receiver, tmp_path, monkeypatch, capsys):
    """``--spawn`` asks Rerun to start a viewer on VIEWER_PORT (here the receiver's port)
    and streams to it. Rerun's own ``spawn`` runs, down to the helper that would start the
    viewer process (recorded, not done: there is no display): ``rr.spawn`` ignores a call
    made without an enabled recording, and mocking it whole hid that --spawn never started
    anything."""
    import rerun.sinks

    port, received = receiver
    spawned = []
    monkeypatch.setattr(recording, "VIEWER_PORT", port)
    monkeypatch.setattr(rerun.sinks, "_spawn_viewer", lambda **kw: spawned.append(kw))
    assert main(["run", str(PAPER), "--set", "duration=0.5", "-o", str(tmp_path / "r.rrd"),
                 "--spawn"]) == 0, capsys.readouterr().err
    assert [s["port"] for s in spawned] == [port]
    assert len(_received(received, 51).step) == 51


class _Clock:
    """Wall-clock time that passes only when slept."""

    def __init__(self):
        self.now, self.wakeups = 100.0, []

    def monotonic(self):
        return self.now

    def sleep(self, seconds):
        assert seconds > 0
        self.now += seconds
        self.wakeups.append(self.now)


def test_realtime_paces_the_run_at_wall_clock_speed_in_chunks_of_50_ms(tmp_path,
                                                                         monkeypatch):
    clock = _Clock()
    monkeypatch.setattr(recording, "_clock", clock)
    scenario = robobs.load_scenario(PAPER, {"duration": 2.0})
    out = tmp_path / "rt.rrd"
    with live(Live(realtime=True)):
        result = robobs.run(scenario, recording=out)
    chunks = _chunk_steps(out)
    np.testing.assert_array_equal(np.concatenate(chunks), np.arange(201))
    # 20 chunks per simulated second (5 steps of 10 ms), the first and last shorter
    assert [len(c) for c in chunks] == [1] + [5] * 40
    # before sending each chunk the recorder slept until the wall clock, from its start,
    # reached the simulated time of the chunk's last step
    last = [result.time[c[-1]] for c in chunks]
    np.testing.assert_allclose(np.array(clock.wakeups) - 100.0, last[1:], atol=1e-9)
    assert clock.now - 100.0 == pytest.approx(2.0)


def test_realtime_streams_every_step_when_the_control_period_is_long(tmp_path, monkeypatch):
    """At 100 ms a step is already longer than 50 ms: a chunk per step (the paper's gains
    are for 10 ms, so the run diverges after a few steps: every one is streamed)."""
    monkeypatch.setattr(recording, "_clock", _Clock())
    scenario = robobs.load_scenario(PAPER, {"duration": 1.0, "control_period": 0.1,
                                            "physics_substeps": 100})
    with live(Live(realtime=True)):
        result = robobs.run(scenario, recording=tmp_path / "slow.rrd")
    chunks = _chunk_steps(tmp_path / "slow.rrd")
    assert len(result.time) >= 2
    assert [c.tolist() for c in chunks] == [[k] for k in range(len(result.time))]


def test_a_run_not_watched_keeps_its_one_second_chunks(tmp_path, monkeypatch):
    """Outside ``live`` nothing changes: a chunk per CHUNK_STEPS steps once CHUNK_SECONDS
    have passed (the fake clock never advances: only the final chunk)."""
    monkeypatch.setattr(recording, "_clock", _Clock())
    robobs.run(robobs.load_scenario(PAPER, {"duration": 2.0}), recording=tmp_path / "n.rrd")
    assert [len(c) for c in _chunk_steps(tmp_path / "n.rrd")] == [201]


@pytest.mark.parametrize("url", ["http://127.0.0.1:9876/proxy", "rerun+http://127.0.0.1:9876",
                                 "rerun+http:///proxy", "localhost:9876"])
def test_connect_rejects_what_is_not_a_viewer_url(url, tmp_path, capsys):
    out = tmp_path / "x.rrd"
    assert main(["run", str(PAPER), "-o", str(out), "--connect", url]) == 2
    err = capsys.readouterr().err
    assert err == (f"robobs: error: --connect: {url!r} is not a Rerun viewer URL: expected "
                   f"rerun+http://HOST:PORT/proxy (or rerun://, rerun+https://), e.g. "
                   f"rerun+http://127.0.0.1:9876/proxy\n")
    assert not list(tmp_path.iterdir())


def test_spawn_and_connect_exclude_each_other(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["run", str(PAPER), "--spawn", "--connect"])
    assert exc.value.code == 2
    assert "not allowed with argument" in capsys.readouterr().err


def test_connect_to_no_viewer_is_one_line_and_exit_2_instead_of_a_hang(tmp_path, capsys):
    """Rerun's gRPC sink waits for a viewer forever, deaf to Ctrl-C, before the first step (a
    new user's `--connect` without a viewer used to hang for good, leaving an unreadable
    .partial): the recorder asks first, and nothing is written."""
    port, out = _free_port(), tmp_path / "x.rrd"          # nothing listens there
    start = time.monotonic()
    code = main(["run", str(PAPER), "--set", "duration=0.5", "-o", str(out), "--connect",
                 f"rerun+http://127.0.0.1:{port}/proxy"])
    assert code == 2 and time.monotonic() - start < 60
    err = capsys.readouterr().err
    assert err.startswith(f"robobs: error: --connect: no Rerun viewer is listening at "
                          f"127.0.0.1:{port} within 2 s") and err.count("\n") == 1
    assert not list(tmp_path.iterdir())


def test_a_spawned_viewer_that_never_listens_is_one_line_and_exit_2(tmp_path, capsys,
                                                                    monkeypatch):
    """No display, say: the viewer started by --spawn never opens its port."""
    monkeypatch.setattr(rr, "spawn", lambda **kw: None)
    monkeypatch.setattr(recording, "VIEWER_PORT", _free_port())
    monkeypatch.setattr(recording, "SPAWN_SECONDS", 0.5)
    assert main(["run", str(PAPER), "--set", "duration=0.5", "-o", str(tmp_path / "x.rrd"),
                 "--spawn"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("robobs: error: --spawn: the viewer started by --spawn did not open "
                          "its port at 127.0.0.1:") and err.count("\n") == 1
    assert err.rstrip().endswith("is `rerun` on PATH, with a display? Or start one with `rerun` "
                                 "and use --connect")            # not 'use --spawn'
    assert not list(tmp_path.iterdir())
