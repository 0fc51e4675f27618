"""Figures and numbers of docs/seed000-001.md: the point-mass scenarios of seed 001 run through
uwsim's runner, and the closed loop against the whole mission's optimum by collocation.

    PYTHONPATH=src MUJOCO_GL=egl python docs/seed000-001_figures.py     # writes docs/figures/*.png
"""

from __future__ import annotations

import json
import math
import sys
import tempfile
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
from test_pointmass import collocation_optimum  # noqa: E402  (the independent collocation)

from uwsim.app.runner import Run  # noqa: E402
from uwsim.app.scenario import load_scenario, obstacle_gap  # noqa: E402

OUT = ROOT / "docs" / "figures"


def run(name: str):
    """(summary, t, positions (n, 2), inputs (n, 2)) of a shipped scenario, no records written."""
    sc = load_scenario(name)
    sc = sc.with_outputs(mcap=False, rrd=False, plots=False)
    r = Run(sc, Path(tempfile.mkdtemp()) / "run", progress=False)
    inner, rows = r.controller, []

    class Logged:
        def reset(self, context):
            inner.reset(context)

        def __call__(self, t, eta, nu):
            cmd, info = inner(t, eta, nu)
            u = cmd.actuators if cmd.actuators is not None else (math.nan, math.nan)
            rows.append((t, eta[0], eta[1], *u))
            return cmd, info

    r.controller = Logged()
    summary = r.execute()
    a = np.array(rows)
    return summary, a[:, 0], a[:, 1:3], a[:, 3:5]


