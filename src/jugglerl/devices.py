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


ENV_BYTES = 8192
"""Upper estimate of the memory one simulated env needs while it is stepped (state, task
bookkeeping, temporaries of one step; measured ~3 kB on CPU, see ``tests/test_devices.py``)."""


def available_memory(device: torch.device | str) -> int | None:
    """Bytes that can still be allocated on ``device`` (CPU: MemAvailable; CUDA: free memory), None if unknown."""
    dev = torch.device(device)
    if dev.type == "cuda":
        free, _total = torch.cuda.mem_get_info(dev)
        return int(free)
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        import os

        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(count: int, bytes_each: int, device: torch.device | str, what: str) -> None:
    """ValueError naming ``what`` if ``count`` items of ``bytes_each`` bytes would not fit on ``device``
    (checked up front, so an impossible batch fails at once instead of crashing the allocator)."""
    need = int(count) * int(bytes_each)
    free = available_memory(device)
    if free is not None and need > free:
        raise ValueError(f"{what} = {count} needs about {need / 2**30:.1f} GiB on {torch.device(device)}, "
                         f"only {free / 2**30:.1f} GiB available; use fewer")
