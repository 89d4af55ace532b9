"""Grid files: parse, validate and expand ``jugglerl sweep GRID.yaml`` into cells.

A grid file::

    name: ablations                  # the results table's name (default: the file's stem)
    base:                            # BaseSpec: the training run every cell starts from
      preset: real
      recipe: robust
      iterations: 840                # or minutes: (the budget of each cell's training)
      task: [episode_length=250]     # --task items of every cell
      set: []                        # --set items of every cell
      twin: paper                    # twin preset, a twin YAML file, or a mapping of twin fields
    eval: {episodes: 10, seconds: 20, seed: 0}                       # EvalSpec
    experiment: {name: real-world, trials: 2, cap: 60, seed: 0}      # ExperimentSpec
    seeds: [0, 1, 2]                 # training seeds: one cell per row and seed
    axes:                            # name -> values; the rows are the product of the axes
      ablation:
        - {name: full recipe}
        - {name: w/o r_xy, task: [rewards.xy=0], paper: fail}
        - {name: w/o LCP, twin: {transport: {kind: baseline}}, paper: 200.2}

A value's ``task`` and ``set`` items come after the base's (so they win), its ``twin`` fields are merged
into the base twin's. :func:`load_grid` checks the file's shape and :func:`expand` resolves every cell's
training (``jugglerl.training.resolve``) and twin config, so every error is one line naming the file,
the field and the problem before any cell starts.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import TYPE_CHECKING, Any, Union, get_args, get_origin, get_type_hints

if TYPE_CHECKING:
    from jugglerl.training.resolve import ResolvedTraining
    from jugglerl.twin.config import TwinConfig

MAX_GRID_BYTES = 1 << 20
"""Largest grid file read (a grid is a few hundred lines)."""

EXPERIMENT_SETTINGS = {"real-world": ("fixed", "varying"), "baseline": ("mbpp",), "light-ball": ("5g",),
                       "lcp": ("lcp", "baseline"), "behaviour": ("fixed",)}
"""``jugglerl experiment`` name -> its settings (``jugglerl.twin.experiments``; a test keeps them equal)."""


@dataclass(frozen=True)
class BaseSpec:
    """The training run every cell starts from: the flags of ``jugglerl train``."""

    preset: str = "real"
    """Task preset (``--preset``); eval runs on it too."""
    recipe: str | None = None
    """Training recipe (``--recipe``); default: TrainConfig's."""
    profile: str | None = None
    """Hyper-parameter profile (``--profile``); default: cpu."""
    envs: int | None = None
    """Parallel envs (``--envs``); default: the profile's."""
    iterations: int | None = None
    """PPO iterations per cell (``--iterations``); give this or ``minutes``."""
    minutes: float | None = None
    """Wall-clock minutes per cell (``--minutes``); give this or ``iterations``."""
    threads: int = 1
    """torch CPU threads of every command of a cell (``--threads``)."""
    cpus: int | None = None
    """CPUs a cell reserves (local pool: this machine's CPUs // cpus cells at once; Ray: ``num_cpus``);
    default: ``threads``."""
    gpus: float = 0.0
    """GPUs a cell reserves as a Ray task (``num_gpus``); 0 on CPU."""
    device: str = "cpu"
    """torch device of train and eval (``--device``)."""
    params: str | None = None
    """YAML parameter file for train and eval (``--params``), relative to the grid file."""
    task: tuple[str, ...] = ()
    """``--task`` items of every cell."""
    set: tuple[str, ...] = ()
    """``--set`` items of every cell."""
    twin: Any = "paper"
    """Twin of the experiment: a preset name, a twin YAML file (relative to the grid file) or a mapping
    of twin config fields (as in a twin YAML file)."""

    def __post_init__(self) -> None:
        if (self.iterations is None) == (self.minutes is None):
            raise ValueError("give one of iterations or minutes (each cell's training budget)")
        if self.iterations is not None and self.iterations < 1:
            raise ValueError(f"iterations must be >= 1 (got {self.iterations})")
        if self.minutes is not None and not self.minutes > 0:
            raise ValueError(f"minutes must be > 0 (got {self.minutes})")
        if self.envs is not None and self.envs < 1:
            raise ValueError(f"envs must be >= 1 (got {self.envs})")
        if self.threads < 1 or (self.cpus is not None and self.cpus < 1):
            raise ValueError(f"threads and cpus must be >= 1 (got {self.threads}, {self.cpus})")
        if self.gpus < 0:
            raise ValueError(f"gpus must be >= 0 (got {self.gpus})")

    @property
    def cell_cpus(self) -> int:
        """CPUs one cell reserves."""
        return self.cpus if self.cpus is not None else self.threads


