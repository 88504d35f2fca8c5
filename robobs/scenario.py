"""The scenario schema: typed, unit-commented, validated with one-line errors.

A scenario is a YAML file; ``load_scenario`` reads it, applies dotted overrides (``--set``) and
returns a frozen ``Scenario``. Every field states its unit. A field that is wrong gives a
``ScenarioError`` (a ``ValueError``) whose message is one line: the file, the dotted field and
what is allowed. Nothing else in robobs reads YAML.

The gains and initial values are those of Calugi, Robertsson, Johansson, IROS 2002, section 6;
equation numbers below are the paper's.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import re
import sys
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Optional

import yaml

#: The arm of eq. (38) has two joints; every per-joint field has this many entries (``d``:
#: two per joint).
JOINTS = 2

Vector = tuple[float, ...]


#: Limits that keep a run inside what the machine and MuJoCo can represent.
MAX_STEPS = 10_000_000          # control steps in one run (about 2 GB of signals)
MAX_SUBSTEPS = 100_000          # MuJoCo steps per control period
MIN_AUTO_SUBSTEPS = 2           # physics_substeps: auto never takes fewer
MAX_SEED = 2**63 - 1            # seeds are stored as int64 in the recording
EXCERPT = 60                    # characters: no message quotes more of a value or a file

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


class ScenarioError(ValueError):
    """A scenario is invalid. The message is one line: file, field, what is allowed."""


class YamlLoader(yaml.SafeLoader):
    """PyYAML's safe loader with YAML 1.2 floats (``1e-3`` and ``1.0e6`` are numbers, not
    strings as in YAML 1.1) and an error on a key given twice in one mapping."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"the key {excerpt(key, quoted=True)} appears twice",
                    key_node.start_mark)
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


