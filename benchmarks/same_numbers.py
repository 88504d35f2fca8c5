"""Whether this checkout gives the same numbers as another: every shipped scenario (or those
named) run in both, every recorded signal compared bit for bit.

    python benchmarks/same_numbers.py OTHER_CHECKOUT [SCENARIO.yaml ...]

OTHER_CHECKOUT is a directory holding another version of robobs (``git worktree add /tmp/old
REV``). Each side runs in its own interpreter with its own ``robobs`` first on the path, so the
two versions never share a module. Prints one line per scenario (identical, or the signals that
differ and by how much) and exits 1 if any differ. A refactoring that must not change results
(issue 12: "every existing scenario runs unchanged with identical results") is checked with it.
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]

#: run in each checkout: every signal of every scenario into one .npz
_DUMP = """
import sys
import numpy as np
import robobs
from robobs.recording import SIGNALS
out = {}
for path in sys.argv[2:]:
    r = robobs.run(robobs.load_scenario(path), recording=None)
    out[f"{path}|outcome"] = np.array(f"{r.outcome} {r.diverged_at} {r.reason}")
    for key, _ in SIGNALS:
        out[f"{path}|{key}"] = np.asarray(r[key])
np.savez(sys.argv[1], **out)
"""


def dump(checkout: Path, scenarios: list[str], out: Path) -> dict:
    env = {**os.environ, "PYTHONPATH": str(checkout)}
    subprocess.run([sys.executable, "-c", _DUMP, str(out), *scenarios], cwd=checkout, env=env,
                   check=True)
    with np.load(out) as data:
        return {k: data[k] for k in data.files}


def main(argv: list[str]) -> int:
    if not argv:
        usage = next(line for line in __doc__.splitlines() if "python " in line)
        print(f"usage: {usage.strip()}", file=sys.stderr)
        return 2
    other = Path(argv[0]).resolve()
    scenarios = argv[1:] or sorted(str(p.relative_to(ROOT))
                                   for p in (ROOT / "scenarios").glob("*.yaml"))
    with tempfile.TemporaryDirectory() as tmp:
        ours = dump(ROOT, scenarios, Path(tmp) / "ours.npz")
        theirs = dump(other, scenarios, Path(tmp) / "theirs.npz")
    differing = 0
    for path in scenarios:
        keys = sorted(k for k in ours.keys() | theirs.keys() if k.startswith(f"{path}|"))
        bad = []
        for key in keys:
            a, b = ours.get(key), theirs.get(key)
            if a is None or b is None or a.shape != b.shape:
                bad.append(f"{key.split('|')[1]} (missing or reshaped)")
            elif not np.array_equal(a, b, equal_nan=a.dtype.kind == "f"):
                gap = np.nanmax(np.abs(a - b)) if a.dtype.kind == "f" else "differs"
                bad.append(f"{key.split('|')[1]} ({gap})")
        differing += bool(bad)
        print(f"{path}: " + ("identical, " + f"{len(keys)} signals" if not bad
                             else "DIFFERS in " + ", ".join(bad)))
    return 1 if differing else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
