"""Reading a robobs recording back from its ``.rrd`` file, with Rerun's own reader.

``read_recording`` returns every per-step ``Scalars`` signal of ``recording.SIGNALS`` and a user
controller's own (``controller/<name>``) (sorted by step), the recording properties, and whether the file is complete. A file whose writer was
killed has no footer and may end inside a message: it is read up to its last whole message and
flagged ``complete = False``. Anything that is not a readable robobs recording raises
``RecordingError`` with a one-line message; for a missing ``OUT.rrd`` whose run left
``OUT.rrd.partial`` (killed, interrupted or still running), the message names that file.
Times are the recorded whole nanoseconds / 1e9: the float nearest each decimal time.
"""

from __future__ import annotations

import json
import re
import tempfile
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from . import lazy
from .outputs import being_written, partial_path
from .recording import SIGNALS, Event, RecordingError

rr = lazy.rerun

#: Rerun frames a message as a 16-byte header (kind, length) followed by its payload.
_MESSAGE_HEADER_BYTES = 16
_CUT_PAYLOAD = re.compile(r"Message payload \(start (\d+), length \d+\) exceeds file size")


#: a hinge's units and a slide joint's (``RecordingData.joint_units``: "rad" or "m")
LINEAR = {"rad": "m", "rad/s": "m/s", "Nm": "N"}


def unit_for(unit: str, joint_unit: str | None) -> str:
    """``unit`` (rad, rad/s, Nm) as it is for a joint of ``joint_unit``: m, m/s, N for a slide."""
    return LINEAR.get(unit, unit) if joint_unit == "m" else unit


@dataclass(frozen=True)
class RecordingData:
    """A recording read back: per-step signals keyed by path, sorted by step."""

    path: Path
    step: np.ndarray                 # control step index, (steps,)
    time: np.ndarray                 # s, (steps,): the stored whole nanoseconds / 1e9
    signals: dict[str, np.ndarray]   # path -> (steps, width)
    properties: dict[str, dict]      # "scenario" -> {"yaml": ...}, "run" -> {...}
    complete: bool                   # the footer was written: the run ended normally
    writing: bool = False            # a robobs process is writing the file now (its lock)
    events: tuple[Event, ...] = ()   # the run's events (``Result.events``), by step

    def __getitem__(self, path: str) -> np.ndarray:
        return self.signals[path]

    @property
    def scenario(self) -> dict:
        """The resolved scenario the recording holds, as plain data."""
        return yaml.safe_load(self.properties["scenario"].get("yaml", "")) or {}

    @property
    def run_info(self) -> dict:
        return self.properties.get("run", {})

    @property
    def joint_names(self) -> list[str] | None:
        """The plant's joints in column order, as the run's events name them (run property
        ``joint_names``; None in a recording made before robobs recorded them)."""
        names = self.run_info.get("joint_names")
        return json.loads(names) if names else None

    @property
    def joint_units(self) -> list[str] | None:
        """Each joint's unit, "rad" (a hinge) or "m" (a slide), or None (as ``joint_names``)."""
        units = self.run_info.get("joint_units")
        return json.loads(units) if units else None

    @property
    def unfinished(self) -> str:
        """Why the run did not finish (``"cut short"``: no footer, the writer was killed;
        ``"still being written"``: its writer is running; ``"interrupted"``: Ctrl-C), or ``""``
        for a run that completed or diverged."""
        if self.writing:
            return "still being written"
        if not self.complete:
            return "cut short"
        return "interrupted" if self.run_info.get("outcome") == "interrupted" else ""

    def require_steps(self, what: str) -> None:
        """``RecordingError`` (one line, with the reason) if no step was recorded."""
        if len(self.step):
            return
        info = self.run_info
        if info.get("outcome") == "diverged":
            why = (f"the run diverged at t = {info.get('diverged_at', 0):.2f} s: "
                   f"{info.get('reason')}")
        elif self.unfinished:
            why = f"the run was {self.unfinished} before its first step"
        else:
            why = "it holds no step"
        raise RecordingError(f"{self.path}: no complete step to {what} ({why})")


