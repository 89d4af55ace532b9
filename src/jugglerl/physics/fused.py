"""The compiled step's layout: the simulator's equations run on components for ``torch.compile``.

:func:`step_components` runs the same sub-step loop and equations as the eager step
(:func:`jugglerl.physics.substeps.step_vectors`) with every vector split into its (N,) components
(:class:`~jugglerl.physics.vec.Comps`), so all operations share one iteration space and Inductor
fuses a whole control step into a single loop over the envs with the intermediates in registers,
instead of materialising (3, N)/(4, N)/(9, N) buffers between differently shaped loops. Eagerly it is
correct but slow (many tiny ops): ``make_step`` uses it only under ``torch.compile``.
"""

from __future__ import annotations

import torch

from jugglerl.params import SimParams
from jugglerl.physics.consts import Consts
from jugglerl.physics.substeps import step_vectors
from jugglerl.physics.vec import Comps


def step_components(
    params: SimParams,
    c: Consts,
    rows: tuple[torch.Tensor, ...],
    per_env: tuple[torch.Tensor | None, ...],
    command: torch.Tensor,
) -> tuple[tuple[torch.Tensor, ...], torch.Tensor, torch.Tensor]:
    """Drop-in for :func:`~jugglerl.physics.substeps.step_vectors` on rows tensors with masked contacts: the
    same arguments ((K, N) rows tensors and the rows constants ``c``) and returns, computed on components."""
    vectors = tuple(Comps.of_rows(x) for x in rows)
    out, ev, contact = step_vectors(params, c.components, vectors, per_env, Comps.of_rows(command), False)
    return tuple(x.stack() for x in out), ev, contact
