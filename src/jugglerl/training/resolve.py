"""One resolver for what a training run is asked: preset, parameter file, config file, flags, ``--set``,
``--task`` and recipe -> the TrainConfig and the training TaskConfig.

``jugglerl train`` (with or without ``--config``) builds a :class:`TrainingRequest` from its flags and
calls :func:`resolve_training`; anything else that launches runs (a sweep over seeds or ``--set``
values) does the same, so every run is resolved by the same rules:

* TrainConfig fields, lowest to highest precedence: the profile's defaults, the config file's
  ``train:`` section, the flags (``preset``, ``seed``, ``num_envs``, ``threads``, ``logger``,
  ``log_project``, ``recipe``; ``profile`` picks the defaults), then ``--set`` items. ``--task`` items
  are appended to whatever ``task_overrides`` the file or ``--set`` gave.
* The training task: the preset, its physics from the parameter file, the config file's ``task:``
  section, then ``TrainConfig.training_task_overrides`` (the recipe's items, ``task_overrides``, and
  the ``--task`` items last). A run's saved ``config.yaml`` holds that task whole, so passing it back
  as the config file gives the same resolved configs.

``update_precision='auto'`` stays 'auto' here: :func:`jugglerl.training.train.train` makes it concrete
for its device (and keeps a resumed run's). This module imports no torch.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING

from jugglerl.training.config import TrainConfig

if TYPE_CHECKING:
    from jugglerl.task.config import TaskConfig


@dataclass(frozen=True)
class TrainingRequest:
    """What a training run is asked for, source by source (None / empty: not given)."""

    preset: str | None = None
    """Task preset (``--preset``); default: the config file's, else ``TrainConfig.preset``."""
    params: Path | str | None = None
    """YAML parameter file replacing the preset's physics (``--params``)."""
    config: Path | str | None = None
    """Config file with ``train:`` and ``task:`` sections (``--config``; a run's config.yaml is one)."""
    profile: str | None = None
    """Hyper-parameter profile (``--profile``); default: the config file's, else 'cpu'."""
    seed: int | None = None
    """``--seed``."""
    num_envs: int | None = None
    """``--envs``."""
    threads: int | None = None
    """``--threads``."""
    logger: str | None = None
    """``--logger``."""
    log_project: str | None = None
    """``--log-project``."""
    recipe: str | None = None
    """``--recipe``."""
    train_items: tuple[str, ...] = ()
    """``FIELD=VALUE`` TrainConfig overrides (``--set``), applied last."""
    task_items: tuple[str, ...] = ()
    """``dotted.FIELD=VALUE`` task overrides (``--task``), applied after every other task override."""

    def flags(self) -> dict[str, object]:
        """The TrainConfig fields the flags give (those not None)."""
        given = {"preset": self.preset, "seed": self.seed, "num_envs": self.num_envs, "threads": self.threads,
                 "logger": self.logger, "log_project": self.log_project, "recipe": self.recipe}
        return {k: v for k, v in given.items() if v is not None}


@dataclass(frozen=True)
class ResolvedTraining:
    """A resolved training run: what :func:`jugglerl.training.train.train` takes, and what was asked."""

    train: TrainConfig
    """The run's TrainConfig (``task_overrides`` includes the ``--task`` items; precision may be 'auto')."""
    task: TaskConfig
    """The training task, every override applied (what the run trains on and saves in config.yaml)."""
    request: TrainingRequest
    """What was asked."""
    unchanged_task_items: tuple[str, ...] = ()
    """``task_items`` that changed nothing (the preset or recipe already has that value): worth a note."""


def training_task(cfg: TrainConfig, base: TaskConfig | None = None) -> TaskConfig:
    """``base`` (default: the ``cfg.preset`` preset) with ``cfg.training_task_overrides`` applied."""
    from jugglerl.task.config import TaskConfig
    from jugglerl.task.overrides import apply_task_overrides

    return apply_task_overrides(base if base is not None else TaskConfig.preset(cfg.preset),
                                list(cfg.training_task_overrides))


def resolve_training(request: TrainingRequest,
                     check_threads: Callable[[int], None] | None = None) -> ResolvedTraining:
    """The TrainConfig and training task of ``request`` (precedence: module docstring).

    ``check_threads`` is called with a thread count that the file, a flag or ``--set`` gives, before
    anything is built (the CLI's check against this machine's CPUs). Raises ValueError /
    FileNotFoundError naming the source of a bad value.
    """
    from jugglerl.overrides import parse_fields
    from jugglerl.registry import make_task
    from jugglerl.task.overrides import apply_task_overrides
    from jugglerl.training.config_file import ConfigItems, read_config_file

    config = request.config
    file = read_config_file(config) if config is not None else ConfigItems((), ())
    if any(item.startswith("name=") for item in file.task) and (request.preset or request.params):
        raise ValueError(f"--config {config} fixes the whole task (it is a run's config.yaml), so --preset "
                         "and --params would be overwritten by it; drop them, or delete the file's task section")
    overrides: dict = parse_fields(TrainConfig, file.train, f"--config {config} train:")
    overrides.update(request.flags())
    overrides.update(parse_fields(TrainConfig, request.train_items, "--set"))
    profile = request.profile or overrides.pop("profile", "cpu")
    overrides.pop("profile", None)
    if check_threads is not None and isinstance(overrides.get("threads"), int):
        check_threads(overrides["threads"])
    before = TrainConfig.from_profile(profile, **overrides)  # every TrainConfig source but --task
    cfg = before
    if request.task_items:
        cfg = replace(before, task_overrides=(*before.task_overrides, *request.task_items))
    # the preset, the parameter file, the config file's task section, the recipe and the other task
    # overrides, then the --task items one by one (noting those that change nothing)
    task = training_task(before, make_task(cfg.preset, request.params, overrides=file.task))
    unchanged = []
    for item in request.task_items:
        after = apply_task_overrides(task, [item])
        if after == task:
            unchanged.append(item)
        task = after
    return ResolvedTraining(train=cfg, task=task, request=request, unchanged_task_items=tuple(unchanged))