def read_recording(path: str | Path) -> RecordingData:
    """Read a robobs recording; raises ``RecordingError`` if it is not one."""
    path = Path(path)
    if path.is_dir():
        raise RecordingError(f"{path}: is a directory, not a recording")
    if not path.is_file():
        partial = partial_path(path)
        if partial.is_file():
            raise RecordingError(f"{path}: no such file; its run left {partial} (it was killed "
                                 f"or interrupted, or is still running): read that file")
        raise RecordingError(f"{path}: no such file")
    complete, chunks = _read_chunks(path)
    parts: dict[str, list[tuple[np.ndarray, np.ndarray, np.ndarray]]] = {}
    properties: dict[str, dict] = {}
    events: list[Event] = []
    for chunk in chunks:
        batch = chunk.to_record_batch()
        entity = chunk.entity_path.lstrip("/")
        names = batch.schema.names
        if entity == "events" and "TextLog:text" in names and "step" in names:
            events += _events(batch)
            continue
        if entity.startswith("__properties"):
            key = entity.partition("/")[2]
            for n in names:
                if ":" not in n and not n.startswith("rerun."):
                    values = [v for v in batch.column(n).to_pylist() if v]
                    if values:
                        last = values[-1]
                        properties.setdefault(key, {})[n] = (
                            last[0] if isinstance(last, list) and len(last) == 1 else last)
            continue
        if "Scalars:scalars" not in names or "step" not in names or "time" not in names:
            continue
        step = batch.column("step").to_numpy()
        time = batch.column("time").cast("int64").to_numpy() / 1e9   # not * 1e-9: inexact
        values = np.stack(batch.column("Scalars:scalars").to_numpy(zero_copy_only=False))
        parts.setdefault(entity, []).append((step, time, values))
    if "scenario" not in properties:
        raise RecordingError(f"{path}: not a robobs recording (it has no scenario property)")
    sorted_parts = {}
    for entity, chunks_ in parts.items():
        step = np.concatenate([c[0] for c in chunks_])
        order = np.argsort(step, kind="stable")
        sorted_parts[entity] = (step[order], np.concatenate([c[1] for c in chunks_])[order],
                                np.concatenate([c[2] for c in chunks_])[order])
    if "truth/theta" not in sorted_parts and "truth/payload_mass" in sorted_parts:
        sorted_parts["truth/theta"] = sorted_parts["truth/payload_mass"]   # older: the payload
    # A cut file may hold a chunk less of some signals, or none yet of some (a run that
    # diverged at step 0 has none at all): keep the steps that every signal has.
    n = min(len(sorted_parts[p][0]) if p in sorted_parts else 0 for p, _ in SIGNALS)
    empty = (np.zeros(0, dtype=np.int64), np.zeros(0), None)
    step_ref, time_ref, _ = next(iter(sorted_parts.values()), empty)
    joints = sorted_parts["truth/q"][2].shape[1] if "truth/q" in sorted_parts else 2
    signals = {p: (sorted_parts[p][2][:n] if p in sorted_parts else np.zeros((0, w or joints)))
               for p, w in SIGNALS}
    own = sorted(p for p in sorted_parts if p.startswith("controller/"))   # a user controller's
    n_own = min((len(sorted_parts[p][0]) for p in own), default=n)
    if n_own < n:                                  # a cut file: the steps all of them have
        n = n_own
        signals = {p: v[:n] for p, v in signals.items()}
    signals.update({p: sorted_parts[p][2][:n] for p in own})
    return RecordingData(path, step_ref[:n], time_ref[:n], signals, properties, complete,
                         not complete and being_written(path),
                         tuple(sorted(events, key=lambda e: e.step)))


def _events(batch) -> list[Event]:
    """The events of a chunk of the ``events`` TextLog (``Recorder.event``: each text starts
    with its time, ``t = ... s: ``, which the Event's time holds)."""
    out = []
    for step, time, text, level in zip(batch.column("step").to_pylist(),
                                       batch.column("time").cast("int64").to_pylist(),
                                       batch.column("TextLog:text").to_pylist(),
                                       batch.column("TextLog:level").to_pylist()):
        text = (text or [""])[0]
        out.append(Event(int(step), time / 1e9, text.split(" s: ", 1)[-1]
                         if text.startswith("t = ") else text, (level or ["INFO"])[0]))
    return out


def _read_chunks(path: Path):
    """(has footer, list of chunks); reads a file cut inside a message up to the cut."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")          # "no footer/manifest": reported as complete
        try:
            reader = rr.chunk.RrdReader(path)
            try:
                reader.store()
                complete = True
            except (RuntimeError, ValueError):
                complete = False
            return complete, list(reader.stream())
        except (RuntimeError, ValueError) as exc:
            cut = _CUT_PAYLOAD.search(str(exc))
            if cut is None:
                raise RecordingError(f"{path}: not a readable .rrd file "
                                     f"({_first_line(exc)})") from None
        end = int(cut.group(1)) - _MESSAGE_HEADER_BYTES
        with tempfile.TemporaryDirectory() as tmp:
            prefix = Path(tmp) / path.name
            with open(path, "rb") as src:
                prefix.write_bytes(src.read(end))
            try:
                return False, list(rr.chunk.RrdReader(prefix).stream())
            except (RuntimeError, ValueError) as exc:
                raise RecordingError(f"{path}: not a readable .rrd file "
                                     f"({_first_line(exc)})") from None


def _first_line(exc: Exception) -> str:
    text = str(exc).strip()
    return text.splitlines()[0] if text else type(exc).__name__
