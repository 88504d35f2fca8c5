"""A recording as CSV: one row per control step, one column per signal and joint."""

from __future__ import annotations

import csv
from pathlib import Path

from .outputs import write_replacing
from .readback import RecordingData


def columns(data: RecordingData) -> list[str]:
    """``step``, ``time``, then ``<path>[<index>]`` for every signal, e.g. ``control/tau[1]``."""
    return ["step", "time"] + [f"{path}[{k}]" for path, v in data.signals.items()
                               for k in range(v.shape[1])]


def write_csv(data: RecordingData, out: str | Path) -> int:
    """Write ``data`` to ``out``; floats are written with ``repr`` so they read back exactly
    (times as their decimal value, e.g. ``0.03``). The file is written beside ``out`` and
    renamed onto it when whole (``outputs.write_replacing``).

    Returns the number of data rows.
    """
    values = [v for v in data.signals.values()]

    def write(path):
        with open(path, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(columns(data))
            for i, step in enumerate(data.step):
                row = [int(step), repr(float(data.time[i]))]
                for v in values:
                    row.extend(repr(float(x)) for x in v[i])
                w.writerow(row)

    write_replacing(out, "the CSV", write)
    return len(data.step)
