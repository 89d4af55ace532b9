"""Factories by name: tasks, envs and controllers (the CLI and the tests build through these).

``make_task(preset, params=..., release_height=..., ...)`` is a preset with its physics from a
parameter file and the evaluation overrides; ``make_env`` wraps it in a :class:`JuggleEnv`;
``make_controller(name, task, n, ...)`` builds a trained policy or the MBPP baseline behind the one
controller interface (``act(obs (N, obs_dim)) -> action (N, 4)``, optional ``reset(mask)``).
Unknown names raise :class:`UnknownNameError` listing the valid ones. Heavy modules (rsl_rl, MBPP)
are imported only when their factory runs.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from jugglerl.task.config import PRESETS, TaskConfig

if TYPE_CHECKING:
    import torch

    from jugglerl.task.env import JuggleEnv

CONTROLLERS = ("policy", "mbpp")
"""Names accepted by :func:`make_controller`."""


class UnknownNameError(ValueError):
    """A factory got a name it does not know; the message lists the valid names."""


def check_name(kind: str, name: str, valid: Iterable[str]) -> str:
    """``name`` if it is one of ``valid``, else :class:`UnknownNameError` ("unknown preset 'x'; valid: ...")."""
    valid = sorted(valid)
    if name not in valid:
        raise UnknownNameError(f"unknown {kind} {name!r}; valid: {', '.join(valid)}")
    return name


def make_task(
    preset: str,
    params: Path | str | None = None,
    release_height: float | None = None,
    restitution: float | None = None,
    ball_mass: float | None = None,
    overrides: Sequence[str] = (),
) -> TaskConfig:
    """The preset, its physics replaced by the parameter file ``params`` (if given), then the fixed
    values (each switches its randomisation off), then dotted ``overrides`` (``"rewards.xy=0"``).

    release_height: fixed ball release height, m (inside ``ball_z_bounds``); restitution: fixed
    sweet-spot restitution, in [0, 1]; ball_mass: fixed ball mass, kg, below the drone's mass.
    """
    from jugglerl.params import BallParams, RacketParams

    task = TaskConfig.preset(check_name("preset", preset, PRESETS))
    if params is not None:
        from jugglerl.params_file import load_params

        task = replace(task, sim=load_params(params))
    dr, sim = task.dr, task.sim
    if release_height is not None:
        if not task.ball_z_bounds[0] < release_height < task.ball_z_bounds[1]:
            raise ValueError(f"release_height (--release-height) must be inside the ball workspace "
                             f"{task.ball_z_bounds} m (got {release_height})")
        task = replace(task, release_height=release_height)
        dr = replace(dr, ball_z=())
    if restitution is not None:
        if not 0.0 <= restitution <= 1.0:  # also NaN
            raise ValueError(f"restitution (--restitution, the sweet spot's e_sweet) must be in [0, 1] "
                             f"(got {restitution})")
        sim = replace(sim, racket=RacketParams(**{**sim.racket.__dict__, "e_sweet": restitution}))
        dr = replace(dr, restitution=())
    if ball_mass is not None:
        if not 0.0 < ball_mass < sim.quad.mass:  # also NaN and inf
            raise ValueError(f"ball_mass (--ball-mass) must be in (0, {sim.quad.mass:g}) kg, lighter than the drone "
                             f"(got {ball_mass})")
        sim = replace(sim, ball=BallParams(**{**sim.ball.__dict__, "mass": ball_mass}))
        dr = replace(dr, ball_mass=())
    task = replace(task, sim=sim, dr=dr)
    if overrides:
        from jugglerl.task.overrides import apply_task_overrides

        task = apply_task_overrides(task, overrides)
    return task


def make_env(
    preset: str | TaskConfig,
    num_envs: int,
    device: str | torch.device = "cpu",
    seed: int = 0,
    compiled: bool = False,
    **task_options: Any,
) -> JuggleEnv:
    """A :class:`JuggleEnv` of ``num_envs`` envs for a preset name (``task_options`` go to
    :func:`make_task`) or a ready TaskConfig."""
    from jugglerl.task.env import JuggleEnv

    if isinstance(preset, TaskConfig):
        if task_options:
            raise TypeError(f"make_env: task options {sorted(task_options)} need a preset name, not a TaskConfig")
        task = preset
    else:
        task = make_task(preset, **task_options)
    return JuggleEnv(task, num_envs, device=device, seed=seed, compiled=compiled)


@dataclass(frozen=True)
class ControllerOptions:
    """Options of :func:`make_controller` (each controller reads its own)."""

    checkpoint: str | Path = "default"
    """policy: 'default' (the shipped policy for ``preset``), a policy.pt, or a run's model_*.pt."""
    preset: str | None = None
    """policy: preset whose shipped policy 'default' means (None: the task's preset)."""
    mbpp_open_loop: bool = False
    """mbpp: plan each hit once and follow it (no replanning; the paper's variant)."""
    mocap_sigma: float = 1e-3
    """mbpp: std of the simulated mocap noise on the ball position, m."""
    seed: int = 0
    """mbpp: seed of the simulated mocap noise."""
    mbpp_target_apex: float | None = None
    """mbpp: apex height to aim for, m (None: the centre of the task's apex window)."""


def make_controller(
    name: str,
    task: TaskConfig,
    num_envs: int,
    device: str | torch.device = "cpu",
    options: ControllerOptions | None = None,
) -> tuple[Any, str]:
    """The controller ``name`` (see CONTROLLERS) for ``num_envs`` envs of ``task``.

    Returns (controller, description): the description names the checkpoint file or the MBPP variant.
    """
    import torch

    check_name("controller", name, CONTROLLERS)
    opt = options or ControllerOptions()
    device = torch.device(device)
    if name == "mbpp":
        from jugglerl.baseline import MBPPConfig, MBPPController

        cfg = MBPPConfig(replan=not opt.mbpp_open_loop, mocap_sigma=opt.mocap_sigma, seed=opt.seed,
                         target_apex=opt.mbpp_target_apex)
        label = "mbpp (open loop)" if opt.mbpp_open_loop else "mbpp"
        if opt.mbpp_target_apex is not None:
            label += f" (apex {opt.mbpp_target_apex:g} m)"
        return MBPPController(task, num_envs, cfg, device=device), label
    from jugglerl.training.checkpoints import load_policy

    policy = load_policy(opt.checkpoint, preset=opt.preset or task.name, device=device)
    return policy, portable_path(policy.meta.get("path"))


def portable_path(path: str | Path | None) -> str | None:
    """A policy file's path for reports: shipped policies relative to the installed package
    (``jugglerl/training/policies/real.pt``), other paths as given."""
    if path is None:
        return None
    package = Path(__file__).resolve().parent
    try:
        return str(Path("jugglerl") / Path(path).resolve().relative_to(package))
    except ValueError:
        return str(path)
