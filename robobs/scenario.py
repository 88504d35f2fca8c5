"""The scenario: the parts' settings composed into one run, read from YAML.

A scenario is a YAML file; ``load_scenario`` reads it, applies dotted overrides (``--set``) and
returns a frozen ``Scenario``. Each part declares its own settings beside its code (``Plant``
and ``PayloadEvent`` in ``plant``, ``Sensor`` in ``sensor``, ``Reference`` in ``reference``,
``Adaptation`` in ``observer``); this module composes them with the run-level fields, checks
what concerns more than one part (``_check_whole``), and re-exports every name, so
``from robobs.scenario import Sensor`` works as it always has. Every field states its unit. A
field that is wrong gives a ``ScenarioError`` (a ``ValueError``) whose message is one line: the
file, the dotted field and what is allowed (the engine that reads and checks the fields is
``schema``).

The gains and initial values are those of Calugi, Robertsson, Johansson, IROS 2002, section 6;
equation numbers below are the paper's.
"""

from __future__ import annotations

import dataclasses
import math
import re
import typing
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Optional

import yaml

# each part's settings, and the engine's names, re-exported (public as robobs.scenario.X); the
# controllers' settings live with them (robobs.controllers)
from .arm import Known  # noqa: F401  (the settings of eq. (38), importable here as before)
from .controllers import built_in as _built_in_controllers
from .controllers.computed_torque import ComputedTorqueOracle  # noqa: F401
from .controllers.erlic_lu_pd import ErlicLuPD  # noqa: F401
from .controllers.interface import Context
from .controllers.observer_backstepping import Controller
from .controllers.pd_gravity import PDGravity  # noqa: F401
from .controllers.plugin import Plugin, parse_block as _plugin_block
from .error_control import MIN_AUTO_SUBSTEPS  # noqa: F401
from .observer import Adaptation  # noqa: F401
from .plant import PayloadEvent, Plant, arm_model  # noqa: F401
from .reference import Reference
from .schema import (EXCERPT, JOINTS, CrossFieldError, Parser, ScenarioError, Vector,  # noqa: F401
                     YamlLoader, every_entry, excerpt, describe, parse_yaml, plain, plain_value,
                     read_yaml_mapping, setting, type_hints, yaml_problem)
from .sensor import Sensor

#: Limits that keep a run inside what the machine and MuJoCo can represent.
MAX_STEPS = 10_000_000          # control steps in one run (about 2 GB of signals)
MAX_SUBSTEPS = 100_000          # MuJoCo steps per control period
MAX_NAME = 100                  # characters in a run name (file names stay within the OS's)
MAX_SEED = 2**63 - 1            # seeds are stored as int64 in the recording

_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_.-]*")


#: the built-in controllers' settings, one of them by ``type`` (a user's type: ``Plugin``)
ControllerSpec = typing.Union[tuple(k.settings for k in _built_in_controllers())]


@dataclass(frozen=True)
class Divergence:
    """When a run counts as diverged (besides any non-finite value or MuJoCo warning)."""

    max_velocity: float = setting("rad/s, |qdot| of any joint", check="positive", default=1.0e3)
    max_torque: float = setting("Nm, |tau| of any joint", check="positive", default=1.0e6)
    max_theta_hat: float = setting("kg, |theta_hat|", check="positive", default=1.0e6)


