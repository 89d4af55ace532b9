"""Training configuration (PPO via rsl_rl) with hardware profiles.

``TrainConfig.profile("cpu")`` is tuned for a 2-core CPU (64x64 ELU MLPs, 4096 envs x 16 steps);
``"gpu"`` follows the reference implementation (3x256, 4096 x 64 steps, 4 epochs, 16 minibatches).
``to_rsl_rl()`` produces the dict rsl_rl's OnPolicyRunner expects.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import torch

LOGGERS = ("tensorboard", "wandb", "neptune")
"""Experiment loggers (rsl_rl's writers); wandb and neptune also write the TensorBoard files."""

_WRITERS = {"wandb": "rsl_rl.utils.wandb_log_writer:WandbLogWriter",
            "neptune": "rsl_rl.utils.neptune_log_writer:NeptuneLogWriter"}
"""rsl_rl writer class for each non-default logger."""

UPDATE_PRECISIONS = ("auto", "float32", "bfloat16")
"""Valid ``TrainConfig.update_precision`` values ('auto': see :func:`auto_update_precision`)."""


def auto_update_precision(device: str | torch.device = "cpu") -> str:
    """What ``update_precision='auto'`` runs on ``device``: 'bfloat16' on a CPU with AMX bfloat16 tiles
    (``torch.cpu.get_capabilities()['amx_bf16']``: Intel Sapphire Rapids and later, where the bfloat16
    update was measured faster with an unchanged learning curve: docs/training.md, "Speed"), else
    'float32' (other CPUs and GPUs: not measured; CPUs without bfloat16 units are slower in it)."""
    return _auto_choice(device, True)[0]


def auto_update_precision_reason(device: str | torch.device = "cpu", fast_update: bool = True) -> str:
    """Why ``update_precision='auto'`` resolves as it does on ``device`` (one clause, for the run's log)."""
    return _auto_choice(device, fast_update)[1]


def _auto_choice(device: str | torch.device, fast_update: bool) -> tuple[str, str]:
    """(precision, why) of ``update_precision='auto'`` for ``device`` and ``TrainConfig.fast_update``."""
    import torch  # here, not at import: building the CLI's parsers imports this module

    if not fast_update:
        return "float32", "rsl_rl's own update runs in float32"
    if torch.device(device).type != "cpu":
        return "float32", "bfloat16 is not measured on GPUs"
    if not hasattr(torch.cpu, "get_capabilities"):
        return "float32", "this torch cannot report the CPU's capabilities"
    if torch.cpu.get_capabilities().get("amx_bf16"):
        return "bfloat16", "this CPU multiplies bfloat16 on AMX tiles"
    return "float32", "this CPU has no AMX bfloat16 tiles"


MAX_HIDDEN_DIM = 4096
"""Widest hidden layer of the actor and critic MLPs (a training config or a policy file)."""
MAX_HIDDEN_LAYERS = 16
"""Most hidden layers of the actor and critic MLPs (a training config or a policy file)."""

@dataclass(frozen=True)
class TrainConfig:
    """PPO hyper-parameters and run settings."""

    profile: str = "cpu"
    """Profile this config came from."""
    preset: str = "real"
    """Task preset (see jugglerl.task.config.PRESETS)."""
    num_envs: int = 4096
    """Parallel envs."""
    steps_per_env: int = 16
    """Rollout length per env per PPO iteration."""
    hidden_dims: tuple[int, ...] = (64, 64)
    """Hidden layer sizes of actor and critic MLPs."""
    activation: str = "elu"
    """MLP activation."""
    init_std: float = 0.5
    """Initial action noise std (actions live in [-1, 1])."""
    learning_rate: float = 1e-3
    """Adam learning rate (start value for the adaptive-KL schedule)."""
    schedule: str = "adaptive"
    """'adaptive' (KL-driven learning rate) or 'fixed'."""
    desired_kl: float = 0.01
    """Target KL for the adaptive schedule."""
    num_epochs: int = 5
    """PPO epochs per iteration."""
    num_minibatches: int = 4
    """Minibatches per epoch."""
    clip_param: float = 0.2
    """PPO ratio (and value) clip."""
    entropy_coef: float = 0.005
    """Entropy bonus."""
    value_loss_coef: float = 1.0
    """Value loss weight."""
    gamma: float = 0.99
    """Discount."""
    lam: float = 0.95
    """GAE lambda."""
    max_grad_norm: float = 1.0
    """Gradient-norm clip."""
    reward_scale: float = 0.1
    """Multiplier on the task reward fed to PPO (logged episode terms stay unscaled)."""
    init_thrust_at_hover: bool = True
    """Initialise the actor's thrust output bias to the hover action."""
    recipe: str = ""
    """Named training recipe (RECIPES): task fields changed for training only; "" (default) = the
    preset's own (PRESET_RECIPES: ``tilt`` for ``real`` and ``twin``, ``adaptive`` otherwise).
    'paper' trains on the preset exactly as the paper defines it; 'wide-release' widens the ball release
    x, y to U[-0.12, 0.12] m; 'adaptive' adds the bounce-memory observation and the apex-shaping reward
    (docs/training.md); 'robust' is 'adaptive' trained for the twin: rotor-lag and thrust randomisation,
    observation latency and noise; 'margins' is 'robust' with the first-catch levers and randomised
    command latency, latency jitter and racket tilt N(0, 2 deg); 'tilt' is 'margins' with the racket tilt's
    std grown from 2 to 3.5 deg over iterations 300-700 (docs/training.md, "Recipes")."""
    task_overrides: tuple[str, ...] = ()
    """More task fields changed for training only, as ``FIELD=VALUE``, applied after the recipe's
    (``train --task`` appends to these; evaluation uses the preset as is)."""
    seed: int = 0
    """Seed for torch, the env generator and PPO."""
    threads: int = 1
    """torch.set_num_threads for the run (CPU). 1 (default): single-threaded kernels, and the fast update and
    rollout put the critic's work on a second single-threaded stream (``parallel_update``, ``parallel_act``),
    so a run still uses two cores and keeps its speed when another job shares them. 2 or more: every kernel
    uses that many threads (the update's too), 1.2-1.35x faster end to end on an idle 2-core machine but
    4-5x slower than 1 when one other busy process shares it (docs/training.md, "Speed")."""
    save_interval: int = 25
    """Iterations between checkpoints."""
    fast_update: bool = True
    """PPO update through :class:`~jugglerl.training.fast_ppo.FastPPO` (rsl_rl's PPO maths, gathered once
    per update); False: rsl_rl's own ``PPO.update``."""
    compile_update: bool = True
    """``torch.compile`` the per-minibatch loss (forward + backward) of the fast update (compiles once
    per run, ~20-60 s on a 2-core CPU the first time, seconds from Inductor's on-disk cache)."""
    parallel_update: bool = True
    """Fast update at ``threads=1`` on a CPU: the critic's loss and gradient on a second single-threaded
    stream while the actor's run on the first (the same gradients). At ``threads`` >= 2 the update's
    kernels use the threads instead."""
    fused_optimizer: bool = True
    """Fast update on CPU: Adam as one fused kernel per step (``torch.optim.Adam(fused=True)``, the same
    update rule) instead of a loop of ops per parameter tensor."""
    compile_act: bool = True
    """Fast update's rollout: the actor's and critic's forward pass (normaliser + MLP) for the actions
    and values through ``torch.compile`` (inference only; compiles once per run, cached on disk)."""
    parallel_act: bool = True
    """Fast update's rollout at ``threads=1`` on a CPU: the critic's forward (the values) on a second
    thread while the actor's runs on the first (the same values)."""
    update_precision: str = "auto"
    """Fast update: precision of the hidden layers' matrix products in the PPO losses: 'float32' (rsl_rl's
    arithmetic), 'bfloat16' (autocast: products in bfloat16, accumulated in float32; inputs, output
    layers, losses, gradients and Adam stay float32; the mean action and the value differ by ~0.3 %
    rounding) or 'auto' (default): 'bfloat16' on a CPU with AMX bfloat16 tiles, else 'float32'
    (:func:`auto_update_precision`; a run records what it resolved to). docs/training.md, "Speed"."""
    compiled_physics: bool = True
    """Roll out on the ``torch.compile``-d simulator step (``JuggleEnv(compiled=True)``; compiles once
    per num_envs, cached on disk)."""
    compiled_task: bool = True
    """Roll out on the ``torch.compile``-d task step after the physics (events, rewards, terminations,
    observations: ``task.step.make_outcome``; compiles once per num_envs, cached on disk)."""
    logger: str = "tensorboard"
    """Experiment logger, one of LOGGERS (wandb: WANDB_MODE=offline logs without an account)."""
    log_project: str = "jugglerl"
    """wandb / neptune project name."""

    def __post_init__(self) -> None:
        if self.profile not in PROFILES:
            raise ValueError(f"unknown profile {self.profile!r}; valid profiles: {', '.join(PROFILES)}")
        for name in ("num_envs", "steps_per_env", "num_epochs", "num_minibatches", "threads", "save_interval"):
            if getattr(self, name) < 1:
                raise ValueError(f"TrainConfig.{name} must be >= 1 (got {getattr(self, name)})")
        if not self.recipe:
            object.__setattr__(self, "recipe", PRESET_RECIPES.get(self.preset, "adaptive"))
        if self.recipe not in RECIPES:
            raise ValueError(f"unknown recipe {self.recipe!r}; valid recipes: {', '.join(RECIPES)}")
        if self.schedule not in ("adaptive", "fixed"):
            raise ValueError(f"TrainConfig.schedule must be 'adaptive' or 'fixed' (got {self.schedule!r})")
        if (not self.hidden_dims or len(self.hidden_dims) > MAX_HIDDEN_LAYERS
                or any(not 1 <= int(h) <= MAX_HIDDEN_DIM for h in self.hidden_dims)):
            raise ValueError(f"TrainConfig.hidden_dims must be 1 to {MAX_HIDDEN_LAYERS} layer sizes in "
                             f"[1, {MAX_HIDDEN_DIM}] (got {self.hidden_dims})")
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, float) and not math.isfinite(v):
                raise ValueError(f"TrainConfig.{f.name} must be a finite number (got {v})")
        for name in ("learning_rate", "init_std", "desired_kl", "gamma", "lam", "clip_param", "reward_scale"):
            if not getattr(self, name) > 0:
                raise ValueError(f"TrainConfig.{name} must be > 0 (got {getattr(self, name)})")
        for name in ("entropy_coef", "value_loss_coef", "max_grad_norm"):
            if getattr(self, name) < 0:
                raise ValueError(f"TrainConfig.{name} must be >= 0 (got {getattr(self, name)})")
        if self.update_precision not in UPDATE_PRECISIONS:
            raise ValueError(f"TrainConfig.update_precision must be one of {', '.join(UPDATE_PRECISIONS)} "
                             f"(got {self.update_precision!r})")
        if self.update_precision == "bfloat16" and not self.fast_update:
            raise ValueError("TrainConfig.update_precision='bfloat16' needs fast_update=true "
                             "(rsl_rl's own PPO.update runs in float32)")
        if self.logger not in LOGGERS:
            raise ValueError(f"TrainConfig.logger must be one of {', '.join(LOGGERS)} (got {self.logger!r})")

    @property
    def training_task_overrides(self) -> tuple[str, ...]:
        """The recipe's task overrides, then ``task_overrides``."""
        return (*RECIPES[self.recipe], *self.task_overrides)

    @staticmethod
    def from_profile(name: str, **overrides: object) -> TrainConfig:
        if name not in PROFILES:
            raise ValueError(f"unknown profile {name!r}; valid profiles: {', '.join(PROFILES)}")
        return TrainConfig(**{"profile": name, **PROFILES[name], **overrides})  # the preset picks the recipe

    def resolved(self, device: str | torch.device = "cpu") -> TrainConfig:
        """This config with machine-dependent choices made for ``device`` ('auto' update precision
        -> :func:`auto_update_precision`); what a run's ``config.yaml`` records."""
        if self.update_precision != "auto":
            return self
        return replace(self, update_precision=_auto_choice(device, self.fast_update)[0])

    def to_rsl_rl(self, device: str | torch.device = "cpu") -> dict:
        """The OnPolicyRunner ``train_cfg`` dict (for ``device``: see :meth:`resolved`)."""
        if self.update_precision == "auto":
            return self.resolved(device).to_rsl_rl(device)
        mlp = {"class_name": "MLPModel", "hidden_dims": list(self.hidden_dims), "activation": self.activation,
               "obs_normalization": True}
        return {
            "num_steps_per_env": self.steps_per_env,
            "save_interval": self.save_interval,
            "obs_groups": {"actor": ["policy"], "critic": ["critic"]},
            "logger": ("tensorboard" if self.logger == "tensorboard" else
                       {"class_name": _WRITERS[self.logger], "project_name": self.log_project}),
            "check_for_nan": False,  # jugglerl's runner does its own check that names the term
            "algorithm": {
                **({"class_name": "jugglerl.training.fast_ppo:FastPPO", "compile_update": self.compile_update,
                    "parallel_actor_critic": self.parallel_update, "fused_optimizer": self.fused_optimizer,
                    "compile_act": self.compile_act, "parallel_act": self.parallel_act,
                    "update_precision": self.update_precision}
                   if self.fast_update else {"class_name": "PPO"}),
                "num_learning_epochs": self.num_epochs,
                "num_mini_batches": self.num_minibatches,
                "clip_param": self.clip_param,
                "gamma": self.gamma,
                "lam": self.lam,
                "value_loss_coef": self.value_loss_coef,
                "entropy_coef": self.entropy_coef,
                "learning_rate": self.learning_rate,
                "max_grad_norm": self.max_grad_norm,
                "schedule": self.schedule,
                "desired_kl": self.desired_kl,
            },
            "actor": {**mlp, "distribution_cfg": {"class_name": "GaussianDistribution",
                                                  "init_std": self.init_std}},
            "critic": dict(mlp),
        }


