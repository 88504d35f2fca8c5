"""robobs sweep --executor ray: the same rows as the local pool, a dying worker, Ctrl-C.

Ray runs apart from this process (Ray's threads and the local pool's fork do not mix): one
local Ray cluster (`ray start --head`, 2 CPUs, on the loopback) for the module, and each test
drives a sweep in a subprocess through `robobs.cli.main`, connected by `--address` (one test
lets the sweep start its own Ray). Failures are injected deterministically: a hook replaces
the task (``robobs.ray_executor.TASK``) and acts at a chosen job, never a timed kill.
"""

import csv
import os
import secrets
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import pytest

from conftest import PAPER

if os.environ.get("CI"):
    import ray  # noqa: F401  (CI installs the test extra, Ray included: never skip there)
else:
    pytest.importorskip("ray")

_DRIVER = """
import os, signal, sys, time
from robobs import cli, ray_executor, sweep as sw

hook, at = os.environ.get("HOOK", ""), int(os.environ.get("HOOK_AT", "-1"))
DRIVER, HERE = os.getpid(), os.getcwd()
real = sw.run_batch_jobs

def hooked(batch):
    if any(job.index == at for job in batch):
        if hook == "die":
            os._exit(1)                          # like a segfault: no exception, no row
        if hook == "interrupt":                  # Ctrl-C to the sweep while this task runs
            open(os.path.join(HERE, "blocked.pid"), "w").write(str(os.getpid()))
            os.kill(DRIVER, signal.SIGINT)
            time.sleep(60)
            open(os.path.join(HERE, "finished"), "w").close()
    return real(batch)

ray_executor.TASK = hooked
sys.exit(cli.main(sys.argv[1:]))
"""


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module", autouse=True)
def token():
    """Ray's authentication token for this module's clusters, in a file of its own: since Ray
    2.5x a cluster runs with token authentication by default, and `ray start` refuses to start
    without a token (a bare `ray.init` makes one in ~/.ray). Older Rays ignore the variable."""
    path = Path(tempfile.mkdtemp(prefix="rb", dir="/tmp")) / "auth_token"
    path.write_text(secrets.token_hex(32))
    before = os.environ.get("RAY_AUTH_TOKEN_PATH")
    os.environ["RAY_AUTH_TOKEN_PATH"] = str(path)          # the head and every driver read it
    yield path
    if before is None:
        os.environ.pop("RAY_AUTH_TOKEN_PATH")
    else:
        os.environ["RAY_AUTH_TOKEN_PATH"] = before


@pytest.fixture(scope="module")
def cluster(token):
    """The address of a local Ray cluster of 2 CPUs, stopped after the module."""
    port, tmp = _free_port(), tempfile.mkdtemp(prefix="rb", dir="/tmp")   # short socket paths
    log = open(Path(tmp) / "log", "w+")
    head = subprocess.Popen(
        [sys.executable, "-m", "ray.scripts.scripts", "start", "--head", "--block",
         "--port", str(port), "--num-cpus", "2", "--include-dashboard", "false",
         "--temp-dir", tmp, "--node-ip-address", "127.0.0.1", "--disable-usage-stats"],
        stdout=log, stderr=subprocess.STDOUT, start_new_session=True)
    try:
        deadline = time.monotonic() + 240
        while "Ray runtime started" not in Path(log.name).read_text():
            assert head.poll() is None and time.monotonic() < deadline, Path(log.name).read_text()
            time.sleep(0.5)
        yield f"127.0.0.1:{port}"
    finally:
        if head.poll() is None:                   # (a head that failed to start is gone)
            os.killpg(head.pid, signal.SIGTERM)   # `ray start --block` stops its processes
        head.wait(timeout=120)
        log.close()


def _sweep(tmp_path, runs=8):
    f = tmp_path / "sweep.yaml"
    f.write_text(f"base: {PAPER}\nset: {{duration: 0.5}}\naxes:\n  seed: {list(range(runs // 2))}\n"
                 f"  sensor.noise_std: [0.0, 0.001]\n")
    return f


def _drive(tmp_path, *args, hook="", at=-1):
    (tmp_path / "driver.py").write_text(_DRIVER)
    env = {**os.environ, "HOOK": hook, "HOOK_AT": str(at)}
    return subprocess.run([sys.executable, "driver.py", *map(str, args)], cwd=tmp_path, env=env,
                          capture_output=True, text=True, timeout=600)


def _rows(path):
    with open(path) as f:
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in csv.DictReader(f)]


def test_ray_gives_the_rows_of_the_local_pool(tmp_path, cluster):
    f = _sweep(tmp_path)
    local = _drive(tmp_path, "sweep", f, "-o", "local.csv", "--workers", "2")
    on_ray = _drive(tmp_path, "sweep", f, "-o", "ray.csv", "--workers", "2", "--executor", "ray",
                    "--address", cluster)
    assert local.returncode == on_ray.returncode == 0, on_ray.stderr
    rows = _rows(tmp_path / "ray.csv")
    assert len(rows) == 8 and rows == _rows(tmp_path / "local.csv")
    assert [r["outcome"] for r in rows] == ["completed"] * 8
    assert on_ray.stdout.startswith("ray.csv: 8 rows (8 completed)")


