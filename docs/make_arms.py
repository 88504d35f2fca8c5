"""Figures and numbers of docs/arms.md: runs scenarios/planar_3link.yaml and scenarios/panda.yaml
(each recorded), draws docs/planar_3link.png and docs/panda.png from the recordings with
``robobs.plot``, and prints every number docs/arms.md quotes.

    python docs/make_arms.py        (needs matplotlib: pip install -e '.[plot]')
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path

import numpy as np

import robobs
from robobs.plot import plot_run

ROOT = Path(__file__).resolve().parent.parent
ARMS = ("planar_3link", "panda")


def numbers(data) -> dict:
    """What docs/arms.md quotes, from the recording: theta_hat at the end, when it enters and
    stays within 2 % of the true payload, the tracking error q - q_d per joint over t >= 2 s
    (RMS and max), the peak commanded torque per joint, whether any torque saturated."""
    t, s = data.time, data.signals
    theta, mass = s["observer/theta_hat"][:, 0], s["truth/payload_mass"][:, 0]
    outside = np.flatnonzero(np.abs(theta - mass) > 0.02 * mass)
    within = (0.0 if not len(outside) else
              None if outside[-1] + 1 == len(t) else float(t[outside[-1] + 1]))
    e = (s["truth/q"] - s["reference/q"])[t >= 2.0]
    tau = s["control/tau"]
    return {"theta_hat_end": float(theta[-1]), "payload": float(mass[-1]), "within_2pc_from": within,
            "rms": np.sqrt((e ** 2).mean(axis=0)), "max": np.abs(e).max(axis=0),
            "peak_tau": np.abs(tau).max(axis=0),
            "saturated": bool((tau != s["control/tau_applied"]).any()),
            "joints": tau.shape[1]}


def main() -> int:
    with tempfile.TemporaryDirectory() as tmp:
        for name in ARMS:
            scenario = robobs.load_scenario(ROOT / "scenarios" / f"{name}.yaml")
            rec = Path(tmp) / f"{name}.rrd"
            result = robobs.run(scenario, rec)
            data = robobs.read_recording(rec)
            out = ROOT / "docs" / f"{name}.png"
            plot_run(data, out, title=f"scenarios/{name}.yaml ({scenario.plant.model.name})")
            n = numbers(data)
            fmt = lambda x, f="{:.4f}": ", ".join(f.format(v) for v in x)   # noqa: E731
            print(f"{name}: {n['joints']} joints, {result.outcome.value}, "
                  f"{len(data.time)} steps -> {out.relative_to(ROOT)}")
            within = n["within_2pc_from"]
            print(f"  theta_hat at {data.time[-1]:g} s: {n['theta_hat_end']:.5f} kg "
                  f"(true {n['payload']:g} kg); within 2 % from "
                  f"{'never' if within is None else f'{within:g} s'}")
            print(f"  q - q_d over t >= 2 s, RMS (rad): {fmt(n['rms'])}")
            print(f"  q - q_d over t >= 2 s, max (rad): {fmt(n['max'])}")
            print(f"  peak |tau| (Nm): {fmt(n['peak_tau'], '{:.2f}')}; "
                  f"saturated: {'yes' if n['saturated'] else 'no'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
