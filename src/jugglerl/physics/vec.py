"""The two layouts the physics equations run on, so that each equation is written once.

Every vector quantity of the simulator is stored component-major: a K-vector field over N envs is K
rows of N values. The equation functions (``rate_controller``, ``quadrotor``, ``rotations``,
``ball``, ``racket``) accept either form of those rows:

* **rows tensor** -- one contiguous (K, N) tensor (the eager step): an op covers all K components
  at once, and the linear maps are one GEMM each (few, large ops; fastest eagerly).
* :class:`Comps` -- a tuple of K separate (N,) tensors (the compiled step): every op is on (N,)
  tensors, so Inductor fuses a whole control step into one loop over the envs, with the
  intermediates in registers, instead of materialising (3, N)/(4, N)/(9, N) buffers between
  differently shaped loops.

Written for both, an equation uses only what the two share:

* ``v[i]`` is component i, an (N,) tensor; ``v[a:b:s]`` is a vector of those components;
* arithmetic (``+ - * /``, unary ``-``) with vectors of the same K, (N,) tensors (broadcast to every
  component) and Python floats; ``torch.add`` / ``sub`` / ``mul`` / ``div`` / ``addcmul`` / ``lerp`` /
  ``minimum`` / ``maximum`` and ``torch.linalg.vecdot(a, b, dim=0)`` (sum over the components);
* the methods ``abs``, ``sqrt``, ``rsqrt``, ``clamp``, ``clamp_min``, ``clamp_max``, ``flip(0)``,
  ``amax(0)`` / ``amin(0)`` (over the components) and ``add_`` (see :meth:`Comps.add_`);
* :func:`cat`, :func:`stack`, :func:`outer` and :func:`as_rows` from this module, and
  :class:`~jugglerl.physics.linmap.LinearMap` for constant matrices;
* constants: (K, 1) tensors for rows, :class:`Comps` of Python floats for components
  (:func:`jugglerl.physics.consts.consts` builds both sets).

:class:`Comps` implements the torch functions through ``__torch_function__``, which ``torch.compile``
traces (it is how ``tensor * comps`` reaches :class:`Comps` under Dynamo, which does not fall back
to reflected operators for tensors); anything else raises ``TypeError`` naming the function.
``tests/physics/test_vec.py`` checks every listed operation against the rows result, eagerly and
compiled.
"""

from __future__ import annotations

from collections.abc import Callable, Iterable, Sequence
from typing import Any

import torch

Vec = Any
"""A vector in either layout: a (K, N) rows tensor or a :class:`Comps` of K (N,) tensors (or floats)."""


def _is_float(x: object) -> bool:
    return type(x) is float


def _add(a: Any, b: Any, alpha: float = 1.0) -> Any:
    if alpha == -1.0:
        return _sub(a, b)
    if alpha != 1.0:
        b = _mul(b, alpha)
    if _is_float(b) and b == 0.0:
        return a
    if _is_float(a) and a == 0.0:
        return b
    return a + b


def _sub(a: Any, b: Any, alpha: float = 1.0) -> Any:
    if alpha != 1.0:
        b = _mul(b, alpha)
    if _is_float(b) and b == 0.0:
        return a
    if _is_float(a) and a == 0.0:
        return -b
    return a - b


def _mul(a: Any, b: Any) -> Any:
    if _is_float(b) and b == 1.0:
        return a
    if _is_float(a) and a == 1.0:
        return b
    if _is_float(b) and b == -1.0:
        return -a
    if _is_float(a) and a == -1.0:
        return -b
    return a * b


def _div(a: Any, b: Any) -> Any:
    return a if _is_float(b) and b == 1.0 else a / b


def _addcmul(a: Any, b: Any, c: Any, value: float = 1.0) -> Any:
    """a + value b c; a Python-float factor is folded into ``value`` (one multiply), and a negative
    factor becomes a subtraction."""
    if _is_float(c):
        b, c = c, b
    if _is_float(b):
        k = b * value
        return _sub(a, _mul(c, -k)) if k < 0.0 else _add(a, _mul(c, k))
    prod = _mul(b, c)
    return _sub(a, _mul(prod, -value)) if value < 0.0 else _add(a, _mul(prod, value))


def _lerp(a: Any, b: Any, w: Any) -> Any:
    if isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor):
        return torch.lerp(a, b, w)
    return a + (b - a) * w


def _minimum(a: Any, b: Any) -> Any:
    if isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor):
        return torch.minimum(a, b)
    return a.clamp_max(b) if isinstance(a, torch.Tensor) else b.clamp_max(a)


