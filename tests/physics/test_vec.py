"""The two vector layouts (``physics/vec.py``): every operation the equations may use gives the same
numbers on a (K, N) rows tensor and on Comps of (N,) tensors, eagerly and under torch.compile."""

from __future__ import annotations

import shutil

import pytest
import torch

from jugglerl.params import SimParams
from jugglerl.physics.consts import consts
from jugglerl.physics.linmap import LinearMap
from jugglerl.physics.vec import Comps, as_rows, cat, outer, stack

F64 = torch.float64
WEIGHT = torch.tensor([[1.0, -1.0, 0.5], [0.0, 0.0, 0.0], [-1.0, 1.0, -0.5], [2.0, 0.0, -1.0]], dtype=F64)
"""A map with +-1 weights, a zero row and a row that negates an earlier one."""
LIN = LinearMap(WEIGHT)


def _all_ops(x, y, s: torch.Tensor, k) -> list:
    """x, y: 3-vectors; s: (N,) tensor; k: a constant 3-vector ((3, 1) tensor or Comps of floats)."""
    pos = x.abs() + 0.5
    return [
        x + y, x - y, x * y, x / pos, -x,
        x * s, s * x, x + s, s + x, x - s, s - x, x / s.exp(), s / pos,
        2.0 * x, x * 2.0, x + 1.0, 1.0 + x, x - 1.0, 1.0 - x, x / 2.0, 3.0 / pos,
        x * k, k * x, k * s, s * k, x + k, x - k, k - x, x / k,
        torch.add(x, y, alpha=0.5), torch.add(x, s), torch.sub(x, y), torch.mul(s, x), torch.div(x, 2.0),
        torch.addcmul(x, y, s), torch.addcmul(x, y, s, value=-0.5), torch.addcmul(k, x, k), torch.addcmul(s, x, y),
        torch.lerp(x, y, 0.3), torch.lerp(x, y, 0.8), torch.lerp(x, y, s.sigmoid()),
        torch.minimum(x, y), torch.maximum(x, y), torch.minimum(x, s), torch.maximum(s, x),
        x.abs(), pos.sqrt(), pos.rsqrt(), x.clamp(-0.5, 0.5), x.clamp(0.0), x.clamp_min(0.1), x.clamp_max(0.1),
        x.flip(0), torch.add(x, y).add_(y, alpha=2.0), torch.add(x, y).add_(k),
        x.amax(0), x.amin(0), torch.linalg.vecdot(x, y, dim=0), torch.linalg.vecdot(x, k, dim=0),
        x[1], x[::2], x[1:], x[:2] * y[1:],
        cat((x, s, y[:2])), cat((s, x)), stack((s, 2.0 * s), like=x), outer(x), outer(y[:2]), LIN(x),
    ]


K = (0.5, -2.0, 1.5)
"""The constant vector: a (3, 1) tensor for rows, Python floats for components (as in ``Consts``)."""


def _inputs(n: int = 64):
    gen = torch.Generator().manual_seed(0)
    x, y = torch.randn(3, n, generator=gen, dtype=F64), torch.randn(3, n, generator=gen, dtype=F64)
    return x, y, torch.randn(n, generator=gen, dtype=F64)


def _rows(x: torch.Tensor, y: torch.Tensor, s: torch.Tensor) -> list[torch.Tensor]:
    return _all_ops(x, y, s, torch.tensor(K, dtype=F64).unsqueeze(-1))


def _components(x: torch.Tensor, y: torch.Tensor, s: torch.Tensor) -> list[torch.Tensor]:
    return [as_rows(o) for o in _all_ops(Comps.of_rows(x), Comps.of_rows(y), s, Comps(K))]


def test_components_match_rows_eagerly() -> None:
    rows = _rows(*_inputs())
    comps = _components(*_inputs())
    assert len(rows) == len(comps)
    for i, (a, b) in enumerate(zip(rows, comps, strict=True)):
        assert a.shape == b.shape, i
        assert torch.allclose(a, b, rtol=1e-12, atol=1e-12), i


HAS_COMPILER = any(shutil.which(c) for c in ("gcc", "g++", "cc"))


@pytest.mark.skipif(not HAS_COMPILER, reason="torch.compile on CPU needs a C++ compiler")
@pytest.mark.slow
def test_components_compile_to_the_same_numbers() -> None:
    """Dynamo traces Comps (including ``tensor * comps`` through ``__torch_function__``) in one graph."""
    rows = _rows(*_inputs())
    compiled = torch.compile(_components, fullgraph=True, dynamic=False)(*_inputs())
    for i, (a, b) in enumerate(zip(rows, compiled, strict=True)):
        assert torch.allclose(a, b, rtol=1e-10, atol=1e-10), i


def test_unsupported_operations_name_themselves() -> None:
    x = Comps.of_rows(torch.ones(3, 4))
    with pytest.raises(TypeError, match="exp"):
        torch.exp(x)
    with pytest.raises(TypeError, match="dim=0"):
        torch.linalg.vecdot(x, x, dim=-1)
    with pytest.raises(TypeError, match="component dimension"):
        x.amax(1)


def test_linear_map_reuses_negated_rows() -> None:
    assert LIN.negated == {2: 0}


def test_component_constants_equal_the_rows_constants() -> None:
    c = consts(SimParams(), torch.device("cpu"), F64)
    comps = c.components
    assert comps is not None and comps.components is None
    for name in ("spin", "spin_half", "gyro_inv_j", "gravity_dt", "gravity", "inertia", "inv_inertia_xy"):
        rows, floats = getattr(c, name), getattr(comps, name)
        assert rows.shape == (len(floats), 1), name
        assert rows.flatten().tolist() == list(floats), name
    for name in ("pid_mix", "wrench", "quat_from_outer", "quat_mul"):
        assert getattr(c, name) is getattr(comps, name)