@dataclass(frozen=True)
class EvalSpec:
    """``jugglerl eval`` of each cell's policy (on the base preset)."""

    episodes: int = 10
    """Episodes (``--episodes``)."""
    seconds: float = 20.0
    """Episode length, s (``--seconds``)."""
    seed: int = 0
    """Evaluation seed (``--seed``), the same for every cell."""

    def __post_init__(self) -> None:
        if self.episodes < 1 or not self.seconds > 0:
            raise ValueError(f"episodes must be >= 1 and seconds > 0 (got {self.episodes}, {self.seconds})")


@dataclass(frozen=True)
class ExperimentSpec:
    """``jugglerl experiment`` of each cell's policy in the twin."""

    name: str = "real-world"
    """Experiment (``jugglerl experiment NAME``)."""
    trials: int = 2
    """Trials per setting (``--trials``)."""
    cap: float | None = 60.0
    """Trial cap, s of simulated flight (``--cap``); None: the twin's."""
    seed: int = 0
    """Experiment seed (``--seed``), the same for every cell."""
    setting: str = "fixed"
    """The experiment's setting the results table reports (real-world: fixed or varying)."""

    def __post_init__(self) -> None:
        if self.name not in EXPERIMENT_SETTINGS:
            raise ValueError(f"unknown experiment {self.name!r}; valid: {', '.join(EXPERIMENT_SETTINGS)}")
        if self.setting not in EXPERIMENT_SETTINGS[self.name]:
            raise ValueError(f"experiment {self.name} has no setting {self.setting!r}; valid: "
                             f"{', '.join(EXPERIMENT_SETTINGS[self.name])}")
        if self.trials < 1 or (self.cap is not None and not self.cap > 0):
            raise ValueError(f"trials must be >= 1 and cap > 0 (got {self.trials}, {self.cap})")


@dataclass(frozen=True)
class AxisValue:
    """One value of an axis: overrides on top of the base."""

    name: str
    """Its label in the results table."""
    task: tuple[str, ...] = ()
    """``--task`` items, after the base's."""
    set: tuple[str, ...] = ()
    """``--set`` items, after the base's."""
    twin: Any = None
    """Twin config fields (a mapping, or a twin YAML file) merged into the base twin's."""
    paper: float | str | None = None
    """The paper's number for this row (a number or text such as 'fail'), printed beside ours."""
    paper_std: float | None = None
    """The paper's std beside that number (over its trials), if it gives one."""


@dataclass(frozen=True)
class GridSpec:
    """A parsed grid file."""

    name: str
    """Results table name (``OUT/NAME.json``, ``OUT/NAME.md``)."""
    base: BaseSpec
    """The training run every cell starts from."""
    eval: EvalSpec
    """Evaluation of each cell."""
    experiment: ExperimentSpec
    """Twin experiment of each cell."""
    seeds: tuple[int, ...]
    """Training seeds."""
    axes: tuple[tuple[str, tuple[AxisValue, ...]], ...]
    """(axis name, its values), in file order."""
    path: Path = field(default=Path("grid.yaml"))
    """The grid file (relative paths in it start at its folder)."""

    @property
    def folder(self) -> Path:
        """Folder of the grid file."""
        return self.path.parent


@dataclass(frozen=True)
class Row:
    """One combination of axis values."""

    name: str
    """Label: the values' names joined with ', '."""
    task: tuple[str, ...]
    """Every ``--task`` item (base, then the values')."""
    set: tuple[str, ...]
    """Every ``--set`` item (base, then the values')."""
    twin: dict
    """Twin config mapping (``twin_config_from_dict``)."""
    paper: float | str | None
    """The paper's number (the first value that gives one)."""
    paper_std: float | None = None
    """The paper's std beside it (of the same value)."""


@dataclass(frozen=True)
class CellSpec:
    """One (row, seed): what it trains, evaluates and flies, resolved."""

    row: Row
    """Its row."""
    seed: int
    """Training seed."""
    training: ResolvedTraining
    """The resolved TrainConfig and training task."""
    twin: TwinConfig
    """The resolved twin config of the experiment."""


