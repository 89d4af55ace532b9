"""The one policy loader, used by every command (eval, play, baseline comparison, export).

A *policy file* (``policy.pt``) holds the actor's weights with its observation normaliser, the
architecture needed to rebuild it, and metadata (task preset, the exact train command, seed, wall
time, machine). ``load_policy("default", preset)`` picks the policy shipped in the package for the
preset; a path to ``policy.pt`` or to a training checkpoint ``model_*.pt`` inside a run folder works
too. Failures raise ``FileNotFoundError`` / ``ValueError`` with a one-line reason.

Every field is checked before the network is built (:func:`check_policy_blob`): ``obs_dim`` one of
:data:`OBS_DIMS`, ``hidden_dims`` 1 to :data:`MAX_HIDDEN_LAYERS` integers in [1, :data:`MAX_HIDDEN_DIM`] with
at most :data:`MAX_PARAMETERS` weights in all, an activation rsl_rl knows, the weights a mapping of names to
tensors that are all finite (a NaN or inf weight, e.g. from a diverged run, is refused naming the tensor).

Loading is safe: every ``.pt`` file is read with ``torch.load(weights_only=True)``, whose unpickler
builds only tensors and plain data (dict, list, tuple, str, numbers, None) and refuses anything else,
so a crafted checkpoint cannot run code; the metadata is written as JSON-compatible plain data and
run configs are read with :func:`jugglerl.yaml_file.read_yaml_mapping` (size, alias and depth limits;
:func:`read_run_config`).
"""

from __future__ import annotations

import json
import pickle
import re
from importlib import resources
from pathlib import Path

import torch
from rsl_rl.models import MLPModel
from tensordict import TensorDict

from jugglerl.task.interface import ACTION_DIM, OBSERVATION_FEATURES, POLICY_OBS_DIM, observation_width
from jugglerl.training.config import MAX_HIDDEN_DIM, MAX_HIDDEN_LAYERS

OBS_DIMS = tuple(OBSERVATION_FEATURES)
"""Observation widths a policy file may declare: the paper's 24, 26 with the bounce features, 28 with the
apex features too (``task.interface.OBSERVATION_FEATURES``)."""

FORMAT = "jugglerl-policy-1"
MAX_CONFIG_BYTES = 1_000_000
"""Largest run config.yaml read (a real one is a few kB)."""
SHIPPED = {"real": "real.pt", "paper-sim": "paper-sim.pt", "twin": "real.pt"}
"""Preset -> shipped policy file in jugglerl/training/policies/."""
MAX_PARAMETERS = 20_000_000
"""Most actor weights a policy file may declare (80 MB in float32; the shipped policies have about 6,000)."""
MAX_CHECKPOINT_BYTES = 1 << 30
"""Largest policy or training checkpoint file read (a policy.pt is about 30 kB)."""
ACTIVATIONS = ("elu", "selu", "relu", "crelu", "lrelu", "tanh", "sigmoid", "softplus", "gelu", "swish", "mish",
               "identity")
"""Activation names rsl_rl's MLP builds (``rsl_rl.utils.resolve_nn_activation``)."""


class Policy(torch.nn.Module):
    """Deterministic policy: (N, D) observations -> (N, 4) actions in [-1, 1] (D = 24, 26 with the
    bounce features, 28 with the apex features too; see :meth:`observation_overrides`)."""

    def __init__(self, hidden_dims: list[int], activation: str, obs_dim: int = POLICY_OBS_DIM,
                 meta: dict | None = None) -> None:
        super().__init__()
        dummy = TensorDict({"policy": torch.zeros(1, obs_dim)}, batch_size=[1])
        self.actor = MLPModel(dummy, {"actor": ["policy"]}, "actor", ACTION_DIM, hidden_dims=hidden_dims,
                              activation=activation, obs_normalization=True,
                              distribution_cfg={"class_name": "GaussianDistribution", "init_std": 1.0})
        self.obs_dim = obs_dim
        self.hidden_dims = list(hidden_dims)
        self.activation = activation
        self.meta = meta or {}

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        td = TensorDict({"policy": obs}, batch_size=[obs.shape[0]])
        return self.actor(td).clamp(-1.0, 1.0)

    @torch.no_grad()
    def act(self, obs: torch.Tensor) -> torch.Tensor:
        """Controller interface: observation (N, D) -> action (N, 4)."""
        return self.forward(obs)

    @property
    def bounce_features(self) -> bool:
        """The policy was trained on the observation with the bounce features (26-d or 28-d)."""
        return OBSERVATION_FEATURES[self.obs_dim][0]

    @property
    def apex_features(self) -> bool:
        """The policy was trained on the observation with the apex features too (28-d)."""
        return OBSERVATION_FEATURES[self.obs_dim][1]

    def observation_overrides(self) -> dict:
        """Task observation settings this policy needs (see controllers.task_for_controller)."""
        return {"bounce_features": self.bounce_features, "apex_features": self.apex_features}