YamlLoader.add_implicit_resolver(
    "tag:yaml.org,2002:float",
    re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
                 |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
                 |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
                 |[-+]?\.(?:inf|Inf|INF)
                 |\.(?:nan|NaN|NAN))$""", re.X),
    list("-+0123456789."))


def parse_yaml(text: str):
    """YAML text to plain data with ``YamlLoader`` (a fresh copy: callers may change it)."""
    return copy.deepcopy(_parse_yaml(text))


@functools.lru_cache(maxsize=64)
def _parse_yaml(text: str):
    # pure-Python YAML takes about 7 ms for a scenario: a sweep worker parses its base once
    return yaml.load(text, Loader=YamlLoader)


def _field(unit: str, *, check: str | None = None, length: int | None = None,
           per_joint: bool | None = None, default: Any = dataclasses.MISSING) -> Any:
    """A schema field: its ``unit`` (and meaning), the ``check`` of its value(s), ``length``
    for a list of numbers. ``per_joint``: the list holds entries per joint (``length`` of them:
    ``JOINTS``, or ``2 * JOINTS`` for ``d``), and one number stands for that number in every
    entry (``K: 5`` is ``K: [5, 5]``). Unset, a list of ``JOINTS`` numbers is per joint; a pair
    that is not (``theta_bounds``) says ``per_joint=False``."""
    if per_joint is None:
        per_joint = length == JOINTS
    return field(default=default, metadata={"unit": unit, "check": check, "length": length,
                                            "per_joint": per_joint})


@dataclass(frozen=True)
class Plant:
    """The true plant: an MJCF model run by MuJoCo."""

    model: Path = _field("path, relative to the scenario file")
    payload_mass: float = _field("kg, true tip mass m2 = theta (unknown to the controller)",
                                 check="positive")
    q0: Vector = _field("rad, initial joint angles", length=JOINTS, default=(0.0, 0.0))
    qdot0: Vector = _field("rad/s, initial joint velocities", length=JOINTS, default=(0.0, 0.0))
    integrator: Optional[Literal["Euler", "RK4", "implicit", "implicitfast", "discrete"]] = _field(
        "MuJoCo integrator; default: the one in the MJCF <option>", default=None)
    torque_limit: Optional[Vector] = _field(
        "Nm per joint, |applied torque| limit (MuJoCo actuator force range); none: unlimited",
        check="positive", length=JOINTS, default=None)
    joint_damping: Vector = _field("N m s/rad per joint, viscous friction the controller does "
                                   "not know", check="nonnegative", length=JOINTS,
                                   default=(0.0, 0.0))
    joint_friction: Vector = _field("N m per joint, Coulomb friction (MuJoCo frictionloss) the "
                                    "controller does not know", check="nonnegative",
                                    length=JOINTS, default=(0.0, 0.0))
    link_inertia: Vector = _field("kg m^2 per link about its joint axis, beyond the point "
                                  "masses of eq. (38); the controller does not know it",
                                  check="nonnegative", length=JOINTS, default=(0.0, 0.0))
    tolerance: float = _field("rad, for physics_substeps: auto: the bound on the estimated "
                              "error one control period adds (the larger of the position error "
                              "and the velocity error times the control period); see "
                              "robobs.error_control", check="positive", default=3e-12)


@dataclass(frozen=True)
class Sensor:
    """The measurement chain, applied at the control rate in this order:
    bias, gaussian noise, outliers, quantization, dropouts, delay."""

    bias: Vector = _field("rad per joint, constant offset", length=JOINTS, per_joint=True,
                          default=(0.0, 0.0))
    noise_std: Vector = _field("rad, per-joint standard deviation", check="nonnegative",
                               length=JOINTS, per_joint=True, default=(0.0, 0.0))
    outlier_probability: float = _field("per sample and joint, chance of an outlier",
                                        check="probability", default=0.0)
    outlier_magnitude: float = _field("rad, an outlier adds +-this (random sign)",
                                      check="nonnegative", default=0.0)
    resolution: Optional[float] = _field("rad, quantization step (y = resolution * round(x / "
                                         "resolution)); none: no quantization",
                                         check="positive", default=None)
    counts_per_rev: Optional[int] = _field("encoder counts per revolution: resolution = "
                                           "2 pi / counts_per_rev (instead of resolution)",
                                           check="at least 1", default=None)
    dropout_probability: float = _field("per sample, chance that no new sample arrives (the "
                                        "last delivered value is held)", check="probability",
                                        default=0.0)
    delay_steps: int = _field("control periods", check="nonnegative", default=0)

    @property
    def quantum(self) -> float | None:
        """rad, the quantization step from ``resolution`` or ``counts_per_rev``."""
        if self.counts_per_rev is not None:
            return 2.0 * math.pi / self.counts_per_rev
        return self.resolution


@dataclass(frozen=True)
class Adaptation:
    """The adaptation law for theta_hat: the paper's gradient law (7)/(65) and robust options."""

    law: Literal["gradient"] = _field("the update (65)", default="gradient")
    theta_bounds: Optional[Vector] = _field("kg [lo, hi]: project theta_hat onto this interval",
                                            length=2, per_joint=False, default=None)
    sigma: float = _field("1/s, sigma-modification: leakage of theta_hat towards theta_hat0",
                          check="nonnegative", default=0.0)
    dead_zone: float = _field("rad, no update while |Delta v_hat - (y(i) - y(i-1))| of every "
                              "joint is below this", check="nonnegative", default=0.0)


@dataclass(frozen=True)
class PayloadEvent:
    """A change of the true payload, unknown to the controller."""

    time: float = _field("s, applied at the first control step with t >= time",
                         check="nonnegative")
    payload_mass: float = _field("kg, the new true payload", check="positive")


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
                       length=JOINTS, per_joint=True)
    Gamma: float = _field("kg s^2/m^2, adaptation gain of (7) and (65); 0 freezes theta_hat",
                          check="nonnegative")
    C1: Vector = _field("1/s, diagonal of C1 in (17)", check="positive", length=JOINTS,
                        per_joint=True)
    C2: Vector = _field("1/s, diagonal of C2 in (21)", check="positive", length=JOINTS,
                        per_joint=True)
    d: Vector = _field("damping gains d_1..d_2n of (18) and (24); one number: all 2n",
                       check="positive", length=2 * JOINTS, per_joint=True)
    qdot_hat0: Vector = _field("rad/s, initial velocity estimate", length=JOINTS,
                               per_joint=True)
    theta_hat0: float = _field("kg, initial payload estimate")
    adaptation: Adaptation = _field("the adaptation law and its robust options",
                                    default=Adaptation())


