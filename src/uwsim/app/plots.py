"""PNG plots of a run: states, commands and errors (matplotlib, headless)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_plots(out_dir: Path, rows: list, targets: list) -> list[Path]:
    """Write states.png, commands.png and errors.png from (t, eta, nu, wrench) rows."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not rows:
        return []
    t = np.array([r[0] for r in rows])
    eta = np.array([r[1] for r in rows])
    nu = np.array([r[2] for r in rows])
    wrench = np.array([r[3] for r in rows])
    written = []

    fig, axes = plt.subplots(3, 2, figsize=(11, 8), sharex=True)
    labels_p = ["north x (m)", "east y (m)", "depth z (m)"]
    for i in range(3):
        axes[i, 0].plot(t, eta[:, i])
        axes[i, 0].set_ylabel(labels_p[i])
        angle = np.unwrap(eta[:, 3 + i]) if i == 2 else eta[:, 3 + i]
        axes[i, 1].plot(t, np.degrees(angle))
        axes[i, 1].set_ylabel(["roll (deg)", "pitch (deg)", "yaw (deg)"][i])
    axes[2, 0].invert_yaxis()
    for ax in axes[-1]:
        ax.set_xlabel("sim time (s)")
    fig.suptitle("pose (NED)")
    fig.tight_layout()
    written.append(_save(fig, out_dir / "states.png"))

    fig, axes = plt.subplots(2, 1, figsize=(11, 6), sharex=True)
    for i, name in enumerate("uvw"):
        axes[0].plot(t, nu[:, i], label=name)
    for i, name in enumerate("pqr"):
        axes[0].plot(t, nu[:, 3 + i], "--", label=f"{name} (rad/s)")
    axes[0].set_ylabel("body velocity (m/s, rad/s)")
    axes[0].legend(ncol=6, fontsize=8)
    for i, name in enumerate(["X", "Y", "Z", "K", "M", "N"]):
        axes[1].plot(t, wrench[:, i], label=name)
    axes[1].set_ylabel("applied wrench, body + actuators (N, N m)")
    axes[1].set_xlabel("sim time (s)")
    axes[1].legend(ncol=6, fontsize=8)
    fig.tight_layout()
    written.append(_save(fig, out_dir / "commands.png"))

    fig, ax = plt.subplots(figsize=(11, 4))
    if targets:
        goal = targets[-1].position_n
        ax.plot(t, np.linalg.norm(eta[:, :3] - goal, axis=1), label="distance to final waypoint (m)")
        ax.axhline(targets[-1].tolerance, color="gray", ls=":", label="acceptance radius")
    ax.plot(t, np.degrees(np.hypot(eta[:, 3], eta[:, 4])), label="tilt |roll, pitch| (deg)")
    ax.set_xlabel("sim time (s)")
    ax.legend()
    fig.tight_layout()
    written.append(_save(fig, out_dir / "errors.png"))
    return written


def _save(fig, path: Path) -> Path:
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
