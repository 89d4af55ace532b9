"""Export a policy to ONNX, with its observation normaliser and the deterministic action baked in.

The ONNX graph maps ``obs`` (N, D) float32 (the observation of ``jugglerl.task.observations``, D one of
``OBS_WIDTHS``: ``POLICY_OBS_DIM`` = 24, 26 with the bounce features of ``jugglerl.task.bounce_memory``, 28 with
its apex features too) to
``action`` (N, 4) float32 in [-1, 1]: normalise -> MLP -> mean action -> clip. It is written with a
pinned opset and carries metadata (``metadata_props``) that the runtime checks at start-up:

==================== ==========================================================================
key                  value
==================== ==========================================================================
jugglerl_format      ``EXPORT_FORMAT``
obs_layout           JSON list of the D observation names, in order
action_mapping       JSON: formula, thrust_max_acc (m/s^2), mass (kg), rate_max (rad/s)
preset               task preset the policy was trained for
train_config_hash    sha256 of the policy file's task config and train info (canonical JSON)
source               path of the policy file it came from
==================== ==========================================================================

The policy is loaded through :func:`jugglerl.training.checkpoints.load_policy` (the one loader).
"""

from __future__ import annotations

import hashlib
import json
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from jugglerl.registry import portable_path
from jugglerl.task.bounce_memory import observation_names
from jugglerl.task.config import TaskConfig
from jugglerl.task.interface import ACTION_DIM, OBSERVATION_FEATURES, action_mapping

EXPORT_FORMAT = "jugglerl-onnx-1"
OBS_WIDTHS = tuple(OBSERVATION_FEATURES)
"""Observation widths a policy may take (from ``task.interface``; = ``training.checkpoints.OBS_DIMS``, which
the runtime does not import: it would load the training stack)."""
INPUT_NAME = "obs"
OUTPUT_NAME = "action"


@dataclass(frozen=True)
class ExportConfig:
    """How a policy is exported to ONNX."""

    opset: int = 18
    """ONNX opset the graph is written with (pinned; onnxruntime >= 1.16 runs 18)."""
    dynamic_batch: bool = True
    """Leave the batch dimension symbolic (the runtime uses batch 1)."""

    def __post_init__(self) -> None:
        if not 13 <= self.opset <= 21:
            raise ValueError(f"ExportConfig.opset must be in [13, 21] (got {self.opset})")


class _ExportedPolicy(torch.nn.Module):
    """obs (N, D) -> normaliser -> MLP -> deterministic action -> clip to [-1, 1]."""

    def __init__(self, policy: torch.nn.Module) -> None:
        super().__init__()
        self.core = policy.actor.as_onnx(verbose=False)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.core(obs).clamp(-1.0, 1.0)


