"""The mismatch experiment of docs/seed002.md: seed 002's explanations of Fig. 2's deviations, simulated.

The STPP plan of ``scenarios/odin_stpp.toml`` (to eta_T = (6, 4, 1, 0, 0, 0)) executed open loop with
what the seed blames for its deviations: a thruster a few percent off ("any misappropriated horizontal
thrust results in a parasite yaw torque") and a drag coefficient off by 20 % ("an over estimation of the
drag coefficient ... looks very similar to what would happen to a less damped system"). The plant is
ODIN as modelled; only the plan's inputs or the plan's drag model change. Writes
``docs/seed002_mismatch.png`` and prints the table of the page.

    python docs/seed002_figures.py
"""

from __future__ import annotations

import dataclasses
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from uwsim.app.runner import Run
from uwsim.app.scenario import load_scenario
from uwsim.dynamics.frames import wrap_angle

DOCS = Path(__file__).resolve().parent
DURATION = 20.0  # s: the 10.15 s plan, then 10 s with the thrusters at 0 N
ONES = [1.0] * 8  # thruster_h1..h4, thruster_v1..v4
CASES = {  # label -> the plan controller's settings changed
    "as planned": {},
    "thruster_h1 at 97 %": {"command_scale": [0.97] + ONES[1:]},
    "thruster_v1 at 97 %": {"command_scale": ONES[:4] + [0.97] + ONES[5:]},
    "all eight within +-3 %": {"command_scale": [1.03, 0.97, 0.98, 1.02, 1.03, 0.97, 1.01, 0.99]},
    "drag planned 20 % high": {"planning_drag_scale": 1.2},
    "drag planned 20 % low": {"planning_drag_scale": 0.8},
}


def execute(changes: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """(t, executed eta, planned eta at t, plan duration) of odin_stpp with ``changes`` to its settings."""
    base = load_scenario("odin_stpp")
    control = dataclasses.replace(base.control, settings={**base.control.settings, **changes})
    outputs = dataclasses.replace(base.outputs, mcap=False, rrd=False, plots=False)
    scenario = dataclasses.replace(base, control=control, outputs=outputs, duration=DURATION)
    with tempfile.TemporaryDirectory() as out:
        run = Run(scenario, Path(out) / "run", progress=False)
        summary = run.execute()
    if summary["status"] != "completed":
        raise RuntimeError(f"{changes}: {summary['status']}: {summary['message']}")
    ctrl = run.controller
    t, eta = np.array(ctrl.log_t), np.array(ctrl.log_eta)
    ref = np.array([ctrl.plan.reference(min(tk, ctrl.plan.duration))[0] for tk in t])
    return t, eta, ref, ctrl.plan.duration


def deviation(eta: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """Executed minus planned: metres for x, y, z, degrees for roll, pitch, yaw."""
    return np.column_stack([eta[:, :3] - ref[:, :3], np.degrees(wrap_angle(eta[:, 3:] - ref[:, 3:]))])


def main() -> int:
    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8), sharex=True)
    print("| case | plan (s) | yaw at plan end / at 20 s (deg) | largest roll / pitch deviation (deg) "
          "| position error at plan end / at 20 s (m) |")
    print("|---|---|---|---|---|")
    for label, changes in CASES.items():
        t, eta, ref, T = execute(changes)
        dev = deviation(eta, ref)
        k_end = int(np.searchsorted(t, T))
        horiz = np.linalg.norm(dev[:, :3], axis=1)
        print(f"| {label} | {T:.2f} | {dev[k_end, 5]:+.1f} / {dev[-1, 5]:+.1f} | "
              f"{np.abs(dev[:, 3]).max():.1f} / {np.abs(dev[:, 4]).max():.1f} | {horiz[k_end]:.2f} / {horiz[-1]:.2f} |")
        axes[0].plot(t, dev[:, 5], label=label)
        axes[1].plot(t, np.abs(dev[:, 3:5]).max(axis=1), label=label)
        axes[2].plot(t, horiz, label=label)
    for ax, ylabel in zip(axes, ("yaw: executed - planned (deg)", "max(|roll|, |pitch|) deviation (deg)",
                                 "position deviation |p - p_plan| (m)")):
        ax.axvline(T, color="k", lw=0.8, ls=":")
        ax.set_xlabel("t (s)  (dotted: plan ends, thrusters at 0 N)")
        ax.set_ylabel(ylabel)
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.suptitle("STPP plan to (6, 4, 1, 0, 0, 0) executed open loop with a thruster mismatch or a drag estimate "
                 "off by 20 % (ODIN, CG 5 cm below CB)", fontsize=10)
    fig.tight_layout()
    fig.savefig(DOCS / "seed002_mismatch.png", dpi=90)
    print(f"wrote {DOCS / 'seed002_mismatch.png'}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
