"""Ball drag coefficient C_d from free-flight marker tracks.

Free flight is found from the track itself: a local quadratic fit (15 samples, 0.125 s at 120 Hz)
gives the acceleration at each sample, and runs of samples whose acceleration is within ``tol`` of
(0, 0, -g) for at least ``min_track_s`` are tracks (throws, the flight between bounces). Each track is
fitted with the drag model p'' = g - k |v| v (RK4, Gauss-Newton on initial position, velocity and k),
and the tracks' k are combined weighted by their inverse variance:

    C_d = 2 m k / (rho pi r^2)    (ball mass m, radius r, air density rho from the parameter file).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from jugglerl.params import BallParams
from jugglerl.sysid.fitting import fit_flight, local_acceleration
from jugglerl.sysid.log_format import BALL_POS, Log

MAX_GAP_S = 0.1
"""A ball-track gap longer than this ends a free-flight track, s."""


@dataclass(frozen=True)
class DragConfig:
    """Free-flight detection of :func:`fit_drag`."""

    tol: float = 3.0
    """Largest |a + g| (local quadratic fit) still counted as free flight, m/s^2."""
    min_track_s: float = 0.3
    """Shortest free-flight track used, s."""

    def __post_init__(self) -> None:
        for name in ("tol", "min_track_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"DragConfig.{name} must be > 0 (got {getattr(self, name)})")


@dataclass(frozen=True)
class DragFit:
    """Result of :func:`fit_drag`."""

    drag_coefficient: float
    """Fitted C_d."""
    drag_coefficient_std: float
    """Standard error of C_d from the track fits."""
    k: float
    """Drag constant k = rho C_d pi r^2 / (2 m), 1/m."""
    tracks: int
    """Free-flight tracks used."""
    samples: int
    """Marker samples in those tracks."""
    rms_m: float
    """RMS position residual of the track fits, m."""
    per_track_cd: tuple[float, ...]
    """C_d of each track."""


def free_flight_tracks(t: np.ndarray, p: np.ndarray, gravity: float, tol: float = 3.0, min_track_s: float = 0.3,
                       trim: int = 2) -> list[np.ndarray]:
    """Index arrays (into t (T,), p (T, 3), valid samples only) of free-flight runs."""
    acc = local_acceleration(t, p)
    err = np.linalg.norm(acc - np.array([0.0, 0.0, -gravity]), axis=1)
    ok = np.isfinite(err) & (err < tol)
    tracks = []
    start = None
    for i in range(t.size + 1):
        inside = i < t.size and ok[i] and (start is None or t[i] - t[i - 1] <= MAX_GAP_S)
        if inside and start is None:
            start = i
        elif not inside and start is not None:
            idx = np.arange(start + trim, i - trim)
            if idx.size >= 3 and t[idx[-1]] - t[idx[0]] >= min_track_s:
                tracks.append(idx)
            start = i if (i < t.size and ok[i]) else None
    return tracks


def fit_drag(log: Log, ball: BallParams, gravity: float = 9.81, cfg: DragConfig | None = None) -> DragFit:
    """C_d of ``ball`` (mass, radius, air density taken from it) from the ball tracks in ``log``."""
    cfg = cfg or DragConfig()
    tol, min_track_s = cfg.tol, cfg.min_track_s
    log.require("drag")
    ok = log.valid(*BALL_POS)
    t, p = log.t[ok], log.get(*BALL_POS)[ok]
    tracks = free_flight_tracks(t, p, gravity, tol, min_track_s)
    if not tracks:
        raise ValueError(f"log {log.source}: no free-flight ball track of >= {min_track_s:g} s found (the ball "
                         f"must fly with |a + g| < {tol:g} m/s^2 without gaps > {MAX_GAP_S:g} s)")
    to_cd = 2.0 * ball.mass / (ball.air_density * math.pi * ball.radius**2)
    k0 = ball.drag_k
    ks, ws, rms, samples = [], [], [], 0
    for idx in tracks:
        ti, pi = t[idx], p[idx]
        fit = fit_flight(ti, pi, float(np.median(ti)), gravity, k0, fit_k=True)
        if not math.isfinite(fit.k_std) or fit.k_std <= 0:
            continue
        ks.append(fit.k)
        ws.append(1.0 / fit.k_std**2)
        rms.append(fit.rms**2 * idx.size)
        samples += idx.size
    if not ks:
        raise ValueError(f"log {log.source}: the free-flight tracks could not be fitted")
    k_arr, w_arr = np.array(ks), np.array(ws)
    k = float(np.sum(w_arr * k_arr) / np.sum(w_arr))
    k_std = float(1.0 / math.sqrt(np.sum(w_arr)))
    return DragFit(drag_coefficient=k * to_cd, drag_coefficient_std=k_std * to_cd, k=k, tracks=len(ks),
                   samples=samples, rms_m=math.sqrt(sum(rms) / samples),
                   per_track_cd=tuple(float(x * to_cd) for x in ks))
