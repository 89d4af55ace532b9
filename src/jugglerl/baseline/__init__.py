"""The model-based predictive planner baseline (MBPP, Müller, Lupashin & D'Andrea, IROS 2011).

min_jerk.py (motion primitive), impact.py (ball prediction and aim), tracking.py (trajectory ->
CTBR action), mbpp.py (the controller behind the one Controller interface).
"""

from jugglerl.baseline.mbpp import MBPPConfig, MBPPController

__all__ = ["MBPPConfig", "MBPPController"]
