"""``robobs show RUN.rrd``: the scenario a recording was made from, as YAML to save and re-run.

The recording holds the resolved scenario (``Scenario.to_yaml``: every default filled in, the
``--set`` overrides applied, model paths absolute); printed without its null fields (those at
their default None, which the loader takes as absent), ``robobs run`` of the saved text gives
the same numbers, as long as the MJCF files are those the run used: the recording keeps their
sha256 (run property ``mjcf_sha256``, ``provenance``) and ``warnings`` names each file that is
missing or has changed since.
"""

from __future__ import annotations

import json

import yaml

from .provenance import changes
from .readback import RecordingData


def scenario_text(data: RecordingData) -> str:
    """The resolved scenario as YAML, after a comment saying where it comes from."""
    overrides = json.loads(data.run_info.get("overrides") or "{}")
    head = [f"# the resolved scenario of {data.path} (robobs show): save it and "
            f"`robobs run` it to repeat the run"]
    if overrides:
        head.append("# it includes the run's overrides: " + " ".join(
            f"--set {k}={json.dumps(v)}" for k, v in overrides.items()))
    body = yaml.dump(_without_nulls(data.scenario), sort_keys=False)
    return "\n".join(head) + "\n" + body


def _without_nulls(x):
    """``x`` without the mapping entries that are null: a field left at its default None (the
    scenario loader takes a field's absence, not a null, for that)."""
    if isinstance(x, dict):
        return {k: _without_nulls(v) for k, v in x.items() if v is not None}
    return [_without_nulls(v) for v in x] if isinstance(x, list) else x


def warnings(data: RecordingData) -> list[str]:
    """One line per MJCF file the run used that is missing or changed since (one line if the
    recording holds no hashes: written before robobs kept them), and one if its controller was
    an object of a script's own (``robobs.run(controller=...)`` from ``__main__``), which
    ``robobs run`` cannot import."""
    kind = str((data.scenario.get("controller") or {}).get("type", ""))
    script = []
    if kind.startswith("__main__:"):
        script = [f"{data.path}: controller.type {kind} is a class of the script that made the "
                  f"run (robobs.run(controller=...)): robobs run cannot import it; move the "
                  f"class to an importable module and name it there"]
    elif data.run_info.get("controller_object"):
        script = [f"{data.path}: the controller was an object handed to "
                  f"robobs.run(controller=...): robobs run builds a new {kind} from the "
                  f"settings in this YAML, which need not be how that object was made"]
    recorded = data.run_info.get("mjcf_sha256")
    if recorded is None:
        return [f"{data.path}: holds no MJCF hashes (an older recording): cannot tell whether "
                f"the model files changed since"] + script
    return changes(json.loads(recorded)) + script