def config_hash(policy_meta: dict) -> str:
    """sha256 (hex) of a policy's task config and training info, as canonical JSON."""
    blob = {"preset": policy_meta.get("preset"), "info": policy_meta.get("info", {}),
            "task": policy_meta.get("task")}
    text = json.dumps(blob, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


def export_onnx(checkpoint: str | Path, out: Path, preset: str = "real", cfg: ExportConfig | None = None) -> dict:
    """Export ``checkpoint`` (anything ``load_policy`` takes) to ``out``; returns the metadata written."""
    import onnx

    from jugglerl.training.checkpoints import load_policy

    cfg = cfg or ExportConfig()
    if Path(out).is_dir():
        raise ValueError(f"--out {out} is a directory; give the .onnx file to write")
    policy = load_policy(checkpoint, preset=preset, device="cpu")
    task = TaskConfig.preset(policy.meta.get("preset") or preset)
    module = _ExportedPolicy(policy).eval()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    dummy = torch.zeros(1, policy.obs_dim)
    dyn = {INPUT_NAME: {0: "batch"}, OUTPUT_NAME: {0: "batch"}} if cfg.dynamic_batch else None
    # the TorchScript exporter (dynamo=False): deterministic and fast for an MLP; its deprecation notice is muted
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        torch.onnx.export(module, (dummy,), str(out), input_names=[INPUT_NAME], output_names=[OUTPUT_NAME],
                          opset_version=cfg.opset, dynamic_axes=dyn, dynamo=False)
    meta = {
        "jugglerl_format": EXPORT_FORMAT,
        "obs_layout": json.dumps(observation_names(policy.bounce_features, policy.apex_features)),
        "action_mapping": json.dumps(action_mapping(task, policy.meta.get("task"))),
        "preset": str(task.name),
        "train_config_hash": config_hash(policy.meta),
        "source": str(portable_path(policy.meta.get("path"))),
    }
    model = onnx.load(str(out))
    del model.metadata_props[:]
    for k, v in meta.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = k, v
    onnx.checker.check_model(model)
    onnx.save(model, str(out))
    return meta


class OnnxPolicy:
    """A policy.onnx loaded for inference with onnxruntime (one thread, CPU).

    Start-up checks: the file exists, is an ONNX model exported by :func:`export_onnx`, has input
    ``obs`` of a width in ``OBS_WIDTHS`` and output ``action`` of width ``ACTION_DIM``, and its
    observation layout equals this version's for that width. Any mismatch raises ``ValueError`` /
    ``FileNotFoundError`` naming what is wrong.
    """

    def __init__(self, path: str | Path, threads: int = 1) -> None:
        import onnxruntime as ort

        path = Path(path)
        if not path.exists():
            raise FileNotFoundError(f"policy file not found: {path}")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = threads
        opts.inter_op_num_threads = 1
        try:
            self.session = ort.InferenceSession(str(path), sess_options=opts, providers=["CPUExecutionProvider"])
        except Exception as exc:
            raise ValueError(f"{path} is not a loadable ONNX model: {type(exc).__name__}: {exc}") from None
        inputs, outputs = self.session.get_inputs(), self.session.get_outputs()
        if len(inputs) != 1 or inputs[0].name != INPUT_NAME:
            raise ValueError(f"{path}: expected one input named {INPUT_NAME!r}, got {[i.name for i in inputs]}")
        width = inputs[0].shape[-1]
        if width not in OBS_WIDTHS:
            raise ValueError(f"{path}: input {INPUT_NAME!r} has width {width}; this runtime builds "
                             f"{' or '.join(f'{w}-d' for w in OBS_WIDTHS)} observations")
        if len(outputs) != 1 or outputs[0].name != OUTPUT_NAME or outputs[0].shape[-1] != ACTION_DIM:
            raise ValueError(f"{path}: expected one output {OUTPUT_NAME!r} of width {ACTION_DIM}, got "
                             f"{[(o.name, o.shape) for o in outputs]}")
        self.meta = dict(self.session.get_modelmeta().custom_metadata_map)
        if self.meta.get("jugglerl_format") != EXPORT_FORMAT:
            raise ValueError(f"{path}: not exported by `jugglerl export` (format "
                             f"{self.meta.get('jugglerl_format')!r}, expected {EXPORT_FORMAT!r})")
        if json.loads(self.meta.get("obs_layout", "[]")) != observation_names(*OBSERVATION_FEATURES[width]):
            raise ValueError(f"{path}: observation layout differs from this version's {width}-d layout")
        self.path = path
        self.obs_dim = int(width)

    @property
    def bounce_features(self) -> bool:
        """The policy needs the bounce-memory features (26-d or 28-d)."""
        return OBSERVATION_FEATURES[self.obs_dim][0]

    @property
    def apex_features(self) -> bool:
        """The policy needs the apex features too (28-d)."""
        return OBSERVATION_FEATURES[self.obs_dim][1]

    @property
    def preset(self) -> str:
        return self.meta.get("preset", "real")

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """(N, D) float32 observations -> (N, 4) float32 actions in [-1, 1]."""
        return self.session.run(None, {INPUT_NAME: np.ascontiguousarray(obs, dtype=np.float32)})[0]
