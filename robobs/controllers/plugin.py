"""User controllers (plug-ins): the contract, and the checks that make a broken one one line.

A scenario's ``controller.type`` names a user's class as ``"package.module:ClassName"``
(importable from the environment) or by a name in the entry-point group ``robobs.controllers``
(name -> class). The contract (docs/plugins.md):

- built as ``ClassName(params, dt)``: ``params`` the scenario's ``controller`` block without
  ``type``, as a plain dict, or, if the class declares ``settings`` (a dataclass, its fields
  made with ``robobs.schema.setting`` to carry units and checks), that block validated into it
  like a built-in block; ``dt`` the control period (s). A class whose ``__init__`` takes a
  ``context`` argument is also given the ``interface.Context``: the number of joints, their
  names, the control period and the MJCF file of its model, no ground truth;
- ``step(t, y, ref) -> tau``: ``t`` the time (s), ``y`` the n measured joint positions (rad),
  ``ref.q``, ``ref.qdot``, ``ref.qddot`` the reference (n each); returns n torques (Nm);
- optional ``signals() -> {name: value or values}``, recorded under ``controller/<name>``;
  called once before the first step (to learn the names and sizes) and after every step.

It receives nothing else. A class that cannot be imported or lacks ``step`` is a
``PluginError`` at load (a ``ScenarioError``: one line, exit 2); a constructor that raises, or
an object whose ``step`` cannot be called as ``step(t, y, ref)``, is one too, raised before
anything is written. At run time a step that raises, or returns the
wrong number of torques, or signals that change their names or sizes, stop the run as
diverged with that message (``ControllerFailure``), the recording kept.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
import importlib.metadata
import inspect
import math
import os
import re
import traceback
from dataclasses import dataclass, field
from typing import Any, Optional

from ..schema import EXCERPT, ScenarioError, excerpt
from .interface import Context, Kind

#: the entry-point group of user controllers (name -> class)
ENTRY_POINTS = "robobs.controllers"

_SIGNAL = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.-]*")


class PluginError(ScenarioError):
    """A user controller cannot be had or built: one line naming the field and the class."""


class ControllerFailure(ArithmeticError):
    """A user controller's step failed at run time: the run stops as diverged with this
    message."""


@dataclass(frozen=True)
class Plugin:
    """The ``controller`` block of a user's type: ``type`` as the scenario gives it, and
    ``params``, the rest of the block (a plain dict, or the class's ``settings`` dataclass).
    ``context`` is what the loop tells the plug-in (set when the scenario is resolved),
    ``where`` names the field and the class in messages (``label``: the scenario file, for
    the errors before a run), ``instance`` an object given from Python
    (``robobs.run(scenario, controller=obj)``) to run as it is."""

    type: str
    params: Any = field(default_factory=dict)
    context: Optional[Context] = field(default=None, compare=False, repr=False)
    where: str = field(default="controller.type", compare=False, repr=False)
    label: str = field(default="", compare=False, repr=False)
    instance: Any = field(default=None, compare=False, repr=False)

    def to_block(self) -> dict:
        """The block as a scenario file gives it."""
        params = dataclasses.asdict(self.params) if dataclasses.is_dataclass(self.params) \
            else copy.deepcopy(self.params)
        return {"type": self.type, **params}


def load_class(type_name: str, where: str = "controller.type") -> type:
    """The class that ``type_name`` names: ``module:Class`` or an entry point of
    ``ENTRY_POINTS``; ``PluginError`` (one line) if it cannot be had or has no ``step``."""
    from . import BUILT_IN

    if ":" in type_name:
        module, _, qualname = type_name.partition(":")
        try:
            obj = importlib.import_module(module)
        except Exception as exc:           # ModuleNotFoundError, or the module itself fails
            hint = ("; robobs imports it from Python's path: is its directory on PYTHONPATH, "
                    "or the package installed?" if isinstance(exc, ModuleNotFoundError)
                    and exc.name == module.split(".")[0] else "")
            raise PluginError(f"{where}: cannot import the module {excerpt(module, quoted=True)} "
                              f"of {excerpt(type_name, quoted=True)} ({raised(exc)}){hint}") \
                from None
        for part in qualname.split("."):
            if not part or not hasattr(obj, part):
                raise PluginError(f"{where}: the module {module} has no "
                                  f"{excerpt(qualname, quoted=True)}")
            obj = getattr(obj, part)
    else:
        points = importlib.metadata.entry_points(group=ENTRY_POINTS, name=type_name)
        if not points:
            raise PluginError(f"{where}: must be one of {', '.join(BUILT_IN)}, a user's "
                              f"'package.module:ClassName' or the name of an entry point of "
                              f"the group {ENTRY_POINTS}, got {excerpt(type_name, quoted=True)}")
        point = next(iter(points))
        try:
            obj = point.load()
        except Exception as exc:
            raise PluginError(f"{where}: the entry point {type_name} = {point.value} cannot be "
                              f"loaded ({raised(exc)})") from None
    if not isinstance(obj, type):
        raise PluginError(f"{where}: {excerpt(type_name, quoted=True)} must name a class, got "
                          f"{type(obj).__name__}")
    if not callable(getattr(obj, "step", None)):
        raise PluginError(f"{where}: the class {obj.__qualname__} of {type_name} has no "
                          f"step(t, y, ref) method")
    return obj


def settings_of(cls: type) -> type | None:
    """The settings dataclass a plug-in class declares (``settings``), or None."""
    settings = getattr(cls, "settings", None)
    return settings if isinstance(settings, type) and dataclasses.is_dataclass(settings) \
        else None


def parse_block(parser, raw: dict, name: str) -> Plugin:
    """The ``controller`` block ``raw`` of a user's type (``schema.Parser`` calls this for a
    type that is not built in): its class is imported now, so a bad one stops the load."""
    type_name = raw["type"]
    where = f"{name}.type {type_name}"
    try:
        cls = load_class(type_name, f"{name}.type")
    except PluginError as exc:
        parser.fail(f"{name}.type", str(exc).split(": ", 1)[1])
    rest = {k: v for k, v in raw.items() if k != "type"}
    settings = settings_of(cls)
    params = parser.build(settings, rest, name + ".") if settings else copy.deepcopy(rest)
    return Plugin(type_name, params, where=where, label=parser.label)


def kind(type_name: str) -> Kind:
    """A user controller's ``Kind``: never an oracle, no batch form, no compare defaults."""
    cls = load_class(type_name)
    return Kind(type_name, settings_of(cls) or Plugin, build)


