"""Rerun recordings: writing a run into an ``.rrd`` file and reading it back.

Layout (entity paths, every one a ``Scalars`` entity logged at every control step on the
timelines ``step`` (sequence) and ``time`` (duration, s)):

==========================  ==================================================  ======
path                        signal                                              width
==========================  ==================================================  ======
``truth/q``                 true joint angles, rad                              joints
``truth/qdot``              true joint velocities, rad/s                        joints
``truth/payload_mass``      true payload m2, kg                                 1
``sensor/q``                the measurement the controller received, rad        joints
``reference/q``             q_d, rad                                            joints
``reference/qdot``          qdot_d, rad/s                                       joints
``reference/qddot``         qddot_d, rad/s^2                                    joints
``observer/qdot_hat``       velocity estimate v_hat, rad/s                      joints
``observer/theta_hat``      payload estimate theta_hat, kg                      1
``control/tau``             torque tau commanded by the controller, Nm          joints
``control/tau_applied``     torque the plant applied (after its limits), Nm     joints
``control/z1``              z1 = q - q_d (14), rad                              joints
``control/z2``              z2 = v_hat - alpha1 (15), rad/s                     joints
``analysis/lyapunov``       V of (30) from ground truth (see ``analysis``)      1
``truth/theta``             true mass of each unknown body (the payload's is    p
                            ``truth/payload_mass``), kg
``analysis/log10_lyapunov`` log10 of ``analysis/lyapunov`` (NaN where V <= 0),  1
                            for the viewer (Rerun has no log axis); written by
                            the recorder, not a ``SIGNALS`` entry
==========================  ==================================================  ======

p is the number of unknown bodies (``controller.unknown_bodies``; 1 by default, the payload):
``observer/theta_hat`` has one column per body, in that order (``PER_BODY``).

``events`` is a ``TextLog``; ``world/`` holds the arm in 3D (see ``world``); ``scenario``
(static) is the resolved scenario as a markdown ``TextDocument`` for the viewer. Recording
properties: ``scenario`` (``yaml``: the resolved scenario) and ``run`` (versions, integrator,
timesteps, seed, the ``--set`` overrides as JSON, ``mjcf_sha256``: {path: sha256} of every MJCF
file the run used as JSON (``provenance``), outcome; ``diverged_at`` only for a run that
diverged). The default layout (``blueprint``) is embedded in the file. Times are whole
nanoseconds (``step_times``).

The file is written at ``OUT.rrd.partial`` (locked: one writer at a time, see ``outputs``) and
renamed onto ``OUT.rrd`` when the run has completed or diverged; an interrupted run's file
keeps the partial name (``OUT.rrd`` only ever holds a finished run).

Data is sent in columns (``send_columns``) in chunks (see ``CHUNK_STEPS``, ``CHUNK_SECONDS``),
each flushed to the file, so a run that is killed leaves a file readable up to its last chunk;
``close`` writes the footer. Only the two timelines are recorded (no wall-clock
``log_time``): the viewer shows simulated time.

Live viewing (``Live``, set for the runs inside ``with live(...)``): the same stream also goes
to a Rerun viewer (``spawn``: one started on ``VIEWER_PORT``; ``url``: one already running),
the file is still written; ``realtime`` paces the run at wall-clock speed and sends a chunk
every ``LIVE_SECONDS`` of simulated time (at least 20 per simulated second; every step when
the control period is longer), sleeping before each until the wall clock has caught up.
"""

from __future__ import annotations

import json
import time as _clock
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from . import lazy
from .blueprint import SCENARIO_DOCUMENT, default_blueprint, series_style
from .outputs import PartialFile, RecordingError  # noqa: F401  (its home until now)
from .provenance import file_hashes
from .world import ArmScene

rr = lazy.rerun

#: (path, width) of every per-step signal; width None means one value per joint.
SIGNALS: tuple[tuple[str, int | None], ...] = (
    ("truth/q", None), ("truth/qdot", None), ("truth/payload_mass", 1),
    ("sensor/q", None),
    ("reference/q", None), ("reference/qdot", None), ("reference/qddot", None),
    ("observer/qdot_hat", None), ("observer/theta_hat", 1),
    ("control/tau", None), ("control/tau_applied", None),
    ("control/z1", None), ("control/z2", None),
    ("analysis/lyapunov", 1), ("truth/theta", 1),
)