def _maximum(a: Any, b: Any) -> Any:
    if isinstance(a, torch.Tensor) and isinstance(b, torch.Tensor):
        return torch.maximum(a, b)
    return a.clamp_min(b) if isinstance(a, torch.Tensor) else b.clamp_min(a)


def _swap(fn: Callable) -> Callable:
    return lambda a, b: fn(b, a)


_OPERATORS = {"add": _add, "sub": _sub, "mul": _mul, "div": _div}


def _element_functions() -> dict[Callable, Callable]:
    """torch functions and Tensor methods -> the function applied to each component."""
    table: dict[Callable, Callable] = {}
    for name, fn in _OPERATORS.items():
        for owner in (torch, torch.Tensor):
            table[getattr(owner, name)] = fn
    table[torch.true_divide] = _div
    table[torch.Tensor.true_divide] = _div
    table[torch.rsub] = _swap(_sub)
    for owner in (torch, torch.Tensor):
        table[owner.addcmul] = _addcmul
        table[owner.lerp] = _lerp
        table[owner.minimum] = _minimum
        table[owner.maximum] = _maximum
    return table


def _dunder_functions() -> dict[str, Callable]:
    """Tensor operator names -> the function applied to each component. Looked up by name: Dynamo
    hands ``__torch_function__`` the unwrapped C methods of some (``__rsub__``, ``__rdiv__``), which are
    not the objects ``torch.Tensor`` exposes."""
    table: dict[str, Callable] = {}
    for name, fn in _OPERATORS.items():
        table[f"__{name}__"] = fn
        table[f"__r{name}__"] = _swap(fn)
        table[f"__i{name}__"] = fn
    table["__truediv__"] = table["__itruediv__"] = _div
    table["__rtruediv__"] = _swap(_div)
    return table


def _tree(fn: Callable[[Any, Any], Any], xs: Sequence[Any]) -> Any:
    """fn-reduction of xs as a balanced tree ((x0, x1), (x2, x3)), ..."""
    xs = list(xs)
    while len(xs) > 1:
        xs = [fn(xs[i], xs[i + 1]) if i + 1 < len(xs) else xs[i] for i in range(0, len(xs), 2)]
    return xs[0]


def _dot(a: Comps | torch.Tensor, b: Comps | torch.Tensor) -> Any:
    """Sum over components of a * b (in order, as ``w0 w0 + w1 w1 + w2 w2``)."""
    out = None
    for x, y in zip(a, b, strict=True):
        term = _mul(x, y)
        out = term if out is None else out + term
    return out