@dataclass(frozen=True)
class Scenario:
    """One run: plant, sensor, controller, reference, and how long and how fast."""

    name: str = setting("run name; the default recording is runs/<name>.rrd")
    duration: float = setting("s, a whole number of control periods", check="positive")
    control_period: float = setting("s, Delta: the controller's sampling period",
                                   check="positive")
    physics_substeps: typing.Union[int, Literal["auto"]] = setting(
        "MuJoCo steps per control period, or auto: the plant chooses them (at least 2) to keep "
        "its estimated error within plant.tolerance (RK4 only)", check="at least 1")
    plant: Plant = setting("the true plant")
    controller: ControllerSpec = setting(
        "the controller; its fields depend on its type: a built-in one, or a user's "
        "(package.module:ClassName, or an entry point of robobs.controllers)",
        other_types=_plugin_block)
    reference: Reference = setting("the reference generator")
    seed: int = setting("seed of every random generator", check="nonnegative", default=0)
    sensor: Sensor = setting("the measurement", default=Sensor())
    divergence: Divergence = setting("runaway bounds", default=Divergence())
    events: tuple[PayloadEvent, ...] = setting("payload changes during the run", default=())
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
        c = self.controller
        out = plain(dataclasses.asdict(dataclasses.replace(self, controller=None)))
        out["controller"] = plain(c.to_block() if isinstance(c, Plugin) else dataclasses.asdict(c))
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
    set_keys, indexed = set(), {}
    for key, value in (overrides or {}).items():
        if not isinstance(key, str):
            raise ScenarioError(f"{label}: override key {excerpt(key, quoted=True)}: expected a "
                                f"dotted field name such as 'sensor.delay_steps'")
        if _INDEX.fullmatch(key):          # one joint's entry: once the model's n is known
            indexed[key] = value
        else:
            _apply_override(raw, key, plain_value(value), label)
        set_keys |= {key, key.split("[", 1)[0]}
    arm = _plant_arm(raw, path.parent, label)
    for key, value in indexed.items():
        _apply_override(raw, key, plain_value(value), label, arm[:2])
    parser = Parser(label, path.parent, set_keys, arm[:2])
    scenario = parser.build(Scenario, raw, "")
    scenario = dataclasses.replace(scenario, source=path)
    try:
        _check_whole(scenario, parser)
        scenario = _resolve_bodies(scenario, parser)
        return _resolve_arm(scenario, parser, arm[2:], "q0" in raw.get("plant", {}))
    except CrossFieldError:
        raise
    except ScenarioError as exc:
        raise CrossFieldError(str(exc)) from None


def check_made_with(scenario: Scenario, overrides: dict[str, Any]) -> None:
    """Refuse ``overrides`` as the provenance of ``scenario`` (``runner.run``'s keyword)
    unless each overridden field of ``scenario`` holds what ``load_scenario(scenario.source,
    overrides)`` gives it: a recording must never claim overrides that were not applied.

    Raises ``ScenarioError`` for overrides that ``load_scenario`` refuses, and ValueError
    (one line) for overrides the scenario was not made with."""
    if scenario.source is None:
        raise ValueError("overrides record how a scenario was loaded from its file, and this "
                         "scenario has no file: leave overrides out")
    if not Path(scenario.source).is_file():
        raise ValueError(f"overrides cannot be checked: the scenario's file "
                         f"{scenario.source} is not found from here (the working directory "
                         f"changed, or the file is gone): load the scenario from an absolute "
                         f"path, or leave overrides out")
    made = load_scenario(scenario.source, overrides).to_dict()
    have = scenario.to_dict()
    for key in overrides:
        if _at(made, key) != _at(have, key):
            raise ValueError(f"overrides: {key} is {_at(have, key)!r} in this scenario, not "
                             f"{_at(made, key)!r} as these overrides make it; overrides are the "
                             f"provenance of a scenario made by "
                             f"robobs.load_scenario(path, overrides): apply them there")


def _at(d: dict, key: str) -> Any:
    """The value at dotted ``key`` (an entry ``name[i]`` of a list included) of ``to_dict``'s
    plain data; None where there is none."""
    for part in key.split("."):
        m = _INDEX.fullmatch(part)
        name, index = (m.group(1), _entry(m.group(2))) if m else (part, None)
        d = d.get(name) if isinstance(d, dict) else None
        if m is not None:
            d = d[index] if isinstance(d, list) and index is not None \
                and 0 <= index < len(d) else None
    return d


