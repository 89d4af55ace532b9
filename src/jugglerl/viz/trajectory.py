"""Record one episode of a controller on the juggling task as NumPy arrays (for plots and videos).

``rollout(controller, task_cfg, seconds, seed, device)`` runs :class:`~jugglerl.task.env.JuggleEnv`
with one env and ``episode_length = seconds / control_dt`` and stops at the first ``done``. Sample
0 is the initial state (t = 0); sample k is the state after control step k (the final sample is the
last state of the episode, before the env's auto-reset). ``rollout_batch`` records a batch of
episodes in the loop of ``jugglerl eval`` (:func:`jugglerl.evaluation.evaluate.evaluate` with a
:class:`TrajectoryRecorder`; episode i there is episode i of the metric).
"""

from __future__ import annotations

from dataclasses import MISSING, asdict, dataclass, field, fields
from pathlib import Path

import numpy as np
import torch

from jugglerl.controllers import Controller, reset_controller
from jugglerl.physics.state import SimState
from jugglerl.task.config import TaskConfig
from jugglerl.task.env import JuggleEnv, StepResult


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
    contact_radius: np.ndarray | None = None
    """(T+1,) distance of the contact point from the racket centre where ``contact`` (else nan), m;
    None in files without this field."""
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
        if data["contact_radius"].ndim == 0:  # None
            data.pop("contact_radius")
        np.savez_compressed(path, **data)
        return path

    @classmethod
    def load_npz(cls, path: Path | str) -> Trajectory:
        """Read a file written by :meth:`save_npz`."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"no trajectory file {path}")
        try:
            with np.load(path, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
        except (OSError, ValueError) as exc:
            raise ValueError(f"{path} is not a trajectory .npz file ({exc})") from exc
        names = {f.name for f in fields(cls)}
        missing = [f.name for f in fields(cls) if f.name not in data and f.default is MISSING
                   and f.default_factory is MISSING]
        if missing:
            raise ValueError(f"{path} is not a trajectory file: missing {', '.join(missing)}")
        kw = {k: v for k, v in data.items() if k in names}
        for k in ("contact_window", "apex_window"):
            if k in kw:
                kw[k] = tuple(float(x) for x in kw[k])
        for k in ("dt",):
            if k in kw:
                kw[k] = float(kw[k])
        for k in ("preset", "cause"):
            if k in kw:
                kw[k] = str(kw[k])
        return cls(meta={"file": str(path)}, **kw)


def rollout(controller: Controller, task_cfg: TaskConfig, seconds: float = 20.0, seed: int = 0,
            device: str | torch.device = "cpu") -> Trajectory:
    """Run one episode of at most ``seconds`` and record it (see module docstring)."""
    return rollout_batch(controller, task_cfg, episodes=1, seconds=seconds, seed=seed, device=device)[0]


_STATE_FIELDS = (("drone_pos", "pos"), ("drone_quat", "quat"), ("drone_vel", "vel"), ("ball_pos", "ball_pos"),
                 ("ball_vel", "ball_vel"))
_COLUMNS = (*(f for f, _ in _STATE_FIELDS), "action", "reward", "contact", "hit", "apex", "success", "contact_z",
            "apex_z", "contact_radius")


class TrajectoryRecorder:
    """An :class:`~jugglerl.evaluation.evaluate.EpisodeRecorder` that records every env's first episode.

    Sample 0 is the env's initial state; each step adds the state after the physics step (before the
    auto-reset), the action, reward and events; an env's recording ends at the step its episode ended
    (or the last step). :meth:`trajectories` returns them.
    """

    def __init__(self) -> None:
        self.cols: dict[str, list[torch.Tensor]] = {k: [] for k in _COLUMNS}
        self.cfg: TaskConfig | None = None
        self.last = torch.zeros(0, dtype=torch.long)
        """(N,) int64: the step each env's recording ends at."""
        self.causes: list[str] = []
        """Per env: why its episode ended ('' if it did not)."""

    def _put_state(self, s: SimState) -> None:
        for name, attr in _STATE_FIELDS:
            self.cols[name].append(getattr(s, attr).detach().double())

    def start(self, env: JuggleEnv) -> None:
        """Record the initial state (sample 0: zero action and reward, no events)."""
        n, dev = env.num_envs, env.device
        self.cfg = env.cfg
        self.last = torch.full((n,), env.cfg.episode_length, dtype=torch.long, device=dev)
        self.causes = [""] * n
        self._put_state(env.state)
        zeros = torch.zeros(n, device=dev, dtype=torch.float64)
        no = torch.zeros(n, device=dev, dtype=torch.bool)
        self.cols["action"].append(torch.zeros(n, 4, device=dev, dtype=torch.float64))
        self.cols["reward"].append(zeros)
        for k in ("contact", "hit", "apex", "success"):
            self.cols[k].append(no)
        for k in ("contact_z", "apex_z", "contact_radius"):
            self.cols[k].append(torch.full_like(zeros, float("nan")))

    def record(self, step: int, action: torch.Tensor, result: StepResult, ended: torch.Tensor) -> None:
        """Add control step ``step``: (N, 4) ``action``, the step's ``result``, ``ended`` (N,) bool."""
        cols, ev = self.cols, result.events
        self._put_state(result.final_state)
        nan = torch.full_like(result.reward, float("nan"), dtype=torch.float64)
        cols["action"].append(action.clamp(-1, 1).double())
        cols["reward"].append(result.reward.double())
        for name in ("contact", "hit", "apex", "success"):
            cols[name].append(getattr(ev, name).bool())
        cols["contact_z"].append(torch.where(ev.contact, ev.contact_z.double(), nan))
        cols["contact_radius"].append(torch.where(ev.contact, ev.contact_radius.double(), nan))
        cols["apex_z"].append(torch.where(ev.apex, ev.apex_z.double(), nan))
        if bool(ended.any()):
            self.last = torch.where(ended, torch.full_like(self.last, step), self.last)
            for c, m in result.causes.items():
                for i in torch.nonzero(m & ended).flatten().tolist():
                    self.causes[i] = c

    def trajectories(self, seed: int) -> list[Trajectory]:
        """The recorded episodes, one :class:`Trajectory` per env (``meta``: the env ``seed``, the episode's
        index and the number of episodes)."""
        cfg = self.cfg
        if cfg is None:
            raise RuntimeError("TrajectoryRecorder.trajectories: nothing recorded (start was not called)")
        data = {name: torch.stack(v, dim=1).cpu().numpy() for name, v in self.cols.items()}  # (N, T+1, ...)
        out = []
        for i, end in enumerate(self.last.tolist()):
            rec = {name: v[i, : end + 1].copy() for name, v in data.items()}
            out.append(Trajectory(
                t=np.arange(end + 1) * cfg.control_dt,
                hit_successful=successful_hit_marks(rec["hit"], rec["success"]),
                contact_window=tuple(cfg.contact_window), apex_window=tuple(cfg.apex_window),
                dt=cfg.control_dt, preset=cfg.name, cause=self.causes[i],
                meta={"seed": seed, "episode": i, "episodes": len(self.causes)}, **rec,
            ))
        return out


