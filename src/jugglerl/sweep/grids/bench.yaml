# The grid of `jugglerl bench --sweep`: four small, independent cells (one row, four seeds) of the shipped
# recipe, each a short training run, evaluation and twin trial, one thread per cell, so that the local pool
# runs as many at once as this machine has CPUs. About 1-2 minutes per cell on a 2-core CPU.
#   jugglerl bench --sweep src/jugglerl/sweep/grids/bench.yaml     (docs/sweep.md, "Speed")
name: bench
base:
  preset: real
  iterations: 40
  envs: 1024
  threads: 1
  cpus: 1
  set: [update_precision=float32]
  twin: paper
eval: {episodes: 10, seconds: 20, seed: 0}
experiment: {name: real-world, trials: 1, cap: 20, seed: 0, setting: fixed}
seeds: [1, 2, 3, 4]
axes:
  recipe:
    - {name: shipped recipe}
