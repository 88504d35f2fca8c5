"""Controllers: the interface (``interface``), one module per built-in controller with its
settings beside it, and the registry every part of robobs reads (the scenario schema, the
loop, ``compare-controllers`` and the CLI).

A scenario's ``controller.type`` is one of ``BUILT_IN``, or a user's controller (a plug-in,
``plugin``): ``"package.module:ClassName"`` importable from the environment, or a name
registered in the entry-point group ``robobs.controllers`` (name -> class). Adding a built-in
controller is one new module with a ``KIND`` plus one line in ``BUILT_IN``.
"""

from __future__ import annotations

import importlib

from .interface import Context, Controller, Kind, ReferenceSample  # noqa: F401

#: the built-in controller types, each the module that holds its settings, classes and ``KIND``
BUILT_IN = {
    "observer_backstepping": "observer_backstepping",
    "pd_gravity": "pd_gravity",
    "erlic_lu_pd": "erlic_lu_pd",
    "computed_torque_true_velocity": "computed_torque",
}


def built_in() -> list[Kind]:
    """Every built-in controller type, in ``BUILT_IN``'s order."""
    return [importlib.import_module(f".{module}", __name__).KIND for module in BUILT_IN.values()]


def kind(type_name: str) -> Kind:
    """The ``Kind`` of the controller type ``type_name``: a built-in, or a plug-in
    (``plugin.kind``; ``plugin.PluginError`` if it cannot be had)."""
    if type_name in BUILT_IN:
        return importlib.import_module(f".{BUILT_IN[type_name]}", __name__).KIND
    from .plugin import kind as plugin_kind
    return plugin_kind(type_name)


def is_oracle(type_name: str) -> bool:
    """Whether the controller type is given ground truth (an oracle baseline)."""
    return type_name in BUILT_IN and kind(type_name).oracle


def make_controller(spec, dt: float) -> Controller:
    """One run's controller from its settings block ``spec`` and the control period (s)
    alone: never the plant, the true velocity or the true payload. An object given from
    Python (``robobs.run(scenario, controller=obj)``) runs as it is: its class is not looked
    up by its name (a class defined in a function has none to import)."""
    if getattr(spec, "instance", None) is not None:
        from .plugin import build
        return build(spec, dt)
    return kind(spec.type).build(spec, dt)
