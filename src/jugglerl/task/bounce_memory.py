"""Memory of the last bounces, built from the observation stream: an online restitution estimate
and the height of the last apex.

A policy that sees only the current 24-d observation cannot tell a bouncy racket from a dull one
before it hits, so it learns one hit strength (docs/training.md). This module gives it what MBPP
estimates online: the racket's restitution, measured from its own bounces. It reads nothing but
consecutive 24-d policy observations (``task/observations.py``), so training, evaluation, the twin and
the deployment runtime compute it with the same code from whatever produces those observations.

Per control step (observations ``prev`` and ``obs``, ``dt`` apart): a bounce is a jump of the ball's
vertical velocity by more than ``jump`` m/s (gravity alone lowers it by g dt = 0.2 m/s) while the
ball is just above the drone (0 < z_ball - z_drone < ``max_rel_z`` before the step). Its drop-test
restitution (``RacketParams.restitution_meaning``) is

    e = (v1 - v0 + g dt) / (-(v0 - g dt / 2 - w0)) - 1

with v0, v1 the ball's vertical velocity before/after the step and w0 the drone's before it (the ball
leaves the racket with speed ratio e relative to its approach speed at mid-step). The estimate is an
exponential average over the episode's bounces (``alpha``), clipped to [0, 1.2].

Features appended to the policy observation when ``TaskConfig.bounce_features`` is on (2 columns):

====== =================== ==============================================
index  name                meaning
====== =================== ==============================================
24     bounce_seen         1 after the episode's first bounce, else 0
25     bounce_restitution  restitution estimate (0 before the first bounce)
====== =================== ==============================================

The apex features (``TaskConfig.apex_features``, 2 more columns, only with the bounce features) tell the
policy how high its last hit sent the ball, so that it can correct the next one (feedback on the apex
error, which the restitution estimate alone leaves to the policy to infer). An apex is a step in which
the ball's vertical velocity turns from v0 > 0 to v1 <= 0 while the ball is more than ``apex_min_rel_z``
above the drone; its height is the ballistic peak from the step's start, z0 + min(v0, g dt)^2 / (2 g).

====== =================== ==============================================
26     apex_seen           1 after the episode's first apex, else 0
27     last_apex_z         height of the last apex, world z in m (0 before)
====== =================== ==============================================
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from jugglerl.task.interface import (
    BOUNCE_FEATURE_DIM,
    BOUNCE_FEATURE_NAMES,
    OBS_SLICES,
    POLICY_OBS_DIM,
    observation_names,  # re-exported: the deployment side imports it from here
    observation_width,
)

__all__ = ["BOUNCE_FEATURE_DIM", "BOUNCE_FEATURE_NAMES", "BounceMemory", "BounceMemoryConfig", "StreamObservation",
           "observation_names", "update_bounce_memory"]

# columns of the 24-d policy observation used here (the layout is task/interface.py's)
_QUAD_VZ = OBS_SLICES["quad_vel"].start + 2
_BALL_VZ = OBS_SLICES["ball_vel"].start + 2
_REL_Z = OBS_SLICES["rel_pos"].start + 2
_BALL_Z = OBS_SLICES["ball_pos"].start + 2


@dataclass(frozen=True)
class BounceMemoryConfig:
    """Bounce detection and averaging."""

    jump: float = 1.0
    """Smallest upward jump of the ball's vertical velocity in one step that is a bounce, m/s."""
    max_rel_z: float = 0.4
    """The ball must be at most this far above the drone's CoG before the step, m."""
    alpha: float = 0.5
    """Weight of the newest bounce in the running estimate (1 = last bounce only)."""
    min_approach: float = 0.5
    """Bounces approaching slower than this (m/s) are ignored (the ratio is ill-conditioned)."""
    apex_min_rel_z: float = 0.2
    """An apex counts only with the ball more than this far above the drone's CoG, m (not a dribble)."""


@dataclass
class BounceMemory:
    """Per-env memory. All (N,) float tensors."""

    seen: torch.Tensor
    """1.0 after the first bounce of the episode."""
    restitution: torch.Tensor
    """Running drop-test restitution estimate (0 before the first bounce)."""
    apex_seen: torch.Tensor
    """1.0 after the first apex of the episode."""
    last_apex: torch.Tensor
    """Height of the last apex, world z in m (0 before the first)."""

    @staticmethod
    def initial(n: int, device: torch.device | str = "cpu", dtype: torch.dtype = torch.float32) -> BounceMemory:
        z = torch.zeros(n, device=device, dtype=dtype)
        return BounceMemory(seen=z, restitution=z.clone(), apex_seen=z.clone(), last_apex=z.clone())

    def where(self, mask: torch.Tensor, other: BounceMemory) -> BounceMemory:
        """Rows of ``other`` where (N,) bool ``mask``, else rows of self."""
        return BounceMemory(*(torch.where(mask, o, m) for o, m in zip(other.fields(), self.fields(), strict=True)))

    def fields(self) -> tuple[torch.Tensor, ...]:
        """The (N,) fields in declaration order."""
        return self.seen, self.restitution, self.apex_seen, self.last_apex

    def rows(self, r: torch.Tensor | slice) -> BounceMemory:
        """The memory of rows ``r`` (an index tensor or a slice)."""
        return BounceMemory(*(f[r] for f in self.fields()))

    def features(self, apex: bool = False) -> torch.Tensor:
        """(N, 2) features in BOUNCE_FEATURE_NAMES order, (N, 4) with the APEX_FEATURE_NAMES (``apex``)."""
        return torch.stack(self.fields() if apex else (self.seen, self.restitution), dim=-1)


