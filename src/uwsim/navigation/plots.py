"""navigation.png: truth against estimate, the estimate's errors inside their 3-sigma bounds, the
current's error and the compass bias's estimate."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..dynamics import frames


def write_navigation_plot(out_dir: Path, rows: list, title: str = "navigation") -> Path:
    """Save :func:`navigation_figure` as ``out_dir/navigation.png``."""
    path = Path(out_dir) / "navigation.png"
    navigation_figure(rows, title).savefig(path, dpi=90)
    return path


def navigation_figure(rows: list, title: str = "navigation"):
    """The run's navigation plot from its :class:`uwsim.navigation.loop.TrackRow` list,
    ``title`` (e.g. the scenario's name) above it, on its own Agg canvas (not pyplot's:
    nothing to register or close)."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    t = np.array([r.t for r in rows])
    eta = np.array([r.eta_true for r in rows])
    eta_hat = np.array([r.eta_hat for r in rows])
    sigma = np.array([r.sigma_eta for r in rows])
    err = eta_hat - eta
    err[:, 3:] = frames.wrap_angle(err[:, 3:])
    unaided = np.array([not r.aided_velocity for r in rows])
    fixes = t[np.array([r.fixed for r in rows])]
    fig = Figure(figsize=(20, 8.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(2, 4)
    fig.suptitle(f"{title}: the filter's estimate against the truth (grey: no DVL bottom lock)", fontsize=13)
    panels = ((0, "north error (m)", 1.0), (1, "east error (m)", 1.0), (2, "depth error (m)", 1.0),
              (5, "heading error (deg)", np.degrees(1.0)))
    for ax, (i, label, scale) in zip((axes[0, 0], axes[0, 1], axes[0, 2], axes[1, 0]), panels):
        ax.fill_between(t, -3 * scale * sigma[:, i], 3 * scale * sigma[:, i], color="tab:blue", alpha=0.2,
                        label="3 sigma")
        ax.plot(t, scale * err[:, i], color="tab:blue", lw=1, label="estimate - truth")
        _shade(ax, t, unaided)
        ax.set_xlabel("t (s)")
        ax.set_ylabel(label)
    axes[0, 0].legend(loc="upper left", fontsize=8)
    current = np.array([r.current for r in rows])  # steps x [estimate, std, truth] x [north, east]
    ax = axes[0, 3]
    for j, (name, color) in enumerate((("north", "tab:blue"), ("east", "tab:green"))):
        e = current[:, 0, j] - current[:, 2, j]
        ax.fill_between(t, -3 * current[:, 1, j], 3 * current[:, 1, j], color=color, alpha=0.15)
        ax.plot(t, e, color=color, lw=1, label=f"{name}: estimate - truth (3 sigma shaded)")
    _shade(ax, t, unaided)
    ax.set_ylim(-0.3, 0.3)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("current error (m/s)")
    ax.legend(loc="upper right", fontsize=8)
    bias = np.degrees(np.array([r.compass_bias for r in rows]))
    ax = axes[1, 3]
    ax.fill_between(t, bias[:, 0] - 3 * bias[:, 1], bias[:, 0] + 3 * bias[:, 1], color="tab:blue", alpha=0.2,
                    label="estimate +- 3 sigma")
    ax.plot(t, bias[:, 0], color="tab:blue", lw=1)
    ax.plot(t, bias[:, 2], color="k", lw=1, label="truth")
    for tf in fixes:
        ax.axvline(tf, color="tab:orange", lw=0.8)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("compass heading bias (deg)")
    ax.legend(loc="upper right", fontsize=8)
    ax = axes[1, 1]
    ax.plot(t, np.linalg.norm(err[:, :3], axis=1), color="k", lw=1, label="|position error|")
    ax.plot(t, 3 * np.linalg.norm(sigma[:, :3], axis=1), color="tab:blue", lw=1, ls="--", label="3 sigma (rss)")
    for tf in fixes:
        ax.axvline(tf, color="tab:orange", lw=0.8)
    _shade(ax, t, unaided)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("position error (m)")
    handles = ax.get_legend_handles_labels()[0] + [Line2D([], [], color="tab:orange", lw=0.8),
                                                   Patch(color="0.85")]
    ax.legend(handles, ["|position error|", "3 sigma (rss)", "position fix", "no DVL lock"], loc="upper left",
              fontsize=8)
    ax = axes[1, 2]
    ax.plot(eta[:, 1], eta[:, 0], color="k", lw=1.2, label="truth")
    ax.plot(eta_hat[:, 1], eta_hat[:, 0], color="tab:blue", lw=1, ls="--", label="estimate")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=8)
    return fig


def _shade(ax, t: np.ndarray, mask: np.ndarray) -> None:
    """Grey spans where ``mask`` holds (no DVL bottom lock)."""
    edges = np.flatnonzero(np.diff(np.r_[0, mask.astype(int), 0]))
    for a, b in zip(edges[::2], edges[1::2]):
        ax.axvspan(t[a], t[min(b, len(t)) - 1], color="0.85", zorder=0)


def write_nees_plot(out_dir: Path, results: list[dict]) -> Path:
    """nees.png: each point's run-averaged NEES (``metrics.nees_consistency`` results) at each
    step against its two-sided chi-square interval."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4))
    for r in results:
        label = ", ".join(f"{k.split('.')[-1]}={v}" for k, v in r["values"].items())
        line, = ax.plot(r["t"], r["average"], lw=1, label=f"point {r['point']} ({label}): "
                        f"{100 * r['fraction_inside_99']:.1f} % inside")
        for bound in r["interval_99"]:
            ax.axhline(bound, color=line.get_color(), ls="--", lw=0.8)
    ax.axhline(results[0]["dof"], color="k", lw=0.5)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(f"NEES averaged over {results[0]['runs']} runs")
    ax.set_title(f"{results[0]['dof']}-dof NEES against its 99 % chi-square interval (dashed)")
    ax.legend(fontsize=7)
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    path = out_dir / "nees.png"
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path
