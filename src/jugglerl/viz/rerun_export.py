"""Optional export of an episode to a Rerun recording (``.rrd``) for people who use the Rerun viewer.

Needs the optional extra ``pip install 'jugglerl[rerun]'`` (rerun-sdk, about 190 MB with its
viewer); nothing else in jugglerl imports it. Entities (world frame z up, m; timeline ``time`` in s):
``world/windows/contact`` and ``world/windows/apex`` (translucent boxes), ``world/drone`` (transform
per sample; arms, rotors and racket as static children), ``world/drone/contacts`` (contact points on
the racket so far, coloured like the HTML viewer), ``world/ball`` and ``world/ball_trail`` (last 1 s),
and the scalars ``metrics/successful_hits``, ``metrics/hits``, ``metrics/ball_z``, ``metrics/drone_z``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from jugglerl.viz.html_viewer import ViewerGeometry, episode_payload
from jugglerl.viz.trajectory import Trajectory

COLORS = {"success": (44, 160, 44), "missed": (214, 39, 40), "other": (154, 154, 154)}


def write_rrd(traj: Trajectory, path: Path | str, geometry: ViewerGeometry | None = None,
              application_id: str = "jugglerl") -> Path:
    """Write ``traj`` as a Rerun recording to ``path``; returns it. Raises ValueError without rerun-sdk."""
    try:
        import rerun as rr
    except ImportError as exc:
        raise ValueError("the Rerun export needs the optional rerun-sdk: pip install 'jugglerl[rerun]'") from exc
    geometry = geometry or ViewerGeometry()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    rec = rr.RecordingStream(application_id)
    rec.save(str(path))
    rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
    for name, (lo, hi), color in (("contact", traj.contact_window, (44, 160, 44, 40)),
                                  ("apex", traj.apex_window, (148, 103, 189, 40))):
        rec.log(f"world/windows/{name}", rr.Boxes3D(centers=[[0.0, 0.0, (lo + hi) / 2]],
                                                    half_sizes=[[0.45, 0.45, (hi - lo) / 2]], colors=[color],
                                                    fill_mode="solid"), static=True)
    a = geometry.arm_length
    ang = np.pi / 4 + np.arange(4) * np.pi / 2
    tips = np.stack([a * np.cos(ang), a * np.sin(ang), np.zeros(4)], axis=1)
    rec.log("world/drone/arms", rr.LineStrips3D([[tips[0], tips[2]], [tips[1], tips[3]]], colors=[(31, 78, 156)],
                                                radii=[0.005]), static=True)
    rec.log("world/drone/rotors", rr.Cylinders3D(lengths=[0.003] * 4, radii=[geometry.rotor_radius] * 4,
                                                 centers=tips + [0, 0, 0.012], colors=[(85, 85, 85, 140)]),
            static=True)
    rec.log("world/drone/racket", rr.Cylinders3D(lengths=[0.004], radii=[geometry.racket_radius],
                                                 centers=[[0, 0, geometry.racket_offset]], colors=[(46, 46, 46)]),
            static=True)
    payload = episode_payload(traj, "", geometry)
    contact_steps = payload["contacts"]["index"]
    contact_xy = np.array(payload["contacts"]["racket_xy"]).reshape(-1, 2)
    contact_rgb = [COLORS[k] for k in payload["contacts"]["kind"]]
    trail = max(2, round(1.0 / traj.dt))
    succ, hits = np.cumsum(traj.success), np.cumsum(traj.hit)
    nc = 0
    for k in range(len(traj.t)):
        rec.set_time("time", duration=float(traj.t[k]))
        w, x, y, z = (float(v) for v in traj.drone_quat[k])
        rec.log("world/drone", rr.Transform3D(translation=traj.drone_pos[k],
                                              quaternion=rr.Quaternion(xyzw=[x, y, z, w])))
        rec.log("world/ball", rr.Points3D([traj.ball_pos[k]], radii=[geometry.ball_radius], colors=[(232, 115, 26)]))
        rec.log("world/ball_trail", rr.LineStrips3D([traj.ball_pos[max(0, k - trail + 1): k + 1]],
                                                    colors=[(242, 178, 122)], radii=[0.003]))
        while nc < len(contact_steps) and contact_steps[nc] <= k:
            nc += 1
            pts = np.column_stack([contact_xy[:nc], np.full(nc, geometry.racket_offset + 0.003)])
            rec.log("world/drone/contacts", rr.Points3D(pts, radii=[0.0045], colors=contact_rgb[:nc]))
        rec.log("metrics/successful_hits", rr.Scalars(float(succ[k])))
        rec.log("metrics/hits", rr.Scalars(float(hits[k])))
        rec.log("metrics/ball_z", rr.Scalars(float(traj.ball_pos[k, 2])))
        rec.log("metrics/drone_z", rr.Scalars(float(traj.drone_pos[k, 2])))
    rec.flush()
    rec.disconnect()
    return path