def _resolve_bodies(s: Scenario, parser: Parser) -> Scenario:
    """The fields given once per unknown body: ``controller.unknown_bodies`` defaults to
    [payload_body] (the closed form of (38) and the baselines have the payload alone);
    ``theta_hat0`` takes one number per body (a number when there is one), ``Gamma`` a number
    or one per body, ``adaptation.theta_bounds`` one [lo, hi] per body (a pair when there is
    one; a list of one is that one). Each [lo, hi] has lo < hi and holds its theta_hat0."""
    c = s.controller
    if not hasattr(c, "theta_hat0"):
        return s
    bodies = getattr(c, "unknown_bodies", None)
    if isinstance(c, Controller) and bodies is None:
        c = dataclasses.replace(c, unknown_bodies=(c.payload_body,))
    p = len(c.unknown_bodies) if isinstance(c, Controller) else 1
    if isinstance(c, Controller) and c.known is not None and c.model is None \
            and c.unknown_bodies != (c.payload_body,):      # (controller.model wins over known)
        parser.fail("controller.unknown_bodies", f"the closed form of eq. (38) (controller."
                                                 f"known) estimates the payload alone, got "
                                                 f"{list(c.unknown_bodies)}: give controller."
                                                 f"model (or known: null)")
    names = f" ({', '.join(c.unknown_bodies)})" if isinstance(c, Controller) else ""

    def count(field: str, value, what: str, one_allowed: bool):
        if not isinstance(value, tuple):
            if p == 1 or one_allowed:
                return value                 # one number (one pair): as it was, or all bodies
            parser.fail(field, f"must be a list of {p} {what}, one per unknown body{names}, got "
                               f"one")
        if len(value) != p:
            parser.fail(field, f"must be a list of {p} {what}, one per unknown body{names}, got "
                               f"{len(value)}")
        return value[0] if p == 1 else value

    adaptation = c.adaptation
    bounds = adaptation.theta_bounds
    if bounds is not None:
        pairs = bounds if isinstance(bounds[0], tuple) else (bounds,)
        bounds = count("controller.adaptation.theta_bounds", pairs, "[lo, hi] pairs", False)
        adaptation = dataclasses.replace(adaptation, theta_bounds=bounds)
    theta0 = count("controller.theta_hat0", c.theta_hat0, "numbers", False)
    gamma = count("controller.Gamma", c.Gamma, "numbers", True)
    c = dataclasses.replace(c, theta_hat0=theta0, Gamma=gamma, adaptation=adaptation)
    if bounds is not None:
        field = "controller.adaptation.theta_bounds"
        for k, (pair, start) in enumerate(zip(bounds if p > 1 else (bounds,),
                                              theta0 if p > 1 else (theta0,))):
            at = f"{field}[{k}]" if p > 1 else field
            if not pair[0] < pair[1]:
                parser.fail(at, f"must be [lo, hi] with lo < hi, got {list(pair)}")
            if not pair[0] <= start <= pair[1]:
                parser.fail(f"controller.theta_hat0{f'[{k}]' if p > 1 else ''}",
                            f"must lie within {at} {list(pair)}, got {start}")
    return dataclasses.replace(s, controller=c)


def _plant_arm(raw: dict, base_dir: Path, label: str) -> tuple:
    """(n, file name, home keyframe qpos or None, joint names, each joint's range or None)
    of the plant model named in ``raw``, a model the plant takes (else ``ScenarioError``:
    MuJoCo cannot load it, or ``plant.arm_misfit``); for a field that names no file (its own
    check reports it): (JOINTS, "", None, (), ())."""
    plant = raw.get("plant")
    model = plant.get("model") if isinstance(plant, dict) else None
    if not isinstance(model, str) or not model or not (base_dir / model).is_file():
        return JOINTS, "", None, (), ()
    body = plant.get("payload_body", "payload")
    path = (base_dir / model).resolve()
    m = arm_model(path, body if isinstance(body, str) else "payload", f"{label}: plant.model",
                  plant.get("torque_motors") is True)
    home = None
    for k in range(m.nkey):
        if m.key(k).name == "home" and m.nq == m.njnt:      # hinges and slides only
            home = tuple(float(x) for x in m.key_qpos[k])
    ranges = tuple(tuple(float(x) for x in m.jnt_range[j]) if m.jnt_limited[j] else None
                   for j in range(m.njnt))
    return int(m.njnt), path.name, home, tuple(m.joint(j).name for j in range(m.njnt)), ranges


