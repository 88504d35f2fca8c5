"""The reference generator: a command r(t) through the filter F(s) = a^2 / (s + a)^2, eq. (44).

Calugi, Robertsson, Johansson, IROS 2002, section 6. Per joint the filter is

.. math::

    \\dot x = A x + B r, \\quad x = (q_d, \\dot q_d), \\quad
    A = \\begin{pmatrix} 0 & 1 \\\\ -a^2 & -2a \\end{pmatrix}, \\quad B = (0, a^2)^T,

discretised exactly under a zero-order hold on r over each control period Delta:
x(i+1) = Ad x(i) + Bd r(i), with (repeated pole at -a, E = exp(-a Delta))

.. math::

    A_d = E \\begin{pmatrix} 1 + a\\Delta & \\Delta \\\\ -a^2\\Delta & 1 - a\\Delta \\end{pmatrix},
    \\qquad B_d = \\begin{pmatrix} 1 - E(1 + a\\Delta) \\\\ a^2 \\Delta E \\end{pmatrix}.

q_d(i), qdot_d(i) are the filter state at step i and qddot_d(i) = -a^2 q_d - 2a qdot_d + a^2 r(i)
its derivative there under the command r(i). Time is i * Delta, from the integer step index.
"""

from __future__ import annotations

import csv
import functools
import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, Optional

import numpy as np

from .schema import JOINTS, Parser, Vector, setting


@dataclass(frozen=True)
class Reference:
    """The command r(t) and the filter F(s) = a^2/(s+a)^2 of eq. (44)."""

    type: Literal["step", "square", "sine", "file"] = setting("command shape")
    filter_pole: float = setting("1/s, the filter pole a of (44)", check="positive")
    amplitude: Optional[Vector] = setting("rad, per joint (step, square, sine)", length=JOINTS,
                                         per_joint=True, default=None)
    period: Optional[float] = setting("s, for square and sine", check="positive", default=None)
    path: Optional[Path] = setting("for file: a CSV of samples held between them, relative to "
                                  "the scenario file, rows "
                                  "t (s), then one command per joint (rad); an optional header "
                                  "row; t increasing", default=None)
    offset: Vector = setting("rad, added to the command", length=JOINTS, per_joint=True,
                            default=(0.0, 0.0))
    start: Vector = setting("rad, filter state at t = 0 (at rest)", length=JOINTS,
                           per_joint=True, default=(0.0, 0.0))

    def check(self, parser: Parser) -> None:
        """The fields each command type needs, and none it would ignore; a file command's file
        is read and checked here (``read_command``), so a bad row stops the load."""
        if self.type == "file":
            for name in ("amplitude", "period"):
                if getattr(self, name) is not None:
                    parser.fail(f"reference.{name}", "not used by a file command (the file "
                                                     "gives it); remove it (null if it comes "
                                                     "from base:)")
            if self.path is None:
                parser.fail("reference.path", "required for a file command (a CSV file)")
            try:
                read_command(self.path, parser.joints)
            except ValueError as exc:
                parser.fail("reference.path", str(exc))
            return
        if self.amplitude is None:
            parser.fail("reference.amplitude", f"required for a {self.type} command (rad, per "
                                               f"joint)")
        if self.path is not None:
            parser.fail("reference.path", f"only for a file command, not {self.type}")
        if self.type in ("square", "sine") and self.period is None:
            parser.fail("reference.period", f"required for a {self.type} command (s)")


#: Tolerance on the phase of a square command, in half periods: t = i * Delta lands on a flip up
#: to rounding, and must count as past it (at t = 5 s a 10 s square is already -amplitude).
_PHASE_EPS = 1e-9


def command(spec: Reference, t: np.ndarray) -> np.ndarray:
    """The command r(t) fed to the filter, rad, shape (len(t), joints).

    step: offset + amplitude for t >= 0; square: offset + amplitude, sign flipping every half
    period, + first; sine: offset + amplitude sin(2 pi t / period); file: offset + the file's
    samples (``read_command``), each held until the next (``held``).
    """
    t = np.asarray(t, dtype=float)[:, None]
    off = np.asarray(spec.offset)
    if spec.type == "file":
        times, values = read_command(spec.path, len(spec.offset))
        return off + values[held(times, t[:, 0])]
    amp = np.asarray(spec.amplitude)
    if spec.type == "step":
        return off + amp * np.ones_like(t)
    if spec.type == "square":
        half_periods = np.floor(t / (0.5 * spec.period) + _PHASE_EPS)
        return off + amp * np.where(half_periods % 2 == 0, 1.0, -1.0)
    if spec.type == "sine":
        return off + amp * np.sin(2.0 * math.pi * t / spec.period)
    raise ValueError(f"unknown reference type {spec.type!r}")


