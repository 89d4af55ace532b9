"""Videos of an episode: side (x-z) and top (x-y) views of drone, racket and ball, drawn with matplotlib.

Rendering is fast by construction: one Agg figure is built once, the static parts (axes, ground,
contact and apex windows) are drawn once and cached, and each frame only restores that background
and redraws a handful of artists (blitting). The MP4 is encoded by the ffmpeg binary that ships with
``imageio-ffmpeg``; if that fails, a GIF is written with Pillow instead.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from jugglerl.task.config import TaskConfig
from jugglerl.viz.trajectory import Trajectory

DRONE, RACKET, BALL, TRAIL = "#1f4e9c", "#2e2e2e", "#e8731a", "#f2b27a"
ROTOR_ANGLES = np.deg2rad([45.0, 135.0, 225.0, 315.0])
"""X layout: rotor j at this angle in the body x-y plane."""


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """(4,) quaternion (w, x, y, z) -> (3, 3) rotation matrix (v_world = R v_body)."""
    w, x, y, z = np.asarray(q, dtype=np.float64) / np.linalg.norm(q)
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


class SceneRenderer:
    """Draws one frame of the scene into an (H, W, 3) uint8 array; reuse it for every frame.

    Args:
        cfg: task configuration (racket geometry, windows, view height).
        size: (width, height) in pixels (even numbers, for H.264).
        trail_seconds: length of the ball's trail, s (used by :func:`render_frames`).
    """

    def __init__(self, cfg: TaskConfig, size: tuple[int, int] = (800, 450)) -> None:
        self.cfg = cfg
        self.size = size
        quad, racket = cfg.sim.quad, cfg.sim.racket
        c, s = np.cos(ROTOR_ANGLES), np.sin(ROTOR_ANGLES)
        self._rotors = quad.arm_length * np.stack((c, s, np.zeros(4)), axis=1)        # (4, 3) body
        th = np.linspace(0.0, 2.0 * np.pi, 33)
        ring = np.stack((np.cos(th), np.sin(th), np.zeros_like(th)), axis=1)
        self._racket = ring * racket.outer_radius + np.array([0.0, 0.0, racket.offset])  # (33, 3) body
        self._sweet = ring * racket.sweet_radius + np.array([0.0, 0.0, racket.offset])
        self._two_zones = racket.sweet_radius < racket.outer_radius
        z_top = max(cfg.apex_window[1], max(cfg.dr.ball_z) if cfg.dr.ball_z else cfg.release_height) + 0.35
        self._build(z_top)

    # ----------------------------------------------------------------------------------------------
    def _build(self, z_top: float) -> None:
        w, h = self.size
        dpi = 100
        fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi)
        self.canvas = FigureCanvasAgg(fig)
        self.fig = fig
        half = 1.0
        gs = fig.add_gridspec(1, 2, width_ratios=[2 * half / z_top, 1.0], left=0.07, right=0.98,
                              bottom=0.1, top=0.88, wspace=0.18)
        side, top = fig.add_subplot(gs[0]), fig.add_subplot(gs[1])
        side.set(xlim=(-half, half), ylim=(0.0, z_top), xlabel="x [m]", ylabel="z [m]", title="side (x-z)")
        top.set(xlim=(-half, half), ylim=(-half, half), xlabel="x [m]", ylabel="y [m]", title="top (x-y)")
        for ax in (side, top):
            ax.set_aspect("equal", adjustable="box")
            ax.grid(True, alpha=0.25)
            ax.title.set_fontsize(9)
            ax.tick_params(labelsize=7)
            ax.xaxis.label.set_fontsize(8)
            ax.yaxis.label.set_fontsize(8)
        cw, aw = self.cfg.contact_window, self.cfg.apex_window
        side.axhspan(*cw, color="#4caf50", alpha=0.12, lw=0)
        side.axhspan(*aw, color="#7e57c2", alpha=0.12, lw=0)
        side.text(-half + 0.03, cw[1] - 0.06, "contact window", fontsize=7, color="#2e7d32")
        side.text(-half + 0.03, aw[1] - 0.06, "apex window", fontsize=7, color="#5e35b1")
        side.axhline(0.0, color="#555555", lw=1.5)

        def line(ax, **kw):
            return ax.plot([], [], animated=True, **kw)[0]

        self._side = {
            "trail": line(side, color=TRAIL, lw=1.2),
            "arms": line(side, color=DRONE, lw=2.5, solid_capstyle="round"),
            "rotors": line(side, color=DRONE, ls="none", marker="o", ms=3.5),
            "racket": line(side, color=RACKET, lw=2.0),
            "ball": line(side, color=BALL, ls="none", marker="o", ms=6, mec="#8a3d00"),
        }
        self._top = {
            "trail": line(top, color=TRAIL, lw=1.2),
            "arms": line(top, color=DRONE, lw=2.5, solid_capstyle="round"),
            "rotors": line(top, color=DRONE, ls="none", marker="o", ms=3.5),
            "racket": line(top, color=RACKET, lw=1.5),
            "ball": line(top, color=BALL, ls="none", marker="o", ms=6, mec="#8a3d00"),
        }
        if self._two_zones:
            self._side["sweet"] = line(side, color="#888888", lw=1.0)
            self._top["sweet"] = line(top, color="#888888", lw=1.0)
        self._text = fig.text(0.07, 0.95, "", fontsize=10, family="monospace", animated=True, va="center")
        self.canvas.draw()
        self._background = self.canvas.copy_from_bbox(fig.bbox)

    # ----------------------------------------------------------------------------------------------
    def frame(self, drone_pos: np.ndarray, drone_quat: np.ndarray, ball_pos: np.ndarray,
              trail: np.ndarray | None, t: float, hits: int) -> np.ndarray:
        """Draw one frame. drone_pos (3,), drone_quat (4,) wxyz, ball_pos (3,), trail (K, 3) past ball
        positions (or None), t seconds, hits = successful hits so far. Returns (H, W, 3) uint8."""
        rot = quat_to_matrix(drone_quat)
        p = np.asarray(drone_pos, dtype=np.float64)
        rotors = self._rotors @ rot.T + p                                   # (4, 3) world
        arms = rotors[[0, 2, 2, 1, 3]].copy()
        arms[2] = np.nan                                                    # break between the arms
        racket = self._racket @ rot.T + p
        ball = np.asarray(ball_pos, dtype=np.float64)
        tr = np.asarray(trail, dtype=np.float64) if trail is not None and len(trail) else np.zeros((0, 3))
        for artists, (i, j) in ((self._side, (0, 2)), (self._top, (0, 1))):
            artists["trail"].set_data(tr[:, i], tr[:, j])
            artists["arms"].set_data(arms[:, i], arms[:, j])
            artists["rotors"].set_data(rotors[:, i], rotors[:, j])
            artists["racket"].set_data(racket[:, i], racket[:, j])
            artists["ball"].set_data([ball[i]], [ball[j]])
            if self._two_zones:
                sweet = self._sweet @ rot.T + p
                artists["sweet"].set_data(sweet[:, i], sweet[:, j])
        self._text.set_text(f"t = {t:5.2f} s    successful hits: {hits:3d}    [{self.cfg.name}]")
        self.canvas.restore_region(self._background)
        for artists in (self._side, self._top):
            for a in artists.values():
                a.axes.draw_artist(a)
        self.fig.draw_artist(self._text)
        buf = np.asarray(self.canvas.buffer_rgba())
        return np.ascontiguousarray(buf[..., :3])

    def close(self) -> None:
        self.fig.clear()


def render_frames(traj: Trajectory, cfg: TaskConfig, fps: int = 25, size: tuple[int, int] = (800, 450),
                  trail_seconds: float = 1.0) -> Iterator[np.ndarray]:
    """Yield (H, W, 3) uint8 frames of ``traj`` at ``fps`` (every ``1 / (fps dt)``-th sample)."""
    stride = max(1, round(1.0 / (fps * traj.dt)))
    trail_n = max(1, round(trail_seconds / traj.dt))
    hits = np.cumsum(traj.success)
    renderer = SceneRenderer(cfg, size)
    try:
        for k in range(0, len(traj.t), stride):
            yield renderer.frame(traj.drone_pos[k], traj.drone_quat[k], traj.ball_pos[k],
                                 traj.ball_pos[max(0, k - trail_n): k + 1], float(traj.t[k]), int(hits[k]))
    finally:
        renderer.close()


def _write_mp4(frames: Iterator[np.ndarray], path: Path, fps: int, size: tuple[int, int]) -> None:
    import imageio_ffmpeg

    writer = imageio_ffmpeg.write_frames(str(path), size, fps=fps, codec="libx264", quality=7,
                                         macro_block_size=2, pix_fmt_out="yuv420p",
                                         ffmpeg_log_level="error")
    writer.send(None)
    try:
        for f in frames:
            writer.send(f)
    finally:
        writer.close()


def _write_gif(frames: Iterator[np.ndarray], path: Path, fps: int, scale: int = 2) -> None:
    from PIL import Image

    images = [Image.fromarray(f[::scale, ::scale]).quantize(colors=64) for f in frames]
    if not images:
        raise ValueError("no frames to write")
    images[0].save(path, save_all=True, append_images=images[1:], duration=round(1000 / fps), loop=0)


def write_video(traj: Trajectory, path: Path | str, cfg: TaskConfig, fps: int = 25,
                size: tuple[int, int] = (800, 450), fmt: str = "auto") -> Path:
    """Write ``traj`` as a video and return the path written.

    fmt: ``"mp4"`` (ffmpeg, error if it fails), ``"gif"`` (Pillow), or ``"auto"`` (MP4, falling back to
    a GIF next to it with the same stem if ffmpeg fails).
    """
    if fmt not in ("auto", "mp4", "gif"):
        raise ValueError(f"fmt must be one of auto, mp4, gif (got {fmt!r})")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "gif":
        gif = path.with_suffix(".gif")
        _write_gif(render_frames(traj, cfg, fps, size), gif, fps)
        return gif
    mp4 = path.with_suffix(".mp4")
    try:
        _write_mp4(render_frames(traj, cfg, fps, size), mp4, fps, size)
        return mp4
    except Exception as exc:  # ffmpeg missing or failing: fall back to a GIF
        if fmt == "mp4":
            raise ValueError(f"could not write {mp4} with ffmpeg: {type(exc).__name__}: {exc}") from None
        mp4.unlink(missing_ok=True)
        gif = path.with_suffix(".gif")
        _write_gif(render_frames(traj, cfg, fps, size), gif, fps)
        return gif