def jet_background(ax, ylim):
    """The jet's envelope 1.1 exp(-(y/0.3)^2) as shading over east (the plots' horizontal axis)."""
    y = np.linspace(*ylim, 200)
    env = 1.1 * np.exp(-((y / 0.3) ** 2))
    ax.imshow(env[None, :], extent=(ylim[0], ylim[1], -1.5, 3.5), aspect="auto", cmap="Blues", alpha=0.35,
              origin="lower", vmin=0, vmax=1.5)


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    numbers = {}
    goal_f, t_f, p_f, u_f = run("pointmass_aguiar_goal")
    goal_n, t_n, p_n, u_n = run("pointmass_aguiar_goal_no_forecast")
    cross, t_c, p_c, u_c = run("pointmass_aguiar_crossflow")
    for key, s in (("goal", goal_f), ("goal_no_forecast", goal_n), ("crossflow", cross)):
        m = s["metrics"]
        mi = m["mission"]
        numbers[key] = {"status": s["status"], "time_to_goal_s": m["time_to_target_s"],
                        "fallbacks": m["controller"]["fallbacks"], "path_length_m": m["path_length_m"],
                        "int_u2_m2_s": mi["water_speed_sq_integral_m2_s"],
                        "J_closed_loop": mi["water_speed_sq_integral_m2_s"] + mi["goal_distance_sq_integral_m2_s"],
                        "min_obstacle_clearance_m": mi["min_obstacle_clearance_m"],
                        "final_error_m": m.get("final_position_error_m"),
                        "solve_median_ms": m["controller"]["solve_time_median_ms"],
                        "real_time_factor": m["real_time_factor"]}
    # the whole 8 s mission solved once (collocation, IPOPT): a lower bound on any closed loop's J
    J_opt, t_o, u_o, P_o = collocation_optimum(np.array([0.0, -1.0]), 0.0, np.array([2.0, 1.0]), 8.0, 400)
    numbers["goal_mission_optimum_J"] = J_opt

    fig, ax = plt.subplots(figsize=(6, 5))
    jet_background(ax, (-1.3, 1.3))
    ax.plot(p_f[:, 1], p_f[:, 0], label="MPC, flow forecast")
    ax.plot(p_n[:, 1], p_n[:, 0], "--", label="MPC, constant estimated current")
    ax.plot(P_o[:, 1], P_o[:, 0], ":", color="k", label="whole-mission optimum (collocation)")
    ax.plot([-1.0], [0.0], "ko")
    ax.plot([1.0], [2.0], "r*", ms=12)
    ax.set_xlabel("east y (m)")
    ax.set_ylabel("north x (m)")
    ax.set_title("pointmass_aguiar_goal: jet 1.1 exp(-(y/0.3)^2) cos(2 pi t) (shaded)")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_xlim(-1.3, 1.3)
    ax.set_ylim(-1.5, 3.5)
    fig.tight_layout()
    fig.savefig(OUT / "pointmass_goal_paths.png", dpi=80)
    plt.close(fig)

    sc = load_scenario("pointmass_aguiar_crossflow")
    pillar = sc.obstacles[0]
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 4.5))
    jet_background(ax, (-1.7, 1.7))
    ax.add_patch(plt.Circle((pillar.position[1], pillar.position[0]), pillar.size[0], color="0.4"))
    ax.add_patch(plt.Circle((pillar.position[1], pillar.position[0]), pillar.size[0] + 0.1, fill=False, ls="--",
                            color="0.4"))
    ax.plot(p_c[:, 1], p_c[:, 0])
    ax.plot([-1.5], [0.0], "ko")
    ax.plot([1.5], [0.0], "r*", ms=12)
    ax.set_aspect("equal")
    ax.set_xlim(-1.7, 1.7)
    ax.set_ylim(-1.5, 1.5)
    ax.set_xlabel("east y (m)")
    ax.set_ylabel("north x (m)")
    ax.set_title("pointmass_aguiar_crossflow (dashed: 0.1 m kept)")
    gaps = [obstacle_gap(pillar, np.array([p[0], p[1], 1.0])) for p in p_c]
    ax2.plot(t_c, gaps)
    ax2.axhline(0.1, ls="--", color="r", label="vehicle radius + clearance")
    ax2.set_xlabel("t (s)")
    ax2.set_ylabel("centre to pillar surface (m)")
    ax2.set_ylim(0, 1.0)
    ax2.legend()
    fig.tight_layout()
    fig.savefig(OUT / "pointmass_crossflow.png", dpi=80)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 3))
    ax.plot(t_f, np.linalg.norm(p_f - [2.0, 1.0], axis=1), label="flow forecast")
    ax.plot(t_n, np.linalg.norm(p_n - [2.0, 1.0], axis=1), "--", label="constant estimate")
    ax.set_xlabel("t (s)")
    ax.set_ylabel("distance to goal (m)")
    ax.legend()
    fig.tight_layout()
    fig.savefig(OUT / "pointmass_goal_distance.png", dpi=80)
    plt.close(fig)
    odin = {name: run(name) for name in ("odin_tidal_goal", "odin_tidal_goal_no_forecast")}
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for (name, (summary, t, p, _)), style in zip(odin.items(), ("-", "--")):
        label = "forecast along the horizon" if name == "odin_tidal_goal" else "constant estimated current"
        ax.plot(p[:, 1], p[:, 0], style, label=label)
        ax2.semilogy(t, np.maximum(np.linalg.norm(p - [15.0, 0.0], axis=1), 1e-5), style, label=label)
        hold = t >= 20.0
        m = summary["metrics"]
        numbers[name] = {"time_to_goal_s": m["time_to_target_s"], "fallbacks": m["controller"]["fallbacks"],
                         "energy_proxy_J": m["energy_proxy_J"], "path_length_m": m["path_length_m"],
                         "final_error_m": m["final_position_error_m"],
                         "hold_rms_m": float(np.sqrt(np.mean(np.sum((p[hold] - [15.0, 0.0]) ** 2, axis=1)))),
                         "max_east_en_route_m": float(np.abs(p[~hold, 1]).max())}
    ax.plot([0.0], [0.0], "ko")
    ax.plot([0.0], [15.0], "r*", ms=12)
    ax.set_xlabel("east y (m)")
    ax.set_ylabel("north x (m)")
    ax.set_title("ODIN in a 0.5 m/s tidal current (east-west, 30 s)")
    ax.legend(fontsize=8)
    ax2.set_xlabel("t (s)")
    ax2.set_ylabel("horizontal distance to goal (m)")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(OUT / "odin_tidal_forecast.png", dpi=80)
    plt.close(fig)
    print(json.dumps(numbers, indent=1, default=float))


if __name__ == "__main__":
    main()