RECIPES: dict[str, tuple[str, ...]] = {
    "paper": (),
    "wide-release": ("dr.ball_xy=-0.12,0.12",),
    "adaptive": ("dr.ball_xy=-0.12,0.12", "bounce_features=true", "rewards.apex_shaping=25"),
    "robust": ("dr.ball_xy=-0.12,0.12", "bounce_features=true", "rewards.apex_shaping=25",
               "dr.motor_time_constant=0.8,1.25", "dr.thrust_scale=0.9,1.04",
               "perception.delay_steps=0,0.75", "perception.quad_pos=0.002", "perception.rot=0.005",
               "perception.quad_vel=0.03", "perception.ball_pos=0.003", "perception.ball_vel=0.05"),
    "margins": ("bounce_features=true", "apex_features=true", "episode_length=250",
                "rewards.apex_shaping=25", "rewards.apex_shaping_at=0.3", "rewards.near_miss=50",
                "dr.ball_xy=-0.16,0.16", "dr.restitution_low=0.50,0.75", "dr.restitution_low_prob=0.2",
                "dr.ball_z_short=2.0,2.8", "dr.ball_z_short_prob=0.15", "dr.ball_z_short_start=4800",
                "dr.motor_time_constant=0.72,1.3", "dr.thrust_scale=0.78,1.06", "dr.racket_tilt_deg=2.0",
                "perception.delay_steps=0,1", "perception.delay_jitter_steps=0.25",
                "perception.action_delay_steps=0,0.6", "perception.quad_pos=0.002", "perception.rot=0.005",
                "perception.quad_vel=0.03", "perception.ball_pos=0.004", "perception.ball_vel=0.05"),
}
"""Recipe name -> task overrides for training (see ``TrainConfig.recipe``)."""
RECIPES["tilt"] = (*RECIPES["margins"], "dr.racket_tilt_final_deg=3.5", "dr.racket_tilt_ramp_start=4800",
                   "dr.racket_tilt_ramp_end=11200")  # margins, the racket tilt's std 2 -> 3.5 deg, iterations 300-700

PRESET_RECIPES: dict[str, str] = {"real": "tilt", "twin": "tilt"}
"""Preset -> the recipe ``TrainConfig.recipe = ""`` (the default) trains it with; other presets:
``adaptive``."""

PROFILES: dict[str, dict] = {
    "cpu": {},
    "gpu": {
        "num_envs": 4096,
        "steps_per_env": 64,
        "hidden_dims": (256, 256, 256),
        "num_epochs": 4,
        "num_minibatches": 16,
        "clip_param": 0.1,
        "entropy_coef": 0.0,
        "gamma": 0.995,
        "learning_rate": 5e-4,
        "max_grad_norm": 10.0,
    },
}
"""Profile name -> overrides of the TrainConfig defaults."""