def save_policy(path: Path, runner, cfg, task, info: dict) -> None:
    """Write a policy file from a trained runner (see module docstring)."""
    from jugglerl.params import to_dict

    actor_state = {k: v.detach().cpu() for k, v in runner.alg.get_policy().state_dict().items()}
    blob = {
        "format": FORMAT,
        "actor_state_dict": actor_state,
        # metadata: JSON-compatible plain data only (loadable with weights_only=True)
        **json.loads(json.dumps({
            "hidden_dims": list(cfg.hidden_dims),
            "activation": cfg.activation,
            "obs_dim": task.policy_obs_dim,
            "preset": task.name,
            "info": info,
            "task": to_dict(task),
        })),
    }
    tmp = Path(str(path) + ".tmp")
    torch.save(blob, tmp)
    tmp.replace(path)


def shipped_policy_path(preset: str) -> Path:
    if preset not in SHIPPED:
        raise ValueError(f"no shipped policy for preset {preset!r}; valid: {', '.join(sorted(SHIPPED))}")
    return Path(str(resources.files("jugglerl.training") / "policies" / SHIPPED[preset]))


def safe_torch_load(path: Path, what: str = "checkpoint", device: str | torch.device = "cpu"):
    """``torch.load(path, weights_only=True)``; ValueError naming ``path`` if it is truncated, not a
    torch file, or holds anything but tensors and plain data (such a file is never unpickled)."""
    try:
        return torch.load(path, map_location=device, weights_only=True)
    except pickle.UnpicklingError as exc:
        text = str(exc)
        found = re.search(r"[^\n]*\bGLOBAL\b[^\n]*", text, flags=re.IGNORECASE)
        if found is None:  # not a pickle torch understands: corrupt or truncated
            raise ValueError(f"cannot read {what} {path}: not a torch checkpoint, or truncated") from None
        name = found.group(0).strip().rstrip(" .")
        raise ValueError(f"refusing to load {what} {path}: it holds Python objects other than tensors and plain "
                         f"data, which could run code ({name[:120]})") from None
    except Exception as exc:  # truncated / corrupt / not a torch file
        raise ValueError(f"cannot read {what} {path}: {type(exc).__name__}: {str(exc)[:200]}") from None


def read_run_config(path: Path) -> dict:
    """A run's ``config.yaml``, checked: size-limited, no YAML aliases, and complete (the sections a
    resume or a training checkpoint needs). ValueError naming the problem."""
    from jugglerl.yaml_file import read_yaml_mapping

    path = Path(path)
    meta = read_yaml_mapping(path, "run config", max_bytes=MAX_CONFIG_BYTES)
    missing = [k for k in ("command", "seed", "train", "task") if not isinstance(meta, dict) or k not in meta]
    if not missing:
        missing = [f"train.{k}" for k in ("hidden_dims", "activation", "num_envs")
                   if not isinstance(meta["train"], dict) or k not in meta["train"]]
        missing += [] if isinstance(meta["task"], dict) and "name" in meta["task"] else ["task.name"]
    if missing:
        raise ValueError(f"{path} is incomplete (truncated?): missing {', '.join(missing)}")
    return meta


def _from_training_checkpoint(path: Path, blob: dict) -> dict:
    """A run's model_*.pt -> policy blob, using the run's config.yaml for the architecture."""
    cfg_file = path.parent / "config.yaml"
    if not cfg_file.exists():
        raise ValueError(f"{path} is a training checkpoint but {cfg_file} (its run config) is missing")
    meta = read_run_config(cfg_file)
    actor = blob["actor_state_dict"]
    if not isinstance(actor, dict):
        raise ValueError(f"{path}: field actor_state_dict must be a mapping of names to tensors "
                         f"(got {type(actor).__name__})")
    state = {k.removeprefix("actor.") if isinstance(k, str) else k: v for k, v in actor.items()}
    return {"format": FORMAT, "actor_state_dict": state, "hidden_dims": meta["train"]["hidden_dims"],
            "activation": meta["train"]["activation"],
            "obs_dim": observation_width(bool(meta["task"].get("bounce_features")),
                                         bool(meta["task"].get("apex_features"))),
            "preset": meta["task"]["name"], "info": {"command": meta.get("command"), "seed": meta.get("seed")}}


