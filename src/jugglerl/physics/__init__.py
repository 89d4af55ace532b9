"""Batched quadrotor + ball + racket physics: pure functions on :class:`SimState`.

The names below are loaded on first use, so importing a leaf module (``physics.rotations``,
``physics.state``) does not load the simulator (the deployment runtime relies on that).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from jugglerl.physics.sim import make_step, reset, step
    from jugglerl.physics.state import ContactEvents, SimState

__all__ = ["ContactEvents", "SimState", "make_step", "reset", "step"]
_HOME = {"make_step": "sim", "reset": "sim", "step": "sim", "ContactEvents": "state", "SimState": "state"}


def __getattr__(name: str) -> Any:
    if name in _HOME:
        return getattr(importlib.import_module(f"jugglerl.physics.{_HOME[name]}"), name)
    raise AttributeError(f"module 'jugglerl.physics' has no attribute {name!r}")
