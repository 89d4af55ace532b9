"""A 3-D replay of recorded episodes as one self-contained HTML page (three.js, offline).

``write_viewer(trajectories, path)`` writes a page that opens in any browser without a network: the
three.js bundle (``viz/assets/three.bundle.min.js``, three.js r187, MIT, built by the recipe in
docs/viz.md, "Rebuilding the bundled three.js"), the viewer script (``viz/assets/viewer.js``) and the episodes as JSON
are all inlined. The page shows the drone (body, X arms, rotor discs, racket and its sweet-spot ring),
the ball with a 1 s fading trail, the contact and apex windows as translucent bands, the contact
points of the episode so far on the racket (green: successful hit, red: counted hit whose apex missed
the window, grey: contact that did not count), a timeline to scrub, play/pause, speed, an episode
picker when there are several, orbit/zoom/pan, and a text line with time, successful hits, hits and
the last apex with its error from the apex window's centre.

Contact points on the racket: the recorded distance from the racket centre (``contact_radius``) in
the direction of the ball's position in the racket frame at the end of the contact step (the ball
moves a few millimetres sideways in a 20 ms step, so the direction is close; older files without
``contact_radius`` use that position's distance).
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from dataclasses import asdict, dataclass
from importlib import resources
from pathlib import Path

import numpy as np

from jugglerl.params import SimParams
from jugglerl.viz.trajectory import Trajectory
from jugglerl.viz.video import quat_to_matrix

THREE_VERSION = "0.187.0"
"""three.js release bundled in viz/assets (docs/viz.md, "Rebuilding the bundled three.js")."""


@dataclass(frozen=True)
class ViewerGeometry:
    """Sizes of the drawn drone, racket and ball, m."""

    arm_length: float = 0.125
    """CoG to rotor axis."""
    rotor_radius: float = 0.055
    """Radius of the drawn rotor discs (visual only)."""
    racket_offset: float = 0.055
    """Racket centre above the CoG along body z."""
    racket_radius: float = 0.055
    """Outer radius of the racket disc."""
    sweet_radius: float = 0.055
    """Radius of the sweet spot (a ring is drawn when smaller than racket_radius)."""
    ball_radius: float = 0.02
    """Ball radius."""

    @classmethod
    def from_params(cls, sim: SimParams) -> ViewerGeometry:
        r = sim.racket
        return cls(arm_length=sim.quad.arm_length, rotor_radius=0.44 * sim.quad.arm_length, racket_offset=r.offset,
                   racket_radius=r.outer_radius, sweet_radius=r.sweet_radius, ball_radius=sim.ball.radius)


def _flat(a: np.ndarray, digits: int = 4) -> list[float]:
    return [float(x) for x in np.round(np.asarray(a, dtype=np.float64).reshape(-1), digits)]


def _index(mask: np.ndarray) -> list[int]:
    return [int(i) for i in np.flatnonzero(np.asarray(mask, dtype=bool))]


def episode_payload(traj: Trajectory, label: str, geometry: ViewerGeometry) -> dict:
    """The JSON the viewer draws for one episode (positions rounded to 0.1 mm)."""
    n = len(traj.t)
    if n < 1:
        raise ValueError("trajectory has no samples")
    contacts = _index(traj.contact)
    racket_xy, kind = [], []
    radius = traj.contact_radius
    for k in contacts:
        rel = quat_to_matrix(traj.drone_quat[k]).T @ (traj.ball_pos[k] - traj.drone_pos[k])
        xy = rel[:2]
        d = float(np.hypot(*xy))
        r = float(radius[k]) if radius is not None and len(radius) == n and math.isfinite(radius[k]) else d
        xy = xy / d * r if d > 1e-9 else np.zeros(2)
        racket_xy.append([round(float(xy[0]), 4), round(float(xy[1]), 4)])
        if traj.hit_successful[k]:
            kind.append("success")
        elif traj.hit[k]:
            kind.append("missed")
        else:
            kind.append("other")
    apexes = _index(traj.apex)
    return {
        "label": label,
        "preset": traj.preset,
        "cause": traj.cause,
        "dt": float(traj.dt),
        "n": n,
        "successful_hits": traj.successful_hits,
        "hits": traj.hits,
        "contact_window": [float(x) for x in traj.contact_window],
        "apex_window": [float(x) for x in traj.apex_window],
        "drone_pos": _flat(traj.drone_pos),
        "drone_quat": _flat(traj.drone_quat),
        "ball_pos": _flat(traj.ball_pos),
        "contacts": {"index": contacts, "racket_xy": racket_xy, "kind": kind},
        "apexes": {"index": apexes, "z": [round(float(traj.apex_z[k]), 4) for k in apexes]},
        "hit_index": _index(traj.hit),
        "success_index": _index(traj.success),
    }


def default_label(traj: Trajectory, i: int) -> str:
    """'episode 3: 27 successful hits, 20.0 s, time_out' (episode number from meta if present)."""
    num = traj.meta.get("episode", i)
    return (f"episode {num}: {traj.successful_hits} successful hits, {traj.duration:.1f} s, "
            f"{traj.cause or 'not ended'}")


def _asset(name: str) -> str:
    return resources.files("jugglerl.viz").joinpath("assets", name).read_text(encoding="utf-8")


def _script_safe(text: str) -> str:
    """Text that cannot end the <script> element it is inlined into."""
    return re.sub(r"</(script)", r"<\\/\1", text, flags=re.IGNORECASE).replace("<!--", "<\\!--")


def viewer_html(trajectories: Sequence[Trajectory], labels: Sequence[str] | None = None,
                title: str = "jugglerl replay", geometry: ViewerGeometry | None = None,
                autoplay: bool = True) -> str:
    """The whole page as a string (see module docstring). ``labels[i]`` names episode i in the picker."""
    trajectories = list(trajectories)
    if not trajectories:
        raise ValueError("trajectories must not be empty")
    if labels is not None and len(labels) != len(trajectories):
        raise ValueError(f"labels: {len(labels)} given for {len(trajectories)} trajectories")
    geometry = geometry or ViewerGeometry()
    labels = list(labels) if labels is not None else [default_label(t, i) for i, t in enumerate(trajectories)]
    data = {"geometry": asdict(geometry), "autoplay": autoplay,
            "episodes": [episode_payload(t, lab, geometry) for t, lab in zip(trajectories, labels, strict=True)]}
    parts = {
        "__TITLE__": _escape_text(title),
        "__DATA__": _script_safe(json.dumps(data, separators=(",", ":"), allow_nan=False)),
        "__THREE__": _script_safe(_asset("three.bundle.min.js")),
        "__VIEWER__": _script_safe(_asset("viewer.js")),
    }
    return re.sub("|".join(parts), lambda m: parts[m.group(0)], _asset("viewer.html"))


def _escape_text(s: str) -> str:
    return s.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")


def write_viewer(trajectories: Sequence[Trajectory], path: Path | str, labels: Sequence[str] | None = None,
                 title: str = "jugglerl replay", geometry: ViewerGeometry | None = None) -> Path:
    """Write :func:`viewer_html` to ``path`` (parent folders created). Returns the path."""
    path = Path(path)
    if path.exists() and path.is_dir():
        raise ValueError(f"{path} is a folder; give an .html file name")
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(viewer_html(trajectories, labels, title, geometry), encoding="utf-8")
    return path


def pick_episodes(trajectories: Sequence[Trajectory], picks: Sequence[str]) -> list[tuple[str, Trajectory]]:
    """Choose episodes of a batch: each pick is 'best' (most successful hits), 'worst' (fewest; the
    shortest among equals), 'failed' (the worst episode that ended before the time limit, skipped if
    every episode survived), 'median', or an episode number. Returns (pick, trajectory) pairs without
    repeating an episode."""
    trajs = list(trajectories)
    if not trajs:
        raise ValueError("no episodes to pick from")
    order = sorted(range(len(trajs)), key=lambda i: (trajs[i].successful_hits, trajs[i].duration, -i))
    out: list[tuple[str, Trajectory]] = []
    seen: set[int] = set()
    for p in picks:
        if p == "best":
            idx = order[-1]
        elif p == "worst":
            idx = order[0]
        elif p == "median":
            idx = order[len(order) // 2]
        elif p == "failed":
            failed = [i for i in order if trajs[i].cause not in ("time_out", "")]
            if not failed:
                continue
            idx = failed[0]
        else:
            try:
                idx = int(p)
            except ValueError:
                raise ValueError(f"episode pick {p!r}: use best, worst, failed, median or an episode number") from None
            if not 0 <= idx < len(trajs):
                raise ValueError(f"episode pick {idx} out of range 0..{len(trajs) - 1}")
        if idx not in seen:
            seen.add(idx)
            out.append((p, trajs[idx]))
    return out