#: (path, width, source) of what the recorder derives from SIGNALS for the viewer alone
DERIVED = (("analysis/log10_lyapunov", 1, "analysis/lyapunov"),)

#: the signals with one column per unknown body (width 1 in SIGNALS: one body)
PER_BODY = ("observer/theta_hat", "truth/theta")

#: A chunk is written once at least CHUNK_STEPS steps (one simulated second at Delta = 10 ms) and
#: CHUNK_SECONDS of wall-clock time have passed since the last one, and at the end: a killed
#: run loses at most about CHUNK_SECONDS of work, and a fast run pays for few chunks.
CHUNK_STEPS = 100
CHUNK_SECONDS = 0.25

APPLICATION_ID = "robobs"

_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)     # libyaml when installed: faster

#: s of simulated time between two chunks of a ``realtime`` run (20 per simulated second)
LIVE_SECONDS = 0.05

#: the port of a viewer started by ``Live(spawn=True)`` (Rerun's default), and the URL of a
#: viewer running on this machine
VIEWER_PORT = 9876
DEFAULT_VIEWER_URL = "rerun+http://127.0.0.1:9876/proxy"

_VIEWER_SCHEMES = ("rerun://", "rerun+http://", "rerun+https://")


def check_viewer_url(url: str | None) -> str | None:
    """``url`` if it is a Rerun viewer's gRPC URL (or None), else ``RecordingError``."""
    if url is None:
        return None
    host = url.split("://", 1)[-1].split("/", 1)[0]
    if not url.startswith(_VIEWER_SCHEMES) or not url.endswith("/proxy") or not host:
        raise RecordingError(f"--connect: {url!r} is not a Rerun viewer URL: expected "
                             f"rerun+http://HOST:PORT/proxy (or rerun://, rerun+https://), "
                             f"e.g. {DEFAULT_VIEWER_URL}")
    return url


#: s to wait for a viewer to accept the stream: one already running, one just spawned
CONNECT_SECONDS, SPAWN_SECONDS = 2.0, 15.0


def wait_for_viewer(url: str, seconds: float, spawned: bool = False) -> None:
    """Return once something listens at ``url``'s host and port; ``RecordingError`` after
    ``seconds`` without (Rerun's gRPC sink would otherwise wait for a viewer forever, deaf to
    Ctrl-C, before the run's first step)."""
    import socket

    where = url.split("://", 1)[1].split("/", 1)[0]
    host, _, port = where.rpartition(":") if ":" in where else (where, "", "")
    port = int(port) if port.isdigit() else 443 if url.startswith("rerun+https") else VIEWER_PORT
    host = host.strip("[]")
    deadline = _clock.monotonic() + seconds
    while True:
        try:
            socket.create_connection((host, port), timeout=1.0).close()
            return
        except OSError as exc:
            if _clock.monotonic() >= deadline:
                what = ("the viewer started by --spawn did not open its port " if spawned else
                        "no Rerun viewer is listening ")
                hint = ("is `rerun` on PATH, with a display? Or start one with `rerun` and "
                        "use --connect" if spawned else "start one with `rerun`, or use --spawn")
                raise RecordingError(f"--{'spawn' if spawned else 'connect'}: {what}at "
                                     f"{host}:{port} within {seconds:g} s ({exc.strerror or exc}); "
                                     f"{hint}") from None
            _clock.sleep(0.1)


@dataclass(frozen=True)
class Live:
    """How a run is watched while it happens (``robobs run --spawn/--connect/--realtime``)."""

    url: str | None = None    # stream to the viewer at this gRPC URL (rerun+http://H:P/proxy)
    spawn: bool = False       # start a viewer on VIEWER_PORT and stream to it
    realtime: bool = False    # pace the run at wall-clock speed, a chunk every LIVE_SECONDS

    def viewer_url(self) -> str | None:
        """The gRPC URL to stream to, if any."""
        return f"rerun+http://127.0.0.1:{VIEWER_PORT}/proxy" if self.spawn else self.url


_LIVE: ContextVar[Live] = ContextVar("robobs_live", default=Live())


@contextmanager
def live(settings: Live):
    """Record the runs inside this block with ``settings`` (a ``Live``)."""
    token = _LIVE.set(settings)
    try:
        yield
    finally:
        _LIVE.reset(token)