def build(spec: Plugin, dt: float) -> "PluginController":
    """One run's user controller, from its block (``Plugin``) and the control period."""
    if spec.context is None:              # a Plugin made by hand, not by the scenario loader
        raise PluginError(f"controller.type {spec.type}: no Context (the joints it drives): give "
                          f"the block in a scenario (robobs.load_scenario), or run an object "
                          f"with robobs.run(scenario, controller=obj)")
    if spec.instance is not None:
        return PluginController(spec.instance, spec)
    cls = load_class(spec.type, f"{spec.label + ': ' if spec.label else ''}{spec.where}")
    try:
        takes_context = "context" in inspect.signature(cls).parameters
    except (TypeError, ValueError):
        takes_context = False
    try:
        obj = cls(spec.params, dt, context=spec.context) if takes_context else cls(spec.params, dt)
    except Exception as exc:
        raise PluginError(f"{spec.label + ': ' if spec.label else ''}{spec.where}: "
                          f"{cls.__qualname__}(params, dt) raised "
                          f"{raised(exc)}") from None
    return PluginController(obj, spec)


#: frames of no interest to a plug-in's author: this package's and the import machinery's
_OURS = os.path.dirname(os.path.dirname(os.path.abspath(__file__))) + os.sep
_IMPORTLIB = os.path.dirname(importlib.__file__) + os.sep


def raised(exc: BaseException) -> str:
    """What a plug-in's exception says in one line: its type, its message (up to 240
    characters) and where it was raised (the innermost frame outside robobs and Python's
    import machinery: usually the plug-in's own file and line)."""
    frames = [f for f in traceback.extract_tb(exc.__traceback__)
              if not f.filename.startswith(("<", _OURS, _IMPORTLIB))]   # robobs's, Python's
    at = f" (at {frames[-1].filename}:{frames[-1].lineno})" if frames else ""
    return f"{type(exc).__name__}: {excerpt(exc, 4 * EXCERPT)}{at}"


def _attribute(obj, name: str, where: str):
    """``obj.name``, None if the object has none; ``PluginError`` (one line) if reading it
    raises (a property's own AttributeError included: the attribute is there)."""
    try:
        return getattr(obj, name)
    except Exception as exc:
        try:
            inspect.getattr_static(obj, name)
        except AttributeError:
            return None
        raise PluginError(f"{where}.{name} cannot be read: {raised(exc)}") from None


def _check_step(obj, where: str) -> None:
    """``PluginError`` (one line) if the loop's call ``obj.step(t, y, ref)`` cannot bind to the
    object's step as it is (its own signature, methods bound; a step without one, a C function
    say, is left to its first call)."""
    step = _attribute(obj, "step", where)
    if step is None:
        raise PluginError(f"{where} has no step(t, y, ref) method")
    if not callable(step):
        raise PluginError(f"{where}.step is not callable: {excerpt(step)}")
    try:                               # a wrapper's own (a singledispatchmethod's *args)
        signature = inspect.signature(step, follow_wrapped=False)
    except (TypeError, ValueError):
        return
    try:
        signature.bind(0.0, (), None)
    except TypeError:
        raise PluginError(f"{where}.step{signature} cannot be called as step(t, y, ref)") \
            from None


