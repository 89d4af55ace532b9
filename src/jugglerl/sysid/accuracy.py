"""Recovery accuracy of the SysID tools on synthetic logs with known parameters (``jugglerl sysid accuracy``).

For each seed, one log per kind is simulated with :func:`jugglerl.sysid.synth.synth_log` (the
``jugglerl sysid synth`` default sizes) and fitted; the errors against the true parameters are returned.
"""

from __future__ import annotations

from jugglerl.params import SimParams
from jugglerl.sysid.drag import fit_drag
from jugglerl.sysid.restitution import fit_restitution
from jugglerl.sysid.synth import SynthConfig, synth_log
from jugglerl.sysid.thrust import fit_motor_time_constant, fit_thrust

DEFAULT_SEGMENTS = {"hover": 4, "step": 4, "drop": 80, "throw": 8}
"""Segments per log kind (the ``jugglerl sysid synth`` defaults)."""

TARGETS = {"k_f_rel": 0.02, "T_m_rel": 0.10, "e_sweet_abs": 0.02, "e_outer_abs": 0.02, "sweet_radius_abs_m": 0.005,
           "C_d_rel": 0.10}
"""Recovery targets: the largest error of each fitted parameter on simulated logs (``_rel`` relative,
``_abs`` absolute)."""


def recovery_errors(params: SimParams, seed: int, noise_m: float = 0.001, rate_hz: float = 120.0) -> dict[str, float]:
    """Signed errors of every fitted parameter on logs simulated with ``params`` (relative or absolute,
    see the keys of :data:`TARGETS`)."""
    def log(kind: str):
        return synth_log(params, SynthConfig(kind=kind, segments=DEFAULT_SEGMENTS[kind], seed=seed,
                                             noise_m=noise_m, rate_hz=rate_hz))

    q, b, r = params.quad, params.ball, params.racket
    thrust = fit_thrust(log("hover"), q.mass, q.omega_max, q.gravity)
    motor = fit_motor_time_constant(log("step"))
    rest = fit_restitution(log("drop"), params)
    drag = fit_drag(log("throw"), b, q.gravity)
    return {
        "k_f_rel": thrust.k_f / q.k_f - 1.0,
        "T_m_rel": motor.time_constant / q.motor_time_constant - 1.0,
        "e_sweet_abs": rest.e_sweet - r.e_sweet,
        "e_outer_abs": rest.e_outer - r.e_outer,
        "sweet_radius_abs_m": rest.sweet_radius - r.sweet_radius,
        "C_d_rel": drag.drag_coefficient / b.drag_coefficient - 1.0,
    }