@dataclass(frozen=True)
class PDGravity:
    """A practitioner's baseline: PD on a low-pass-filtered finite difference of the measured
    positions, plus gravity compensation with a nominal payload."""

    type: Literal["pd_gravity"] = _field("controller kind")
    known: Known = _field("the parameters of eq. (38) the controller knows")
    Kp: Vector = _field("Nm/rad, proportional gains", check="nonnegative", length=JOINTS,
                        per_joint=True)
    Kd: Vector = _field("Nm s/rad, derivative gains", check="nonnegative", length=JOINTS,
                        per_joint=True)
    velocity_filter: float = _field("1/s, cutoff of the first-order low-pass on the finite "
                                    "difference (y(i) - y(i-1)) / Delta", check="positive")
    gravity_payload: Optional[float] = _field("kg, the payload assumed in the gravity term G(q); "
                                              "none: no gravity compensation", default=None)


@dataclass(frozen=True)
class ErlicLuPD:
    """The reduced-order adaptive observer (64)-(65) feeding a PD law with the estimated gravity
    term (Erlic and Lu, IEEE T-RA 11(2), 1995: the paper's reference [1])."""

    type: Literal["erlic_lu_pd"] = _field("controller kind")
    known: Known = _field("the parameters of eq. (38) the controller knows")
    K: Vector = _field("1/s, observer gain of (64)", check="positive", length=JOINTS,
                       per_joint=True)
    Gamma: float = _field("kg s^2/m^2, adaptation gain of (65)", check="nonnegative")
    Kp: Vector = _field("Nm/rad, proportional gains", check="nonnegative", length=JOINTS,
                        per_joint=True)
    Kd: Vector = _field("Nm s/rad, derivative gains on qdot_d - v_hat", check="nonnegative",
                        length=JOINTS, per_joint=True)
    qdot_hat0: Vector = _field("rad/s, initial velocity estimate", length=JOINTS,
                               per_joint=True)
    theta_hat0: float = _field("kg, initial payload estimate")
    adaptation: Adaptation = _field("the adaptation law and its robust options",
                                    default=Adaptation())


@dataclass(frozen=True)
class ComputedTorqueOracle:
    """The ideal reference: computed torque given the TRUE velocity and payload (an oracle
    baseline; the only controller allowed ground truth)."""

    type: Literal["computed_torque_true_velocity"] = _field("controller kind")
    known: Known = _field("the parameters of eq. (38) besides the payload")
    Kp: Vector = _field("1/s^2, position gains of the error dynamics", check="nonnegative",
                        length=JOINTS, per_joint=True)
    Kd: Vector = _field("1/s, velocity gains of the error dynamics", check="nonnegative",
                        length=JOINTS, per_joint=True)


ControllerSpec = typing.Union[Controller, PDGravity, ErlicLuPD, ComputedTorqueOracle]


