"""Trajectory plot of one episode (like the paper's Fig. 6): x, y, z of drone and ball vs time.

The z panel shades the contact window (green) and the apex window (purple), marks successful hits
(a counted hit whose next apex fell in the apex window) with green triangles at the contact height,
counted hits whose apex missed the window with red crosses, contacts that did not count as hits
(outside the contact window or gated) with grey pluses, and every apex with a dot. Drawn with matplotlib's Agg
canvas (no display needed).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from jugglerl.viz.trajectory import Trajectory

DRONE, BALL = "#1f4e9c", "#e8731a"


def plot_trajectory(traj: Trajectory, path: Path | str, title: str | None = None, dpi: int = 120) -> Path:
    """Write the x/y/z-vs-time PNG of ``traj`` to ``path`` and return the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = Figure(figsize=(9.0, 6.5), dpi=dpi)
    FigureCanvasAgg(fig)
    axes = fig.subplots(3, 1, sharex=True, gridspec_kw={"height_ratios": [1, 1, 1.8]})
    t = traj.t
    for ax, i, name in zip(axes, range(3), "xyz", strict=True):
        ax.plot(t, traj.drone_pos[:, i], color=DRONE, lw=1.4, label="drone")
        ax.plot(t, traj.ball_pos[:, i], color=BALL, lw=1.4, label="ball")
        ax.set_ylabel(f"{name} [m]")
        ax.grid(True, alpha=0.3)
    z = axes[2]
    z.axhspan(*traj.contact_window, color="#4caf50", alpha=0.15, lw=0, label="contact window")
    z.axhspan(*traj.apex_window, color="#7e57c2", alpha=0.15, lw=0, label="apex window")
    ok = traj.hit_successful
    if ok.any():
        z.plot(t[ok], traj.contact_z[ok], ls="none", marker="^", ms=7, color="#2e7d32",
               label=f"successful hit ({int(ok.sum())})")
    missed = traj.hit & ~ok
    if missed.any():
        z.plot(t[missed], traj.contact_z[missed], ls="none", marker="x", ms=6, color="#c62828",
               label=f"hit, apex missed ({int(missed.sum())})")
    uncounted = traj.contact & ~traj.hit
    if uncounted.any():
        z.plot(t[uncounted], traj.contact_z[uncounted], ls="none", marker="+", ms=7, color="#616161",
               label=f"contact, not a hit ({int(uncounted.sum())})")
    apex = traj.apex & np.isfinite(traj.apex_z)
    if apex.any():
        z.plot(t[apex], traj.apex_z[apex], ls="none", marker="o", ms=3.5, color="#5e35b1", label="apex")
    z.set_xlabel("time [s]")
    z.legend(loc="upper right", fontsize=7, ncol=3, framealpha=0.85)
    axes[0].legend(loc="upper right", fontsize=8, ncol=2, framealpha=0.85)
    end = f", ended: {traj.cause}" if traj.cause else ""
    fig.suptitle(title or (f"{traj.preset}: {traj.successful_hits} successful hits / {traj.hits} hits "
                           f"in {traj.duration:.1f} s{end}"), fontsize=11)
    fig.tight_layout()
    fig.savefig(path)
    return path
