"""``jugglerl sweep GRID.yaml``: a grid of training runs, each evaluated in the simulator and in the twin.

A grid file (:mod:`jugglerl.sweep.grid`) names a base training run, axes of overrides and seeds; every
(row, seed) is a *cell*: ``jugglerl train`` -> ``jugglerl eval`` -> ``jugglerl experiment`` run as
subprocesses (:mod:`jugglerl.sweep.cells`), on this machine's cores or as Ray tasks
(:mod:`jugglerl.sweep.runners`), cached by a hash of the cell's resolved configs; the results are
aggregated per row, mean ± std over seeds (:mod:`jugglerl.sweep.table`). ``jugglerl experiment
ablations`` (:mod:`jugglerl.sweep.ablations`, :mod:`jugglerl.sweep.ablation_plots`) runs the shipped
ablation grid and puts the paper's table beside ours. Imports go one way: grid <- cells <- runners, table
<- ablations. See docs/sweep.md.
"""