def rollout_batch(controller: Controller, task_cfg: TaskConfig, episodes: int, seconds: float = 20.0,
                  seed: int = 0, device: str | torch.device = "cpu", progress: bool = False) -> list[Trajectory]:
    """Run ``episodes`` envs in one batch, each until its first ``done`` (at most ``seconds``), and
    record every one.

    The loop is :func:`jugglerl.evaluation.evaluate.evaluate`'s with a :class:`TrajectoryRecorder` (same
    env, seed, step order and controller resets; the controller is reset for every env first), so episode
    ``i`` here is episode ``i`` of ``jugglerl eval`` with the same preset, seed, episode count and length:
    its successful hits are the same. The controller must be built for ``episodes`` envs. Memory: about
    200 bytes per episode and step. ``progress``: report the steps on stderr
    (:func:`jugglerl.progress.progress`).
    """
    from jugglerl.evaluation.evaluate import evaluate

    if not 0 < seconds <= 3600:  # also NaN and inf
        raise ValueError(f"seconds (--seconds) must be a number in (0, 3600] (got {seconds})")
    if episodes < 1:
        raise ValueError(f"episodes must be >= 1 (got {episodes})")
    reset_controller(controller, torch.ones(episodes, dtype=torch.bool, device=torch.device(device)))
    recorder = TrajectoryRecorder()
    # at least one control step: evaluate runs round(seconds / control_dt) of them
    evaluate(controller, task_cfg, episodes=episodes, seconds=max(seconds, task_cfg.control_dt), seed=seed,
             device=device, progress=progress, recorder=recorder)
    return recorder.trajectories(seed)


def successful_hit_marks(hit: np.ndarray, success: np.ndarray) -> np.ndarray:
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
