"""Restitution heat map of the racket (like the paper's Fig. 4), drawn with matplotlib's Agg canvas.

Left: the racket face seen from above, coloured by a kernel-weighted mean of the bounces' restitution
(Gaussian kernel of ``bandwidth``; blank where no bounce is within about two bandwidths), every
bounce as a dot, the fitted sweet-spot circle (dashed) and the racket rim. Right: e per
bounce against the contact radius with the fitted two-zone step.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from jugglerl.sysid.restitution import RestitutionFit

IMAGE_SUFFIXES = tuple(f".{k}" for k in sorted(FigureCanvasAgg.get_supported_filetypes()))
"""File suffixes the heat map can be written with (the image formats of matplotlib's Agg canvas)."""


def plot_restitution_heatmap(fit: RestitutionFit, outer_radius: float, path: Path | str, bandwidth: float = 0.006,
                             title: str | None = None, dpi: int = 120) -> Path:
    """Write the heat-map PNG of ``fit`` (racket of ``outer_radius`` m) to ``path`` and return it."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    x = np.array([b.x for b in fit.bounces])
    y = np.array([b.y for b in fit.bounces])
    e = np.array([b.e for b in fit.bounces])
    r = np.hypot(x, y)
    extent = max(outer_radius, float(r.max()) if r.size else 0.0) + 0.01
    edges = np.linspace(-extent, extent, 121)
    mid = 0.5 * (edges[1:] + edges[:-1])
    gx, gy = np.meshgrid(mid, mid, indexing="ij")
    d2 = (gx[..., None] - x) ** 2 + (gy[..., None] - y) ** 2
    w = np.exp(-0.5 * d2 / bandwidth**2)
    weight = w.sum(-1)
    mean = np.where((weight > np.exp(-2.0)) & (np.hypot(gx, gy) <= extent - 0.01), (w * e).sum(-1) /
                    np.maximum(weight, 1e-12), np.nan)
    lo, hi = min(0.5, float(np.nanmin(e))), max(0.95, float(np.nanmax(e)))

    fig = Figure(figsize=(11.0, 4.8), dpi=dpi)
    FigureCanvasAgg(fig)
    ax, side = fig.subplots(1, 2, gridspec_kw={"width_ratios": [1.1, 1]})
    mesh = ax.pcolormesh(edges * 100, edges * 100, np.ma.masked_invalid(mean.T), cmap="viridis", vmin=lo, vmax=hi)
    ax.scatter(x * 100, y * 100, s=6, c="k", alpha=0.5, lw=0, label="bounce", zorder=3)
    ax.add_patch(Circle((0, 0), outer_radius * 100, fill=False, color="k", lw=1.5, label="racket rim", zorder=4))
    ax.add_patch(Circle((0, 0), fit.sweet_radius * 100, fill=False, color="r", lw=1.8, ls="--", zorder=4,
                        label=f"sweet spot r = {fit.sweet_radius * 100:.1f} cm"))
    ax.set_aspect("equal")
    ax.set_xlabel("racket x [cm]")
    ax.set_ylabel("racket y [cm]")
    ax.legend(loc="lower left", fontsize=7, framealpha=0.8)
    fig.colorbar(mesh, ax=ax, label="restitution e (kernel mean)")

    side.scatter(r * 100, e, s=10, alpha=0.6, color="#1f4e9c", lw=0, label="bounce")
    rmax = extent * 100
    side.plot([0, fit.sweet_radius * 100, fit.sweet_radius * 100, rmax],
              [fit.e_sweet, fit.e_sweet, fit.e_outer, fit.e_outer], color="#e8731a", lw=2,
              label=f"fit: e_sweet {fit.e_sweet:.3f}, e_outer {fit.e_outer:.3f}")
    side.axvline(outer_radius * 100, color="k", lw=1, alpha=0.5)
    side.set_xlim(0, rmax)
    side.set_xlabel("contact radius [cm]")
    side.set_ylabel("restitution e")
    side.grid(True, alpha=0.3)
    side.legend(loc="lower left", fontsize=8)
    fig.suptitle(title or f"Racket restitution from {len(e)} bounces "
                          f"({fit.n_sweet} in the sweet spot, {fit.n_outer} outside)")
    fig.tight_layout()
    fig.savefig(path)
    return path
