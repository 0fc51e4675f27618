"""Prescribed against executed motion in the layout of seed 002's Fig. 2 (six components)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

LABELS = (("b1 = x north (m)", "b2 = y east (m)", "b3 = z depth (m)"), ("phi roll (deg)", "theta pitch (deg)",
                                                                         "psi yaw (deg)"))


def _angles_deg(eta: np.ndarray) -> np.ndarray:
    return np.degrees(np.unwrap(eta[:, 3:], axis=0))


def write_fig2(path: Path, t_exec, eta_exec, t_plan, eta_plan, title: str, plan_end: float | None = None) -> Path:
    """Left column b1, b2, b3 and right column phi, theta, psi against time: executed solid, plan dashed
    on top (so neither hides the other), the plan's end dotted, and in each panel the largest
    |executed - prescribed| over the run (the plan interpolated at the executed times)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t_exec, t_plan = np.asarray(t_exec, float), np.asarray(t_plan, float)
    eta_exec, eta_plan = np.asarray(eta_exec), np.asarray(eta_plan)
    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    exec_cols = np.column_stack([eta_exec[:, :3], _angles_deg(eta_exec)])
    plan_cols = np.column_stack([eta_plan[:, :3], _angles_deg(eta_plan)])
    for c in range(2):
        for r in range(3):
            i = 3 * c + r
            ax = axes[r, c]
            ax.plot(t_exec, exec_cols[:, i], "-", color="C0", lw=2.2, alpha=0.8, label="executed (uwsim)")
            ax.plot(t_plan, plan_cols[:, i], "--", color="k", lw=1.1, label="prescribed (plan)")
            if plan_end is not None:
                ax.axvline(plan_end, color="0.5", lw=0.8, ls=":")
            dev = np.abs(exec_cols[:, i] - np.interp(t_exec, t_plan, plan_cols[:, i])).max()
            ax.text(0.99, 0.04, f"max |exec - plan| = {dev:.3f} {'m' if c == 0 else 'deg'}", transform=ax.transAxes,
                    ha="right", va="bottom", fontsize=8, bbox={"fc": "white", "ec": "0.8", "alpha": 0.8})
            ax.set_ylabel(LABELS[c][r])
            ax.grid(alpha=0.3)
    axes[0, 0].legend(fontsize=8, loc="upper left")
    for ax in axes[-1]:
        ax.set_xlabel("t (s)" + ("  (dotted: plan ends)" if plan_end is not None else ""))
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return Path(path)
