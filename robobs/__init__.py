"""robobs: a MuJoCo physics-in-the-loop testbench for output-feedback adaptive robot control.

Reproduces and stress-tests the observer-backstepping adaptive controller of F. Calugi,
A. Robertsson, R. Johansson, "Output Feedback Adaptive Control of Robot Manipulators Using
Observer Backstepping", IEEE/RSJ IROS 2002, pp. 2091-2096, doi:10.1109/IRDS.2002.1041575.

>>> import robobs
>>> scenario = robobs.load_scenario("scenarios/paper.yaml", overrides={"sensor.delay_steps": 2})
>>> result = robobs.run(scenario, recording="runs/paper.rrd")
>>> result["observer/theta_hat"][-1]
"""

__version__ = "0.1.0"

from . import export  # noqa: E402,F401  (robobs.export.write_csv)
from . import lockstep, ode_plant  # noqa: E402,F401  (as the README names them)
from .readback import RecordingData, RecordingError, read_recording  # noqa: E402
from .runner import Event, Outcome, Result, run  # noqa: E402
from .scenario import Scenario, ScenarioError, load_scenario  # noqa: E402
from .lockstep import run_batch  # noqa: E402

__all__ = ["Event", "Outcome", "RecordingData", "RecordingError", "Result", "Scenario", "ScenarioError",
           "load_scenario", "read_recording", "run", "run_batch", "__version__"]