def _resolve_arm(s: Scenario, parser: Parser, arm: tuple, q0_given: bool) -> Scenario:
    """The defaults that depend on the plant model (``arm``: its home keyframe and joint
    names), and what its joint count n rules out: q0 the model's home keyframe unless given;
    the observer-backstepping controller's model (``controller.model`` wins over ``known``;
    without either, the plant's MJCF file as written), the same for the baselines; the
    two-link closed form (known) on n != 2; a user controller's ``Context``."""
    n, name = parser.joints, parser.model_name
    home, joint_names, ranges = arm
    if home is not None and not q0_given:
        s = dataclasses.replace(s, plant=dataclasses.replace(s.plant, q0=home))
    for j, (q, limits) in enumerate(zip(s.plant.q0, ranges)):   # the plant's limits act on q
        if limits is not None and not limits[0] <= q <= limits[1]:
            origin = "" if q0_given else " (the model's home keyframe)" if home is not None \
                else " (the default)"
            parser.fail("plant.q0", f"{q:g}{origin} for joint {joint_names[j] or j} is outside "
                                    f"its range [{limits[0]:g}, {limits[1]:g}] in {name}")
    c = s.controller
    if isinstance(c, Plugin):              # its model: its own model field, or the plant's file
        own = c.params.get("model") if isinstance(c.params, dict) else getattr(c.params, "model",
                                                                                None)
        model = own if isinstance(own, Path) else (parser.base_dir / own).resolve() \
            if isinstance(own, str) else s.plant.model
        context = Context(n, joint_names or tuple(f"joint{j + 1}" for j in range(n)),
                          s.control_period, model)
        return dataclasses.replace(s, controller=dataclasses.replace(c, context=context))
    if c.model is not None and c.known is not None:
        c = dataclasses.replace(c, known=None)
    elif c.model is None and c.known is None:
        c = dataclasses.replace(c, model=s.plant.model)
    s = dataclasses.replace(s, controller=c)
    if c.model is not None:
        _check_controller_model(c, n, name, parser)
        if isinstance(c, Controller) and c.unknown_bodies != (c.payload_body,):
            _check_unknown_bodies(c, s.plant, parser)
    if c.known is not None and n != JOINTS:
        parser.fail("controller.known", f"is the two-link arm of eq. (38), the model {name} "
                                        f"has {n} joints: give controller.model (or known: "
                                        f"null for the plant's own MJCF)")
    return s


def _check_controller_model(c: ControllerSpec, n: int, plant_name: str, parser: Parser) -> None:
    """controller.model: an MJCF MuJoCo loads, with the plant model's joint count and the body
    controller.payload_body (``nominal.NominalModel`` checks the rest when it is built)."""
    import mujoco

    from .plant import compiled_mjcf
    m = compiled_mjcf(c.model, f"{parser.label}: controller.model")
    if m.njnt != n:
        parser.fail("controller.model", f"{c.model.name} has {m.njnt} joints, the plant model "
                                        f"{plant_name} has {n}")
    if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, c.payload_body) < 0:
        parser.fail("controller.payload_body", f"the controller's model {c.model.name} has no "
                                               f"body named {excerpt(c.payload_body, quoted=True)}")