@dataclass(frozen=True)
class Reference:
    """The command r(t) and the filter F(s) = a^2/(s+a)^2 of eq. (44)."""

    type: Literal["step", "square", "sine"] = _field("command shape")
    amplitude: Vector = _field("rad, per joint", length=JOINTS, per_joint=True)
    filter_pole: float = _field("1/s, the filter pole a of (44)", check="positive")
    period: Optional[float] = _field("s, for square and sine", check="positive", default=None)
    offset: Vector = _field("rad, added to the command", length=JOINTS, per_joint=True,
                            default=(0.0, 0.0))
    start: Vector = _field("rad, filter state at t = 0 (at rest)", length=JOINTS,
                           per_joint=True, default=(0.0, 0.0))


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
    physics_substeps: typing.Union[int, Literal["auto"]] = _field(
        "MuJoCo steps per control period, or auto: the plant chooses them (at least 2) to keep "
        "its estimated error within plant.tolerance (RK4 only)", check="at least 1")
    plant: Plant = _field("the true plant")
    controller: ControllerSpec = _field("the controller; its fields depend on its type")
    reference: Reference = _field("the reference generator")
    seed: int = _field("seed of every random generator", check="nonnegative", default=0)
    sensor: Sensor = _field("the measurement", default=Sensor())
    divergence: Divergence = _field("runaway bounds", default=Divergence())
    events: tuple[PayloadEvent, ...] = _field("payload changes during the run", default=())
    source: Optional[Path] = field(default=None, compare=False, repr=False)

    @property
    def steps(self) -> int:
        """Control steps 0..N inclusive, N = duration / control_period (2001 for 20 s)."""
        return round(self.duration / self.control_period) + 1

    @property
    def physics_timestep(self) -> float:
        """s, the MuJoCo timestep: control_period / physics_substeps; for ``auto``, the one it
        starts from (and its largest), control_period / MIN_AUTO_SUBSTEPS."""
        if self.physics_substeps == "auto":
            return self.control_period / MIN_AUTO_SUBSTEPS
        return self.control_period / self.physics_substeps

    def to_dict(self) -> dict:
        """The resolved scenario as plain data (the model path made absolute)."""
        out = _plain(dataclasses.asdict(self))
        out.pop("source")
        return out

    def to_yaml(self) -> str:
        dumper = getattr(yaml, "CSafeDumper", yaml.SafeDumper)   # libyaml: 10x faster
        return yaml.dump(self.to_dict(), Dumper=dumper, sort_keys=False)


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
    raw = read_yaml_mapping(path, "the file must be a mapping of scenario fields")
    raw = _with_base(raw, path, label, seen=(path.resolve(),))
    set_keys = set()
    for key, value in (overrides or {}).items():
        if not isinstance(key, str):
            raise ScenarioError(f"{label}: override key {excerpt(key, quoted=True)}: expected a "
                                f"dotted field name such as 'sensor.delay_steps'")
        _apply_override(raw, key, _plain_value(value), label)
        set_keys.add(key)
    parser = _Parser(label, path.parent, set_keys)
    scenario = parser.build(Scenario, raw, "")
    scenario = dataclasses.replace(scenario, source=path)
    _check_whole(scenario, parser)
    return scenario


