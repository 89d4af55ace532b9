"""Constant linear maps on vectors of either layout (:mod:`jugglerl.physics.vec`)."""

from __future__ import annotations

import torch

from jugglerl.physics.vec import Comps, Vec


class LinearMap:
    """y = W x for a constant (M, K) matrix W and a K-vector x; returns an M-vector in x's layout.

    Rows (a (K, N) tensor): one ``mm`` (one dispatch for the whole batch). Components (a
    :class:`~jugglerl.physics.vec.Comps`): sums of products with W's non-zero entries as literals
    (terms of equal magnitude share one multiply; a row that is the negative of an earlier row
    reuses it), so under ``torch.compile`` Inductor fuses it with the surrounding element-wise code
    instead of calling an external GEMM per use.
    """

    def __init__(self, weight: torch.Tensor) -> None:
        if weight.dim() != 2:
            raise ValueError(f"LinearMap weight must be 2-D (got shape {tuple(weight.shape)})")
        self.weight = weight
        self.rows = tuple(
            tuple((k, float(w)) for k, w in enumerate(row.tolist()) if w != 0.0) for row in weight.double()
        )
        negated = {}
        for i, row in enumerate(self.rows):
            for j in range(i):
                if row and row == tuple((k, -w) for k, w in self.rows[j]):
                    negated[i] = j
                    break
        self.negated = negated
        """Row index -> an earlier row whose negative it is (components layout reuses that row)."""

    def __call__(self, x: Vec) -> Vec:
        if type(x) is not Comps:
            return self.weight @ x
        out: list[torch.Tensor] = []
        for i, row in enumerate(self.rows):
            out.append(-out[self.negated[i]] if i in self.negated else _combine(x, row))
        return Comps(out)


def _combine(x: Comps, row: tuple[tuple[int, float], ...]) -> torch.Tensor:
    """sum_k w_k x_k for a Comps x: terms of equal |w| summed first and multiplied once, positive
    terms before negative ones (a - b rather than -b + a), no multiply for |w| = 1."""
    if not row:
        return torch.zeros_like(x[0])
    groups: dict[float, list[tuple[int, bool]]] = {}
    for k, w in row:
        groups.setdefault(abs(w), []).append((k, w > 0))
    total, total_negative = None, False
    for magnitude, terms in sorted(groups.items(), key=lambda g: not any(pos for _, pos in g[1])):
        terms = sorted(terms, key=lambda t: not t[1])  # positive terms first
        acc, negative = x[terms[0][0]], not terms[0][1]
        for k, positive in terms[1:]:
            acc = acc + x[k] if positive != negative else acc - x[k]
        if magnitude != 1.0:
            acc = acc * magnitude
        if total is None:
            total, total_negative = acc, negative
        elif negative == total_negative:
            total = total + acc
        else:
            total = total - acc
    return -total if total_negative else total
