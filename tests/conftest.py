import signal
from pathlib import Path

import numpy as np
import pytest

import robobs

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "scenarios" / "paper.yaml"


@pytest.fixture(scope="session")
def paper_scenario():
    return robobs.load_scenario(PAPER)


@pytest.fixture(scope="session")
def paper_run(paper_scenario):
    """The full 20 s paper scenario on the MuJoCo plant, run once per session."""
    return robobs.run(paper_scenario)


@pytest.fixture(scope="session")
def paper_reference_run(paper_scenario):
    """The paper scenario on the independent scipy plant of eq. (38), run once per session."""
    from robobs.ode_plant import ODEPlant

    return robobs.run(paper_scenario, plant=ODEPlant(paper_scenario, m1=1.0, l1=1.0, l2=1.0))


@pytest.fixture(scope="session", autouse=True)
def ctrl_c_as_at_a_terminal():
    """The tests of Ctrl-C send SIGINT to this process or to children it starts. A process
    started in the background by a shell without job control (as CI may be) inherits SIGINT
    ignored, and robobs rightly keeps ignoring it then (like ``nohup``); the tests need it as
    at a terminal: Python's handler here, and so the default in every child it executes."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    yield


def assert_same_run(a, b):
    """Two results are the same run, bit for bit: outcome, events, time and every signal."""
    assert (a.outcome, a.diverged_at, a.reason) == (b.outcome, b.diverged_at, b.reason)
    assert a.events == b.events
    np.testing.assert_array_equal(a.time, b.time)
    assert a.keys() == b.keys()
    for path in a.keys():
        np.testing.assert_array_equal(a[path], b[path], err_msg=path)