# ---------------------------------------------------------------- parsing

def _is_type(value: object, tp: Any) -> bool:
    origin = get_origin(tp)
    if tp is Any:
        return True
    if origin is Union or type(tp).__name__ == "UnionType":
        return any(_is_type(value, t) for t in get_args(tp))
    if tp is type(None):
        return value is None
    if tp is float:
        return isinstance(value, (int, float)) and not isinstance(value, bool)
    if tp is int:
        return isinstance(value, int) and not isinstance(value, bool)
    if origin is tuple:
        return isinstance(value, tuple) and all(isinstance(v, str) for v in value)
    return isinstance(value, tp)


def _spec(cls: type, data: object, where: str) -> Any:
    """``data`` (a mapping) -> ``cls``; ValueError naming ``where`` and the field."""
    if data is None:
        data = {}
    if not isinstance(data, dict):
        raise ValueError(f"{where}: expected a mapping of fields (got {type(data).__name__})")
    hints = get_type_hints(cls)
    names = [f.name for f in fields(cls)]
    kwargs: dict[str, Any] = {}
    for key, value in data.items():
        if key not in names:
            raise ValueError(f"{where}: unknown field {key!r}; valid: {', '.join(names)}")
        if get_origin(hints[key]) is tuple:  # text items: a list, or one item
            value = tuple(value) if isinstance(value, list) else (value,) if isinstance(value, str) else value
        if not _is_type(value, hints[key]):
            raise ValueError(f"{where}.{key}: expected {_type_name(hints[key])} (got {value!r})")
        kwargs[key] = float(value) if hints[key] is float else value
    try:
        return cls(**kwargs)
    except TypeError as exc:  # a required field left out
        raise ValueError(f"{where}: {exc}") from None
    except ValueError as exc:
        raise ValueError(f"{where}: {exc}") from None


def _type_name(tp: Any) -> str:
    if get_origin(tp) is tuple:
        return "a list of text items"
    if get_origin(tp) is Union or type(tp).__name__ == "UnionType":
        return " or ".join(_type_name(t) for t in get_args(tp))
    return {int: "an integer", float: "a number", str: "text", type(None): "null"}.get(tp, str(tp))


def read_yaml_mapping(path: Path) -> dict:
    """A YAML file whose top level is a mapping, read by :func:`jugglerl.yaml_file.read_yaml_mapping` (at
    most MAX_GRID_BYTES, UTF-8, no YAML aliases); ValueError / FileNotFoundError naming the file (and the
    line of a YAML error)."""
    from jugglerl import yaml_file

    if not path.exists():
        raise FileNotFoundError(f"grid file not found: {path}")
    expected = f"a mapping with keys {', '.join(GRID_KEYS)}"
    data = yaml_file.read_yaml_mapping(path, "", expected, max_bytes=MAX_GRID_BYTES)
    if data is None:
        raise ValueError(f"{path}: expected {expected} (the file is empty)")
    return data


GRID_KEYS = ("name", "base", "eval", "experiment", "seeds", "axes")
"""Top-level keys of a grid file."""


def parse_grid(data: dict, path: Path) -> GridSpec:
    """A grid file's mapping -> GridSpec (shape and field checks; see :func:`expand` for the rest)."""
    where = str(path)
    unknown = [k for k in data if k not in GRID_KEYS]
    if unknown:
        raise ValueError(f"{where}: unknown field {unknown[0]!r}; valid: {', '.join(GRID_KEYS)}")
    name = data.get("name", path.stem)
    if not isinstance(name, str) or not name or not all(c.isalnum() or c in "-_." for c in name):
        raise ValueError(f"{where}: name must be letters, digits, '-', '_' or '.' (got {name!r})")
    if "base" not in data:
        raise ValueError(f"{where}: no base (the training run every cell starts from)")
    base = _spec(BaseSpec, data["base"], f"{where}: base")
    ev = _spec(EvalSpec, data.get("eval"), f"{where}: eval")
    exp = _spec(ExperimentSpec, data.get("experiment"), f"{where}: experiment")
    seeds = data.get("seeds", [0])
    if isinstance(seeds, int) and not isinstance(seeds, bool):
        seeds = [seeds]
    if (not isinstance(seeds, list) or not seeds
            or not all(isinstance(s, int) and not isinstance(s, bool) and s >= 0 for s in seeds)):
        raise ValueError(f"{where}: seeds must be a non-empty list of integers >= 0 (got {seeds!r})")
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"{where}: seeds repeat a seed (got {seeds})")
    axes_data = data.get("axes") or {}
    if not isinstance(axes_data, dict):
        raise ValueError(f"{where}: axes must be a mapping of axis name -> list of values")
    axes = []
    for axis, values in axes_data.items():
        if not isinstance(values, list) or not values:
            raise ValueError(f"{where}: axes.{axis}: empty axis; give a list of at least one value")
        parsed = tuple(_spec(AxisValue, v, f"{where}: axes.{axis}[{i}]") for i, v in enumerate(values))
        names = [v.name for v in parsed]
        dup = next((n for n in names if names.count(n) > 1), None)
        if dup is not None:
            raise ValueError(f"{where}: axes.{axis}: two values are named {dup!r}")
        axes.append((str(axis), parsed))
    return GridSpec(name=name, base=base, eval=ev, experiment=exp, seeds=tuple(seeds), axes=tuple(axes),
                    path=path)


