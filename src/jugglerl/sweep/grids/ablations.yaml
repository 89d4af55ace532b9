# The paper's ablation table (JuggleRL, real-world ablations, Sec. IV-F): each row trains the project's
# shipped recipe (the `real` preset's default, `tilt`) with one component turned off, three seeds,
# evaluates it in the simulator and flies it in the `paper` twin at the fixed 1.65 m release. `paper`: the
# paper's mean real-world successful hits at the fixed release ('fail': the policy did not juggle),
# `paper_std` the std over its trials; the full recipe's 311.0 ± 86.7 is its fixed-height mean.
#   jugglerl experiment ablations      (the table, its figures; about 8 CPU-hours; docs/sweep.md, "Ablations")
#   jugglerl sweep src/jugglerl/sweep/grids/ablations.yaml        (the plain sweep table of the same cells)
name: ablations
base:
  # = jugglerl train --preset real --iterations 840 --seed S (the tilt recipe's seeds 34, 35, 36 of
  # src/jugglerl/training/policies/README.md), the float32 update pinned (what 'auto' picks on a CPU
  # without bfloat16 tiles), so that every machine trains the same cells
  preset: real
  iterations: 840
  threads: 1
  cpus: 2          # at one thread training also runs the critic on a second stream
  set: [update_precision=float32]
  twin: paper
eval: {episodes: 100, seconds: 60, seed: 0}
experiment: {name: real-world, trials: 10, cap: null, seed: 0, setting: fixed}
seeds: [34, 35, 36]
axes:
  ablation:
    - {name: full recipe, paper: 311.0, paper_std: 86.7}
    - {name: w/o r_xy, task: [rewards.xy=0], paper: fail}
    - {name: w/o r_yaw, task: [rewards.spin=0], paper: fail}
    - {name: w/o r_rpos, task: [rewards.rpos=0], paper: 58.7, paper_std: 52.2}
    - {name: w/o r_contact, task: [rewards.contact=0], paper: 55.3, paper_std: 56.0}
    - {name: w/o r_smooth, task: [rewards.smooth=0], paper: 21.3, paper_std: 19.6}
    # horizontal position randomisation: ball release and drone start x, y (the recipe widens the ball's to
    # U[±0.16] m; its per-hit racket tilt is a rebound perturbation, not a start position, and stays on)
    - {name: w/o H-Pos DR, task: [dr.ball_xy=, dr.quad_xy=], paper: 0.5, paper_std: 0.6}
    # restitution randomisation: the main range and the recipe's low-restitution tail (nominal e_sweet)
    - {name: w/o Rest. DR, task: [dr.restitution_low_prob=0, dr.restitution_low=, dr.restitution=], paper: 6.8, paper_std: 5.2}
    # release-height randomisation: the main range and the recipe's short-drop mixture (release at
    # release_height, 1.75 m)
    - {name: w/o Hgt. DR, task: [dr.ball_z_short_prob=0, dr.ball_z_short=, dr.ball_z=], paper: 20.3, paper_std: 18.6}
    # the same policy as the full recipe, flown with the baseline JSON/TCP state transport
    - {name: w/o LCP, twin: {transport: {kind: baseline}}, paper: 200.2, paper_std: 186.8}
