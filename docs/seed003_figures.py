"""The figures and numbers of docs/seed003.md: the two sweeps' tables (from a sweep folder
that benchmarks/bench_sweep.py or `uwsim sweep` wrote) and the dive scenario's settling
times and overshoots (run here).

    python docs/seed003_figures.py HORIZON_SWEEP_DIR RBAR_SWEEP_DIR
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from uwsim.app.metrics import overshoot, settling_time
from uwsim.app.records_read import read_messages
from uwsim.app.runner import run_scenario
from uwsim.app.scenario import load_scenario

DOCS = Path(__file__).resolve().parent
NP, RBAR = "control.settings.prediction_horizon", "control.settings.r_bar"


def sweep_figure(rows, field, label, path):
    rows = sorted((r for r in rows if r["status"] == "completed"), key=lambda r: r[field])
    x = [r[field] for r in rows]
    fig, ax = plt.subplots(1, 2, figsize=(7, 2.6))
    ax[0].plot(x, [r["yaw_total_deviation_rad"] for r in rows], "o-")
    ax[0].set_ylabel("total yaw deviation (rad)")
    ax[1].plot(x, [r["fin_total_deviation_rad"] for r in rows], "o-", color="C1")
    ax[1].set_ylabel("total fin deviation (rad)")
    for a in ax:
        a.set_xlabel(label)
        a.grid(alpha=0.3)
        if field == RBAR:
            a.set_xscale("log")
    fig.tight_layout()
    fig.savefig(path, dpi=70)
    plt.close(fig)
    for r in rows:
        print(f"| {r[field]:g} | {r['yaw_total_deviation_rad']:.2f} | {r['fin_total_deviation_rad']:.2f} | "
              f"{r['fin_angle_integral_rad_s']:.2f} | {r['cross_track_rms_m']:.2f} | {r['energy_proxy_J']:.0f} |")


def states_from_mcap(path: Path):
    t, eta, nu = [], [], []
    for _, _, m in read_messages(path, topics=["/uwsim/state"]):
        t.append(m["t"]), eta.append(m["eta"]), nu.append(m["nu"])
    return np.array(t), np.array(eta), np.array(nu)


def dive():
    out = Path(tempfile.mkdtemp())
    scenario = load_scenario("lauv_seed003_dive")
    run_scenario(scenario, out, progress=False)
    t, eta, nu = states_from_mcap(out / "run.mcap")
    z, phi, theta, u = eta[:, 2], eta[:, 3], eta[:, 4], nu[:, 0]
    z0, phi0 = scenario.initial.position[2], math.radians(scenario.initial.euler_deg[0])
    rows = [("depth (m)", 11.0, z0, z, 0.02 * abs(11.0 - z0)),
            ("speed (m/s)", 1.5, 0.0, u, 0.02 * 1.5),
            ("roll (deg)", 0.0, math.degrees(phi0), np.degrees(phi), 0.5)]
    for name, target, y0, y, band in rows:
        ts = settling_time(t, y, target, band)
        print(f"| {name} | {y0:g} -> {target:g} | +-{band:.3g} | {ts} | {overshoot(y, y0, target):.3g} |")
    print(f"| pitch (deg) | peak {np.degrees(np.abs(theta)).max():.1f} | +-0.5 | "
          f"{settling_time(t, np.degrees(theta), 0.0, 0.5)} | - |")
    fig, ax = plt.subplots(4, 1, figsize=(6, 6), sharex=True)
    for a, y, lab in zip(ax, (z, np.degrees(phi), np.degrees(theta), u),
                         ("depth (m)", "roll (deg)", "pitch (deg)", "u (m/s)")):
        a.plot(t, y)
        a.set_ylabel(lab, fontsize=8)
        a.grid(alpha=0.3)
    ax[0].invert_yaxis()
    ax[-1].set_xlabel("t (s)")
    fig.tight_layout()
    fig.savefig(DOCS / "seed003_dive.png", dpi=70)
    plt.close(fig)


def main():
    horizon, rbar = (json.loads((Path(p) / "results.json").read_text()) for p in sys.argv[1:3])
    print("| Np | yaw dev (rad) | fin dev (rad) | fin integral (rad s) | XTE RMS (m) | energy proxy (J) |")
    sweep_figure(horizon, NP, "prediction horizon Np", DOCS / "seed003_horizon.png")
    print("| R_bar | yaw dev (rad) | fin dev (rad) | fin integral (rad s) | XTE RMS (m) | energy proxy (J) |")
    sweep_figure(rbar, RBAR, "R_bar", DOCS / "seed003_rbar.png")
    print("| signal | step | band | settling time (s) | overshoot |")
    dive()


if __name__ == "__main__":
    main()
