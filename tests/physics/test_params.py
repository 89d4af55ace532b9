"""Invalid parameters and inputs raise ValueError naming the field and the allowed range."""

from __future__ import annotations

import pytest
import torch

from jugglerl.devices import resolve_device
from jugglerl.params import BallParams, QuadParams, RacketParams, RateControllerParams, SimParams, from_dict
from jugglerl.physics import reset, step


@pytest.mark.parametrize(
    ("cls", "kwargs", "field"),
    [
        (QuadParams, {"mass": 0.0}, "mass"),
        (QuadParams, {"mass": -1.0}, "mass"),
        (QuadParams, {"inertia": (5e-3, 0.0, 7e-3)}, "inertia"),
        (QuadParams, {"inertia": (5e-3, 5e-3)}, "inertia"),
        (QuadParams, {"motor_time_constant": 0.0}, "motor_time_constant"),
        (QuadParams, {"omega_max": float("nan")}, "omega_max"),
        (BallParams, {"mass": 0.0}, "mass"),
        (BallParams, {"radius": -0.02}, "radius"),
        (RacketParams, {"e_sweet": 1.2}, "e_sweet"),
        (RacketParams, {"e_outer": -0.1}, "e_outer"),
        (RacketParams, {"sweet_radius": 0.06, "outer_radius": 0.055}, "sweet_radius"),
        (RacketParams, {"friction": -0.5}, "friction"),
        (RateControllerParams, {"kp": (1.0, 2.0)}, "kp"),
        (RateControllerParams, {"rate_filter_alpha": 0.0}, "rate_filter_alpha"),
        (SimParams, {"dt": 0.003}, "dt"),
        (SimParams, {"dt": 0.03}, "dt"),
        (SimParams, {"dt": -0.005}, "dt"),
    ],
)
def test_invalid_params_name_the_field(cls: type, kwargs: dict, field: str) -> None:
    with pytest.raises(ValueError, match=field):
        cls(**kwargs)


def test_error_message_states_the_allowed_range() -> None:
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        RacketParams(e_sweet=1.5)
    with pytest.raises(ValueError, match="> 0"):
        QuadParams(mass=0.0)
    with pytest.raises(ValueError, match="integer number of sub-steps"):
        SimParams(dt=0.007)


def test_valid_configurations() -> None:
    assert SimParams().substeps == 4
    assert SimParams(dt=0.002).substeps == 10
    assert SimParams(dt=0.02).substeps == 1
    RacketParams(sweet_radius=0.03, outer_radius=0.055, e_sweet=0.82, e_outer=0.64)
    RacketParams(e_sweet=0.0, e_outer=1.0)


def test_from_dict_rejects_unknown_fields() -> None:
    with pytest.raises(ValueError, match="unknown"):
        from_dict(SimParams, {"quad": {"mas": 1.0}})
    assert from_dict(SimParams, {"quad": {"mass": 1.2}, "dt": 0.01}).quad.mass == 1.2


def test_unknown_device_lists_choices() -> None:
    assert resolve_device("cpu") == torch.device("cpu")
    assert resolve_device("auto").type in ("cpu", "cuda")
    with pytest.raises(ValueError, match="valid choices: cpu, cuda"):
        resolve_device("tpu")
    with pytest.raises(ValueError, match="not valid"):
        resolve_device("cuda:x")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="CUDA is not available"):
            resolve_device("cuda")


def test_bad_reset_and_step_inputs() -> None:
    p = SimParams()
    pos = torch.zeros(4, 3)
    with pytest.raises(ValueError, match="pos"):
        reset(p, torch.zeros(4, 2), pos)
    with pytest.raises(ValueError, match="ball_pos"):
        reset(p, pos, torch.zeros(3, 3))
    with pytest.raises(ValueError, match="e_sweet"):
        reset(p, pos, pos, e_sweet=1.5)
    with pytest.raises(ValueError, match="ball_mass"):
        reset(p, pos, pos, ball_mass=0.0)
    with pytest.raises(ValueError, match=r"shape \(4,\)"):
        reset(p, pos, pos, e_outer=torch.full((3,), 0.5))
    state = reset(p, pos, pos)
    with pytest.raises(ValueError, match="command"):
        step(state, torch.zeros(4, 3), p)