def update_bounce_memory(mem: BounceMemory, prev_obs: torch.Tensor, obs: torch.Tensor, dt: float,
                         gravity: float, cfg: BounceMemoryConfig | None = None, apex: bool = True) -> BounceMemory:
    """Advance the memory by one step. prev_obs, obs: (N, >=24) consecutive policy observations.
    ``apex=False`` leaves the apex fields as they are (a policy without the apex features)."""
    cfg = cfg or BounceMemoryConfig()
    v0, v1 = prev_obs[:, _BALL_VZ], obs[:, _BALL_VZ]
    rel_z = prev_obs[:, _REL_Z]
    approach = -(v0 - 0.5 * gravity * dt - prev_obs[:, _QUAD_VZ])
    bounce = (v1 - v0 > cfg.jump) & (rel_z > 0.0) & (rel_z < cfg.max_rel_z) & (approach > cfg.min_approach)
    e = ((v1 - v0 + gravity * dt) / approach.clamp_min(cfg.min_approach) - 1.0).clamp(0.0, 1.2)
    avg = torch.where(mem.seen > 0, (1.0 - cfg.alpha) * mem.restitution + cfg.alpha * e, e)
    seen = torch.where(bounce, torch.ones_like(mem.seen), mem.seen)
    restitution = torch.where(bounce, avg, mem.restitution)
    if not apex:
        return BounceMemory(seen, restitution, mem.apex_seen, mem.last_apex)
    # apex: the vertical velocity turns from up to down while the ball is well above the drone
    at_apex = (v0 > 0.0) & (v1 <= 0.0) & (rel_z > cfg.apex_min_rel_z)
    rise = v0.clamp(0.0, gravity * dt)
    peak = prev_obs[:, _BALL_Z] + rise * rise / (2.0 * gravity)
    return BounceMemory(seen, restitution, torch.where(at_apex, torch.ones_like(mem.apex_seen), mem.apex_seen),
                        torch.where(at_apex, peak, mem.last_apex))


class StreamObservation:
    """Stateful observation builder for ``num`` streams of 24-d observations (the deployment runtime, the
    twin's batched runtimes): appends the bounce features when ``bounce_features`` (and the apex features
    when ``apex_features``), else passes the observation through.

    ``__call__(obs24 (num, 24)) -> (num, 24|26|28)``, or with ``rows`` (k distinct row indices) the k
    streams that tick now: ``obs24`` (k, 24) -> (k, 24|26|28), each stream on its own clock. A stream's
    consecutive calls are ``dt`` s apart. ``reset()`` clears the memory (a new trial).
    """

    def __init__(self, bounce_features: bool, dt: float, gravity: float, num: int = 1,
                 cfg: BounceMemoryConfig | None = None, apex_features: bool = False) -> None:
        observation_width(bounce_features, apex_features)  # apex without bounce: ValueError
        self.bounce_features, self.dt, self.gravity, self.num, self.cfg = bounce_features, dt, gravity, num, cfg
        self.apex_features = apex_features
        self.reset()

    @property
    def width(self) -> int:
        return observation_width(self.bounce_features, self.apex_features)

    def reset(self) -> None:
        self.memory = BounceMemory.initial(self.num)
        self._prev = torch.zeros(self.num, POLICY_OBS_DIM)
        self._has_prev = torch.zeros(self.num, dtype=torch.bool)

    def __call__(self, obs24, rows=None):
        """(num | k, 24) torch tensor or numpy array -> the policy observation, same type (float32).
        ``rows``: the (k,) distinct streams ``obs24`` belongs to (None: all ``num``, in order)."""
        if not self.bounce_features:
            return obs24
        is_numpy = not isinstance(obs24, torch.Tensor)
        t = torch.as_tensor(obs24, dtype=torch.float32)
        r = slice(None) if rows is None else torch.as_tensor(rows, dtype=torch.long)
        mem = self.memory.rows(r)
        # a stream's first call has nothing to compare with: its memory stays as it is
        mem = mem.where(self._has_prev[r], update_bounce_memory(mem, self._prev[r], t, self.dt, self.gravity,
                                                                self.cfg, apex=self.apex_features))
        for stored, new in zip(self.memory.fields(), mem.fields(), strict=True):
            stored[r] = new
        self._prev[r], self._has_prev[r] = t, True
        out = torch.cat((t, mem.features(self.apex_features).to(t.dtype)), dim=-1)
        return out.numpy() if is_numpy else out