def test_a_dying_ray_worker_makes_error_rows_of_its_runs_only_and_is_not_retried(tmp_path,
                                                                                 cluster):
    p = _drive(tmp_path, "sweep", _sweep(tmp_path), "-o", "out.csv", "--workers", "2",
               "--executor", "ray", "--address", cluster, hook="die", at=3)
    assert p.returncode == 1, p.stderr
    rows = _rows(tmp_path / "out.csv")
    assert [int(r["run"]) for r in rows] == list(range(8))          # whole, sorted
    assert [r["outcome"] for r in rows] == ["completed"] * 3 + ["error"] + ["completed"] * 4
    assert rows[3]["reason"] == "a worker process died during the run"
    assert p.stderr.strip().splitlines()[-1].startswith("robobs: 1 of 8 runs gave no result")
    assert "Traceback" not in p.stderr


def test_ctrl_c_cancels_the_ray_tasks_and_keeps_the_finished_rows(tmp_path, cluster):
    p = _drive(tmp_path, "sweep", _sweep(tmp_path), "-o", "out.csv", "--workers", "2",
               "--executor", "ray", "--address", cluster, hook="interrupt", at=5)
    assert p.returncode == 130, p.stderr
    rows = _rows(tmp_path / "out.csv.partial")
    runs = [int(r["run"]) for r in rows]
    assert runs == sorted(runs) and 5 not in runs and len(runs) < 8
    assert p.stderr.strip().splitlines()[-1] == (
        f"robobs: interrupted: the runs finished so far are in out.csv.partial "
        f"({len(rows)} of 8 runs, sorted by run); out.csv is unchanged")
    assert not (tmp_path / "out.csv").exists() and "Traceback" not in p.stderr
    pid = int((tmp_path / "blocked.pid").read_text())  # the blocked task's worker is ended,
    deadline = time.monotonic() + 50                   # well before its 60 s are up
    while _alive(pid) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not _alive(pid) and not (tmp_path / "finished").exists()


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_a_sweep_starts_its_own_local_ray_without_an_address(tmp_path):
    p = _drive(tmp_path, "sweep", _sweep(tmp_path, runs=4), "-o", "out.csv", "--workers", "2",
               "--executor", "ray")
    assert p.returncode == 0, p.stderr
    assert [r["outcome"] for r in _rows(tmp_path / "out.csv")] == ["completed"] * 4


@pytest.mark.parametrize("args, message", [
    (["--address", "127.0.0.1:1"], "robobs: error: --address: only with --executor ray"),
    (["--executor", "ray", "--find-boundary", "sensor.delay_steps", "--range", "0", "9"],
     "robobs: error: --executor ray: not for --find-boundary"),
])
def test_executor_options_in_the_wrong_place_are_one_line_and_exit_2(tmp_path, args, message):
    p = subprocess.run([sys.executable, "-m", "robobs", "sweep", str(PAPER), *args],
                       cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and p.stderr.startswith(message) and p.stderr.count("\n") == 1


def test_without_ray_installed_the_executor_says_how_to_get_it(tmp_path):
    script = ("import sys; sys.modules['ray'] = None\n"      # as if Ray were not installed
              "from robobs import cli; sys.exit(cli.main(sys.argv[1:]))\n")
    p = subprocess.run([sys.executable, "-c", script, "sweep", str(_sweep(tmp_path, runs=2)),
                        "-o", "out.csv", "--executor", "ray"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2, p.stderr
    assert p.stderr.strip().splitlines()[-1] == (
        "robobs: error: --executor ray needs Ray: pip install 'robobs[ray]'")
    assert list(tmp_path.iterdir()) == [tmp_path / "sweep.yaml"]        # nothing written


def test_a_cluster_reached_without_its_token_is_one_line_and_leaves_nothing(tmp_path, cluster):
    """Ray 2.5x clusters authenticate by token: a sweep whose machine lacks the cluster's token
    stops before any run, in one line naming the address, exit 2, with no partial CSV."""
    sweep = _sweep(tmp_path, runs=2)
    wrong = tmp_path / "not_the_token"
    wrong.write_text(secrets.token_hex(32))
    env = {**os.environ, "RAY_AUTH_TOKEN_PATH": str(wrong)}
    p = subprocess.run([sys.executable, "-m", "robobs", "sweep", str(sweep), "-o", "out.csv",
                        "--executor", "ray", "--address", cluster], cwd=tmp_path, env=env,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 2, p.stderr
    header, *ray_log, error = p.stderr.splitlines()     # (Ray's C++ client logs its own line)
    assert header.startswith("sweep: 2 runs") and all(line.startswith("[") for line in ray_log)
    assert error.startswith(f"robobs: error: --executor ray: cannot start or reach Ray at "
                            f"{cluster} (") and "token" in error
    assert sorted(f.name for f in tmp_path.iterdir()) == ["not_the_token", "sweep.yaml"]


def test_an_address_where_no_cluster_answers_is_one_line_at_once(tmp_path):
    """Nothing listens at the address: one line naming it, exit 2, before the sweep's header
    and with nothing written (ray.init alone retried for minutes, and Ctrl-C then named a
    partial CSV that did not exist)."""
    import socket

    with socket.socket() as s:                      # a port nothing listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    sweep = _sweep(tmp_path, runs=2)
    p = subprocess.run([sys.executable, "-m", "robobs", "sweep", str(sweep), "-o", "o/out.csv",
                        "--executor", "ray", "--address", f"127.0.0.1:{port}"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=60)
    assert p.returncode == 2, p.stderr
    assert p.stderr == (f"robobs: error: --executor ray: no Ray cluster answers at 127.0.0.1:"
                        f"{port} (Connection refused); start one with ray start --head, or "
                        f"leave out --address for a local Ray\n")
    assert list(tmp_path.iterdir()) == [tmp_path / "sweep.yaml"]
