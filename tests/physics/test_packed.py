"""The packed-state step (physics/packed.py) computes what ``make_step`` computes."""

from __future__ import annotations

import pytest
import torch

from jugglerl.params import SimParams
from jugglerl.physics import make_step
from jugglerl.physics.packed import NUM_ROWS, STATE_ROWS, PackedState, events_of, make_packed_step

from .helpers import F64
from .test_compile import FIELDS, _compiler_available, _scenario


def test_pack_and_unpack_round_trip() -> None:
    state, _ = _scenario(SimParams(), 16, F64)
    packed = PackedState.of(state)
    assert packed.rows.shape == (NUM_ROWS, 16) and NUM_ROWS == 29
    assert [name for name, _ in STATE_ROWS] == list(FIELDS)
    back = packed.state()
    for name in FIELDS:
        assert torch.equal(getattr(back, name), getattr(state, name)), name
    assert back.e_sweet is state.e_sweet and back.motor_time_constant is None


def test_eager_packed_step_is_the_eager_step_bit_for_bit() -> None:
    p = SimParams()
    state, commands = _scenario(p, 128, torch.float32, seed=1)
    step, packed_step = make_step(p), make_packed_step(p)
    s, packed, contacts = state, PackedState.of(state), 0
    for cmd in commands:
        s, ev = step(s, cmd)
        packed, pev = packed_step(packed, cmd.T.contiguous())
        unpacked = events_of(pev)
        assert torch.equal(unpacked.contact, ev.contact)
        assert torch.equal(unpacked.relative_speed, ev.relative_speed)
        assert torch.equal(unpacked.world_position, ev.world_position)
        contacts += int(ev.contact.sum())
    assert contacts > 20
    out = packed.state()
    for name in FIELDS:
        assert torch.equal(getattr(out, name), getattr(s, name)), name


def test_packed_step_rejects_wrong_shapes() -> None:
    p = SimParams()
    state, commands = _scenario(p, 8, torch.float32)
    packed = PackedState.of(state)
    fn = make_packed_step(p)
    with pytest.raises(ValueError, match=r"command must have shape \(4, 8\)"):
        fn(packed, commands[0])  # (N, 4) instead of rows
    with pytest.raises(ValueError, match=r"rows must have shape \(29, N\)"):
        fn(PackedState(packed.rows[:28], packed.per_env), commands[0].T.contiguous())


@pytest.mark.skipif(not _compiler_available(), reason="torch.compile on CPU needs a C++ compiler")
@pytest.mark.slow
def test_compiled_packed_step_matches_compiled_make_step() -> None:
    p = SimParams(control_dt=0.01)  # 2 sub-steps: a smaller graph compiles faster, same code paths
    n = 64
    state, commands = _scenario(p, n, torch.float32)
    step, packed_step = make_step(p, compiled=True), make_packed_step(p, compiled=True)
    s, packed, contacts = state, PackedState.of(state), 0
    for cmd in commands:
        s, ev = step(s, cmd)
        packed, pev = packed_step(packed, cmd.T.contiguous())
        assert pev.shape == (p.substeps, 9, n)
        unpacked = events_of(pev)
        assert torch.equal(unpacked.contact, ev.contact)
        assert torch.allclose(unpacked.relative_speed, ev.relative_speed, atol=1e-5)
        contacts += int(ev.contact.sum())
    assert contacts >= 10
    out = packed.state()
    for name in FIELDS:
        a, b = getattr(s, name), getattr(out, name)
        assert torch.allclose(a, b, atol=1e-5 * max(1.0, float(a.abs().max()))), name
