"""The scenario schema: typed, unit-commented, validated with one-line errors.

A scenario is a YAML file; ``load_scenario`` reads it, applies dotted overrides (``--set``) and
returns a frozen ``Scenario``. Every field states its unit. A field that is wrong gives a
``ScenarioError`` (a ``ValueError``) whose message is one line: the file, the dotted field and
what is allowed. Nothing else in robobs reads YAML.

The gains and initial values are those of Calugi, Robertsson, Johansson, IROS 2002, section 6;
equation numbers below are the paper's.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Optional

import yaml

#: The arm of eq. (38) has two joints; every per-joint field has this many entries.
JOINTS = 2

Vector = tuple[float, ...]


class ScenarioError(ValueError):
    """A scenario is invalid. The message is one line: file, field, what is allowed."""


def _field(unit: str, *, check: str | None = None, length: int | None = None,
           default: Any = dataclasses.MISSING) -> Any:
    return field(default=default, metadata={"unit": unit, "check": check, "length": length})


@dataclass(frozen=True)
class Plant:
    """The true plant: an MJCF model run by MuJoCo."""

    model: Path = _field("path, relative to the scenario file")
    payload_mass: float = _field("kg, true tip mass m2 = theta (unknown to the controller)",
                                 check="positive")
    q0: Vector = _field("rad, initial joint angles", length=JOINTS, default=(0.0, 0.0))
    qdot0: Vector = _field("rad/s, initial joint velocities", length=JOINTS, default=(0.0, 0.0))
    integrator: Optional[Literal["Euler", "RK4", "implicit", "implicitfast"]] = _field(
        "MuJoCo integrator; default: the one in the MJCF <option>", default=None)


@dataclass(frozen=True)
class Sensor:
    """Joint-position measurement: gaussian noise, then an integer delay."""

    noise_std: Vector = _field("rad, per-joint standard deviation", check="nonnegative",
                               length=JOINTS, default=(0.0, 0.0))
    delay_steps: int = _field("control periods", check="nonnegative", default=0)


@dataclass(frozen=True)
class Known:
    """Plant parameters the controller knows (everything but the payload m2)."""

    m1: float = _field("kg, tip mass of link 1", check="positive")
    l1: float = _field("m, length of link 1", check="positive")
    l2: float = _field("m, length of link 2", check="positive")
    g: float = _field("m/s^2, gravitational acceleration", check="positive")


@dataclass(frozen=True)
class Controller:
    """The discrete adaptive observer (64)-(65) with the backstepping law (21)."""

    type: Literal["observer_backstepping"] = _field("controller kind")
    known: Known = _field("the parameters of eq. (38) the controller knows")
    K: Vector = _field("1/s, observer gain, diagonal of K in (6) and (64)", check="positive",
                       length=JOINTS)
    Gamma: float = _field("1/(kg s) adaptation gain of (7) and (65); 0 freezes theta_hat",
                          check="nonnegative")
    C1: Vector = _field("1/s, diagonal of C1 in (17)", check="positive", length=JOINTS)
    C2: Vector = _field("1/s, diagonal of C2 in (21)", check="positive", length=JOINTS)
    d: Vector = _field("damping gains d_1..d_2n of (18) and (24)", check="positive",
                       length=2 * JOINTS)
    qdot_hat0: Vector = _field("rad/s, initial velocity estimate", length=JOINTS)
    theta_hat0: float = _field("kg, initial payload estimate")


@dataclass(frozen=True)
class Reference:
    """The command r(t) and the filter F(s) = a^2/(s+a)^2 of eq. (44)."""

    type: Literal["step", "square", "sine"] = _field("command shape")
    amplitude: Vector = _field("rad, per joint", length=JOINTS)
    filter_pole: float = _field("1/s, the filter pole a of (44)", check="positive")
    period: Optional[float] = _field("s, for square and sine", check="positive", default=None)
    offset: Vector = _field("rad, added to the command", length=JOINTS, default=(0.0, 0.0))
    start: Vector = _field("rad, filter state at t = 0 (at rest)", length=JOINTS,
                           default=(0.0, 0.0))


@dataclass(frozen=True)
class Divergence:
    """When a run counts as diverged (besides any non-finite value or MuJoCo warning)."""

    max_velocity: float = _field("rad/s, |qdot| of any joint", check="positive", default=1.0e3)
    max_torque: float = _field("Nm, |tau| of any joint", check="positive", default=1.0e6)
    max_theta_hat: float = _field("kg, |theta_hat|", check="positive", default=1.0e6)


@dataclass(frozen=True)
class Scenario:
    """One run: plant, sensor, controller, reference, and how long and how fast."""

    name: str = _field("run name; the default recording is runs/<name>.rrd")
    duration: float = _field("s, a whole number of control periods", check="positive")
    control_period: float = _field("s, Delta: the controller's sampling period",
                                   check="positive")
    physics_substeps: int = _field("MuJoCo steps per control period", check="at least 1")
    plant: Plant = _field("the true plant")
    controller: Controller = _field("the controller")
    reference: Reference = _field("the reference generator")
    seed: int = _field("seed of every random generator", check="nonnegative", default=0)
    sensor: Sensor = _field("the measurement", default=Sensor())
    divergence: Divergence = _field("runaway bounds", default=Divergence())
    source: Optional[Path] = field(default=None, compare=False, repr=False)

    @property
    def steps(self) -> int:
        """Control steps 0..N inclusive, N = duration / control_period (2001 for 20 s)."""
        return round(self.duration / self.control_period) + 1

    @property
    def physics_timestep(self) -> float:
        """s, the MuJoCo timestep: control_period / physics_substeps."""
        return self.control_period / self.physics_substeps

    def to_dict(self) -> dict:
        """The resolved scenario as plain data (the model path made absolute)."""
        out = _plain(dataclasses.asdict(self))
        out.pop("source")
        return out

    def to_yaml(self) -> str:
        return yaml.safe_dump(self.to_dict(), sort_keys=False)


def load_scenario(path: str | Path, overrides: dict[str, Any] | None = None) -> Scenario:
    """Read, override and validate a scenario file.

    Parameters
    ----------
    path : the YAML file.
    overrides : dotted field -> value, e.g. ``{"sensor.delay_steps": 2}``; applied after the
        file. Values that are strings are not parsed: the CLI parses ``--set`` values as YAML.

    Raises
    ------
    ScenarioError : with a one-line message naming the file, the field and what is allowed.
    """
    path = Path(path)
    label = str(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ScenarioError(f"{label}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{label}: cannot read it ({exc.__class__.__name__})") from None
    try:
        raw = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise ScenarioError(f"{label}: YAML syntax error{where}: {problem}") from None
    if not isinstance(raw, dict):
        raise ScenarioError(f"{label}: the file must be a mapping of scenario fields, "
                            f"got {_kind(raw)}")
    set_keys = set()
    for key, value in (overrides or {}).items():
        _apply_override(raw, key, value, label)
        set_keys.add(key)
    parser = _Parser(label, path.parent, set_keys)
    scenario = parser.build(Scenario, raw, "")
    scenario = dataclasses.replace(scenario, source=path)
    _check_whole(scenario, parser)
    return scenario


def _apply_override(raw: dict, key: str, value: Any, label: str) -> None:
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise ScenarioError(f"{label}: --set {key!r}: expected a dotted field like "
                            f"sensor.delay_steps")
    node = raw
    for i, part in enumerate(parts[:-1]):
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ScenarioError(f"{label}: {'.'.join(parts[:i + 1])}: is not a section, "
                                f"cannot --set {key}")
        node = child
    node[parts[-1]] = value


class _Parser:
    """Builds the frozen dataclasses from plain YAML data, checking every field."""

    def __init__(self, label: str, base_dir: Path, set_keys: set[str]):
        self.label, self.base_dir, self.set_keys = label, base_dir, set_keys

    def fail(self, name: str, message: str) -> typing.NoReturn:
        origin = " (from --set)" if name in self.set_keys else ""
        raise ScenarioError(f"{self.label}: {name}{origin}: {message}")

    def build(self, cls: type, raw: Any, prefix: str) -> Any:
        if not isinstance(raw, dict):
            self.fail(prefix.rstrip("."), f"must be a mapping of fields, got {_kind(raw)}")
        fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "source"}
        for key in raw:
            if key not in fields:
                self.fail(prefix + str(key), f"unknown field; allowed: {', '.join(fields)}")
        hints = typing.get_type_hints(cls)
        values = {}
        for name, f in fields.items():
            dotted = prefix + name
            if name in raw:
                values[name] = self.value(hints[name], raw[name], dotted, f.metadata)
            elif (f.default is dataclasses.MISSING
                  and f.default_factory is dataclasses.MISSING):
                self.fail(dotted, f"required field is missing ({f.metadata['unit']})")
        return cls(**values)

    def value(self, hint: Any, raw: Any, name: str, meta: Any) -> Any:
        origin, args = typing.get_origin(hint), typing.get_args(hint)
        if origin is typing.Union:  # Optional[X]
            if raw is None:
                return None
            return self.value(args[0], raw, name, meta)
        if dataclasses.is_dataclass(hint):
            return self.build(hint, raw, name + ".")
        if origin is Literal:
            if raw not in args:
                self.fail(name, f"must be one of {', '.join(map(str, args))}, got {raw!r}")
            return raw
        if hint is Path:
            if not isinstance(raw, str) or not raw:
                self.fail(name, f"must be a file path, got {_kind(raw)}")
            resolved = (self.base_dir / raw).resolve()
            if not resolved.is_file():
                self.fail(name, f"no such file: {resolved}")
            return resolved
        if hint is str:
            if not isinstance(raw, str) or not raw.strip():
                self.fail(name, f"must be a non-empty string, got {_kind(raw)}")
            return raw
        if hint is int:
            if isinstance(raw, bool) or not isinstance(raw, int):
                self.fail(name, f"must be an integer, got {_kind(raw)}")
            return self.checked(raw, name, meta, "an integer")
        if hint is float:
            return self.checked(self.number(raw, name), name, meta, "a number")
        if origin is tuple:
            length = meta["length"]
            if not isinstance(raw, list):
                self.fail(name, f"must be a list of {length} numbers, got {_kind(raw)}")
            if len(raw) != length:
                self.fail(name, f"must be a list of {length} numbers, got {len(raw)}")
            return tuple(self.checked(self.number(x, f"{name}[{i}]"), f"{name}[{i}]", meta,
                                      "a number") for i, x in enumerate(raw))
        raise TypeError(f"unsupported schema type {hint!r} for {name}")  # a schema bug

    def number(self, raw: Any, name: str) -> float:
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            self.fail(name, f"must be a number, got {_kind(raw)}")
        if not math.isfinite(raw):
            self.fail(name, f"must be a finite number, got {raw}")
        return float(raw)

    def checked(self, x: Any, name: str, meta: Any, what: str) -> Any:
        check = meta["check"]
        bad = ((check == "positive" and not x > 0) or (check == "nonnegative" and not x >= 0)
               or (check == "at least 1" and not x >= 1))
        if bad:
            allowed = {"positive": "> 0", "nonnegative": ">= 0", "at least 1": ">= 1"}[check]
            self.fail(name, f"must be {what} {allowed}, got {x}")
        return x


def _check_whole(s: Scenario, parser: _Parser) -> None:
    """Checks that involve more than one field."""
    n = s.duration / s.control_period
    if abs(n - round(n)) > 1e-9 * max(1.0, n):
        parser.fail("duration", f"must be a whole number of control periods "
                                f"({s.control_period} s), got {s.duration} s")
    if s.reference.type in ("square", "sine") and s.reference.period is None:
        parser.fail("reference.period", f"required for a {s.reference.type} command (s)")


def _kind(x: Any) -> str:
    if x is None:
        return "nothing"
    if isinstance(x, bool):
        return f"a boolean ({x})"
    if isinstance(x, (dict, list, str)):
        return {dict: "a mapping", list: "a list", str: f"the string {x!r}"}[type(x)]
    return f"{type(x).__name__} {x!r}"


def _plain(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, Path):
        return str(x)
    return x
