"""The settings engine: typed, unit-commented settings validated with one-line errors.

Each part of robobs declares its own settings as a frozen dataclass whose fields are made by
``setting`` (unit, check, list length), beside the code that uses them, as Drake's
``hardware_sim`` does: the plant's in ``plant``, the sensor's in ``sensor``, the reference's in
``reference``, the adaptation law's in ``observer``, each controller's in its module of
``robobs.controllers``. ``scenario`` composes them into a ``Scenario`` and ``sweep`` its sweep
file; both are read by the one ``Parser`` here, so every file robobs reads reports a wrong
field the same way: a ``ScenarioError`` (a ``ValueError``) whose message is one line, the file,
the dotted field and what is allowed. Nothing else in robobs reads YAML.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import re
import sys
import typing
from dataclasses import field
from pathlib import Path
from typing import Any, Literal

import yaml

#: The arm of eq. (38) has two joints: the schema's per-joint fields are declared with this many
#: entries (``d``: two per joint); a scenario's own lists take as many per joint as its plant
#: model has joints (``Parser.length``; ``scenario.broadcast``, which knows no model, counts
#: JOINTS).
JOINTS = 2

Vector = tuple[float, ...]

EXCERPT = 60                    # characters: no message quotes more of a value or a file


@functools.lru_cache(maxsize=None)
def type_hints(cls: type) -> dict[str, Any]:
    """``typing.get_type_hints(cls)``, evaluated once per class: the annotations are strings
    (``from __future__ import annotations``) that each call would compile again, most of the
    time a scenario took to load. Read only."""
    return typing.get_type_hints(cls)


class ScenarioError(ValueError):
    """A scenario is invalid. The message is one line: file, field, what is allowed."""


class CrossFieldError(ScenarioError):
    """Fields valid each on its own are invalid together (e.g. a delay longer than the run):
    the checks of ``_check_whole``."""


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


def setting(unit: str, *, check: str | None = None, length: int | None = None,
           per_joint: bool | None = None, per_body: bool = False,
           default: Any = dataclasses.MISSING, other_types=None) -> Any:
    """A schema field: its ``unit`` (and meaning), the ``check`` of its value(s), ``length``
    for a list of numbers. ``per_joint``: the list holds entries per joint (``length`` of them:
    ``JOINTS``, or ``2 * JOINTS`` for ``d``), and one number stands for that number in every
    entry (``K: 5`` is ``K: [5, 5]``). Unset, a list of ``JOINTS`` numbers is per joint; a pair
    that is not (``theta_bounds``) says ``per_joint=False``. ``per_body``: the value may also
    be given once per unknown body (``controller.unknown_bodies``), as a list of them: a number
    or a list of numbers (``theta_hat0``, ``Gamma``), a pair or a list of pairs
    (``theta_bounds``); ``_resolve_bodies`` checks the count. ``other_types``: for a union of
    settings told apart by their ``type``, ``other_types(parser, raw, name)`` reads a block of a
    type none of them has (a user's controller) or fails."""
    if per_joint is None:
        per_joint = length == JOINTS
    return field(default=default, metadata={"unit": unit, "check": check, "length": length,
                                            "per_joint": per_joint, "per_body": per_body,
                                            "other_types": other_types})


def plain_value(value: Any) -> Any:
    """Tuples and numpy values from Python callers, as the YAML types the schema checks."""
    if hasattr(value, "tolist"):          # numpy arrays and scalars
        value = value.tolist()
    if isinstance(value, tuple):
        value = list(value)
    if isinstance(value, list):
        return [plain_value(v) for v in value]
    if isinstance(value, dict):
        return {k: plain_value(v) for k, v in value.items()}
    return value


def read_yaml_mapping(path: Path, what: str) -> dict:
    """A YAML file that must hold a mapping; ``ScenarioError`` with one line otherwise."""
    label = str(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise ScenarioError(f"{label}: no such file") from None
    except IsADirectoryError:
        raise ScenarioError(f"{label}: is a directory, not a YAML file") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise ScenarioError(f"{label}: cannot read it ({exc.__class__.__name__})") from None
    try:
        raw = parse_yaml(text)
    except (yaml.YAMLError, ValueError, RecursionError) as exc:   # an int of > 4300 digits,
        raise ScenarioError(f"{label}: {yaml_problem(exc)}") from None   # nested too deep
    if not isinstance(raw, dict):
        raise ScenarioError(f"{label}: {what}, got {describe(raw)}")
    return raw


def yaml_problem(exc: Exception) -> str:
    """What is wrong with a YAML text, on one short line (never the text itself)."""
    mark = getattr(exc, "problem_mark", None)
    where = f" at line {mark.line + 1}, column {mark.column + 1}" if mark else ""
    if isinstance(exc, RecursionError):
        return "YAML error: nested too deeply to read"
    if not isinstance(exc, yaml.YAMLError):
        return f"YAML error: {excerpt(exc, 2 * EXCERPT)}"
    problem = excerpt(getattr(exc, "problem", None) or "invalid YAML", 2 * EXCERPT)
    kind = "YAML error" if isinstance(exc, yaml.constructor.ConstructorError) else \
        "YAML syntax error"
    return f"{kind}{where}: {problem}"


class Parser:
    """Builds the frozen dataclasses from plain YAML data, checking every field."""

    def __init__(self, label: str, base_dir: Path, set_keys: set[str],
                 arm: tuple[int, str] = (JOINTS, "")):
        self.label, self.base_dir, self.set_keys = label, base_dir, set_keys
        #: the plant model's joint count n (per-joint lists take n entries) and its file name
        self.joints, self.model_name = arm

    def fail(self, name: str, message: str) -> typing.NoReturn:
        base = name.split("[", 1)[0]
        from_set = any(base == k or base.startswith(k + ".") or k.startswith(base + ".")
                       for k in self.set_keys)
        origin = " (from --set)" if from_set else ""
        raise ScenarioError(f"{self.label}: {excerpt(name)}{origin}: {message}")

    def build(self, cls: type, raw: Any, prefix: str) -> Any:
        if not isinstance(raw, dict):
            self.fail(prefix.rstrip("."), f"must be a mapping of fields, got {describe(raw)}")
        fields = {f.name: f for f in dataclasses.fields(cls) if f.name != "source"}
        for key in raw:
            if key not in fields:
                self.fail(prefix + str(key), f"unknown field; allowed: {', '.join(fields)}")
        hints = type_hints(cls)
        values = {}
        for name, f in fields.items():
            dotted = prefix + name
            if name in raw:
                values[name] = self.value(hints[name], raw[name], dotted, f.metadata)
            elif (f.default is dataclasses.MISSING
                  and f.default_factory is dataclasses.MISSING):
                self.fail(dotted, f"required field is missing ({f.metadata.get('unit', f.type)})")
            elif self.joints != JOINTS and dataclasses.is_dataclass(f.default):
                values[name] = self.build(type(f.default), {}, dotted + ".")  # n-joint defaults
            elif self.joints != JOINTS and f.metadata.get("per_joint") and f.default:
                values[name] = (f.default[0],) * self.length(f.metadata)       # all equal
        return cls(**values)

    def length(self, meta: Any) -> int:
        """The entries of a list field: per joint, as many per joint of the plant model as
        the schema declares per joint of JOINTS (``d``: 2 n); else the declared length."""
        if meta.get("per_joint"):
            return meta["length"] // JOINTS * self.joints
        return meta.get("length")

    def value(self, hint: Any, raw: Any, name: str, meta: Any) -> Any:
        origin, args = typing.get_origin(hint), typing.get_args(hint)
        if meta.get("per_body") and isinstance(raw, list) and (
                hint is float or (raw and all(isinstance(x, list) for x in raw))):
            one = {**meta, "per_body": False}          # one value per unknown body
            return tuple(self.value(hint, x, f"{name}[{i}]", one) for i, x in enumerate(raw))
        if origin is typing.Union and all(dataclasses.is_dataclass(a) for a in args):
            kinds = {typing.get_args(type_hints(a)["type"])[0]: a for a in args}
            kind = raw.get("type") if isinstance(raw, dict) else None
            known = isinstance(kind, str) and kind in kinds       # (a list is no kind)
            if not known and meta.get("other_types") and isinstance(kind, str) \
                    and kind.strip():
                return meta["other_types"](self, raw, name)
            if not known:
                other = ", a user's 'package.module:ClassName' or an entry point" \
                    if meta.get("other_types") else ""
                self.fail(f"{name}.type", f"must be one of {', '.join(kinds)}{other}, got "
                                          f"{excerpt(kind, quoted=True)}")
            if f"{name}.type" in self.set_keys:
                self.check_retyped(kinds[kind], raw, name)
            return self.build(kinds[kind], raw, name + ".")
        if origin is typing.Union and int in args and any(
                typing.get_origin(a) is Literal for a in args):   # an integer or a word
            words = [w for a in args if typing.get_origin(a) is Literal
                     for w in typing.get_args(a)]
            if isinstance(raw, str) and raw not in words:
                self.fail(name, f"must be an integer >= 1 or {' or '.join(words)}, "
                                f"got {describe(raw)}")
            return raw if isinstance(raw, str) else self.value(int, raw, name, meta)
        if origin is typing.Union and type(None) not in args:   # a list or a mapping (an axis)
            for kind in args:
                if isinstance(raw, list) if _listlike(kind) else isinstance(raw, dict):
                    return self.value(kind, raw, name, meta)
            self.fail(name, f"must be {' or '.join(map(_kind, args))}, got {describe(raw)}")
        if origin is typing.Union:  # Optional[X]
            if raw is None:
                return None
            return self.value(args[0], raw, name, meta)
        if hint is Any:                 # plain data, as it is (a --set value in a sweep file)
            return raw
        if origin is dict:              # names -> values, each checked as args[1]
            if not isinstance(raw, dict):
                self.fail(name, f"must be {_kind(hint)}, got {describe(raw)}")
            for key in raw:
                if not isinstance(key, str) or not key.strip():
                    self.fail(name, f"must be {_kind(hint)}, got the key {describe(key)}")
            return {k: self.value(args[1], v, f"{name}.{k}", meta) for k, v in raw.items()}
        if hint is list:                # values of any kind, as they are (an axis's values)
            if not isinstance(raw, list) or not raw:
                got = "an empty list" if raw == [] else describe(raw)
                self.fail(name, f"must be {_kind(hint)}, got {got}")
            return list(raw)
        if dataclasses.is_dataclass(hint):
            return self.build(hint, raw, name + ".")
        if origin is Literal:
            if raw not in args:
                self.fail(name, f"must be one of {', '.join(map(str, args))}, got "
                                f"{excerpt(raw, quoted=True)}")
            return raw
        if hint is Path:
            if not isinstance(raw, str) or not raw:
                self.fail(name, f"must be a file path, got {describe(raw)}")
            resolved = (self.base_dir / raw).resolve()
            if resolved.is_dir():
                self.fail(name, f"must be a file, got the directory {resolved}")
            if not resolved.is_file():
                self.fail(name, f"no such file: {resolved}")
            return resolved
        if hint is bool:
            if not isinstance(raw, bool):
                self.fail(name, f"must be true or false, got {describe(raw)}")
            return raw
        if hint is str:
            if not isinstance(raw, str) or not raw.strip():
                self.fail(name, f"must be a non-empty string, got {describe(raw)}")
            return raw
        if hint is int:
            if isinstance(raw, bool) or not isinstance(raw, int):
                self.fail(name, f"must be an integer, got {describe(raw)}")
            return self.checked(raw, name, meta, "an integer")
        if hint is float:
            return self.checked(self.number(raw, name), name, meta, "a number")
        if origin is tuple and args[0] is str:
            if not isinstance(raw, list) or not raw:
                self.fail(name, f"must be a non-empty list of names, got {describe(raw)}")
            return tuple(self.value(str, x, f"{name}[{i}]", meta) for i, x in enumerate(raw))
        if origin is tuple and dataclasses.is_dataclass(args[0]):
            if not isinstance(raw, list):
                self.fail(name, f"must be a list of mappings, got {describe(raw)}")
            return tuple(self.build(args[0], x, f"{name}[{i}].") for i, x in enumerate(raw))
        if origin is tuple:
            length, per_joint = self.length(meta), meta.get("per_joint", False)
            if every_entry(meta, raw):          # one number for every joint
                return (self.checked(self.number(raw, name), name, meta, "a number"),) * length
            every = "" if not per_joint else " (or one number for every joint)" \
                if length == self.joints else f" (or one number for all {length})"
            if not isinstance(raw, list):
                count = "" if length is None else f"{length} "
                self.fail(name, f"must be a list of {count}numbers{every}, got {describe(raw)}")
            if length is not None and len(raw) != length:
                model = (f" for the {self.joints} joints of the model {self.model_name}"
                         if per_joint and self.model_name else "")
                self.fail(name, f"must be a list of {length} numbers{model}, got "
                                f"{len(raw)}{every}")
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
            self.fail(name, f"must be a number, got {describe(raw)}")
        try:
            value = float(raw)
        except OverflowError:
            self.fail(name, "must be a finite number, got an integer too large for a float")
        if not math.isfinite(value):
            self.fail(name, f"must be a finite number, got {raw}")
        return value

    def checked(self, x: Any, name: str, meta: Any, what: str) -> Any:
        check = meta.get("check")
        bad = ((check == "positive" and not x > 0) or (check == "nonnegative" and not x >= 0)
               or (check == "at least 1" and not x >= 1)
               or (check == "probability" and not 0 <= x <= 1))
        if bad:
            allowed = {"positive": "> 0", "nonnegative": ">= 0", "at least 1": ">= 1",
                       "probability": "in [0, 1]"}[check]
            self.fail(name, f"must be {what} {allowed}, got {excerpt(x)}")
        return x


def _listlike(hint: Any) -> bool:
    return hint is list or typing.get_origin(hint) in (list, tuple)


def _kind(hint: Any) -> str:
    """What a value of the schema type ``hint`` is, for a message: "a list of values"."""
    if dataclasses.is_dataclass(hint):
        names = [f.name for f in dataclasses.fields(hint) if f.name != "source"]
        return f"a mapping of {', '.join(names)}"
    if typing.get_origin(hint) is dict:
        return "a mapping of names to values"
    if hint is list:
        return "a non-empty list of values"
    return getattr(hint, "__name__", str(hint))


def every_entry(meta: Any, value: Any) -> bool:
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


def describe(x: Any) -> str:
    if x is None:
        return "nothing"
    if isinstance(x, bool):
        return f"a boolean ({x})"
    if isinstance(x, (dict, list)):
        return "a mapping" if isinstance(x, dict) else "a list"
    if isinstance(x, str):
        return f"the string {excerpt(x, quoted=True)}"
    return f"{type(x).__name__} {excerpt(x, quoted=True)}"


def plain(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    if isinstance(x, Path):
        return str(x)
    return x