def _plain_value(value: Any) -> Any:
    """Tuples and numpy values from Python callers, as the YAML types the schema checks."""
    if hasattr(value, "tolist"):          # numpy arrays and scalars
        value = value.tolist()
    if isinstance(value, tuple):
        value = list(value)
    if isinstance(value, list):
        return [_plain_value(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain_value(v) for k, v in value.items()}
    return value


def read_yaml_mapping(path: Path, what: str) -> dict:
    """A YAML file that must hold a mapping; ``ScenarioError`` with one line otherwise."""
    label = str(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ScenarioError(f"{label}: no such file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{label}: cannot read it ({exc.__class__.__name__})") from None
    try:
        raw = parse_yaml(text)
    except (yaml.YAMLError, ValueError) as exc:    # ValueError: an int of > 4300 digits
        raise ScenarioError(f"{label}: {yaml_problem(exc)}") from None
    if not isinstance(raw, dict):
        raise ScenarioError(f"{label}: {what}, got {_kind(raw)}")
    return raw


def yaml_problem(exc: Exception) -> str:
    """What is wrong with a YAML text, on one short line (never the text itself)."""
    mark = getattr(exc, "problem_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
    if not isinstance(exc, yaml.YAMLError):
        return f"YAML error: {excerpt(exc, 2 * EXCERPT)}"
    problem = excerpt(getattr(exc, "problem", None) or "invalid YAML", 2 * EXCERPT)
    kind = "YAML error" if isinstance(exc, yaml.constructor.ConstructorError) else \
        "YAML syntax error"
    return f"{kind}{where}: {problem}"


def _with_base(raw: dict, path: Path, label: str, seen: tuple) -> dict:
    """Merge the scenario named by ``base:`` (relative to this file) under this file's fields.

    A base's relative ``plant.model`` stays relative to the base file.
    """
    if "base" not in raw:
        return raw
    base = raw.pop("base")
    if not isinstance(base, str) or not base:
        raise ScenarioError(f"{label}: base: must be the path of a scenario file, "
                            f"got {_kind(base)}")
    base_path = (path.parent / base).resolve()
    if base_path in seen:
        raise ScenarioError(f"{label}: base: {excerpt(base)} includes itself")
    if not base_path.is_file():
        what = "must be a scenario file, got the directory" if base_path.is_dir() else \
            "no such file:"
        raise ScenarioError(f"{label}: base: {what} {base_path}")
    try:
        base_raw = read_yaml_mapping(base_path, "the file must be a mapping of scenario fields")
    except ScenarioError as exc:           # say which file's base it is
        raise ScenarioError(f"{label}: base: {exc}") from None
    base_raw = _with_base(base_raw, base_path, str(base_path), seen + (base_path,))
    model = base_raw.get("plant", {}).get("model") if isinstance(base_raw.get("plant"), dict) \
        else None
    if isinstance(model, str):
        base_raw["plant"]["model"] = str((base_path.parent / model).resolve())
    return _merge(base_raw, raw)


def _merge(base: dict, top: dict, key: str = "") -> dict:
    """``top`` over ``base``, mapping by mapping; a ``controller`` of another ``type`` replaces
    the base's instead of merging with it (the types have different fields)."""
    out = dict(base)
    for k, v in top.items():
        old = out.get(k)
        other_controller = (not key and k == "controller" and isinstance(v, dict)
                            and isinstance(old, dict)
                            and v.get("type", old.get("type")) != old.get("type"))
        if isinstance(v, dict) and isinstance(old, dict) and not other_controller:
            out[k] = _merge(old, v, k)
        else:
            out[k] = v
    return out


def _apply_override(raw: dict, key: str, value: Any, label: str) -> None:
    parts = key.split(".")
    if not key or any(not p for p in parts):
        raise ScenarioError(f"{label}: --set {excerpt(key, quoted=True)}: expected a dotted "
                            f"field like sensor.delay_steps")
    node = raw
    for i, part in enumerate(parts[:-1]):
        child = node.setdefault(part, {})
        if not isinstance(child, dict):
            raise ScenarioError(f"{label}: {excerpt('.'.join(parts[:i + 1]))}: is not a "
                                f"section, cannot --set {excerpt(key)}")
        node = child
    node[parts[-1]] = value


class _Parser:
    """Builds the frozen dataclasses from plain YAML data, checking every field."""

    def __init__(self, label: str, base_dir: Path, set_keys: set[str]):
        self.label, self.base_dir, self.set_keys = label, base_dir, set_keys

    def fail(self, name: str, message: str) -> typing.NoReturn:
        base = name.split("[", 1)[0]
        from_set = any(base == k or base.startswith(k + ".") or k.startswith(base + ".")
                       for k in self.set_keys)
        origin = " (from --set)" if from_set else ""
        raise ScenarioError(f"{self.label}: {excerpt(name)}{origin}: {message}")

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
        if origin is typing.Union and all(dataclasses.is_dataclass(a) for a in args):
            kinds = {typing.get_args(typing.get_type_hints(a)["type"])[0]: a for a in args}
            kind = raw.get("type") if isinstance(raw, dict) else None
            if kind not in kinds:
                self.fail(f"{name}.type", f"must be one of {', '.join(kinds)}, got "
                                          f"{excerpt(kind, quoted=True)}")
            if f"{name}.type" in self.set_keys:
                self.check_retyped(kinds[kind], raw, name)
            return self.build(kinds[kind], raw, name + ".")
        if origin is typing.Union and int in args:   # an integer or a word (physics_substeps)
            words = [w for a in args if typing.get_origin(a) is Literal
                     for w in typing.get_args(a)]
            if isinstance(raw, str) and raw not in words:
                self.fail(name, f"must be an integer >= 1 or {' or '.join(words)}, "
                                f"got {_kind(raw)}")
            return raw if isinstance(raw, str) else self.value(int, raw, name, meta)
        if origin is typing.Union:  # Optional[X]
            if raw is None:
                return None
            return self.value(args[0], raw, name, meta)
        if dataclasses.is_dataclass(hint):
            return self.build(hint, raw, name + ".")
        if origin is Literal:
            if raw not in args:
                self.fail(name, f"must be one of {', '.join(map(str, args))}, got "
                                f"{excerpt(raw, quoted=True)}")
            return raw
        if hint is Path:
            if not isinstance(raw, str) or not raw:
                self.fail(name, f"must be a file path, got {_kind(raw)}")
            resolved = (self.base_dir / raw).resolve()
            if resolved.is_dir():
                self.fail(name, f"must be a file, got the directory {resolved}")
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
        if origin is tuple and dataclasses.is_dataclass(args[0]):
            if not isinstance(raw, list):
                self.fail(name, f"must be a list of mappings, got {_kind(raw)}")
            return tuple(self.build(args[0], x, f"{name}[{i}].") for i, x in enumerate(raw))
        if origin is tuple:
            length, per_joint = meta["length"], meta["per_joint"]
            if _every_entry(meta, raw):          # one number for every joint
                return (self.checked(self.number(raw, name), name, meta, "a number"),) * length
            every = "" if not per_joint else " (or one number for every joint)" \
                if length == JOINTS else f" (or one number for all {length})"
            if not isinstance(raw, list):
                self.fail(name, f"must be a list of {length} numbers{every}, got {_kind(raw)}")
            if len(raw) != length:
                self.fail(name, f"must be a list of {length} numbers, got {len(raw)}{every}")
            return tuple(self.checked(self.number(x, f"{name}[{i}]"), f"{name}[{i}]", meta,
                                      "a number") for i, x in enumerate(raw))
        raise TypeError(f"unsupported schema type {hint!r} for {name}")  # a schema bug

    def check_retyped(self, cls: type, raw: dict, name: str) -> None:
        """A ``--set NAME.type`` onto a block of another type: the block's other fields are
        the old type's; say so, and how to give the whole block."""
        fields = [f for f in dataclasses.fields(cls) if f.name != "type"]
        stray = [k for k in raw if k not in {f.name for f in fields} | {"type"}]
        if stray:
            needed = ", ".join(f"{f.name}: ..." for f in fields
                               if f.default is dataclasses.MISSING)
            self.fail(f"{name}.type", f"a {raw['type']} {name} has other fields than the block "
                                      f"it replaces ({name}.{excerpt(stray[0])} is not one "
                                      f"of them); set the whole block instead, e.g. --set "
                                      f"'{name}={{type: {raw['type']}, {needed}}}'")

    def number(self, raw: Any, name: str) -> float:
        if isinstance(raw, bool) or not isinstance(raw, (int, float)):
            self.fail(name, f"must be a number, got {_kind(raw)}")
        try:
            value = float(raw)
        except OverflowError:
            self.fail(name, "must be a finite number, got an integer too large for a float")
        if not math.isfinite(value):
            self.fail(name, f"must be a finite number, got {raw}")
        return value

    def checked(self, x: Any, name: str, meta: Any, what: str) -> Any:
        check = meta["check"]
        bad = ((check == "positive" and not x > 0) or (check == "nonnegative" and not x >= 0)
               or (check == "at least 1" and not x >= 1)
               or (check == "probability" and not 0 <= x <= 1))
        if bad:
            allowed = {"positive": "> 0", "nonnegative": ">= 0", "at least 1": ">= 1",
                       "probability": "in [0, 1]"}[check]
            self.fail(name, f"must be {what} {allowed}, got {excerpt(x)}")
        return x


def _check_whole(s: Scenario, parser: _Parser) -> None:
    """Checks that involve more than one field."""
    if not _NAME.fullmatch(s.name):
        parser.fail("name", f"must be a file-name-safe word (letters, digits, _ . -, not "
                            f"starting with . or -), got {excerpt(s.name, quoted=True)}")
    n = s.duration / s.control_period
    if not math.isfinite(n) or n > MAX_STEPS:
        parser.fail("duration", f"must be at most {MAX_STEPS} control periods, got "
                                f"{s.duration} s / {s.control_period} s")
    if abs(n - round(n)) > 1e-9 * max(1.0, n):
        parser.fail("duration", f"must be a whole number of control periods "
                                f"({s.control_period} s), got {s.duration} s")
    if s.physics_substeps == "auto":
        if s.plant.integrator not in (None, "RK4"):
            parser.fail("physics_substeps", f"auto needs plant.integrator RK4 (its error "
                                            f"estimate is RK4's), got {s.plant.integrator}; "
                                            f"give a number of substeps instead")
    elif s.physics_substeps > MAX_SUBSTEPS:
        parser.fail("physics_substeps", f"must be at most {MAX_SUBSTEPS}, "
                                        f"got {excerpt(s.physics_substeps)}")
    if s.sensor.delay_steps >= s.steps:
        parser.fail("sensor.delay_steps", f"must be less than the run's {s.steps} steps, "
                                          f"got {excerpt(s.sensor.delay_steps)}")
    if s.seed > MAX_SEED:
        parser.fail("seed", f"must be at most 2**63 - 1, got {excerpt(s.seed)}")
    if s.sensor.resolution is not None and s.sensor.counts_per_rev is not None:
        parser.fail("sensor.counts_per_rev", "give either sensor.resolution or "
                                             "sensor.counts_per_rev, not both")
    adaptation = getattr(s.controller, "adaptation", None)
    bounds = adaptation.theta_bounds if adaptation else None
    if bounds is not None and not bounds[0] < bounds[1]:
        parser.fail("controller.adaptation.theta_bounds", f"must be [lo, hi] with lo < hi, "
                                                          f"got {list(bounds)}")
    if bounds is not None and not bounds[0] <= s.controller.theta_hat0 <= bounds[1]:
        parser.fail("controller.theta_hat0", f"must lie within controller.adaptation."
                                             f"theta_bounds {list(bounds)}, got "
                                             f"{s.controller.theta_hat0}")
    if s.reference.type in ("square", "sine") and s.reference.period is None:
        parser.fail("reference.period", f"required for a {s.reference.type} command (s)")
    dt = s.control_period
    if s.reference.type in ("square", "sine") and s.reference.period < 2 * dt * (1 - 1e-9):
        parser.fail("reference.period", f"must be at least two control periods ({2 * dt:g} "
                                        f"s): sampled every {dt:g} s a shorter one aliases (to "
                                        f"a constant or slower command), got "
                                        f"{s.reference.period:g} s")
    last = (s.steps - 1) * dt + 1e-9 * dt        # the loop applies an event at t >= time
    for k, e in enumerate(s.events):
        if e.time > last:
            parser.fail(f"events[{k}].time", f"must be at most the duration ({s.duration:g} s): "
                                             f"the run ends before it, got {e.time:g} s")


def field_info(dotted: str) -> tuple[Any, Any]:
    """(type hint, metadata) of a dotted scenario field, e.g. ``sensor.noise_std``; KeyError if
    there is no such field (for the controller: in any controller type)."""
    def walk(cls: Any, parts: list[str]) -> tuple[Any, Any]:
        if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
            raise KeyError(dotted)
        fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "source"}
        if parts[0] not in fields:
            raise KeyError(dotted)
        hint, meta = typing.get_type_hints(cls)[parts[0]], fields[parts[0]].metadata
        if len(parts) == 1:
            return hint, meta
        options = [a for a in typing.get_args(hint) if a is not type(None)] or [hint]
        for option in options:          # Optional[X] or a union of controller types
            try:
                return walk(option, parts[1:])
            except KeyError:
                pass
        raise KeyError(dotted)

    return walk(Scenario, dotted.split("."))


def broadcast(dotted: str, value: Any) -> Any:
    """A single number for a per-joint field as the list it stands for (``noise_std: 0.01`` ->
    ``[0.01, 0.01]``), by the rule the schema applies itself (``_every_entry``); anything else
    is returned as it is."""
    try:
        _, meta = field_info(dotted)
    except KeyError:
        return value
    return [value] * meta["length"] if _every_entry(meta, value) else value


def _every_entry(meta: Any, value: Any) -> bool:
    """Whether ``value`` is one number given for a per-joint field: it means every entry."""
    return bool(meta.get("per_joint")) and isinstance(value, (int, float)) \
        and not isinstance(value, bool)


def excerpt(x: Any, limit: int = EXCERPT, *, quoted: bool = False) -> str:
    """``str(x)`` (``repr`` if ``quoted``) on one line, cut to ``limit`` characters and its
    length: no message quotes more of a value or a file."""
    try:
        text = (repr(x) if quoted else str(x)).replace("\n", " ")
    except ValueError:                   # an int of more than 4300 digits
        return f"an integer of more than {sys.get_int_max_str_digits()} digits"
    if len(text) <= limit:
        return text
    return f"{text[:limit]}... ({len(text)} characters)"


def _kind(x: Any) -> str:
    if x is None:
        return "nothing"
    if isinstance(x, bool):
        return f"a boolean ({x})"
    if isinstance(x, (dict, list)):
        return "a mapping" if isinstance(x, dict) else "a list"
    if isinstance(x, str):
        return f"the string {excerpt(x, quoted=True)}"
    return f"{type(x).__name__} {excerpt(x, quoted=True)}"


def _plain(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, Path):
        return str(x)
    return x