def actor_parameters(obs_dim: int, hidden_dims: list[int]) -> int:
    """Weights and biases of the actor MLP obs_dim -> hidden_dims -> ACTION_DIM."""
    sizes = [obs_dim, *hidden_dims, ACTION_DIM]
    return sum((a + 1) * b for a, b in zip(sizes, sizes[1:], strict=False))


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def check_policy_blob(blob: dict, source: str) -> None:
    """ValueError naming ``source`` and the field unless ``blob`` declares a network this version builds, of
    bounded size, with finite weights. Runs before any network is allocated (see the module docstring)."""
    missing = [k for k in ("obs_dim", "hidden_dims", "activation", "actor_state_dict") if k not in blob]
    if missing:
        raise ValueError(f"{source}: missing field(s) {', '.join(missing)} (not a complete jugglerl policy)")
    obs_dim, dims, activation = blob["obs_dim"], blob["hidden_dims"], blob["activation"]
    if not _is_int(obs_dim):
        raise ValueError(f"{source}: field obs_dim must be an integer, {' or '.join(map(str, OBS_DIMS))} "
                         f"(got {repr(obs_dim)[:40]})")
    if obs_dim not in OBS_DIMS:
        raise ValueError(f"{source} expects {obs_dim}-d observations (field obs_dim); this version builds "
                         f"{' or '.join(map(str, OBS_DIMS))}")
    if (not isinstance(dims, (list, tuple)) or not 1 <= len(dims) <= MAX_HIDDEN_LAYERS
            or not all(_is_int(d) and 1 <= d <= MAX_HIDDEN_DIM for d in dims)):
        raise ValueError(f"{source}: field hidden_dims must be a list of 1 to {MAX_HIDDEN_LAYERS} layer widths, "
                         f"integers in [1, {MAX_HIDDEN_DIM}] (got {repr(dims)[:80]})")
    n_params = actor_parameters(obs_dim, list(dims))
    if n_params > MAX_PARAMETERS:
        raise ValueError(f"{source}: field hidden_dims {list(dims)} declares {n_params:,} weights; a policy has at "
                         f"most {MAX_PARAMETERS:,}")
    if not isinstance(activation, str) or activation.lower() not in ACTIVATIONS:
        raise ValueError(f"{source}: field activation must be one of {', '.join(ACTIVATIONS)} "
                         f"(got {repr(activation)[:40]})")
    for key, kinds in (("preset", (str, type(None))), ("info", (dict,)), ("task", (dict, type(None)))):
        if key in blob and not isinstance(blob[key], kinds):
            raise ValueError(f"{source}: field {key} must be a {' or '.join(k.__name__ for k in kinds)} "
                             f"(got {type(blob[key]).__name__})")
    state = blob["actor_state_dict"]
    if not isinstance(state, dict) or not state:
        raise ValueError(f"{source}: field actor_state_dict must be a non-empty mapping of names to tensors "
                         f"(got {type(state).__name__})")
    for name, value in state.items():
        if not isinstance(name, str) or not isinstance(value, torch.Tensor):
            raise ValueError(f"{source}: actor_state_dict entry {repr(name)[:60]} is a {type(value).__name__}, "
                             f"not a tensor")
        if value.is_floating_point() and not bool(torch.isfinite(value).all()):
            bad = int((~torch.isfinite(value)).sum())
            raise ValueError(f"{source}: tensor {name} holds {bad} non-finite value(s) (NaN or inf); the "
                             f"checkpoint is corrupt or its training diverged")


def load_policy(spec: str | Path = "default", preset: str = "real", device: str | torch.device = "cpu") -> Policy:
    """Load a policy: ``"default"`` (shipped for ``preset``), a ``policy.pt`` or a run's ``model_*.pt``."""
    path = shipped_policy_path(preset) if str(spec) == "default" else Path(spec)
    try:
        exists, is_dir = path.exists(), path.is_dir()
        size = path.stat().st_size if exists and not is_dir else 0
    except OSError as exc:  # e.g. a file name longer than the file system takes
        raise ValueError(f"cannot read checkpoint {str(path)[:80]}: {exc.strerror or exc}") from None
    if not exists:
        hint = " (the package ships no policy for it yet)" if str(spec) == "default" else ""
        raise FileNotFoundError(f"checkpoint not found: {path}{hint}")
    if is_dir:
        raise ValueError(f"checkpoint {path} is a folder; give its policy.pt (or a model_*.pt)")
    if size > MAX_CHECKPOINT_BYTES:
        raise ValueError(f"checkpoint {path}: {size:,} bytes; a policy or training checkpoint is at most "
                         f"{MAX_CHECKPOINT_BYTES:,}")
    blob = safe_torch_load(path)
    if not isinstance(blob, dict):
        raise ValueError(f"{path} is not a jugglerl policy or checkpoint")
    source = str(path)
    if blob.get("format") != FORMAT:
        if "actor_state_dict" in blob and "optimizer_state_dict" in blob:
            blob = _from_training_checkpoint(path, blob)
            source = f"{path} (architecture from {path.parent / 'config.yaml'})"
        else:
            raise ValueError(f"{path} is not a jugglerl policy (format {str(blob.get('format'))[:40]!r})")
    check_policy_blob(blob, source)
    policy = Policy(list(blob["hidden_dims"]), blob["activation"], blob["obs_dim"],
                    meta={"preset": blob.get("preset"), "info": blob.get("info", {}), "path": str(path),
                          "task": blob.get("task")})
    try:
        policy.actor.load_state_dict(blob["actor_state_dict"], strict=True)
    except RuntimeError as exc:
        first = str(exc).splitlines()[1].strip() if len(str(exc).splitlines()) > 1 else str(exc)
        raise ValueError(f"{path} does not match its declared network: {first}") from None
    return policy.to(device).eval()
