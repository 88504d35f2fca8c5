"""A sweep file is read by the scenario's engine (``schema.Parser`` on ``sweep.SweepFile``):
each wrong field is one line naming the file, the field and what is allowed, as in a scenario."""

import os

import pytest

from conftest import PAPER
from robobs import sweep as sw
from robobs.scenario import ScenarioError

RANDOM = "mode: random\nsamples: 3\naxes:\n"


@pytest.mark.parametrize("body, message", [
    ("bogus: 1\naxes:\n  seed: [1]",
     "bogus: unknown field; allowed: base, set, mode, samples, seed, axes"),
    ("mode: rand\naxes:\n  seed: [1]", "mode: must be one of grid, random, got 'rand'"),
    ("seed: -1\naxes:\n  seed: [1]", "seed: must be an integer >= 0, got -1"),
    ("set: [1]\naxes:\n  seed: [1]", "set: must be a mapping of names to values, got a list"),
    ("set: {1: 2}\naxes:\n  seed: [1]",
     "set: must be a mapping of names to values, got the key int 1"),
    ("axes: null", "axes: must be a mapping of names to values, got nothing"),
    ("axes: {}", "axes: must be a mapping of dotted fields to values"),
    ("axes:\n  seed: 5", "axes.seed: must be a non-empty list of values or a mapping of low, "
                         "high, integer, choices, got int 5"),
    ("axes:\n  seed: []", "axes.seed: must be a non-empty list of values, got an empty list"),
    ("axes:\n  seed: {choices: [1, 2]}", "axes.seed: must be a non-empty list of values in "
                                         "grid mode"),
    ("mode: random\naxes:\n  seed: {choices: [1, 2]}",
     "samples: required in random mode: the number of runs, an integer >= 1"),
    ("mode: random\nsamples: 0\naxes:\n  seed: {choices: [1, 2]}",
     "samples: must be an integer >= 1, got 0"),
    ("samples: 4\naxes:\n  seed: [1, 2]", "samples: only in random mode (a grid runs every "
                                         "combination of its axes); give mode: random, or "
                                         "leave samples out"),
    ("axis:\n  seed: [1, 2]", "axis: unknown field; did you mean axes? (a sweep file's "
                             "fields: base, set, mode, samples, seed, axes)"),
    (RANDOM + "  plant.payload_mass: {low: 1, hihg: 2}",     # a typo is caught, not ignored
     "axes.plant.payload_mass.hihg: unknown field; allowed: low, high, integer, choices"),
    (RANDOM + "  plant.payload_mass: {low: a, high: 2}",
     "axes.plant.payload_mass.low: must be a number, got the string 'a'"),
    (RANDOM + "  sensor.delay_steps: {choices: []}",
     "axes.sensor.delay_steps.choices: must be a non-empty list of values, got an empty list"),
    (RANDOM + "  sensor.delay_steps: {choices: [1], low: 2}",
     "axes.sensor.delay_steps: give either {choices: [...]} or {low: x, high: y[, integer: "
     "true]}, not both"),
    *((RANDOM + f"  sensor.delay_steps: {axis}",
       "axes.sensor.delay_steps: must be {low: x, high: y[, integer: true]} (x <= y, integers "
       "with integer: true) or {choices: [...]} in random mode")
      for axis in ("{low: 3, high: 2}", "{low: 0.5, high: 2, integer: true}", "{low: 1}",
                   "[1, 2]")),
])
def test_a_wrong_sweep_field_is_one_line_naming_it(tmp_path, body, message):
    f = tmp_path / "bad.yaml"
    f.write_text(f"base: {PAPER}\n{body}\n")
    with pytest.raises(ScenarioError) as exc:
        sw.load_sweep(f)
    assert str(exc.value) == f"{f}: {message}"


def test_the_base_is_a_file_relative_to_the_sweep_file(tmp_path):
    f = tmp_path / "bad.yaml"
    f.write_text("axes:\n  seed: [1]\n")
    with pytest.raises(ScenarioError) as exc:
        sw.load_sweep(f)
    assert str(exc.value) == (f"{f}: base: required field is missing (the scenario every run "
                              f"starts from, relative to the sweep file)")
    f.write_text("base: nope.yaml\naxes:\n  seed: [1]\n")
    with pytest.raises(ScenarioError) as exc:
        sw.load_sweep(f)
    assert str(exc.value) == f"{f}: base: no such file: {tmp_path / 'nope.yaml'}"
    relative = os.path.relpath(PAPER, tmp_path)          # ../../.../scenarios/paper.yaml
    f.write_text(f"base: {relative}\nset: {{duration: 1.0}}\naxes:\n  seed: [1, 2]\n")
    spec = sw.load_sweep(f)
    assert spec.base == PAPER and spec.overrides == {"duration": 1.0}


def test_axes_hold_the_values_as_written_and_draw_as_before(tmp_path):
    """``Sweep.axes`` is plain data: a grid axis its list, a random one its mapping (integer
    bounds as integers); the draws are numpy's from the sweep's seed, the same whether the
    bounds of an integer axis are written 0 and 4 or 0.0 and 4.0."""
    import numpy as np

    f = tmp_path / "s.yaml"
    f.write_text(f"base: {PAPER}\naxes:\n  sensor.noise_std: [0.0, [0.001, 0.002]]\n")
    assert sw.load_sweep(f).axes == {"sensor.noise_std": [0.0, [0.001, 0.002]]}
    draws = []
    for low, high in (("0", "4"), ("0.0", "4.0")):
        f.write_text(f"base: {PAPER}\nmode: random\nsamples: 5\nseed: 7\naxes:\n"
                     f"  sensor.delay_steps: {{low: {low}, high: {high}, integer: true}}\n"
                     f"  plant.payload_mass: {{low: 1, high: 2}}\n"
                     f"  reference.type: {{choices: [step, sine]}}\n")
        spec = sw.load_sweep(f)
        assert spec.axes == {"sensor.delay_steps": {"low": 0, "high": 4, "integer": True},
                             "plant.payload_mass": {"low": 1.0, "high": 2.0},
                             "reference.type": {"choices": ["step", "sine"]}}
        draws.append(spec.runs())
    rng = np.random.default_rng(7)
    expected = []
    for _ in range(5):
        expected.append({"sensor.delay_steps": int(rng.integers(0, 5)),
                         "plant.payload_mass": float(rng.uniform(1, 2)),
                         "reference.type": ["step", "sine"][int(rng.integers(2))]})
    assert draws == [expected, expected]
    assert all(type(r["sensor.delay_steps"]) is int for r in expected)
