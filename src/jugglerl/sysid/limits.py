"""Accepted ranges of the SysID tools' inputs: physical parameters of a racket-carrying quadrotor and the
sizes of a synthetic log. One place for the library checks and the ``jugglerl sysid`` flags (their --help
states them); this module imports nothing, so the command-line parsers can read it without numpy or torch.
"""

from __future__ import annotations

import math
import numbers

MASS_RANGE_KG = (0.1, 10.0)
"""Total masses accepted, kg: a racket-carrying quadrotor (the paper's weighs 1.09 kg)."""
OMEGA_MAX_RANGE_RAD_S = (100.0, 10000.0)
"""Maximum rotor speeds accepted, rad/s (about 1,000 to 95,000 rpm; the paper's is 1356.6)."""
OUTER_RADIUS_RANGE_M = (0.01, 0.5)
"""Racket radii accepted, m (the paper's racket is 5.5 cm, the twin preset's 10 cm)."""
MAX_MIN_BOUNCES = 100_000
"""Largest ``min_bounces`` accepted (a drop-test session has tens to hundreds of bounces)."""

RATE_RANGE_HZ = (10.0, 2000.0)
"""Mocap sample rates accepted, Hz (motion-capture systems record between tens of Hz and 2 kHz)."""
MAX_NOISE_M = 0.1
"""Largest mocap position noise std accepted, m (motion capture is sub-millimetre; 10 cm is no mocap)."""
MAX_QUAT_NOISE_RAD = 0.5
"""Largest mocap attitude noise std accepted, rad."""
MAX_SEGMENTS = 10_000
"""Most segments in one synthetic log."""
MAX_SEGMENT_S = 600.0
"""Longest synthetic segment, s."""
MAX_GAP_S = 3600.0
"""Longest time between synthetic segments, s."""
MAX_SUBSTEPS = 100
"""Most physics sub-steps per synthetic sample."""
MAX_BURST_LEN = 1000.0
"""Longest mean dropout burst, samples."""
MAX_SAMPLES = 1_000_000
"""Most rows in one synthetic log (segments x samples per segment): about 140 MB of arrays while it is
simulated, 2.3 h of 120 Hz mocap."""
MAX_SEEDS = 100
"""Most seeds ``jugglerl sysid accuracy`` runs (each takes about 10 s)."""


def in_range(name: str, value: float, lo: float, hi: float, unit: str = "") -> None:
    """ValueError naming ``name`` unless ``value`` is a finite real number in [lo, hi]."""
    if not (isinstance(value, numbers.Real) and math.isfinite(value) and lo <= value <= hi):
        raise ValueError(f"{name} must be a finite number in [{lo:g}, {hi:g}]{' ' + unit if unit else ''} "
                         f"(got {value})")
