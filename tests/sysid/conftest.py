"""Synthetic SysID logs shared by the tests (seeded, so deterministic), generated once per session."""

from __future__ import annotations

import pytest
import torch

from jugglerl.sysid.synth import SynthConfig, synth_log
from jugglerl.task.config import TaskConfig

SEGMENTS = {"hover": 4, "step": 4, "drop": 80, "throw": 8}
"""Segments per kind: the `jugglerl sysid synth` defaults."""


@pytest.fixture(scope="session")
def true_params():
    """The known parameters the logs are simulated with: paper values, racket annulus out to 10 cm."""
    return TaskConfig.preset("twin").sim


@pytest.fixture(scope="session")
def synth_logs(true_params):
    """kind -> Log with 1 mm mocap noise at 120 Hz and 2 % dropouts (seed 0)."""
    torch.set_num_threads(1)
    return {kind: synth_log(true_params, SynthConfig(kind=kind, segments=n, seed=0)) for kind, n in SEGMENTS.items()}
