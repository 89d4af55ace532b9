"""Record one episode of a controller on the juggling task as NumPy arrays (for plots and videos).

``rollout(controller, task_cfg, seconds, seed, device)`` runs :class:`~jugglerl.task.env.JuggleEnv`
with one env and ``episode_length = seconds / control_dt`` and stops at the first ``done``. Sample
0 is the initial state (t = 0); sample k is the state after control step k (the final sample is the
last state of the episode, before the env's auto-reset).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import torch

from jugglerl.controllers import Controller, reset_controller, task_for_controller
from jugglerl.task.config import TaskConfig
from jugglerl.task.env import JuggleEnv


@dataclass
class Trajectory:
    """One recorded episode; T + 1 samples (index 0 = initial state). Positions world frame, m."""

    t: np.ndarray
    """(T+1,) time of each sample, s."""
    drone_pos: np.ndarray
    """(T+1, 3) drone CoG position."""
    drone_quat: np.ndarray
    """(T+1, 4) drone attitude quaternion (w, x, y, z), body to world."""
    drone_vel: np.ndarray
    """(T+1, 3) drone velocity, m/s."""
    ball_pos: np.ndarray
    """(T+1, 3) ball centre."""
    ball_vel: np.ndarray
    """(T+1, 3) ball velocity, m/s."""
    action: np.ndarray
    """(T+1, 4) action applied in the step that led to the sample (row 0: zeros)."""
    reward: np.ndarray
    """(T+1,) reward of the step (row 0: 0)."""
    contact: np.ndarray
    """(T+1,) bool, a ball-racket contact happened in the step."""
    contact_z: np.ndarray
    """(T+1,) world height of the contact point where ``contact`` (else nan), m."""
    hit: np.ndarray
    """(T+1,) bool, the contact counted as a hit (window and gates satisfied)."""
    hit_successful: np.ndarray
    """(T+1,) bool, a counted hit whose next apex fell in the apex window (marked at the contact)."""
    apex: np.ndarray
    """(T+1,) bool, the ball passed an apex in the step."""
    apex_z: np.ndarray
    """(T+1,) apex height where ``apex`` (else nan), m."""
    success: np.ndarray
    """(T+1,) bool, a successful apex (the paper's metric counts these; marked at the apex)."""
    contact_window: tuple[float, float] = (0.8, 1.2)
    apex_window: tuple[float, float] = (1.6, 1.85)
    dt: float = 0.02
    preset: str = "real"
    cause: str = ""
    """Why the episode ended: a termination cause, 'time_out', or '' if it did not end."""
    meta: dict = field(default_factory=dict)

    @property
    def steps(self) -> int:
        return len(self.t) - 1

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    @property
    def successful_hits(self) -> int:
        return int(self.success.sum())

    @property
    def hits(self) -> int:
        return int(self.hit.sum())

    def save_npz(self, path: Path | str) -> Path:
        """Write every field to an ``.npz`` file (scalars and tuples as 0-d/1-d arrays)."""
        path = Path(path)
        data = {k: np.asarray(v) for k, v in asdict(self).items() if k != "meta"}
        np.savez_compressed(path, **data)
        return path


def rollout(controller: Controller, task_cfg: TaskConfig, seconds: float = 20.0, seed: int = 0,
            device: str | torch.device = "cpu") -> Trajectory:
    """Run one episode of at most ``seconds`` and record it (see module docstring)."""
    if not 0 < seconds <= 3600:
        raise ValueError(f"seconds (--seconds) must be a number in (0, 3600] (got {seconds})")
    steps = max(1, round(seconds / task_cfg.control_dt))
    cfg = task_for_controller(controller, task_cfg).with_overrides(episode_length=steps)
    env = JuggleEnv(cfg, 1, device=device, seed=seed)
    reset_controller(controller, torch.ones(1, dtype=torch.bool, device=env.device))

    n = steps + 1
    rec = {
        "drone_pos": np.zeros((n, 3)), "drone_quat": np.zeros((n, 4)), "drone_vel": np.zeros((n, 3)),
        "ball_pos": np.zeros((n, 3)), "ball_vel": np.zeros((n, 3)), "action": np.zeros((n, 4)),
        "reward": np.zeros(n), "contact": np.zeros(n, bool), "contact_z": np.full(n, np.nan),
        "hit": np.zeros(n, bool), "apex": np.zeros(n, bool), "apex_z": np.full(n, np.nan),
        "success": np.zeros(n, bool),
    }

    def put(k: int, s) -> None:
        for name, value in (("drone_pos", s.pos), ("drone_quat", s.quat), ("drone_vel", s.vel),
                            ("ball_pos", s.ball_pos), ("ball_vel", s.ball_vel)):
            rec[name][k] = value[0].detach().cpu().numpy()

    put(0, env.state)
    obs, _ = env.observations()
    cause, last = "", steps
    with torch.no_grad():
        for k in range(1, n):
            action = torch.as_tensor(controller.act(obs), dtype=torch.float32, device=env.device)
            r = env.step(action.reshape(1, 4))
            put(k, r.final_state)
            ev = r.events
            rec["action"][k] = action.reshape(4).clamp(-1, 1).cpu().numpy()
            rec["reward"][k] = float(r.reward[0])
            rec["contact"][k] = bool(ev.contact[0])
            rec["hit"][k] = bool(ev.hit[0])
            rec["apex"][k] = bool(ev.apex[0])
            rec["success"][k] = bool(ev.success[0])
            if rec["contact"][k]:
                rec["contact_z"][k] = float(ev.contact_z[0])
            if rec["apex"][k]:
                rec["apex_z"][k] = float(ev.apex_z[0])
            obs = r.obs
            if bool(r.done[0]):
                cause = next((c for c, m in r.causes.items() if bool(m[0])), "")
                last = k
                break
    rec = {k: v[: last + 1] for k, v in rec.items()}
    return Trajectory(
        t=np.arange(last + 1) * cfg.control_dt,
        hit_successful=_successful_hits(rec["hit"], rec["success"]),
        contact_window=tuple(cfg.contact_window), apex_window=tuple(cfg.apex_window),
        dt=cfg.control_dt, preset=cfg.name, cause=cause, meta={"seed": seed}, **rec,
    )


def _successful_hits(hit: np.ndarray, success: np.ndarray) -> np.ndarray:
    """Mark, for every successful apex, the counted hit that preceded it. (T+1,) bool."""
    out = np.zeros_like(hit)
    last_hit = -1
    for k in range(len(hit)):
        if hit[k]:
            last_hit = k
        if success[k] and last_hit >= 0:
            out[last_hit] = True
            last_hit = -1
    return out