def _check_unknown_bodies(c: Controller, plant: Plant, parser: Parser) -> None:
    """controller.unknown_bodies: bodies of the controller's model whose masses the dynamics
    can tell apart (``nominal.NominalModel`` refuses a body fixed to the world, one listed
    twice and linearly dependent regressor columns), each one a body of the plant model (its
    true mass)."""
    import mujoco

    from .nominal import NominalModel
    from .plant import compiled_mjcf
    field = "controller.unknown_bodies"
    NominalModel(c.model, c.unknown_bodies, where=f"{parser.label}: {field}")
    m = compiled_mjcf(plant.model, f"{parser.label}: plant.model")
    for body in c.unknown_bodies:
        if mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, body) < 0:
            parser.fail(field, f"the plant model {plant.model.name} has no body named "
                               f"{excerpt(body, quoted=True)} (the unknown body's true mass)")


def _with_base(raw: dict, path: Path, label: str, seen: tuple) -> dict:
    """Merge the scenario named by ``base:`` (relative to this file) under this file's fields.

    A base's relative ``plant.model`` stays relative to the base file.
    """
    if "base" not in raw:
        return raw
    base = raw.pop("base")
    if not isinstance(base, str) or not base:
        raise ScenarioError(f"{label}: base: must be the path of a scenario file, "
                            f"got {describe(base)}")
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
    for section in ("plant", "controller"):           # plant.model, controller.model
        block = base_raw.get(section)
        model = block.get("model") if isinstance(block, dict) else None
        if isinstance(model, str):
            block["model"] = str((base_path.parent / model).resolve())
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


#: an override of one entry of a per-joint list, ``controller.K[3]``: (field, index text)
_INDEX = re.compile(r"(.+)\[([^\[\]]*)\]")
#: the hints of a list of numbers (``torque_limit`` may also be none)
_NUMBERS = (tuple[float, ...], Optional[tuple[float, ...]])


def _apply_override(raw: dict, key: str, value: Any, label: str,
                    arm: tuple[int, str] = (JOINTS, "")) -> None:
    """``raw[key] = value`` for a dotted ``key``; ``FIELD[i]`` sets entry i of the per-joint
    list FIELD and keeps the others as ``raw`` has them (one number: every entry), ``arm``
    being the plant model's (n, file name)."""
    indexed = _INDEX.fullmatch(key)
    key, index = indexed.groups() if indexed else (key, None)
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
    if index is not None:
        value = _with_entry(node.get(parts[-1]), key, index, value, label, arm)
    node[parts[-1]] = value


def _with_entry(old: Any, key: str, index: str, value: Any, label: str,
                arm: tuple[int, str]) -> Any:
    """The per-joint list ``old`` of the field ``key`` (one number: every entry, expanded to
    the model's n joints) with entry ``index`` set to ``value``; ``ScenarioError`` for an index
    that is not 0 to the list's length - 1, or a field that is not a per-joint list."""
    n, model = arm
    of = f" of the model {model}" if model else ""
    where = f"{label}: {excerpt(key)}[{excerpt(index)}] (from --set)"     # only overrides index
    try:
        hint, meta = field_info(key)
    except KeyError:
        raise ScenarioError(f"{where}: no such scenario field") from None
    if hint not in _NUMBERS or not meta["per_joint"]:
        raise ScenarioError(f"{where}: {excerpt(key)} is not a per-joint list, so it takes no "
                            f"index (a per-joint list takes one per joint, 0 to {n - 1} for "
                            f"the n = {n} joints{of})")
    length = meta["length"] // JOINTS * n
    k = _entry(index)
    if k is None or not 0 <= k < length:
        raise ScenarioError(f"{where}: the index must be an integer from 0 to {length - 1} "
                            f"(the list holds {length} entries for the n = {n} joints{of}), "
                            f"got {excerpt(index, quoted=True)}")
    if old is None:
        raise ScenarioError(f"{where}: {excerpt(key)} is not given, so there are no other "
                            f"entries to keep; give the whole list")
    if every_entry(meta, old):
        old = [old] * length
    if not isinstance(old, list) or k >= len(old):
        return old                        # not a list of n: the schema's check reports it
    return [*old[:k], value, *old[k + 1:]]


