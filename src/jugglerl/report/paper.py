"""The paper's numbers that the report's tables stand beside (JuggleRL, shared/paper/JuggleRL.tex;
collected in shared/REFERENCE.md). Strings, because several are bounds or descriptions, not values."""

from __future__ import annotations

SIM_RL_HITS = "> 58 per 60 s episode at every release height (Fig. 3)"
"""Sec. V-B: JuggleRL 'consistently maintains near-maximum episode performance (over 58 hits)'."""

SIM_MBPP_BELOW_4M = "fails (0 hits) below 4.0 m (Fig. 3)"
SIM_MBPP_4_TO_4_5M = "succeeds for releases of 4.0-4.5 m (Fig. 3; count not stated)"

REAL_RL_HITS = "311 mean (fixed height), 403.6 (varying), max 462: real world, 10 trials until failure"
"""Tab. IV/V: not a 60 s metric (hits until the ball drops)."""

REAL_MBPP_HITS = "3.1 mean, max 14 (real world, from Mueller et al.)"

RESTITUTION_DR = (0.75, 0.90)
"""Tab. III: sweet-spot restitution randomised U[0.75, 0.90] in training (drop-test values)."""
RESTITUTION_INSIDE = "inside the training range U[0.75, 0.90] (Tab. III); no per-value sim number"
RESTITUTION_OUTSIDE = "outside the training range; w/o restitution DR the real-world mean fell to 6.8 hits"

TRAINING = "2e9 frames in < 3 h on an RTX 4090 + i7-13700K (about 185k frames/s, Isaac Sim)"
"""Reference training script and paper Sec. IV: the simulator and PPO together."""

DEPLOY_RATE = "policy at 50 Hz on a Jetson Orin NX (20 ms per step)"
ESTIMATION = ("drone velocity from a Kalman filter on 120 Hz mocap + 200 Hz IMU; ball velocity from a KF "
              "(no error stated)")

SYSID_VALUES = {
    "k_f_rel": "k_f = 5.39e-6 N/(rad/s)^2 (Tab. I)",
    "T_m_rel": "T_m = 0.0272 s (reference code)",
    "e_sweet_abs": "e = 0.82 in the sweet spot (Fig. 2)",
    "e_outer_abs": "e = 0.64 outside it (Fig. 2)",
    "sweet_radius_abs_m": "sweet spot r = 5.5 cm (Fig. 2)",
    "C_d_rel": "C_d ~ 0.47 (sphere; literature, not fitted in the paper)",
}
"""The value the paper measured for each parameter our SysID tools recover (it reports no recovery error)."""
