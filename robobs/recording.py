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
``control/tau``             torque tau, Nm                                      joints
``control/z1``              z1 = q - q_d (14), rad                              joints
``control/z2``              z2 = v_hat - alpha1 (15), rad/s                     joints
==========================  ==================================================  ======

``events`` is a ``TextLog``. Recording properties: ``scenario`` (``yaml``: the resolved
scenario) and ``run`` (versions, integrator, timesteps, seed, outcome).

Data is sent in columns (``send_columns``) every ``CHUNK_STEPS`` control steps, so a run that is
killed leaves a file readable up to its last chunk; ``close`` writes the footer.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import rerun as rr

#: (path, width) of every per-step signal; width None means one value per joint.
SIGNALS: tuple[tuple[str, int | None], ...] = (
    ("truth/q", None), ("truth/qdot", None), ("truth/payload_mass", 1),
    ("sensor/q", None),
    ("reference/q", None), ("reference/qdot", None), ("reference/qddot", None),
    ("observer/qdot_hat", None), ("observer/theta_hat", 1),
    ("control/tau", None), ("control/z1", None), ("control/z2", None),
)

#: Control steps per chunk written to the file (one simulated second at Delta = 10 ms).
CHUNK_STEPS = 100

APPLICATION_ID = "robobs"


class Recorder:
    """Streams a run's signals into an ``.rrd`` file, chunk by chunk."""

    def __init__(self, path: str | Path, *, name: str, scenario_yaml: str,
                 joint_names: tuple[str, ...], run_info: dict):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._rec = rr.RecordingStream(APPLICATION_ID, recording_id=None)
        self._rec.save(self.path)
        self._rec.send_recording_name(name)
        self._rec.send_property("scenario", rr.AnyValues(yaml=scenario_yaml))
        self._run_info = dict(run_info)
        self._rec.send_property("run", rr.AnyValues(**self._run_info))
        for path_, width in SIGNALS:
            names = list(joint_names) if width is None else [path_.rsplit("/", 1)[1]]
            self._rec.log(path_, rr.SeriesLines(names=names), static=True)
        self._sent = 0

    def event(self, step: int, time: float, text: str, level: str = "INFO") -> None:
        self._rec.set_time("step", sequence=step)
        self._rec.set_time("time", duration=time)
        self._rec.log("events", rr.TextLog(text, level=level))

    def write(self, time: np.ndarray, signals: dict[str, np.ndarray], upto: int) -> None:
        """Send rows [already sent, upto) of every signal."""
        lo = self._sent
        if upto <= lo:
            return
        index = [rr.TimeColumn("step", sequence=np.arange(lo, upto)),
                 rr.TimeColumn("time", duration=time[lo:upto])]
        for path_, _ in SIGNALS:
            self._rec.send_columns(path_, indexes=index,
                                   columns=rr.Scalars.columns(scalars=signals[path_][lo:upto]))
        self._sent = upto

    def close(self, outcome: dict) -> None:
        """Record the outcome and write the footer."""
        self._rec.send_property("run", rr.AnyValues(**self._run_info, **outcome))
        self._rec.flush()
        self._rec.disconnect()


@dataclass(frozen=True)
class RecordingData:
    """A recording read back: per-step signals keyed by path, sorted by step."""

    step: np.ndarray
    time: np.ndarray
    signals: dict[str, np.ndarray]
    properties: dict[str, dict]

    def __getitem__(self, path: str) -> np.ndarray:
        return self.signals[path]


def read_recording(path: str | Path) -> RecordingData:
    """Read every ``Scalars`` signal and property of a robobs recording with ``RrdReader``."""
    reader = rr.chunk.RrdReader(Path(path))
    parts: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
    properties: dict[str, dict] = {}
    for chunk in reader.stream():
        batch = chunk.to_record_batch()
        entity = chunk.entity_path.lstrip("/")
        names = batch.schema.names
        if entity.startswith("__properties"):
            key = entity.split("/", 1)[1] if "/" in entity else ""
            row = {n: batch.column(n).to_pylist() for n in names if ":" not in n
                   and not n.startswith("rerun.")}
            properties.setdefault(key, {}).update(
                {k: (v[-1][0] if isinstance(v[-1], list) and len(v[-1]) == 1 else v[-1])
                 for k, v in row.items() if v})
            continue
        if "Scalars:scalars" not in names or "step" not in names:
            continue
        step = batch.column("step").to_numpy()
        time = batch.column("time").cast("int64").to_numpy() * 1e-9
        values = np.stack(batch.column("Scalars:scalars").to_numpy(zero_copy_only=False))
        parts.setdefault(entity, []).append((step, time, values))
    signals, step_ref, time_ref = {}, None, None
    for entity, chunks in parts.items():
        step = np.concatenate([c[0] for c in chunks])
        order = np.argsort(step, kind="stable")
        signals[entity] = np.concatenate([c[2] for c in chunks])[order]
        if step_ref is None:
            step_ref = step[order]
            time_ref = np.concatenate([c[1] for c in chunks])[order]
    if step_ref is None:
        step_ref, time_ref = np.zeros(0, dtype=np.int64), np.zeros(0)
    return RecordingData(step_ref, time_ref, signals, properties)
