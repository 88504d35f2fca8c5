"""Peak memory of a sweep against its number of runs: 1 000 and 10 000 short paper runs.

    python benchmarks/sweep_memory.py [--executor local|ray] [--runs 1000 10000] [--json]

Each sweep runs in a fresh process (`robobs sweep`, 2 workers, runs of 0.05 s: 6 control
steps, so the count of runs, not their length, is what grows); the figure is the peak resident
set size of the sweep's own process (the one that holds the rows and writes the CSV) and, apart,
of its largest worker, from ``getrusage``. A measurement, not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

_MEASURED = """
import resource, sys
from robobs import cli
code = cli.main(sys.argv[1:])
own = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
workers = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
print(f"RSS {own} {workers}", file=sys.stderr)
sys.exit(code)
"""


def measure(runs: int, executor: str) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        sweep = Path(tmp) / "many.yaml"
        sweep.write_text(f"base: {ROOT / 'scenarios' / 'paper.yaml'}\nset: {{duration: 0.05}}\n"
                         f"axes:\n  seed: {list(range(runs))}\n")
        p = subprocess.run([sys.executable, "-c", _MEASURED, "sweep", str(sweep), "-o",
                            str(Path(tmp) / "many.csv"), "--workers", "2", "--executor",
                            executor], capture_output=True, text=True)
        if p.returncode != 0:
            raise SystemExit(p.stderr)
        own, workers = map(int, p.stderr.strip().splitlines()[-1].split()[1:])
        rows = sum(1 for _ in open(Path(tmp) / "many.csv")) - 1
    return {"runs": runs, "rows": rows, "peak_rss_mb": own / 1024,
            "largest_worker_rss_mb": workers / 1024}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--executor", choices=("local", "ray"), default="local")
    ap.add_argument("--runs", type=int, nargs="+", default=[1000, 10000])
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    results = [measure(n, args.executor) for n in args.runs]
    ratio = results[-1]["peak_rss_mb"] / results[0]["peak_rss_mb"]
    out = {"machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
                      f"Python {platform.python_version()}",
           "executor": args.executor, "sweeps": results,
           f"peak_rss_ratio_{args.runs[-1]}_vs_{args.runs[0]}": ratio}
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        for r in results:
            print(f"{r['runs']:>6} runs: sweep process peak RSS {r['peak_rss_mb']:.0f} MB, "
                  f"largest worker {r['largest_worker_rss_mb']:.0f} MB ({r['rows']} rows)")
        print(f"ratio {ratio:.2f} ({out['machine']}, executor {args.executor})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
