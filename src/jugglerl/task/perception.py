"""What the policy perceives in training when ``TaskConfig.perception`` is on: the true observation
delayed and noisy, as the deployment estimators deliver it (not in the paper; the ``robust`` recipe).

Latency: each env has a delay ``d`` in control steps (``Perception.delay_steps``, sampled at reset);
the policy sees ``obs_t - d (obs_t - obs_{t-1})``, the state ``d`` steps old interpolated between the
last two true states. Around an impact this blends the ball's incoming and outgoing velocity for
one step, the transient a Kalman filter shows after a bounce. Noise: white Gaussian per block
(``Perception.quad_pos`` ...), drawn from the env's generator; ``rel_pos`` stays consistent with the
noisy positions. The critic observation keeps the truth (asymmetric actor-critic).
"""

from __future__ import annotations

from functools import lru_cache

import torch

from jugglerl.task.config import NOISE_BLOCKS, Perception
from jugglerl.task.interface import OBS_SLICES


def perceive(
    cfg: Perception,
    base: torch.Tensor,
    prev_base: torch.Tensor,
    delay: torch.Tensor | None,
    gen: torch.Generator | None,
) -> torch.Tensor:
    """(N, 24) perceived observation from the true ``base`` and ``prev_base`` (N, 24) observations.

    delay: (N,) per-env latency in control steps, or None (no latency); ``gen``: the generator the
    noise is drawn from (None: torch's global one).
    """
    seen = base if delay is None else torch.lerp(base, prev_base, delay.unsqueeze(-1))
    scale = _noise_scale(cfg, base.shape[-1], base.device, base.dtype)
    if scale is None:
        return seen
    noise = torch.randn(base.shape, generator=gen, dtype=base.dtype, device=base.device) * scale
    rel = OBS_SLICES["rel_pos"]
    noise[:, rel] = noise[:, OBS_SLICES["ball_pos"]] - noise[:, OBS_SLICES["quad_pos"]]
    return seen + noise


@lru_cache(maxsize=16)
def _noise_scale(cfg: Perception, width: int, device: torch.device, dtype: torch.dtype) -> torch.Tensor | None:
    """(width,) noise std per observation entry (built once per config), or None without noise."""
    if not any(getattr(cfg, name) > 0 for name in NOISE_BLOCKS):
        return None
    scale = torch.zeros(width, dtype=dtype, device=device)
    for name in NOISE_BLOCKS:
        scale[OBS_SLICES[name]] = getattr(cfg, name)
    return scale


def sample_delay(steps: tuple[float, ...], n: int, gen: torch.Generator, device: torch.device,
                 dtype: torch.dtype) -> torch.Tensor | None:
    """(N,) per-env latencies in control steps, U[lo, hi] from ``steps`` = (lo, hi)
    (``Perception.delay_steps`` or ``action_delay_steps``), or None when it is () (off)."""
    if not steps:
        return None
    lo, hi = steps
    return lo + (hi - lo) * torch.rand(n, generator=gen, device=device, dtype=dtype)
