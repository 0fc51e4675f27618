"""Figures and numbers of docs/seed000-001.md for seed 000: the LAUV's minimum-time mission among
ships (lauv_seed000_traffic) and ODIN's go-to-goal past a crossing ship (odin_goal_ship_traffic),
run through uwsim's runner without records.

    PYTHONPATH=src MUJOCO_GL=egl python docs/seed000_figures.py     # writes docs/figures/*.png
"""

from __future__ import annotations

import json
import math
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from uwsim.app.mission_metrics import ship_hull_gap  # noqa: E402
from uwsim.app.runner import Run  # noqa: E402
from uwsim.app.scenario_plant import current_from_spec  # noqa: E402
from uwsim.app.scenario import load_scenario  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "docs" / "figures"


def run(name: str):
    """(summary, log, ships, scenario): log rows t, eta (6), mode, final time T, status; each
    ship's hull clearance per step in log["gap"][ship name]."""
    sc = load_scenario(name)
    sc = sc.with_outputs(mcap=False, rrd=False, plots=False)
    r = Run(sc, Path(tempfile.mkdtemp()) / "run", progress=False)
    inner = r.controller
    log = {"t": [], "eta": [], "mode": [], "T": [], "status": [], "gap": {s.name: [] for s in r.ships}}

    class Logged:
        def reset(self, context):
            inner.reset(context)

        def __call__(self, t, eta, nu):
            cmd, info = inner(t, eta, nu)
            log["t"].append(t)
            log["eta"].append(np.array(eta, float))
            log["mode"].append(info.extra.get("mode"))
            log["T"].append(info.extra.get("final_time", math.nan))
            log["status"].append(info.status)
            for s in r.ships:
                log["gap"][s.name].append(ship_hull_gap(s, t, np.asarray(eta[:3], float)))
            return cmd, info

    r.controller = Logged()
    summary = r.execute()
    log["eta"] = np.array(log["eta"])
    return summary, log, r.ships, sc


def plot_paths(name, log, ships, sc, title):
    """Top-down path (east right, north up) with the ships' lanes, the waypoints and the current."""
    fig, ax = plt.subplots(figsize=(5.5, 4.5))
    eta = log["eta"]
    for s in ships:
        lane = np.asarray(s.path_ne)
        ax.plot(lane[:, 1], lane[:, 0], "--", lw=1, color="grey")
        ax.text(lane[0, 1], lane[0, 0], f" {s.name} lane", fontsize=7, color="grey")
    ax.plot(eta[:, 1], eta[:, 0], lw=1.8, label="vehicle")
    mt = np.array([m == "min_time" for m in log["mode"]])
    ax.plot(eta[mt, 1], eta[mt, 0], ".", ms=2, color="C3", label="minimum-time phase" if mt.any() else None)
    for w in sc.waypoints:
        ax.add_patch(plt.Circle((w.position[1], w.position[0]), w.tolerance, fill=False, color="C2"))
    current = current_from_spec(sc.current)
    xs = np.linspace(*ax.get_xlim(), 4)
    ys = np.linspace(*ax.get_ylim(), 4)
    for tq, col in ((0.0, "C0"), (30.0, "C1"), (60.0, "C4")):  # the (uniform) tide at three times
        v = np.asarray(current.velocity(tq, np.zeros(3)), float)
        ax.quiver(*np.meshgrid(xs, ys), v[1], v[0], color=col, alpha=0.5, scale=2.0, width=0.004,
                  label=f"current at {tq:.0f} s")
    ax.set_aspect("equal")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_title(title, fontsize=9)
    ax.legend(fontsize=6, loc="lower right")
    fig.tight_layout()
    fig.savefig(OUT / f"{name}_paths.png", dpi=70)
    plt.close(fig)


def plot_clearance(name, log, required):
    """Each ship's hull clearance against time, with the least the MPC's constraint guarantees
    (its distance to the hull centre, radius + clearance, less the hull's half length)."""
    fig, ax = plt.subplots(figsize=(5.5, 2.6))
    for ship, gaps in log["gap"].items():
        ax.plot(log["t"], gaps, label=ship)
    ax.axhline(required, color="k", lw=0.8, ls=":", label=f"{required:.1f} m")
    ax.set_ylim(0, 40)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("clearance to hull (m)")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(OUT / f"{name}_clearance.png", dpi=70)
    plt.close(fig)


def numbers(summary, log):
    """The results page's numbers of one run."""
    m = summary["metrics"]
    eta = log["eta"]
    return {"fallbacks": m["controller"]["fallbacks"], "steps": len(log["t"]),
            "waypoint_times_s": m["waypoint_times_s"],
            "min_ship_clearance_m": m["mission"]["min_ship_clearance_m"],
            "max_abs_roll_pitch_deg": np.degrees(np.abs(eta[:, 3:5]).max(axis=0)).round(1).tolist(),
            "depth_range_m": [float(eta[:, 2].min()), float(eta[:, 2].max())],
            "final_position_error_m": m.get("final_position_error_m"),
            "solve_median_ms": m["controller"]["solve_time_median_ms"],
            "real_time_factor": m["real_time_factor"]}


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    out = {}
    for name, title, required in (
            ("lauv_seed000_traffic", "LAUV, minimum time through three waypoints, tide, two ships", 2.5),
            ("odin_goal_ship_traffic", "ODIN to a goal past a crossing ship", 1.0)):
        summary, log, ships, sc = run(name)
        plot_paths(name, log, ships, sc, title)
        plot_clearance(name, log, required)
        out[name] = numbers(summary, log)
    print(json.dumps(out, indent=1, default=float))


if __name__ == "__main__":
    main()
