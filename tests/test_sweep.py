"""robobs sweep: end to end, deterministic across workers, interrupt-safe; the boundary search."""

import csv
import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

import robobs
from robobs import sweep as sw

from conftest import PAPER, ROOT


def _cli(*args, cwd, timeout=600):
    return subprocess.run([sys.executable, "-m", "robobs.cli", *args], cwd=cwd,
                          capture_output=True, text=True, timeout=timeout)


def _rows(path):
    with open(path) as f:
        return list(csv.DictReader(f))


@pytest.fixture
def small_sweep(tmp_path):
    f = tmp_path / "small.yaml"
    f.write_text(f"""
base: {PAPER}
axes:
  sensor.delay_steps: [0, 30, 400]       # 400 is longer than a 3 s run: an invalid row
  sensor.noise_std: [0.0, 0.01]
  duration: [3.0, 5.0]                   # (and valid in a 5 s run, so not refused up front)
""")
    return f


def test_a_small_sweep_end_to_end(small_sweep, tmp_path):
    out = tmp_path / "out.csv"
    p = _cli("sweep", str(small_sweep), "-o", str(out), "--workers", "2",
             "--save-recordings", str(tmp_path / "rec"), cwd=tmp_path)
    assert p.returncode == 1, p.stderr            # 1: the invalid runs gave no result
    assert p.stdout.startswith(f"{out}: 12 rows (") and not (tmp_path / "out.csv.partial").exists()
    assert p.stderr.strip().endswith("robobs: 2 of 12 runs gave no result (outcome error or "
                                     "invalid; the reason column says why)")
    rows = _rows(out)
    assert [int(r["run"]) for r in rows] == list(range(12))
    assert {r["outcome"] for r in rows} == {"completed", "diverged", "invalid"}
    invalid = [r for r in rows if r["outcome"] == "invalid"]
    assert len(invalid) == 2 and all(r["sensor.delay_steps"] == "400" and r["duration"] == "3.0"
                                     and "must be less than the run's 301 steps" in r["reason"]
                                     for r in invalid)
    assert all(r["sensor.delay_steps"] != "0" for r in rows if r["outcome"] == "diverged")
    ok = [r for r in rows if r["outcome"] == "completed"]
    assert len(ok) == 4 and all(float(r["tracking_rms_rad[0]"]) > 0 for r in ok)
    assert "12/12 runs" in p.stderr and "ETA" in p.stderr
    assert len(list((tmp_path / "rec").glob("*.rrd"))) == 10     # the invalid runs write none
    # each recording's provenance: the sweep's set and its run's axis values
    for r in rows:
        if r["outcome"] != "invalid":
            data = robobs.read_recording(tmp_path / "rec" / f"small_{int(r['run']):05d}.rrd")
            made = json.loads(data.properties["run"]["overrides"])
            assert {k: str(v) for k, v in made.items() if k in r} == \
                {k: r[k] for k in made if k in r} and "duration" in made


def test_the_same_sweep_gives_the_same_rows_on_any_number_of_workers(small_sweep, tmp_path):
    spec = sw.load_sweep(small_sweep)
    a = sw.run_sweep(spec, tmp_path / "a.csv", workers=1)
    b = sw.run_sweep(spec, tmp_path / "b.csv", workers=2)
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]
    assert strip(a) == strip(b)


def test_random_mode_draws_are_seeded(tmp_path):
    f = tmp_path / "r.yaml"
    f.write_text(f"""
base: {PAPER}
mode: random
samples: 5
seed: 3
axes:
  plant.payload_mass: {{low: 0.5, high: 5.0}}
  sensor.counts_per_rev: {{low: 256, high: 4096, integer: true}}
  reference.type: {{choices: [square, sine]}}
""")
    runs = sw.load_sweep(f).runs()
    assert runs == sw.load_sweep(f).runs() and len(runs) == 5
    assert all(0.5 <= r["plant.payload_mass"] <= 5.0 and isinstance(r["sensor.counts_per_rev"],
                                                                     int) for r in runs)


def test_an_interrupted_sweep_keeps_the_finished_rows(tmp_path):
    f = tmp_path / "long.yaml"
    f.write_text(f"base: {PAPER}\nset: {{duration: 2.0}}\naxes:\n  seed: {list(range(400))}\n")
    out = tmp_path / "long.csv"
    proc = subprocess.Popen([sys.executable, "-m", "robobs.cli", "sweep", str(f), "-o", str(out),
                             "--workers", "2"], cwd=tmp_path, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    partial = tmp_path / "long.csv.partial"      # where the rows are until the sweep ends
    deadline = time.monotonic() + 600            # a hang, not a slow machine (it was 120 s)
    while proc.poll() is None and time.monotonic() < deadline and (
            not partial.exists() or len(_rows(partial)) < 5):
        time.sleep(0.2)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=600)       # a hang, not a slow machine (it was 60 s)
    assert proc.returncode == 130, err
    assert "interrupted: the runs finished so far are in" in err
    assert not out.exists()
    rows = _rows(partial)
    assert 5 <= len(rows) < 400 and all(r["outcome"] == "completed" for r in rows)


def test_the_boundary_search_finds_the_delay_at_which_the_paper_scenario_diverges(tmp_path):
    b = sw.find_boundary(sw.load_sweep(PAPER), "sensor.delay_steps", 0, 20, workers=2)
    assert b.found and (b.passing, b.failing) == (6, 7)
    assert len(b.probes) <= 10