def load_grid(path: str | Path) -> GridSpec:
    """Read and check a grid file (one-line ValueError / FileNotFoundError naming the problem)."""
    path = Path(path)
    return parse_grid(read_yaml_mapping(path), path)


# ---------------------------------------------------------------- expansion

def _merge(base: dict, over: dict) -> dict:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(out.get(k), dict) and isinstance(v, dict) else v
    return out


def _twin_mapping(spec: object, grid: GridSpec, where: str) -> dict:
    """A twin given as a preset name, a YAML file or a mapping -> a mapping of twin fields."""
    from jugglerl.twin.config import TWIN_PRESETS

    if spec is None:
        return {}
    if isinstance(spec, dict):
        return dict(spec)
    if isinstance(spec, str) and spec in TWIN_PRESETS:
        return {"preset": spec}
    if isinstance(spec, str) and spec.endswith((".yaml", ".yml")):
        return read_yaml_mapping(grid.folder / spec)
    raise ValueError(f"{where}: twin must be a preset ({', '.join(sorted(TWIN_PRESETS))}), a .yaml file or a "
                     f"mapping of twin fields (got {spec!r})")


def rows(grid: GridSpec) -> list[Row]:
    """The rows: the product of the axes (one row of the base alone without axes), in file order."""
    base_twin = _twin_mapping(grid.base.twin, grid, "base")
    out = []
    for combo in itertools.product(*(values for _, values in grid.axes)):
        twin = base_twin
        for v in combo:
            twin = _merge(twin, _twin_mapping(v.twin, grid, f"value {v.name!r}"))
        source = next((v for v in combo if v.paper is not None), None)
        out.append(Row(name=", ".join(v.name for v in combo) or "base",
                       task=(*grid.base.task, *(i for v in combo for i in v.task)),
                       set=(*grid.base.set, *(i for v in combo for i in v.set)), twin=twin,
                       paper=None if source is None else source.paper,
                       paper_std=None if source is None else source.paper_std))
    return out


def expand(grid: GridSpec) -> list[CellSpec]:
    """Every cell (rows x seeds, row-major), each resolved as ``jugglerl train`` resolves its flags and its
    twin as ``jugglerl experiment --twin`` does; ValueError '<grid>: row NAME: ...' on the first bad one."""
    from jugglerl.training.resolve import TrainingRequest, resolve_training
    from jugglerl.twin.config import twin_config_from_dict

    where = str(grid.path)
    cells = []
    params = str(grid.folder / grid.base.params) if grid.base.params else None
    for row in rows(grid):
        try:
            twin = twin_config_from_dict(row.twin)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}: row {row.name!r}: twin: {exc}") from None
        for seed in grid.seeds:
            request = TrainingRequest(preset=grid.base.preset, params=params, profile=grid.base.profile, seed=seed,
                                      num_envs=grid.base.envs, threads=grid.base.threads, recipe=grid.base.recipe,
                                      train_items=row.set, task_items=row.task)
            try:
                training = resolve_training(request)
            except (ValueError, FileNotFoundError) as exc:
                raise ValueError(f"{where}: row {row.name!r}: {exc}") from None
            cells.append(CellSpec(row=row, seed=seed, training=training, twin=twin))
    return cells