def _entry(index: str) -> int | None:
    """The entry an override key's ``[index]`` names (an integer, sign and spaces allowed),
    or None."""
    return int(index) if re.fullmatch(r"[+-]?\d+", index.strip()) else None


def _check_whole(s: Scenario, parser: Parser) -> None:
    """Checks that involve more than one field."""
    if not _NAME.fullmatch(s.name):
        parser.fail("name", f"must be a file-name-safe word (letters, digits, _ . -, not "
                            f"starting with . or -), got {excerpt(s.name, quoted=True)}")
    if len(s.name) > MAX_NAME:
        parser.fail("name", f"must be at most {MAX_NAME} characters (it names the recording "
                            f"file), got {len(s.name)}")
    n = s.duration / s.control_period
    if not math.isfinite(n) or n > MAX_STEPS:
        parser.fail("duration", f"must be at most {MAX_STEPS} control periods, got "
                                f"{s.duration} s / {s.control_period} s")
    if abs(n - round(n)) > 1e-9 * max(1.0, n):
        if "control_period" in parser.set_keys and "duration" not in parser.set_keys:
            parser.fail("control_period", f"must divide duration ({s.duration} s) into whole "
                                          f"control periods, got {s.control_period} s")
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
    for name, delay in (("sensor.delay_steps", s.sensor.delay_steps),
                        ("plant.actuation_delay_steps", s.plant.actuation_delay_steps)):
        if delay >= s.steps:
            parser.fail(name, f"must be less than the run's {s.steps} steps, "
                              f"got {excerpt(delay)}")
    if s.seed > MAX_SEED:
        parser.fail("seed", f"must be at most 2**63 - 1, got {excerpt(s.seed)}")
    s.sensor.check(parser)
    s.reference.check(parser)
    dt = s.control_period
    # sampled every dt, a square needs at least two samples a period and a sine more than two
    # (at exactly two it is sampled at its zeros: a constant command)
    if s.reference.type == "square" and s.reference.period < 2 * dt * (1 - 1e-9):
        parser.fail("reference.period", f"must be at least two control periods ({2 * dt:g} "
                                        f"s): sampled every {dt:g} s a shorter one aliases (to "
                                        f"a constant or slower command), got "
                                        f"{s.reference.period:g} s")
    if s.reference.type == "sine" and s.reference.period <= 2 * dt * (1 + 1e-9):
        parser.fail("reference.period", f"must be more than two control periods ({2 * dt:g} "
                                        f"s) for a sine: sampled every {dt:g} s one of at most "
                                        f"that aliases (to a constant or slower command), got "
                                        f"{s.reference.period:g} s")
    last = (s.steps - 1) * dt + 1e-9 * dt        # the loop applies an event at t >= time
    for k, e in enumerate(s.events):
        if e.time > last:
            parser.fail(f"events[{k}].time", f"must be at most the duration ({s.duration:g} s): "
                                             f"the run ends before it, got {e.time:g} s")


def field_info(dotted: str) -> tuple[Any, Any]:
    """(type hint, metadata) of a dotted scenario field, e.g. ``sensor.noise_std``; KeyError if
    there is no such field (for the controller: in any controller type). ``FIELD[i]``, one
    entry of the list of numbers FIELD, holds a number (``_with_entry`` checks i)."""
    indexed = _INDEX.fullmatch(dotted)
    if indexed:
        hint, meta = field_info(indexed.group(1))
        if hint in _NUMBERS:
            return float, {**meta, "length": None, "per_joint": False}
        return hint, meta
    def walk(cls: Any, parts: list[str]) -> tuple[Any, Any]:
        if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
            raise KeyError(dotted)
        fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "source"}
        if parts[0] not in fields:
            raise KeyError(dotted)
        hint, meta = type_hints(cls)[parts[0]], fields[parts[0]].metadata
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
    return [value] * meta["length"] if every_entry(meta, value) else value

