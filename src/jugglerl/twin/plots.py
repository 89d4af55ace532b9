"""Plots of the twin experiments (matplotlib Agg, no display needed).

* ``plot_trials``: per setting, our trials' hits and the paper's, side by side, with the means.
* ``plot_behaviour``: for one (the longest) trial, like the paper's Fig. 6-8: x/y/z of drone and ball
  over the first ``window_s`` seconds, z over the whole trial, the contact heat map on the racket with
  the sweet spot and the racket edge drawn, and the apex histogram against the apex window.
* ``plot_stress``: the stress sweep, per axis mean successful hits per trial vs the point for each
  controller, the 75 % of nominal line, and crash markers; the envelope's ratios to nominal.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from jugglerl.twin.lockstep import TrialResult

DRONE, BALL, PAPER_C = "#1f4e9c", "#e8731a", "#7a7a7a"


def _fig(w: float, h: float) -> Figure:
    fig = Figure(figsize=(w, h), dpi=110)
    FigureCanvasAgg(fig)
    return fig


def plot_trials(result: dict, path: Path) -> Path:
    """Our trials (dots, bar = mean) and the paper's, per setting."""
    settings = list(result["settings"])
    fig = _fig(1.8 + 1.9 * len(settings), 4.0)
    ax = fig.subplots()
    for k, s in enumerate(settings):
        ours = result["settings"][s]["trials"]
        ax.bar(k - 0.18, np.mean(ours), 0.34, color=DRONE, alpha=0.35)
        ax.scatter(np.full(len(ours), k - 0.18), ours, color=DRONE, s=14, zorder=3, label="twin" if k == 0 else None)
        pp = result["paper"].get(s, {})
        if "trials" in pp:
            ax.bar(k + 0.18, np.mean(pp["trials"]), 0.34, color=PAPER_C, alpha=0.35)
            ax.scatter(np.full(len(pp["trials"]), k + 0.18), pp["trials"], color=PAPER_C, s=14, zorder=3,
                       label="paper (real world)" if k == 0 else None)
        elif "mean" in pp:
            ax.bar(k + 0.18, pp["mean"], 0.34, color=PAPER_C, alpha=0.35, label="paper mean" if k == 0 else None)
            if "max" in pp:
                ax.scatter([k + 0.18], [pp["max"]], color=PAPER_C, marker="^", s=20, zorder=3)
    ax.set_xticks(range(len(settings)), settings)
    ax.set_ylabel("successful hits until failure")
    ax.set_title(f"jugglerl experiment {result['experiment']}")
    ax.legend(loc="upper right", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path


def behaviour_stats(trial: TrialResult, sweet_radius: float, apex_window: tuple[float, float]) -> dict:
    """Hits, length, mean ball displacement, fraction of hits in the sweet spot and of apexes in the window."""
    xy = np.asarray(trial.contact_xy, float).reshape(-1, 2)
    apex = np.asarray(trial.apex_z, float)
    return {"hits": trial.successful_hits, "seconds": trial.seconds, "end": trial.end,
            "mean_ball_xy_m": trial.mean_ball_xy_m,
            "sweet_spot_fraction": float((np.hypot(xy[:, 0], xy[:, 1]) <= sweet_radius).mean())
            if len(xy) else float("nan"),
            "apex_in_window_fraction": float(((apex >= apex_window[0]) & (apex <= apex_window[1])).mean())
            if apex.size else float("nan")}


def plot_behaviour(trial: TrialResult, folder: Path, sweet_radius: float, outer_radius: float,
                   apex_window: tuple[float, float], window_s: float = 20.0) -> list[Path]:
    """Write behaviour_xyz.png, behaviour_z.png, behaviour_contacts.png, behaviour_apex.png to ``folder``."""
    folder.mkdir(parents=True, exist_ok=True)
    tr = trial.trajectory or {"t": [], "drone": [], "ball": []}
    t = np.asarray(tr["t"], float)
    d = np.asarray(tr["drone"], float).reshape(-1, 3)
    b = np.asarray(tr["ball"], float).reshape(-1, 3)
    paths = []

    fig = _fig(9.0, 6.5)
    axes = fig.subplots(3, 1, sharex=True)
    m = t <= window_s
    for k, (ax, lab) in enumerate(zip(axes, "xyz", strict=True)):
        ax.plot(t[m], d[m, k], color=DRONE, lw=1.0, label="drone")
        ax.plot(t[m], b[m, k], color=BALL, lw=1.0, label="ball")
        ax.set_ylabel(f"{lab} (m)")
        if lab == "z":
            ax.axhspan(*apex_window, color="purple", alpha=0.12, label="apex window")
    axes[0].legend(loc="upper right", fontsize=8, ncol=3)
    axes[-1].set_xlabel("time (s)")
    axes[0].set_title(f"longest trial: {trial.successful_hits} hits, first {window_s:g} s")
    fig.tight_layout()
    paths.append(folder / "behaviour_xyz.png")
    fig.savefig(paths[-1])

    fig = _fig(10.0, 3.5)
    ax = fig.subplots()
    ax.plot(t, b[:, 2], color=BALL, lw=0.5, label="ball")
    ax.plot(t, d[:, 2], color=DRONE, lw=0.8, label="drone")
    ax.axhspan(*apex_window, color="purple", alpha=0.12, label="apex window")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("z (m)")
    ax.set_title(f"z over the whole trial ({trial.seconds:.0f} s, ended: {trial.end})")
    ax.legend(loc="lower left", fontsize=8, ncol=3)
    fig.tight_layout()
    paths.append(folder / "behaviour_z.png")
    fig.savefig(paths[-1])

    fig = _fig(5.0, 4.4)
    ax = fig.subplots()
    xy = np.asarray(trial.contact_xy, float).reshape(-1, 2)
    lim = outer_radius * 1.05
    if len(xy):
        h = ax.hist2d(xy[:, 0], xy[:, 1], bins=24, range=[[-lim, lim], [-lim, lim]], cmap="viridis", cmin=1)
        fig.colorbar(h[3], ax=ax, label="hits")
    ax.add_patch(Circle((0, 0), sweet_radius, fill=False, color="red", lw=1.5,
                        label=f"sweet spot r = {sweet_radius * 100:.1f} cm"))
    ax.add_patch(Circle((0, 0), outer_radius, fill=False, color="black", lw=1.0, ls="--", label="racket edge"))
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_aspect("equal")
    ax.set_xlabel("racket x (m)")
    ax.set_ylabel("racket y (m)")
    ax.legend(loc="upper right", fontsize=7)
    ax.set_title("contact points of counted hits")
    fig.tight_layout()
    paths.append(folder / "behaviour_contacts.png")
    fig.savefig(paths[-1])

    fig = _fig(6.0, 3.6)
    ax = fig.subplots()
    apex = np.asarray(trial.apex_z, float)
    if apex.size:
        ax.hist(apex, bins=30, color=BALL, alpha=0.8)
    for z in apex_window:
        ax.axvline(z, color="purple", ls="--")
    ax.set_xlabel("apex height after a hit (m)")
    ax.set_ylabel("count")
    ax.set_title(f"apex heights ({apex.size} apexes), window {apex_window[0]}-{apex_window[1]} m")
    fig.tight_layout()
    paths.append(folder / "behaviour_apex.png")
    fig.savefig(paths[-1])
    return paths


CONTROLLER_COLORS = {"policy": DRONE, "mbpp": BALL}
"""Line colour per controller of ``plot_stress``."""


ENVELOPE_LATENCY_MS = ("mocap_latency_ms", "compute_latency_ms", "command_latency_ms")
"""The envelope values summed into a twin's extra loop latency (the colour of its marker)."""


def _envelope_panel(ax, result: dict, target: float, fig) -> None:
    """The envelope's twins: ratio to nominal against each twin's racket tilt (the effect that decides most),
    coloured by its extra loop latency, numbered; red x where trials crashed."""
    env = result["envelope"]
    tilt = [float(e["values"].get("racket_tilt_deg", np.nan)) for e in env]
    lat = [float(sum(e["values"].get(k, 0.0) for k in ENVELOPE_LATENCY_MS)) for e in env]
    top = max([*lat, 1e-9])
    markers = {"policy": "o", "mbpp": "s"}
    sc = None
    for c in result["protocol"]["controllers"]:
        pts = [(t, l, e["results"][c], i) for i, (t, l, e) in enumerate(zip(tilt, lat, env, strict=True))
               if c in e["results"]]
        if not pts:
            continue
        xs = [t for t, *_ in pts]
        ys = [np.nan if r["ratio"] is None else r["ratio"] for _, _, r, _ in pts]
        sc = ax.scatter(xs, ys, c=[l for _, l, _, _ in pts], cmap="viridis", vmin=0.0, vmax=top,
                        marker=markers.get(c, "^"), s=28, edgecolors="k", linewidths=0.4, label=c)
        for x, y, (_, _, r, i) in zip(xs, ys, pts, strict=True):
            ax.annotate(f"#{i}", (x, y), textcoords="offset points", xytext=(4, -9), fontsize=6)
            if r["crashes"]:
                ax.scatter([x], [y], marker="x", color="red", s=50, zorder=4)
                ax.annotate(str(r["crashes"]), (x, y), textcoords="offset points", xytext=(4, 4), fontsize=7,
                            color="red")
    if sc is not None:
        bar = fig.colorbar(sc, ax=ax, pad=0.02)
        bar.set_label("extra loop latency (ms)", fontsize=7)
        bar.ax.tick_params(labelsize=7)
    ax.axhline(target, color="k", ls="--", lw=0.8)
    ax.set_xlabel("racket tilt std (deg)", fontsize=8)
    ax.set_ylabel("ratio to nominal", fontsize=8)
    ax.set_ylim(bottom=0)
    ax.set_title(f"envelope: {len(env)} twins, every effect at once", fontsize=9)
    ax.tick_params(labelsize=7)
    ax.legend(fontsize=7, loc="best")


def plot_stress(result: dict, path: Path) -> Path:
    """``stress.json``'s result: a panel per axis (and one for the envelope), mean successful hits per trial
    vs the point per controller, dashed at ``nominal_target`` x the nominal mean, red x where trials crashed
    (``drone_out``; the count beside it). The envelope's panel: each twin's ratio to nominal against its
    racket tilt, coloured by its extra loop latency."""
    axes = list(result["axes"].items())
    panels = len(axes) + (1 if result["envelope"] else 0)
    cols = min(4, max(1, panels))
    rows = max(1, -(-panels // cols))
    fig = _fig(max(5.2, 3.4 * cols), 2.8 * rows)  # room for the title over a single panel
    grid = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    target = result["protocol"]["nominal_target"]
    for ax, (name, a) in zip(grid, axes, strict=False):
        for c, recs in a["results"].items():
            color = CONTROLLER_COLORS.get(c, PAPER_C)
            x = [r["value"] for r in recs]
            ax.plot(x, [r["mean"] for r in recs], "o-", color=color, ms=4, label=c)
            nominal = result["nominal"][c]["mean"]
            ax.axhline(target * nominal, color=color, ls="--", lw=0.8, alpha=0.7)
            for r in recs:
                if r["crashes"]:
                    ax.scatter([r["value"]], [r["mean"]], marker="x", color="red", s=40, zorder=4)
                    ax.annotate(str(r["crashes"]), (r["value"], r["mean"]), textcoords="offset points",
                                xytext=(4, 4), fontsize=7, color="red")
        ax.set_xlabel(a["label"], fontsize=8)
        ax.set_ylabel("successful hits / trial", fontsize=8)
        ax.set_title(name, fontsize=9)
        ax.set_ylim(bottom=0)
        ax.tick_params(labelsize=7)
        ax.legend(fontsize=7, loc="best")
    if result["envelope"]:
        _envelope_panel(grid[len(axes)], result, target, fig)
    for ax in grid[panels:]:
        ax.set_visible(False)
    fig.suptitle(f"jugglerl experiment stress (dashed: {100 * target:.0f} % of nominal; x: crashes)", fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path