class Comps:
    """A K-vector field over N envs as K separate components, (N,) tensors or Python floats.

    Immutable: every operation returns a new :class:`Comps`. See the module docstring for what it
    supports; it mirrors the (K, N) rows tensor, so an equation written for one runs on the other.
    """

    __slots__ = ("c",)

    def __init__(self, components: Iterable[Any]) -> None:
        self.c = tuple(components)

    @classmethod
    def of_rows(cls, rows: torch.Tensor) -> Comps:
        """Components of a (K, N) rows tensor (views)."""
        return cls(rows.unbind(0))

    def __len__(self) -> int:
        return len(self.c)

    def __iter__(self):
        return iter(self.c)

    def __getitem__(self, index: int | slice) -> Any:
        if isinstance(index, slice):
            return Comps(self.c[index])
        return self.c[index]

    def __repr__(self) -> str:
        return f"Comps({len(self.c)} components)"

    def _map(self, fn: Callable, *others: Any) -> Comps:
        cols = [o.c if type(o) is Comps else (o,) * len(self.c) for o in others]
        return Comps(fn(x, *ys) for x, *ys in zip(self.c, *cols, strict=True))

    def __add__(self, other: Any) -> Comps:
        return self._map(_add, other)

    def __radd__(self, other: Any) -> Comps:
        return self._map(_swap(_add), other)

    def __sub__(self, other: Any) -> Comps:
        return self._map(_sub, other)

    def __rsub__(self, other: Any) -> Comps:
        return self._map(_swap(_sub), other)

    def __mul__(self, other: Any) -> Comps:
        return self._map(_mul, other)

    def __rmul__(self, other: Any) -> Comps:
        return self._map(_swap(_mul), other)

    def __truediv__(self, other: Any) -> Comps:
        return self._map(_div, other)

    def __rtruediv__(self, other: Any) -> Comps:
        return self._map(_swap(_div), other)

    def __neg__(self) -> Comps:
        return Comps(-x for x in self.c)

    def abs(self) -> Comps:
        return Comps(abs(x) for x in self.c)

    def sqrt(self) -> Comps:
        return Comps(x.sqrt() for x in self.c)

    def rsqrt(self) -> Comps:
        return Comps(x.rsqrt() for x in self.c)

    def clamp(self, min: float | None = None, max: float | None = None) -> Comps:  # noqa: A002 (torch's names)
        return Comps(x.clamp(min, max) for x in self.c)

    def clamp_min(self, value: float) -> Comps:
        return Comps(x.clamp_min(value) for x in self.c)

    def clamp_max(self, value: float) -> Comps:
        return Comps(x.clamp_max(value) for x in self.c)

    def flip(self, dims: int | tuple[int, ...]) -> Comps:
        if dims not in (0, (0,)):
            raise TypeError(f"Comps.flip: only the component dimension 0 (got {dims!r})")
        return Comps(self.c[::-1])

    def amax(self, dim: int) -> torch.Tensor:
        """(N,) maximum over the components (``dim`` must be 0, the component dimension)."""
        _component_dim("amax", dim)
        return _tree(_maximum, self.c)

    def amin(self, dim: int) -> torch.Tensor:
        """(N,) minimum over the components (``dim`` must be 0)."""
        _component_dim("amin", dim)
        return _tree(_minimum, self.c)

    def add_(self, other: Any, alpha: float = 1.0) -> Comps:
        """``self + alpha * other`` as a new Comps. Rows code calls ``Tensor.add_`` on a fresh temporary
        (``torch.add(a, b).add_(c)``); Comps are immutable, so use this only on a result nothing else holds."""
        return self._map(lambda x, y: _add(x, y, alpha), other)

    def stack(self) -> torch.Tensor:
        """The (K, N) rows tensor of these components."""
        return torch.stack(self.c)

    @classmethod
    def __torch_function__(cls, func: Callable, types: tuple, args: tuple = (), kwargs: dict | None = None) -> Any:
        kwargs = kwargs or {}
        if func is torch.linalg.vecdot:
            if kwargs.get("dim", -1) != 0:
                raise TypeError("Comps: torch.linalg.vecdot needs dim=0 (the component dimension)")
            return _dot(*args)
        fn = _ELEMENT.get(func) or _DUNDER.get(getattr(func, "__name__", ""))
        if fn is None:
            raise TypeError(f"Comps does not implement {getattr(func, '__name__', func)} (see jugglerl.physics.vec)")
        k = next(len(a) for a in args if type(a) is Comps)
        cols = [a.c if type(a) is Comps else (a,) * k for a in args]
        return Comps(fn(*xs, **kwargs) for xs in zip(*cols, strict=True))


_ELEMENT = _element_functions()
_DUNDER = _dunder_functions()


def _component_dim(name: str, dim: int) -> None:
    if dim != 0:
        raise TypeError(f"Comps.{name}: only over the component dimension 0 (got {dim!r})")


def cat(parts: Sequence[Vec | torch.Tensor]) -> Vec:
    """Concatenate vectors along the components; an (N,) tensor part is one component.

    Rows: ``torch.cat`` (1-D parts unsqueezed); components: one :class:`Comps` of all components.
    """
    flat = True
    for part in parts:
        if type(part) is Comps:
            return Comps(x for p in parts for x in (p.c if type(p) is Comps else (p,)))
        flat = flat and part.dim() != 1
    if flat:  # the eager hot path: a tuple straight to torch.cat (a list costs ~2 us more per call)
        return torch.cat(parts)
    return torch.cat(tuple(p.unsqueeze(0) if p.dim() == 1 else p for p in parts))


def stack(parts: Sequence[torch.Tensor], like: Vec) -> Vec:
    """A vector from (N,) component tensors, in the layout of ``like``."""
    return Comps(parts) if type(like) is Comps else torch.stack(tuple(parts))


def outer(q: Vec) -> Vec:
    """The K*K products q_i q_j (row-major), for K-vector q: a (K*K, N) rows tensor or a Comps (each
    product computed once, q_j q_i reused for q_i q_j)."""
    if type(q) is not Comps:
        return (q.unsqueeze(1) * q.unsqueeze(0)).view(q.shape[0] ** 2, q.shape[-1])
    k = len(q)
    prods: dict[tuple[int, int], Any] = {}
    for i in range(k):
        for j in range(i, k):
            prods[(i, j)] = _mul(q[i], q[j])
    return Comps(prods[(min(i, j), max(i, j))] for i in range(k) for j in range(k))


def as_rows(x: Vec) -> torch.Tensor:
    """The (K, N) rows tensor of a vector in either layout."""
    return x.stack() if type(x) is Comps else x


__all__ = ["Comps", "Vec", "as_rows", "cat", "outer", "stack"]
