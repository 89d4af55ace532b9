"""jugglerl: quadrotor ball juggling with deep RL (JuggleRL, open and fast)."""

__version__ = "0.1.0"