def step_times(steps: int, dt: float) -> np.ndarray:
    """s, t_i = i * dt for i < ``steps``, each the float nearest its decimal value (whole
    nanoseconds / 1e9, as the ``time`` timeline stores it): ``t[35] == 0.35`` at dt = 10 ms,
    where ``35 * 0.01 == 0.35000000000000003``."""
    return np.rint(np.arange(steps) * dt * 1e9) / 1e9


def step_time(step: int, dt: float) -> float:
    """s, t_i of one step, as ``step_times`` gives it (event times, ``diverged_at``)."""
    return round(step * dt * 1e9) / 1e9


def _seconds(time: float) -> str:
    """A step time in full, shortest form: ``0.02``, ``5``, ``1000.005``."""
    return np.format_float_positional(time, trim="-")


def _ns(time):
    """s as whole nanoseconds, the ``time`` timeline's unit (Rerun would truncate floats)."""
    return np.rint(np.asarray(time) * 1e9).astype(np.int64).astype("timedelta64[ns]")


@dataclass(frozen=True)
class Event:
    """One of a run's events (``Result.events``; the recording's ``events`` TextLog)."""

    step: int
    time: float   # s
    text: str
    level: str = "INFO"


class Recorder:
    """Streams a run's signals into an ``.rrd`` file, chunk by chunk."""

    def __init__(self, path: str | Path, *, name: str, scenario_yaml: str, model_path: Path,
                 joint_names: tuple[str, ...], run_info: dict, payload_body: str = "payload",
                 unknown_bodies: tuple[str, ...] = (), own: tuple[tuple[str, int], ...] = ()):
        """``own``: (path, width) of a user controller's own signals (``controller/<name>``),
        recorded after ``SIGNALS``."""
        self.path = Path(path)
        joints = tuple(j.removesuffix("_joint") for j in joint_names)
        self._scene = ArmScene(model_path, payload_body)
        self._live = _LIVE.get()
        url = self._live.viewer_url()
        if self._live.spawn:     # (rr.spawn ignores the call without an enabled recording)
            rr.spawn(port=VIEWER_PORT, connect=False,
                     recording=rr.RecordingStream(APPLICATION_ID, recording_id=None))
        if url is not None:       # a viewer that is not there: one line, nothing written
            wait_for_viewer(url, SPAWN_SECONDS if self._live.spawn else CONNECT_SECONDS,
                            self._live.spawn)
        # before any Rerun stream exists, so a bad path leaves nothing behind
        self._file = PartialFile(self.path, "the recording", mkdir=True)
        self.partial = self._file.path
        self._rec = rr.RecordingStream(APPLICATION_ID, recording_id=None)
        rr.set_log_time_enabled(False, recording=self._rec)
        sinks = [rr.FileSink(self.partial)]
        if url is not None:
            sinks.append(rr.GrpcSink(url))
        blueprint = default_blueprint(joints, unknown_bodies,
                                      rr.blueprint.EyeControls3D(**self._scene.camera()),
                                      own=bool(own))
        self._own = tuple(path for path, _ in own)
        self._rec.set_sinks(*sinks, default_blueprint=blueprint)
        self._rec.send_recording_name(name)
        self._rec.send_property("scenario", rr.AnyValues(yaml=scenario_yaml))
        document = f"```yaml\n{scenario_yaml.rstrip()}\n```"
        self._rec.log(SCENARIO_DOCUMENT, rr.TextDocument(document, media_type=rr.MediaType.MARKDOWN),
                      static=True)
        # sha256 of every MJCF file the run used, as one JSON string (``robobs show`` checks it)
        self._run_info = {**run_info, "mjcf_sha256": json.dumps(
            file_hashes(yaml.load(scenario_yaml, Loader=_LOADER) or {}))}
        self._rec.send_property("run", rr.AnyValues(**self._run_info))
        for path_, width in (*SIGNALS, *((p, w) for p, w, _ in DERIVED)):
            self._rec.log(path_, series_style(path_, joints, width, unknown_bodies), static=True)
        for path_, width in own:
            name = path_.removeprefix("controller/")
            self._rec.log(path_, rr.SeriesLines(names=[name] if width == 1 else
                                                [f"{name} {j}" for j in range(width)]),
                          static=True)
        self._scene.log_static(self._rec)
        # Properties and static data first in the file, so a file cut anywhere after them is
        # still recognisably a robobs recording (Rerun's batcher would write them later).
        self._rec.flush()
        self._payload_mass = None
        self._sent = 0
        self._last_write = self._start = _clock.monotonic()
        # a realtime run: a chunk every this many steps (the loop's control period is the
        # scenario's, known here from the first write; 0 until then)
        self._live_steps = 0

    def due(self, done: int) -> bool:
        """Whether to write a chunk now, after ``done`` steps (the loop asks at every step):
        every ``CHUNK_STEPS`` steps once ``CHUNK_SECONDS`` have passed, or, in a realtime
        run, every ``LIVE_SECONDS`` of simulated time."""
        if self._live.realtime:
            return done - self._sent >= max(self._live_steps, 1)
        return (done % CHUNK_STEPS == 0 and done - self._sent >= CHUNK_STEPS
                and _clock.monotonic() - self._last_write >= CHUNK_SECONDS)

    def event(self, step: int, time: float, text: str, level: str = "INFO") -> None:
        self._rec.set_time("step", sequence=step)
        self._rec.set_time("time", duration=_ns(time))
        # the time in the text: the events view's time column is cut to its first row's width
        self._rec.log("events", rr.TextLog(f"t = {_seconds(time)} s: {text}", level=level))

    def write(self, time: np.ndarray, signals: dict[str, np.ndarray], upto: int) -> None:
        """Send rows [already sent, upto) of every signal."""
        lo = self._sent
        if upto <= lo:
            return
        if self._live.realtime:
            self._pace(time, upto)
        index = [rr.TimeColumn("step", sequence=np.arange(lo, upto)),
                 rr.TimeColumn("time", duration=_ns(time[lo:upto]))]
        for path_ in (*(p for p, _ in SIGNALS), *self._own):
            self._rec.send_columns(path_, indexes=index,
                                   columns=rr.Scalars.columns(scalars=signals[path_][lo:upto]))
        for path_, _, source in DERIVED:
            value = signals[source][lo:upto]
            with np.errstate(divide="ignore", invalid="ignore"):
                value = np.where(value > 0, np.log10(value), np.nan)
            self._rec.send_columns(path_, indexes=index, columns=rr.Scalars.columns(scalars=value))
        self._write_world(index, time, signals, lo, upto)
        self._sent = upto
        self._rec.flush(timeout_sec=0)   # start writing this chunk to the file now
        self._last_write = _clock.monotonic()

    def _pace(self, time: np.ndarray, upto: int) -> None:
        """Sleep until the wall clock, from the recorder's start, reaches the simulated time
        of row ``upto - 1``; fix the realtime chunk size from the control period."""
        if not self._live_steps and len(time) > 1:
            self._live_steps = max(1, int(round(LIVE_SECONDS / (time[1] - time[0]))))
        wait = self._start + float(time[upto - 1]) - _clock.monotonic()
        if wait > 0:
            _clock.sleep(wait)

    def _write_world(self, index, time, signals, lo: int, upto: int) -> None:
        scene, rec = self._scene, self._rec
        for root, path_ in (("world/arm", "truth/q"), ("world/ghost", "reference/q")):
            pos, quat = scene.poses(signals[path_][lo:upto])
            for b in scene.moving:
                rec.send_columns(f"{root}/{scene.path[b]}", indexes=index,
                                 columns=rr.Transform3D.columns(translation=pos[:, b - 1],
                                                                quaternion=quat[:, b - 1]))
            if root == "world/arm":
                rec.send_columns("world/trail", indexes=index, columns=rr.Points3D.columns(
                    positions=pos[:, scene.payload_body - 1]))
        mass = signals["truth/payload_mass"][lo:upto, 0]
        for i in np.nonzero(np.r_[mass[0] != self._payload_mass, mass[1:] != mass[:-1]])[0]:
            rec.set_time("step", sequence=lo + int(i))
            rec.set_time("time", duration=_ns(time[lo + i]))
            for entity, shape in scene.payload(float(mass[i])).items():
                rec.log(entity, shape)
        self._payload_mass = mass[-1]

    def close(self, outcome: dict, finished: bool = True) -> None:
        """Record the outcome (keys whose value is None are left out) and write the footer;
        rename the file onto ``path`` if the run ``finished`` (completed or diverged), else
        leave it at ``partial``."""
        ending = {k: v for k, v in outcome.items() if v is not None}
        self._rec.send_property("run", rr.AnyValues(**self._run_info, **ending))
        self._rec.flush()
        self._rec.disconnect()
        if finished:
            self._file.commit()
        else:
            self._file.release()