def test_boundary_on_a_float_field_with_a_metric(tmp_path):
    """Noise on every joint until the RMS tracking error over t >= 2 s exceeds 0.2 rad."""
    p = _cli("sweep", str(PAPER), "--find-boundary", "sensor.noise_std", "--metric",
             "tracking_rms_rad", "--threshold", "0.2", "--range", "0", "0.05", "--tol", "0.002",
             "--set", "duration=8.0", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    last = p.stdout.strip().splitlines()[-1]
    assert last.startswith("sensor.noise_std: passes at ")
    lo, hi = (float(x) for x in last.split("passes at ")[1].split(" (")[0].split(", fails at "))
    assert 0 <= lo < hi <= 0.05 and hi - lo <= 0.002 * 1.01


def test_sweep_file_errors(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text(f"base: {PAPER}\naxes:\n  sensor.nope: [1, 2]\n")
    p = _cli("sweep", str(f), cwd=tmp_path)
    assert p.returncode == 2 and p.stderr.strip() == (
        f"robobs: error: {f}: axes.sensor.nope: no such scenario field")
    f.write_text(f"base: {PAPER}\nmode: random\naxes:\n  seed: [1, 2]\n")
    p = _cli("sweep", str(f), cwd=tmp_path)
    assert p.returncode == 2 and "in random mode" in p.stderr


@pytest.mark.parametrize("path", sorted((ROOT / "sweeps").glob("*.yaml")), ids=lambda p: p.name)
def test_every_sweep_file_is_valid(path):
    import robobs

    spec = sw.load_sweep(path)
    runs = spec.runs()
    assert len(runs) >= 200
    for values in (runs[0], runs[-1]):
        robobs.load_scenario(spec.base, {**spec.overrides, **values})   # numbers as they are


def test_boundary_tolerances_are_checked_and_the_search_ends():
    spec = sw.load_sweep(PAPER)
    b = sw.find_boundary(spec, "sensor.delay_steps", 0, 20, workers=2, tol=0.5)  # ints: >= 1
    assert (b.passing, b.failing) == (6, 7)
    with pytest.raises(robobs_error()):
        sw.find_boundary(spec, "controller.Gamma", 0.1, 1000, tol=0.0)
    with pytest.raises(robobs_error()):
        sw.find_boundary(spec, "controller.Gamma", 5.0, 1.0)


def robobs_error():
    import robobs

    return robobs.ScenarioError


@pytest.mark.parametrize("runs", [4, 64])
def test_a_worker_that_dies_hard_does_not_hang_the_sweep(monkeypatch, runs):
    """A crash in native code kills a worker: the pool breaks, and every run not delivered
    by then is a row with outcome 'error' instead of a sweep that waits forever. With 64 runs
    the workers hold lockstep batches, each delivered (or lost) as a whole."""
    monkeypatch.setattr(sw, "_scenario", _crashing_scenario)   # inherited by the forked workers
    jobs = [sw.Job(k, str(PAPER), {"duration": 0.2}, {"seed": k}) for k in range(runs)]
    if runs == 64:
        assert [len(b) for b in sw._batches(jobs, 2)] == [32, 32]      # one per worker
    rows = []
    sw.run_jobs(jobs, 2, rows.append)
    assert sorted(r["run"] for r in rows) == list(range(runs))
    died = [r for r in rows if r["outcome"] == "error" and "worker process died" in r["reason"]]
    assert died and all(r["outcome"] in ("completed", "error") for r in rows)
    if runs == 64:
        assert {r["run"] for r in died} >= set(range(32))         # the dead worker's batch


_REAL_SCENARIO = sw._scenario


def _crashing_scenario(job):
    import os

    if job.index == 1:
        os._exit(1)        # like a segfault: no exception, no row
    return _REAL_SCENARIO(job)


# -- a sweep's process against dying workers, kills and interrupts, through robobs.cli.main ---

#: Runs ``robobs.cli.main`` (so the CLI's own signal setup is in force) with a hook in the
#: workers at the job index HOOK_AT: "die" (a hard crash), "kill-parent" (SIGKILL the sweep's
#: process), "interrupt-parent" (Ctrl-C to the sweep's process), "interrupt-while-blocked"
#: (the job HOOK_AT blocks, its worker busy: it notes "blocking", waits (600 s at most) and notes
#: "finished"; the job HOOK_AT + 2, on the other worker, waits for "blocking" and sends Ctrl-C
#: to the sweep's process) or "interrupt-group" (once the other worker has delivered a row to
#: out.csv.partial and waits for work: Ctrl-C to the whole process group, as a terminal sends
#: it). Each worker notes its pid in PIDS. With BALLAST, every job carries 256 KiB, so that
#: while the workers are busy the parent is still writing the next job into their pipe (more
#: than a pipe holds): when a worker dies and the pool stops the others, that write finds no
#: reader, every time.
_HOOKED = """
import dataclasses, os, signal, sys, time
from robobs import cli, sweep as sw

hook, at, pids = os.environ["HOOK"], int(os.environ["HOOK_AT"]), os.environ["PIDS"]
real = sw._scenario

def wait_for(ready):
    # bounded as the test's own subprocess is (600 s), not by a guess at how long the other
    # worker takes on a loaded machine (30 s used to be); a worker left behind ends anyway
    # when the sweep's process is gone (``sweep._exit_without``)
    deadline = time.monotonic() + 600
    while not ready() and time.monotonic() < deadline:
        time.sleep(0.05)

def hooked(job):
    open(os.path.join(pids, str(os.getpid())), "w").close()
    if job.index == at:
        if hook == "die":
            os.kill(os.getpid(), signal.SIGKILL)
        elif hook == "kill-parent":
            os.kill(os.getppid(), signal.SIGKILL)
        elif hook == "interrupt-parent":
            os.kill(os.getppid(), signal.SIGINT)
        elif hook == "interrupt-while-blocked":
            open("blocking", "w").close()
            wait_for(lambda: False)
            open("finished", "w").close()
        elif hook == "interrupt-group":
            wait_for(lambda: os.path.exists("out.csv.partial")
                     and len(open("out.csv.partial").readlines()) >= 2)
            os.killpg(0, signal.SIGINT)
            wait_for(lambda: False)   # its run never ends (it used to, and its row could come
                                      # before the sweep's process had seen the Ctrl-C)
    if job.index == at + 2 and hook == "interrupt-while-blocked":
        wait_for(lambda: os.path.exists("blocking"))
        os.kill(os.getppid(), signal.SIGINT)
    return real(job)

@dataclasses.dataclass(frozen=True)
class BigJob(sw.Job):
    ballast: bytes = b"x" * (256 * 1024)

sw._scenario = hooked
if os.environ.get("BALLAST"):
    sw.Job = BigJob
sys.exit(cli.main(sys.argv[1:]))
"""


def _hooked(tmp_path, hook, at, *args, ballast=False):
    """(the finished process with its stdout and stderr, the pids of its workers). Its output
    goes to files: workers left behind must not keep a pipe, and this wait, open. It runs in a
    process group of its own (a Ctrl-C to its group reaches it and its workers alone)."""
    script, pids = tmp_path / "hooked.py", tmp_path / "pids"
    script.write_text(_HOOKED)
    pids.mkdir(exist_ok=True)
    env = {**os.environ, "HOOK": hook, "HOOK_AT": str(at), "PIDS": str(pids),
           **({"BALLAST": "1"} if ballast else {})}
    with open(tmp_path / "stdout", "w+") as out, open(tmp_path / "stderr", "w+") as err:
        p = subprocess.run([sys.executable, str(script), *args], cwd=tmp_path, env=env,
                           stdout=out, stderr=err, timeout=600, start_new_session=True)
        out.seek(0)
        err.seek(0)
        p.stdout, p.stderr = out.read(), err.read()
    return p, [int(f.name) for f in pids.iterdir()]


def _seeds(tmp_path, runs, duration=1.0):
    f = tmp_path / "seeds.yaml"
    f.write_text(f"base: {PAPER}\nset: {{duration: {duration}}}\naxes:\n  seed: {list(range(runs))}\n")
    return f


def test_a_worker_that_dies_while_the_sweep_sends_it_work_leaves_a_whole_sorted_csv(tmp_path):
    """The cause of a sweep (or pytest) that died with exit 141: when a worker dies, the pool
    stops the others while this process is still writing work into their pipe; with SIGPIPE
    at SIG_DFL (as ``cli.main`` used to set it) that write killed the sweep, silently, with no
    summary and an unsorted CSV. SIGPIPE left ignored, the write fails and the sweep goes on."""
    out = tmp_path / "out.csv"
    p, _ = _hooked(tmp_path, "die", 2, "sweep", str(_seeds(tmp_path, 8)), "-o", str(out),
                   "--workers", "2", ballast=True)
    assert p.returncode == 1, (p.returncode, p.stderr)           # 1: runs without a result
    rows = _rows(out)
    assert [int(r["run"]) for r in rows] == list(range(8))
    died = [r for r in rows if r["outcome"] == "error"]
    assert died and all(r["reason"] == "a worker process died during the run" for r in died)
    assert all(r["outcome"] in ("completed", "error") for r in rows)
    assert p.stdout.startswith(f"{out}: 8 rows (") and "runs/s" in p.stdout
    assert "gave no result" in p.stderr and "Traceback" not in p.stderr
    assert not (tmp_path / "out.csv.partial").exists()


def _ended(pid):
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_killed_sweep_leaves_the_old_csv_and_its_partial_rows_and_no_workers(tmp_path):
    out = tmp_path / "out.csv"
    out.write_text("the csv of an earlier sweep\n")
    p, pids = _hooked(tmp_path, "kill-parent", 5, "sweep", str(_seeds(tmp_path, 12)), "-o",
                      str(out), "--workers", "2")
    try:
        assert p.returncode == -signal.SIGKILL
        assert out.read_text() == "the csv of an earlier sweep\n"        # untouched
        rows = _rows(tmp_path / "out.csv.partial")       # a CSV of the rows delivered by then
        assert len(rows) < 12 and all(r["outcome"] == "completed" for r in rows)
        deadline = time.monotonic() + 60     # orphaned workers end instead of waiting forever
        while pids and time.monotonic() < deadline and not all(map(_ended, pids)):
            time.sleep(0.2)
        assert pids and all(map(_ended, pids))
    finally:
        for pid in pids:                     # on failure: the workers this test started
            if not _ended(pid):
                os.kill(pid, signal.SIGKILL)


def test_an_interrupted_sweep_leaves_its_finished_rows_sorted_in_the_partial_csv(tmp_path):
    out = tmp_path / "out.csv"
    out.write_text("the csv of an earlier sweep\n")
    p, _ = _hooked(tmp_path, "interrupt-parent", 5, "sweep", str(_seeds(tmp_path, 12)), "-o",
                   str(out), "--workers", "2")
    assert p.returncode == 130, p.stderr
    partial = tmp_path / "out.csv.partial"
    assert out.read_text() == "the csv of an earlier sweep\n"
    rows = _rows(partial)
    runs = [int(r["run"]) for r in rows]
    assert runs == sorted(runs) and len(runs) < 12 and all(r["outcome"] == "completed"
                                                            for r in rows)
    assert p.stderr.strip().splitlines()[-1] == (
        f"robobs: interrupted: the runs finished so far are in {partial} ({len(rows)} of 12 "
        f"runs, sorted by run); {out} is unchanged")
    assert not list(tmp_path.glob("*.tmp"))


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_ctrl_c_stops_the_running_batches_instead_of_waiting_for_them(tmp_path):
    """A worker busy with a long batch is stopped at once: it never gets to the end of its run
    (it used to be waited for, its rows then thrown away); the rows delivered before stay."""
    out = tmp_path / "out.csv"
    p, pids = _hooked(tmp_path, "interrupt-while-blocked", 3, "sweep",
                      str(_seeds(tmp_path, 12)), "-o", str(out), "--workers", "2")
    assert p.returncode == 130, p.stderr
    assert (tmp_path / "blocking").exists() and not (tmp_path / "finished").exists()
    assert pids and all(map(_ended, pids))            # stopped, and waited for by the sweep
    rows = _rows(tmp_path / "out.csv.partial")
    runs = [int(r["run"]) for r in rows]
    assert runs == sorted(runs) and 3 not in runs and len(runs) < 12
    assert p.stderr.strip().splitlines()[-1] == (
        f"robobs: interrupted: the runs finished so far are in {tmp_path / 'out.csv.partial'} "
        f"({len(rows)} of 12 runs, sorted by run); {out} is unchanged")
    assert not out.exists() and "Traceback" not in p.stderr


def test_an_interrupt_between_a_rows_append_and_its_progress_update_still_counts_it(tmp_path):
    """Ctrl-C can land after a row is kept and before the progress bar hears of it: the count
    the sweep then reports (``progress.done``) must be the count the partial file holds. (It
    used to be one short, and the line above asserting the message failed by chance in CI.)"""

    class InterruptedProgress(sw.Progress):
        def update(self, done, row):
            if done == 2:
                raise KeyboardInterrupt       # as if SIGINT arrived just before this update
            super().update(done, row)

    out = tmp_path / "out.csv"
    progress = InterruptedProgress(3, stream=open(os.devnull, "w"))
    with pytest.raises(KeyboardInterrupt):
        sw.run_sweep(sw.load_sweep(_seeds(tmp_path, 3, duration=0.1)), out, 1, None, progress)
    assert len(_rows(tmp_path / "out.csv.partial")) == progress.done == 2 and not out.exists()


def test_ctrl_c_at_a_terminal_reaches_the_workers_too_and_none_prints_a_traceback(tmp_path):
    """The group's SIGINT reaches the idle worker too: it ignores it (it used to print a
    KeyboardInterrupt traceback) and the sweep's process stops it."""
    p, _ = _hooked(tmp_path, "interrupt-group", 0, "sweep", str(_seeds(tmp_path, 2)), "-o",
                   "out.csv", "--workers", "2")
    assert p.returncode == 130, p.stderr
    assert "Traceback" not in p.stderr and "KeyboardInterrupt" not in p.stderr, p.stderr
    assert p.stderr.strip().splitlines()[-1].startswith(
        "robobs: interrupted: the runs finished so far are in out.csv.partial (1 of 2 runs")
    assert [r["run"] for r in _rows(tmp_path / "out.csv.partial")] == ["1"]


#: ``robobs.cli.main`` with a real SIGINT raised in the sweep's process while its main thread
#: holds the lock of one future and is taking the next (as ``concurrent.futures.wait`` and
#: ``as_completed`` do, in ``_AcquireFutures``, on their way to wait for the first batch).
_CTRL_C_IN_THE_EXECUTOR = """
import signal, sys
import concurrent.futures._base as base
from robobs import cli

class Interrupting(base._AcquireFutures):
    done = False

    def __enter__(self):
        for future in self.futures:
            future._condition.acquire()
            if not Interrupting.done and len(self.futures) > 1:
                Interrupting.done = True
                open("raised", "w").close()      # (the test checks it got here)
                signal.raise_signal(signal.SIGINT)

base._AcquireFutures = Interrupting
sys.exit(cli.main(sys.argv[1:]))
"""


def test_ctrl_c_while_the_sweep_holds_a_futures_lock_ends_the_sweep_instead_of_hanging_it(
        tmp_path):
    """A KeyboardInterrupt raised inside the executor's own code used to leave a future's lock
    held by the main thread: the executor's thread, which must take that lock to fail the
    future once the workers are stopped, waited for it forever, and so did the sweep, in
    ``shutdown`` (the test's timeout is the hang). Ctrl-C now only sets a flag there, seen
    between waits for batches."""
    script = tmp_path / "interrupting.py"
    script.write_text(_CTRL_C_IN_THE_EXECUTOR)
    out = tmp_path / "out.csv"
    p = subprocess.run([sys.executable, str(script), "sweep", str(_seeds(tmp_path, 6)), "-o",
                        str(out), "--workers", "2"], cwd=tmp_path, capture_output=True,
                       text=True, timeout=300, start_new_session=True)
    assert p.returncode == 130, p.stderr
    assert (tmp_path / "raised").exists()
    rows = _rows(tmp_path / "out.csv.partial")
    assert p.stderr.strip().splitlines()[-1] == (
        f"robobs: interrupted: the runs finished so far are in {tmp_path / 'out.csv.partial'} "
        f"({len(rows)} of 6 runs, sorted by run); {out} is unchanged")
    assert not out.exists() and "Traceback" not in p.stderr


#: ``robobs.cli.main`` with each worker's first large result (over 16 KiB, which
#: ``multiprocessing`` writes as a header, then the rows) cut after its header: the worker then
#: sends Ctrl-C to the sweep's process and waits, to be stopped there by the sweep (SIGTERM).
_CUT_RESULT = """
import os, signal, struct, sys, time
import multiprocessing.connection as connection
from robobs import cli

parent = os.getpid()

def send_bytes(self, buf):
    if os.getpid() != parent and len(buf) > 16384:
        self._send(struct.pack("!i", len(buf)))     # the header, as _send_bytes writes it
        open(f"cut-{os.getpid()}", "w").close()     # (the test checks it got here)
        os.kill(parent, signal.SIGINT)
        while os.getppid() == parent:               # until the sweep stops it
            time.sleep(0.05)
        os._exit(1)
    real(self, buf)

real = connection.Connection._send_bytes
connection.Connection._send_bytes = send_bytes
sys.exit(cli.main(sys.argv[1:]))
"""


def test_ctrl_c_while_a_worker_is_sending_its_rows_ends_the_sweep_instead_of_hanging_it(
        tmp_path):
    """A worker stopped by Ctrl-C between the header and the rows of its result (a batch of 64
    runs is about 21 KiB) left the executor's thread reading a message that could never end
    (this process holds a writer of that pipe), and the sweep waited for that thread forever
    (the test's timeout is the hang). The sweep now closes its own writer once its workers
    are gone, so the read ends."""
    script = tmp_path / "cut.py"
    script.write_text(_CUT_RESULT)
    out = tmp_path / "out.csv"
    p = subprocess.run([sys.executable, str(script), "sweep",
                        str(_seeds(tmp_path, 256, duration=0.1)), "-o", str(out), "--workers",
                        "2"], cwd=tmp_path, capture_output=True, text=True, timeout=300,
                       start_new_session=True)
    assert p.returncode == 130, p.stderr
    assert list(tmp_path.glob("cut-*"))
    rows = _rows(tmp_path / "out.csv.partial")
    assert p.stderr.strip().splitlines()[-1] == (
        f"robobs: interrupted: the runs finished so far are in {tmp_path / 'out.csv.partial'} "
        f"({len(rows)} of 256 runs, sorted by run); {out} is unchanged")
    assert len(rows) < 256 and not out.exists() and "Traceback" not in p.stderr


def test_an_interrupted_boundary_search_ends_with_one_line(tmp_path):
    p, _ = _hooked(tmp_path, "interrupt-parent", 0, "sweep", str(PAPER), "--find-boundary",
                   "sensor.delay_steps", "--range", "0", "20", "--set", "duration=1.0",
                   "--workers", "2")
    assert p.returncode == 130, p.stderr
    assert p.stderr.strip() == ("robobs: interrupted: the search stopped after 0 runs, before "
                                "it found a boundary") and p.stdout == ""


def test_cli_main_leaves_the_sigpipe_disposition_alone():
    """SIG_DFL set by one in-process call used to stay for the whole pytest session."""
    from robobs import cli

    before = signal.getsignal(signal.SIGPIPE)
    try:
        assert cli.main(["check", str(PAPER)]) in (0, 1)
        assert signal.getsignal(signal.SIGPIPE) == before == signal.SIG_IGN
    finally:
        signal.signal(signal.SIGPIPE, before)


@pytest.mark.parametrize("what", ["inspect", "check"])
def test_output_into_a_closed_pipe_ends_quietly(tmp_path, what):
    """`robobs inspect --json | head`: the reader is gone before anything is written."""
    import robobs

    if what == "inspect":
        rec = tmp_path / "r.rrd"
        robobs.run(robobs.load_scenario(PAPER, {"duration": 0.1}), recording=rec)
        args = ["inspect", str(rec), "--json"]
    else:
        args = ["check", str(PAPER)]
    read, write = os.pipe()
    os.close(read)          # gone before the command starts (closing it after the start
    try:                    # raced the command's first write on a loaded machine)
        proc = subprocess.Popen([sys.executable, "-m", "robobs.cli", *args], cwd=tmp_path,
                                stdout=write, stderr=subprocess.PIPE, text=True)
    finally:
        os.close(write)
    err = proc.stderr.read()
    assert proc.wait(timeout=600) == 141 and err == ""


# -- sweep input that was accepted but should not be ----------------------------------------

def test_a_field_both_set_and_an_axis_is_refused(tmp_path, small_sweep):
    p = _cli("sweep", str(small_sweep), "--set", "sensor.delay_steps=2", cwd=tmp_path)
    assert p.returncode == 2 and p.stderr.strip() == (
        f"robobs: error: {small_sweep}: --set sensor.delay_steps: is also the axis "
        f"sensor.delay_steps, which would override it in every run; give it one way")
    p = _cli("sweep", str(small_sweep), "--set", "sensor={noise_std: 0.1}", cwd=tmp_path)
    assert p.returncode == 2 and "--set sensor: is also the axis sensor.delay_steps" in p.stderr
    f = tmp_path / "both.yaml"
    f.write_text(f"base: {PAPER}\nset: {{seed: 3}}\naxes:\n  seed: [0, 1]\n")
    p = _cli("sweep", str(f), cwd=tmp_path)
    assert p.returncode == 2 and p.stderr.strip() == (
        f"robobs: error: {f}: set.seed: is also the axis seed, which would override it in "
        f"every run; give it one way")
    assert not (tmp_path / "runs").exists()
    p = _cli("sweep", str(PAPER), "--find-boundary", "sensor.delay_steps", "--range", "0", "9",
             "--set", "sensor.delay_steps=3", cwd=tmp_path)
    assert p.returncode == 2 and p.stderr.strip() == (
        "robobs: error: --set sensor.delay_steps: is the field --find-boundary searches "
        "(sensor.delay_steps), which would override it; give it one way")


@pytest.mark.parametrize("axes, message", [
    ("sensor.delay_steps: [0, -1]",
     "axes.sensor.delay_steps: -1 is invalid (must be an integer >= 0, got -1)"),
    ("sensor.noise_std: [0.0, [0.1, -0.1]]",
     "axes.sensor.noise_std: [0.1, -0.1] is invalid (sensor.noise_std[1]: must be a number "
     ">= 0, got -0.1)"),
    ("reference.type: [square, ramp]",
     "axes.reference.type: ramp is invalid (must be one of step, square, sine, file, got 'ramp')"),
])
def test_a_grid_axis_value_invalid_for_its_field_is_refused_before_the_sweep(tmp_path, axes,
                                                                            message):
    f = tmp_path / "bad.yaml"
    f.write_text(f"base: {PAPER}\naxes:\n  {axes}\n  seed: [0, 1]\n")
    p = _cli("sweep", str(f), cwd=tmp_path)
    assert p.returncode == 2 and p.stderr.strip() == f"robobs: error: {f}: {message}"
    assert not (tmp_path / "runs").exists()


@pytest.mark.parametrize("axis, message", [
    ("plant.payload_mass: {low: -1.0, high: 2.0}",
     "axes.plant.payload_mass: -1.0 is invalid (must be a number > 0, got -1.0)"),
    ("sensor.delay_steps: {low: 0, high: 3}",          # drawn as floats without integer: true
     "axes.sensor.delay_steps: 0.0 is invalid (must be an integer, got float 0.0)"),
    ("reference.type: {choices: [sine, ramp]}",
     "axes.reference.type: ramp is invalid (must be one of step, square, sine, file, got 'ramp')"),
])
def test_a_random_axis_bound_invalid_for_its_field_is_refused(tmp_path, axis, message):
    f = tmp_path / "bad.yaml"
    f.write_text(f"base: {PAPER}\nmode: random\nsamples: 3\naxes:\n  {axis}\n")
    with pytest.raises(robobs_error()) as exc:
        sw.load_sweep(f)
    assert str(exc.value) == f"{f}: {message}"


@pytest.mark.parametrize("sweep, message", [
    ("set: {duration: 0.5}\naxes:\n  sensor.delay_steps: [0, 100]",          # one axis
     "axes.sensor.delay_steps: 100 is invalid (must be less than the run's 51 steps, got 100)"),
    ("axes:\n  plant.integrator: [RK4, Euler]\n  seed: [0, 1]",      # physics_substeps: auto
     "axes.plant.integrator: Euler is invalid in every combination with the other axes "
     "(physics_substeps: auto needs plant.integrator RK4 (its error estimate is RK4's), got "
     "Euler; give a number of substeps instead)"),
    ("set: {duration: 3.0}\naxes:\n  sensor.delay_steps: [0, 30, 5000]\n"
     "  sensor.noise_std: [0.0, 0.01]\n  seed: [0, 1]",     # no other axis makes 5000 valid
     "axes.sensor.delay_steps: 5000 is invalid in every combination with the other axes (must "
     "be less than the run's 301 steps, got 5000)"),
    ("mode: random\nsamples: 4\naxes:\n  sensor.delay_steps: {low: 0, high: 5000, integer: "
     "true}\n  duration: {choices: [3.0, 5.0]}",    # the reason: in a run of the sweep's
     "axes.sensor.delay_steps: 5000 is invalid in every combination with the other axes (must "
     "be less than the run's 301 steps, got 5000)"),
    ("axes:\n  sensor.delay_steps: [0, 5000]\n  plant.integrator: [Euler, RK4]",
     "axes.sensor.delay_steps: 5000 is invalid in every combination with the other axes (must "
     "be less than the run's 2001 steps, got 5000)"),   # not Euler's error (its own axis's)
])
def test_an_axis_value_invalid_in_every_run_is_refused_before_the_sweep(tmp_path, sweep,
                                                                         message):
    """A value invalid only with other fields (a CrossFieldError) used to be left to the rows,
    even where no value of the other axes could make it valid."""
    f = tmp_path / "bad.yaml"
    f.write_text(f"base: {PAPER}\n{sweep}\n")
    p = _cli("sweep", str(f), cwd=tmp_path)
    assert p.returncode == 2 and p.stderr.strip() == f"robobs: error: {f}: {message}"
    assert not (tmp_path / "runs").exists()


def test_an_axis_value_valid_in_some_combination_is_left_to_the_rows(tmp_path):
    """Delay 400 is valid in a 5 s run and not in a 3 s one (random mode: by the other axes'
    choices or bounds); beyond ``COMBINATIONS`` combinations the check is left to the rows."""
    f = tmp_path / "s.yaml"
    for axes in ("mode: random\nsamples: 8\naxes:\n  sensor.delay_steps: {choices: [0, 400]}"
                 "\n  duration: {choices: [3.0, 5.0]}",
                 "mode: random\nsamples: 8\naxes:\n  sensor.delay_steps: {low: 0, high: 400, "
                 "integer: true}\n  duration: {low: 3.0, high: 5.0}",
                 f"set: {{duration: 3.0}}\naxes:\n  sensor.delay_steps: [0, 5000]\n  seed: "
                 f"{list(range(sw.COMBINATIONS + 1))}"):
        f.write_text(f"base: {PAPER}\n{axes}\n")
        assert sw.load_sweep(f).axes
    f.write_text(f"base: {PAPER}\nset: {{duration: 3.0}}\naxes:\n  sensor.delay_steps: [0, "
                 f"5000]\n  seed: {list(range(sw.COMBINATIONS))}\n")
    with pytest.raises(robobs_error(), match="5000 is invalid in every combination"):
        sw.load_sweep(f)


def test_a_sweep_of_completed_and_diverged_runs_exits_0(tmp_path):
    f = tmp_path / "ok.yaml"
    f.write_text(f"base: {PAPER}\nset: {{duration: 3.0}}\naxes:\n  sensor.delay_steps: [0, 30]\n")
    p = _cli("sweep", str(f), "-o", str(tmp_path / "ok.csv"), "--workers", "1", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert [r["outcome"] for r in _rows(tmp_path / "ok.csv")] == ["completed", "diverged"]


@pytest.mark.parametrize("name", ["out.rrd", "out", "out.csv.bak"])
def test_the_sweep_output_must_be_a_csv(tmp_path, small_sweep, name):
    p = _cli("sweep", str(small_sweep), "-o", name, cwd=tmp_path)
    assert p.returncode == 2 and p.stderr.strip() == (
        f"robobs: error: {name}: the sweep's CSV must be a .csv file")
    assert sorted(x.name for x in tmp_path.iterdir()) == ["small.yaml"]


def test_the_sweep_output_is_not_its_input_and_has_one_writer(tmp_path, small_sweep):
    """A CSV named like the sweep file (through a link) is refused; while a sweep writes its
    OUT.csv.partial (locked), a second sweep given the same output is refused."""
    from robobs.outputs import PartialFile

    link = tmp_path / "small.csv"
    link.symlink_to(small_sweep)
    p = _cli("sweep", str(small_sweep), "-o", str(link), cwd=tmp_path)
    assert p.returncode == 2 and "an input of this command" in p.stderr
    assert small_sweep.read_text().lstrip().startswith("base:")
    out = tmp_path / "busy.csv"
    held = PartialFile(out, "the sweep's CSV")          # as a running sweep holds it
    try:
        p = _cli("sweep", str(small_sweep), "-o", str(out), cwd=tmp_path)
        assert p.returncode == 2 and "another robobs process is writing it now" in p.stderr
        assert not out.exists()
    finally:
        held.release()


@pytest.mark.parametrize("args, message", [
    (["--find-boundary", "reference.type", "--range", "0", "1"],
     "--find-boundary reference.type: not a numeric field (command shape); the search needs "
     "a field that holds a number"),
    (["--find-boundary", "sensor.delay_steps", "--range", "-1", "10"],
     "--find-boundary sensor.delay_steps: the range end -1 is invalid (must be an integer >= "
     "0, got -1)"),
    (["--find-boundary", "sensor.delay_steps", "--range", "0", "5000"],
     "--find-boundary sensor.delay_steps: the range end 5000 is invalid (must be less than the "
     "run's 2001 steps, got 5000)"),
    (["--find-boundary", "sensor.counts_per_rev", "--range", "0", "64"],   # Optional[int]
     "--find-boundary sensor.counts_per_rev: the range end 0 is invalid (must be an integer "
     ">= 1, got 0)"),
    (["--find-boundary", "sensor.counts_per_rev", "--range", "16", "64", "--set",
      "sensor.resolution=0.001"],
     "--find-boundary sensor.counts_per_rev: the range end 16 is invalid (give either "
     "sensor.resolution or sensor.counts_per_rev, not both)"),
    (["--find-boundary", "sensor.delay_steps", "--range", "0", "2.5"],     # was rounded to 3
     "--find-boundary sensor.delay_steps: holds an integer, so the range must be integers, "
     "got [0, 2.5]"),
    (["--find-boundary", "physics_substeps", "--range", "1.5", "4"],       # an int or "auto"
     "--find-boundary physics_substeps: holds an integer, so the range must be integers, "
     "got [1.5, 4]"),
    (["--find-boundary", "sensor.delay_steps", "--range", "0", "-1"],      # no tolerance given
     "--find-boundary sensor.delay_steps: the range must be finite with LO < HI, got [0, -1]"),
    (["--find-boundary", "sensor.noise_std", "--range", "0.01", "0.01"],
     "--find-boundary sensor.noise_std: the range must be finite with LO < HI, got [0.01, "
     "0.01]"),
    (["--find-boundary", "sensor.noise_std", "--range", "0", "0.05", "--tol", "-0.002"],
     "--tol: must be a finite number > 0, got -0.002"),
    (["--find-boundary", "sensor.delay_steps", "--range", "0", "9", "--tol", "0"],
     "--tol: must be a finite number > 0, got 0"),
    (["--find-boundary", "sensor.delay_steps", "--range", "0", "9", "--threshold", "0.1"],
     "--threshold: needs --metric (with the default, diverged, a run passes when it "
     "completes)"),                              # (it was ignored)
])
def test_boundary_input_errors(tmp_path, args, message):
    p = _cli("sweep", str(PAPER), *args, cwd=tmp_path)
    assert p.returncode == 2 and p.stderr.strip() == f"robobs: error: {message}"


def test_boundary_probes_that_fail_say_why(tmp_path):
    """Durations between whole control periods are invalid runs: each probe line says so."""
    p = _cli("sweep", str(PAPER), "--find-boundary", "control_period", "--range", "0.01",
             "0.05", "--tol", "0.03", "--set", "duration=2.0", "--set", "physics_substeps=2",
             "--workers", "2", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert ("control_period = 0.0233333: invalid: duration (from --set): must be a whole number "
            "of control periods (0.023333333333333334 s), got 2.0 s -> fails") in p.stderr
    assert "control_period = 0.05: diverged: joint velocity" in p.stderr
    p = _cli("sweep", str(PAPER), "--find-boundary", "control_period", "--range", "0.05",
             "0.1", "--set", "duration=2.0", "--set", "physics_substeps=2", "--workers", "2",
             cwd=tmp_path)
    assert p.returncode == 1 and p.stdout.startswith(
        "control_period: no boundary in [0.05, 0.1]: it already fails at control_period = 0.05 "
        "(diverged: joint velocity")


def test_sweep_help_describes_the_file_and_every_option(monkeypatch):
    from robobs import cli

    monkeypatch.setenv("COLUMNS", "100")   # argparse wraps at the terminal's width: below
    # about 60 columns it cut names in two, and the test failed in a narrow terminal
    sub = next(a for a in cli._parser()._actions if a.dest == "command").choices["sweep"]
    text = sub.format_help()
    for key in ("base:", "set:", "mode:", "samples:", "seed:", "axes:", "{low: x, high: y}",
                "{choices: [a, b, ...]}", "OUT.csv.partial"):
        assert key in text, key
    assert ", ".join(sw.BOUNDARY_METRICS) in " ".join(text.split())
    assert all(a.help for a in sub._actions), [a.dest for a in sub._actions if not a.help]


def test_a_sweep_of_a_three_link_arm_takes_one_number_per_joint_axis_and_has_three_columns(
        tmp_path):
    """One number for a per-joint axis means every joint of the base scenario's arm (three
    here, not the paper's two), and the per-joint metrics get one column per joint."""
    f = tmp_path / "three.yaml"
    f.write_text(f"base: {ROOT / 'scenarios' / 'planar_3link.yaml'}\nset: {{duration: 0.5}}\n"
                 f"axes:\n  sensor.noise_std: [0.0, 0.001]\n")
    p = _cli("sweep", str(f), "-o", str(tmp_path / "three.csv"), "--workers", "1", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    rows = _rows(tmp_path / "three.csv")
    assert [r["outcome"] for r in rows] == ["completed", "completed"]
    assert [k for k in rows[0] if k.startswith("tracking_rms_rad[")] == \
        ["tracking_rms_rad[0]", "tracking_rms_rad[1]", "tracking_rms_rad[2]"]
    assert all(rows[0][k] != "" for k in rows[0] if k.startswith("tau_peak_nm["))


@pytest.mark.parametrize("base, index, full", [
    ("paper.yaml", 1, lambda v: [5.0, v]),                    # base K: [5, 5]
    ("planar_3link.yaml", 2, lambda v: [5.0, 5.0, v]),        # base K: 5, every joint
])
def test_an_axis_on_one_joint_of_a_per_joint_field_keeps_the_other_entries(tmp_path, base,
                                                                          index, full):
    """``controller.K[i]`` sets entry i of the base's K (a number expanded to the model's n
    first); each run's numbers are those of the same sweep given the whole list."""
    base = ROOT / "scenarios" / base
    values = [2.0, 8.0]
    one, whole = tmp_path / "one.yaml", tmp_path / "whole.yaml"
    one.write_text(f"base: {base}\nset: {{duration: 0.5}}\naxes:\n"
                   f"  controller.K[{index}]: {values}\n")
    whole.write_text(f"base: {base}\nset: {{duration: 0.5}}\naxes:\n"
                     f"  controller.K: {[full(v) for v in values]}\n")
    spec = sw.load_sweep(one)
    assert [sw._build(base, {**spec.overrides, **run}).controller.K for run in spec.runs()] \
        == [tuple(full(v)) for v in values]
    for f in (one, whole):
        p = _cli("sweep", str(f), "-o", str(tmp_path / f"{f.stem}.csv"), "--workers", "1",
                 cwd=tmp_path)
        assert p.returncode == 0, p.stderr
    rows, ref = _rows(tmp_path / "one.csv"), _rows(tmp_path / "whole.csv")
    assert [r[f"controller.K[{index}]"] for r in rows] == [str(v) for v in values]
    assert [r["outcome"] for r in rows] == ["completed"] * 2
    metrics = [k for k in rows[0] if k not in ("run", f"controller.K[{index}]", "wall_s")]
    assert "tracking_rms_rad[0]" in metrics
    for r, q in zip(rows, ref):
        assert {k: r[k] for k in metrics} == {k: q[k] for k in metrics}


def test_the_boundary_search_on_one_joint_of_k():
    """K[0] alone (K[1] kept at the base's 5): the bracket's ends, run with the whole list,
    complete and diverge."""
    import robobs

    b = sw.find_boundary(sw.load_sweep(PAPER, {"duration": 3.0}), "controller.K[0]", 5.0,
                         20.0, workers=2, tol=1.0)
    assert b.found and 5.0 <= b.passing < b.failing <= 20.0 and b.failing - b.passing <= 1.0
    for value, diverged in ((b.passing, False), (b.failing, True)):
        s = robobs.load_scenario(PAPER, {"duration": 3.0, "controller.K": [value, 5.0]})
        assert (robobs.run(s).outcome.value == "diverged") is diverged


def test_an_axis_on_a_field_and_one_on_its_entry_are_refused_together(tmp_path):
    f = tmp_path / "both.yaml"
    f.write_text(f"base: {PAPER}\naxes:\n  controller.K: [[1, 1]]\n  controller.K[1]: [2]\n")
    p = _cli("sweep", str(f), cwd=tmp_path)
    assert p.returncode == 2 and p.stderr.strip() == (
        f"robobs: error: {f}: axes.controller.K: overlaps the axis controller.K[1] (one sets "
        f"what the other does); give it one way")
    f.write_text(f"base: {PAPER}\naxes:\n  controller.K[1]: [2]\n")
    p = _cli("sweep", str(f), "--set", "controller.K=[1, 1]", cwd=tmp_path)
    assert p.returncode == 2 and "--set controller.K: is also the axis controller.K[1]" in p.stderr
    f.write_text(f"base: {PAPER}\naxes:\n  controller.K[0]: [2]\n  controller.K[1]: [2]\n")
    assert sw.load_sweep(f).runs() == [{"controller.K[0]": 2, "controller.K[1]": 2}]
    f.write_text(f"base: {PAPER}\naxes:\n  controller.K[2]: [2]\n")
    p = _cli("sweep", str(f), cwd=tmp_path)
    assert p.returncode == 2 and len(p.stderr.splitlines()) == 1 and p.stderr.strip() == (
        f"robobs: error: {f}: axes.controller.K[2]: 2 is invalid (the index must be an "
        f"integer from 0 to 1 (the list holds 2 entries for the n = 2 joints of the model "
        f"two_link_arm.xml), got '2')")
    assert not (tmp_path / "runs").exists()


def test_a_windowed_metric_on_runs_too_short_for_its_window_is_refused(tmp_path):
    """tracking_rms_rad is measured over t >= 2 s: on 1.5 s runs it has no value, and every
    probe used to 'fail' (inf), so the search said the range already failed at its low end."""
    p = _cli("sweep", str(PAPER), "--find-boundary", "sensor.noise_std", "--metric",
             "tracking_rms_rad", "--threshold", "0.2", "--range", "0", "0.05", "--set",
             "duration=1.5", cwd=tmp_path)
    assert p.returncode == 2 and p.stdout == ""
    assert p.stderr == ("robobs: error: --metric tracking_rms_rad: measured over t >= 2 s, "
                        "which a 1.5 s run does not reach past; give a longer duration\n")


def test_the_boundary_search_runs_either_way_round(tmp_path):
    """divergence.max_torque fails low and passes high: the search finds the least bound that
    passes. The independent answer is the run's own peak |tau| (a run passes iff every |tau|
    <= the bound): it lies in (failing, passing]. The CLI prints the same bracket."""
    import robobs

    base = {"duration": 1.0, "physics_substeps": 2}
    peak = float(np.max(np.abs(robobs.run(robobs.load_scenario(PAPER, base))["control/tau"])))
    b = sw.find_boundary(sw.load_sweep(PAPER, base), "divergence.max_torque", 100.0, 1000.0,
                         workers=2, tol=0.5)
    assert b.found and b.failing < peak <= b.passing and b.passing - b.failing <= 0.5
    assert all(p["passes"] == (p["value"] >= peak) for p in b.probes)
    p = _cli("sweep", str(PAPER), "--find-boundary", "divergence.max_torque", "--range", "100",
             "1000", "--tol", "0.5", "--set", "duration=1.0", "--set", "physics_substeps=2",
             "--workers", "2", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith(f"divergence.max_torque: passes at {b.passing:.6g}, fails at "
                               f"{b.failing:.6g} ({len(b.probes)} runs)"), p.stdout
    both = sw.find_boundary(sw.load_sweep(PAPER, base), "divergence.max_torque", 400.0, 1000.0,
                            workers=2)
    assert not both.found and both.message == ("no boundary in [400.0, 1000.0]: it passes at "
                                               "divergence.max_torque = 400.0 and at 1000.0")


def test_progress_off_a_terminal_prints_a_line_per_tenth_from_the_first_tenth():
    import io

    out = io.StringIO()
    p = sw.Progress(20, stream=out)
    for k in range(1, 21):
        p.update(k, {"outcome": "completed" if k != 5 else "diverged"})
    lines = out.getvalue().splitlines()
    assert [line.split("] ")[1].split(" runs")[0] for line in lines] == \
        [f"{k}/20" for k in range(2, 21, 2)]
    assert lines[-1].endswith(", 1 not completed")


def test_a_sweep_of_one_run_says_run_and_row(tmp_path):
    f = tmp_path / "one.yaml"
    f.write_text(f"base: {PAPER}\nset: {{duration: 0.1}}\naxes:\n  seed: [1]\n")
    p = _cli("sweep", str(f), "-o", "one.csv", "--workers", "1", cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "one: 1 run of paper.yaml on 1 worker -> one.csv" in p.stderr
    assert p.stdout.startswith("one.csv: 1 row (1 completed) in "), p.stdout


def test_a_probe_of_the_theta_hat_error_says_it_holds_its_absolute_value():
    """find_boundary holds |theta_hat_error_kg| below the threshold (``metric_value``), and
    says so: inspect's value is signed."""
    row = {"outcome": "completed", "theta_hat_error_kg": -1.2125}
    assert sw.metric_value(row, "theta_hat_error_kg") == 1.2125
    probe = {"outcome": "completed", "metric": 1.2125, "reason": None}
    assert sw.probe_result(probe, "theta_hat_error_kg") == \
        "completed, |theta_hat_error_kg| = 1.212"
    assert sw.probe_result(probe, "tracking_rms_rad") == "completed, tracking_rms_rad = 1.212"


def test_a_model_sweep_loads_the_kernels_once_before_its_workers_fork(tmp_path):
    """A sweep of MuJoCo-model runs on a forked pool compiles (or reads from numba's cache)
    ``robobs.kernels`` in the sweep's process before the workers start, which inherit it,
    whether the base or an axis gives the runs that model; a closed-form sweep never loads
    it, an axis over the controller's gains included."""
    closed = {"m1": 1.0, "l1": 1.0, "l2": 1.0, "g": 9.81}
    cases = [({"controller.known": closed}, {"seed": [0, 1]}),
             ({"controller.known": closed}, {"controller.K": [[5, 5], [6, 6]]}),
             ({"controller.known": closed}, {"controller.known": [closed, None]}),
             ({"controller.known": None}, {"seed": [0, 1]})]
    code = (
        "import sys\n"
        "from robobs import sweep as sw\n"
        f"for overrides, axes in {cases!r}:\n"
        f"    s = sw.Sweep({str(PAPER)!r}, {str(PAPER)!r}, {{'duration': 0.05, "
        "**overrides}, 'grid', axes, name='k')\n"
        f"    rows = sw.run_sweep(s, {str(tmp_path / 'k.csv')!r}, 2)\n"
        "    print([r['outcome'] for r in rows], 'robobs.kernels' in sys.modules)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.split("\n")[:4] == ["['completed', 'completed'] False"] * 2 + \
        ["['completed', 'completed'] True"] * 2
