"""robobs: a MuJoCo physics-in-the-loop testbench for output-feedback adaptive robot control.

Reproduces and stress-tests the observer-backstepping adaptive controller of F. Calugi,
A. Robertsson, R. Johansson, "Output Feedback Adaptive Control of Robot Manipulators Using
Observer Backstepping", IEEE/RSJ IROS 2002, pp. 2091-2096, doi:10.1109/IRDS.2002.1041575.

>>> import robobs
>>> scenario = robobs.load_scenario("scenarios/paper.yaml", overrides={"sensor.delay_steps": 2})
>>> result = robobs.run(scenario, recording="runs/paper.rrd")
>>> result["observer/theta_hat"][-1]
"""

import importlib

__version__ = "0.1.0"

#: each public name and the module it is imported from on first use (PEP 562): ``import
#: robobs`` costs nothing until then, so the ``robobs`` command can take Ctrl-C before the
#: heavy imports (``robobs.__main__``)
_HOMES = {"Event": "recording", "Outcome": "runner", "Result": "runner", "run": "runner",
          "RecordingData": "readback", "RecordingError": "readback",
          "read_recording": "readback", "Scenario": "scenario", "ScenarioError": "scenario",
          "load_scenario": "scenario", "run_batch": "lockstep"}

__all__ = ["Event", "Outcome", "RecordingData", "RecordingError", "Result", "Scenario", "ScenarioError",
           "load_scenario", "read_recording", "run", "run_batch", "__version__"]


def __getattr__(name: str):
    """A public name, or a module of the package (``robobs.lockstep``, ``robobs.export``,
    ``robobs.ode_plant``, as the README names them), imported now."""
    if name in _HOMES:
        return getattr(importlib.import_module(f".{_HOMES[name]}", __name__), name)
    try:
        return importlib.import_module(f".{name}", __name__)
    except ModuleNotFoundError as exc:
        if exc.name != f"{__name__}.{name}":   # a module it imports is missing: say so
            raise
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted({*globals(), *_HOMES})
