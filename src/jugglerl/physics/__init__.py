"""Batched quadrotor + ball + racket physics: pure functions on :class:`SimState`."""

from jugglerl.physics.sim import make_step, reset, step
from jugglerl.physics.state import ContactEvents, SimState

__all__ = ["ContactEvents", "SimState", "make_step", "reset", "step"]
