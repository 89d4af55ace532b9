"""Device-name validation shared by the simulator, the benchmark and the training commands."""

from __future__ import annotations

import torch

VALID_DEVICES = ("cpu", "cuda", "cuda:N", "auto")
"""Accepted spellings of a device name (``cuda:N`` for a numbered GPU; ``auto``: CUDA if present)."""


def resolve_device(name: str) -> torch.device:
    """``"cpu" | "cuda" | "cuda:N" | "auto"`` -> :class:`torch.device`.

    Raises ``ValueError`` naming the valid choices for an unknown name, and for a CUDA device when
    CUDA is not available (or the index is out of range).
    """
    if not isinstance(name, str):
        raise ValueError(f"device must be a string, one of {', '.join(VALID_DEVICES)} (got {name!r})")
    key = name.strip().lower()
    if key == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if key == "cpu":
        return torch.device("cpu")
    if key == "cuda" or key.startswith("cuda:"):
        index_text = key[5:] if key.startswith("cuda:") else ""
        if index_text and not index_text.isdigit():
            raise ValueError(f"device {name!r} is not valid; choose one of {', '.join(VALID_DEVICES)}")
        if not torch.cuda.is_available():
            raise ValueError(f"device {name!r} requested but CUDA is not available; use 'cpu' or 'auto'")
        if index_text and int(index_text) >= torch.cuda.device_count():
            raise ValueError(
                f"device {name!r}: only {torch.cuda.device_count()} CUDA device(s) are visible "
                f"(valid: cuda:0..cuda:{torch.cuda.device_count() - 1})"
            )
        return torch.device(key)
    raise ValueError(f"unknown device {name!r}; valid choices: {', '.join(VALID_DEVICES)}")
