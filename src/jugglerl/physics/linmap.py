"""Small constant linear maps on rows-layout tensors, fast both eagerly and under ``torch.compile``."""

from __future__ import annotations

import torch


class LinearMap:
    """y = W x for a constant (M, K) matrix W and a (K, N) rows tensor x; returns (M, N).

    Eagerly this is one ``mm`` (one dispatch for the whole batch). While ``torch.compile`` traces it,
    it unrolls into sums of products with W's non-zero entries as literals, so Inductor fuses it
    with the surrounding element-wise code instead of calling an external GEMM per use.
    """

    def __init__(self, weight: torch.Tensor) -> None:
        if weight.dim() != 2:
            raise ValueError(f"LinearMap weight must be 2-D (got shape {tuple(weight.shape)})")
        self.weight = weight
        self.rows = tuple(
            tuple((k, float(w)) for k, w in enumerate(row.tolist()) if w != 0.0) for row in weight.double()
        )

    def __call__(self, x: torch.Tensor) -> torch.Tensor:
        if not torch.compiler.is_compiling():
            return self.weight @ x
        out = []
        for row in self.rows:
            acc = torch.zeros_like(x[0]) if not row else x[row[0][0]] * row[0][1]
            for k, w in row[1:]:
                acc = acc + x[k] * w
            out.append(acc)
        return torch.stack(out)
