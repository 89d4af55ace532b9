# The paper's ablation table (JuggleRL, real-world ablations): each row trains the shipped real.pt
# recipe with one component turned off, three seeds, evaluates it in the simulator and flies it in the
# `paper` twin at the fixed 1.65 m release. `paper`: the paper's mean real-world successful hits at the
# fixed release ('fail': the policy did not juggle); the full recipe's 311.0 is its fixed-height mean.
#   jugglerl sweep src/jugglerl/sweep/grids/ablations.yaml        (about 7 CPU-hours; docs/sweep.md)
name: ablations
base:
  # the command of real.pt (src/jugglerl/training/policies/README.md), float32 update as it ran
  preset: real
  recipe: robust
  iterations: 840
  threads: 1
  cpus: 2          # at one thread training also runs the critic on a second stream
  task:
    - episode_length=250
    - rewards.near_miss=50
    - dr.ball_xy=-0.16,0.16
    - dr.restitution_low=0.50,0.75
    - dr.restitution_low_prob=0.2
    - rewards.apex_shaping_at=0.3
    - apex_features=true
    - dr.ball_z_short=2.0,2.8
    - dr.ball_z_short_prob=0.15
    - dr.ball_z_short_start=4800
  set: [update_precision=float32]
  twin: paper
eval: {episodes: 100, seconds: 60, seed: 0}
experiment: {name: real-world, trials: 10, cap: null, seed: 0, setting: fixed}
seeds: [6, 7, 8]
axes:
  ablation:
    - {name: full recipe, paper: 311.0}
    - {name: w/o r_xy, task: [rewards.xy=0], paper: fail}
    - {name: w/o r_yaw, task: [rewards.spin=0], paper: fail}
    - {name: w/o r_rpos, task: [rewards.rpos=0], paper: 58.7}
    - {name: w/o r_contact, task: [rewards.contact=0], paper: 55.3}
    - {name: w/o r_smooth, task: [rewards.smooth=0], paper: 21.3}
    # horizontal position randomisation: ball and drone release x, y
    - {name: w/o H-Pos DR, task: [dr.ball_xy=, dr.quad_xy=], paper: 0.5}
    # restitution randomisation, the low-restitution tail included
    - {name: w/o Rest. DR, task: [dr.restitution_low_prob=0, dr.restitution_low=, dr.restitution=], paper: 6.8}
    # release-height randomisation, the short-drop mixture included (release at release_height, 1.75 m)
    - {name: w/o Hgt. DR, task: [dr.ball_z_short_prob=0, dr.ball_z_short=, dr.ball_z=], paper: 20.3}
    # the same policy as the full recipe, flown with the baseline JSON/TCP state transport
    - {name: w/o LCP, twin: {transport: {kind: baseline}}, paper: 200.2}