def _numbers(value) -> tuple[float, ...]:
    """A signal's or a torque's values as floats; TypeError/ValueError if they are not numbers."""
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return (float(value),)
    if hasattr(value, "tolist"):                   # numpy
        value = value.tolist()
        if not isinstance(value, list):
            return (float(value),)
    return tuple(float(v) for v in value)


class PluginController:
    """A user's object under the loop's ``Controller`` interface: its torques checked, its
    ``signals()`` recorded under ``controller/<name>`` (the paper's ``observer/`` and
    ``control/z`` signals are NaN), never an oracle, ``inertia_definite`` always true."""

    oracle = False

    def __init__(self, obj, spec: Plugin):
        self.obj, self.where = obj, spec.where
        label = f"{spec.label}: " if spec.label else ""      # the scenario file, for load
        self.n = spec.context.n if spec.context is not None else None
        self._name = type(obj).__qualname__
        _check_step(obj, f"{label}{self.where}: {self._name}")
        self._signals = _attribute(obj, "signals", f"{label}{self.where}: {self._name}")
        self.layout: tuple[tuple[str, int], ...] = ()
        if self._signals is not None:
            try:
                first = self._extra()
            except Exception as exc:
                raise PluginError(f"{label}{self.where}: {self._name}.signals() before the "
                                  f"first step: {raised(exc)}") from None
            self.layout = tuple((path, len(v)) for path, v in first.items())
        nan = (math.nan,) * (self.n or 0)
        self._standard = {"observer/qdot_hat": nan, "observer/theta_hat": (math.nan,),
                          "control/z1": nan, "control/z2": nan}

    def _extra(self) -> dict[str, tuple[float, ...]]:
        raw = self._signals()
        if not isinstance(raw, dict):
            raise TypeError(f"must return a dict of name -> values, got {type(raw).__name__}")
        out = {}
        for name, value in raw.items():
            if not isinstance(name, str) or not _SIGNAL.fullmatch(name):
                raise ValueError(f"signal name {excerpt(name, quoted=True)}: must be a word of "
                                 f"letters, digits, _ . - (it is recorded as controller/NAME)")
            out[f"controller/{name}"] = _numbers(value)
        return out

    def step(self, t: float, y, ref) -> tuple[float, ...]:
        try:
            tau = self.obj.step(t, y, ref)
        except Exception as exc:
            raise ControllerFailure(f"{self.where}: {self._name}.step raised "
                                    f"{raised(exc)}") from None
        try:
            tau = _numbers(tau)
        except (TypeError, ValueError):
            raise ControllerFailure(f"{self.where}: {self._name}.step must return {self.n} "
                                    f"torques (numbers), got {excerpt(tau)}") from None
        if len(tau) != len(y):
            raise ControllerFailure(f"{self.where}: {self._name}.step returned {len(tau)} "
                                    f"torque{'' if len(tau) == 1 else 's'}, the arm has "
                                    f"{len(y)} joints")
        return tau

    def signals(self) -> dict[str, tuple[float, ...]]:
        if not self.layout:
            return self._standard
        try:
            extra = self._extra()
        except Exception as exc:
            raise ControllerFailure(f"{self.where}: {self._name}.signals() raised "
                                    f"{raised(exc)}") from None
        if tuple((p, len(v)) for p, v in extra.items()) != self.layout:
            raise ControllerFailure(f"{self.where}: {self._name}.signals() changed its names "
                                    f"or sizes: {_shape(self.layout)} before the first step, "
                                    f"now {_shape((p, len(v)) for p, v in extra.items())}")
        return {**self._standard, **extra}

    def inertia_definite(self) -> bool:
        return True


def _shape(layout) -> str:
    return "{" + ", ".join(f"{p.removeprefix('controller/')}: {w}" for p, w in layout) + "}"


def from_object(obj, n: int, joint_names: tuple[str, ...], dt: float, model=None) -> Plugin:
    """The block of an object given from Python (``robobs.run(scenario, controller=obj)``):
    its type is its class's ``module:qualname`` (its step is checked as it is built:
    ``PluginController``)."""
    cls = type(obj)
    type_name = f"{cls.__module__}:{cls.__qualname__}"
    return Plugin(type_name, {}, Context(n, joint_names, dt, model),
                  where=f"controller={type_name}", instance=obj)