def held(times: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Index of the sample in force at each t: the last one at or before t (a zero-order hold;
    t = i * Delta counts as at a sample time it equals up to rounding), the first before it."""
    k = np.searchsorted(times, t + 1e-9 * np.maximum(1.0, np.abs(t)), side="right") - 1
    return np.maximum(k, 0)


def read_command(path, joints: int) -> tuple[np.ndarray, np.ndarray]:
    """(times (s), commands (rad), (samples, joints)) of a command file: CSV rows
    ``t, r_1, ..., r_n``, an optional header row first (its first cell a name, not a number),
    t strictly increasing, every value a
    finite number. ValueError naming the file's line otherwise. Read once per file version."""
    st = os.stat(path)
    return _read_command(str(path), st.st_mtime_ns, st.st_size, joints)


@functools.lru_cache(maxsize=16)
def _read_command(path: str, mtime_ns: int, size: int, joints: int):
    name = os.path.basename(path)
    times: list[float] = []
    rows: list[list[float]] = []
    try:
        with open(path, newline="") as f:
            lines = list(csv.reader(f))
    except (OSError, UnicodeDecodeError, csv.Error) as exc:
        raise ValueError(f"{name}: cannot be read as CSV ({exc})") from None
    for line, cells in enumerate(lines, 1):
        if not cells or not "".join(cells).strip():
            continue                                        # a blank line
        try:
            numbers = [float(c) for c in cells]
        except ValueError:
            if line == 1 and _is_name(cells[0]):
                continue                                    # the header row: t, names
            raise ValueError(f"{name} line {line}: not a row of numbers: "
                             f"{','.join(cells)[:60]!r}") from None
        if len(numbers) != joints + 1:
            raise ValueError(f"{name} line {line}: {len(numbers)} columns; expected "
                             f"{joints + 1} (t, then one command per joint)")
        if not all(map(math.isfinite, numbers)):
            raise ValueError(f"{name} line {line}: values must be finite numbers, got "
                             f"{','.join(cells)[:60]}")
        if times and not numbers[0] > times[-1]:
            raise ValueError(f"{name} line {line}: t = {numbers[0]:g} s is not after the "
                             f"previous row's {times[-1]:g} s (times must increase)")
        times.append(numbers[0])
        rows.append(numbers[1:])
    if not times:
        raise ValueError(f"{name}: no samples (rows t, then one command per joint)")
    out = np.array(times), np.array(rows)
    for x in out:
        x.flags.writeable = False
    return out


def _is_name(text: str) -> bool:
    """A header's first cell: a word such as ``t`` or ``time (s)``, not a number."""
    try:
        float(text)
        return False
    except ValueError:
        return any(ch.isalpha() for ch in text) and not any(ch in text for ch in ";\t")


def filter_matrices(a: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """(Ad, Bd): the exact zero-order-hold discretisation of F(s) = a^2/(s+a)^2, eq. (44)."""
    e = math.exp(-a * dt)
    ad = e * np.array([[1.0 + a * dt, dt], [-a * a * dt, 1.0 - a * dt]])
    bd = np.array([1.0 - e * (1.0 + a * dt), a * a * dt * e])
    return ad, bd


def trajectory(spec: Reference, dt: float, steps: int) -> tuple[np.ndarray, ...]:
    """q_d, qdot_d, qddot_d at steps 0..steps-1, each of shape (steps, joints), read-only.

    The filter starts at rest at ``spec.start``; its state advances after each step under the
    command held over that step. Remembered per (spec, dt, steps), compared by ``repr`` (so
    -0.0 is not 0.0): the runs of a sweep mostly share their reference.
    """
    key = (repr(spec), repr(dt), steps,
           os.stat(spec.path).st_mtime_ns if spec.path is not None else None)
    out = _REMEMBERED.pop(key, None)
    if out is None:
        out = _trajectory(spec, dt, steps)
        for x in out:
            x.flags.writeable = False
    if steps <= 100_000:                                   # at most 4.8 MB an entry
        _REMEMBERED[key] = out                             # the most recently used, last
        if len(_REMEMBERED) > 16:
            _REMEMBERED.pop(next(iter(_REMEMBERED)))       # the least recently used
    return out


_REMEMBERED: dict[tuple, tuple[np.ndarray, ...]] = {}


def _trajectory(spec: Reference, dt: float, steps: int) -> tuple[np.ndarray, ...]:
    a = spec.filter_pole
    r = command(spec, np.arange(steps) * dt)
    ad, bd = filter_matrices(a, dt)
    (a11, a12), (a21, a22) = ad.tolist()
    b1, b2 = bd.tolist()
    qd, qdot_d = np.empty_like(r), np.empty_like(r)
    for j in range(r.shape[1]):          # the recurrence on floats: numpy per step is slower
        x1, x2, rj = float(spec.start[j]), 0.0, r[:, j].tolist()
        col1, col2 = [0.0] * steps, [0.0] * steps
        for i in range(steps):
            col1[i], col2[i] = x1, x2
            x1, x2 = a11 * x1 + a12 * x2 + b1 * rj[i], a21 * x1 + a22 * x2 + b2 * rj[i]
        qd[:, j], qdot_d[:, j] = col1, col2
    qddot_d = a * a * (r - qd) - 2.0 * a * qdot_d
    return qd, qdot_d, qddot_d
