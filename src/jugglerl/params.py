"""Physical and numerical parameters of the simulator, validated on construction.

All defaults come from the JuggleRL paper (Tab. I: mass, inertia, k_f, ball mass, restitution) and the
reference code's numbers in ``shared/REFERENCE.md`` (k_m, omega_max, T_m, arm length).
Every dataclass is frozen; invalid values raise :class:`ValueError` naming the field and the
allowed range. Units are SI throughout (m, s, kg, N, rad).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, fields, is_dataclass
from typing import Any


def _check_positive(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        values = value if isinstance(value, tuple) else (value,)
        for v in values:
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{type(obj).__name__}.{name} must be > 0 (got {value!r})")


def _check_nonneg(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        values = value if isinstance(value, tuple) else (value,)
        for v in values:
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{type(obj).__name__}.{name} must be >= 0 (got {value!r})")


def _check_unit_interval(obj: object, *names: str) -> None:
    for name in names:
        v = getattr(obj, name)
        if not (isinstance(v, (int, float)) and 0.0 <= v <= 1.0):
            raise ValueError(f"{type(obj).__name__}.{name} must be in [0, 1] (got {v!r})")


@dataclass(frozen=True)
class QuadParams:
    """Quadrotor rigid body and rotors (paper Eq. 1-3, Tab. I)."""

    mass: float = 1.090
    """Total mass including the racket, kg."""
    inertia: tuple[float, float, float] = (5.29e-3, 5.62e-3, 7.80e-3)
    """Diagonal inertia about the body axes at the CoG, kg m^2."""
    k_f: float = 5.39e-6
    """Thrust coefficient: rotor force f = k_f * Omega^2, N/(rad/s)^2."""
    k_m: float = 1.52164e-7
    """Moment constant: rotor drag torque = k_m * Omega^2, N m/(rad/s)^2 (reference code's air.yaml)."""
    omega_max: float = 1356.6
    """Maximum rotor speed, rad/s (9.93 N per rotor at the default k_f; reference code's air.yaml)."""
    motor_time_constant: float = 0.0272
    """First-order rotor-speed lag T_m, s, integrated exactly (reference code's air.yaml; its Euler step at
    20 ms behaves like ~15 ms, see docs/physics.md)."""
    arm_length: float = 0.125
    """Distance of each rotor from the CoG, m (X layout, rotors at 45, 135, 225, 315 deg)."""
    gravity: float = 9.81
    """Gravity magnitude, m/s^2 (world z is up)."""
    rotor_thrust_scale: tuple[float, float, float, float] = (1.0, 1.0, 1.0, 1.0)
    """Per-rotor factor on k_f and k_m (motor-to-motor spread); the mixer assumes 1 (the twin sets it)."""

    def __post_init__(self) -> None:
        if len(self.inertia) != 3:
            raise ValueError(f"QuadParams.inertia must have 3 entries (got {self.inertia!r})")
        if len(self.rotor_thrust_scale) != 4:
            raise ValueError(f"QuadParams.rotor_thrust_scale must have 4 entries (got {self.rotor_thrust_scale!r})")
        _check_positive(self, "mass", "inertia", "k_f", "k_m", "omega_max", "motor_time_constant",
                        "arm_length", "rotor_thrust_scale")
        _check_nonneg(self, "gravity")

    @property
    def f_max(self) -> float:
        """Maximum force of one rotor, N."""
        return self.k_f * self.omega_max**2


@dataclass(frozen=True)
class BallParams:
    """Ball: point mass with quadratic air drag F = -1/2 rho C_d A |v| v."""

    mass: float = 0.0472
    """Ball mass, kg (the paper's generalisation test uses 0.005)."""
    radius: float = 0.02
    """Ball radius, m (the reference code used 0.04)."""
    drag_coefficient: float = 0.47
    """Drag coefficient C_d of a sphere."""
    air_density: float = 1.225
    """Air density rho, kg/m^3."""

    def __post_init__(self) -> None:
        _check_positive(self, "mass", "radius")
        _check_nonneg(self, "drag_coefficient", "air_density")

    @property
    def drag_k(self) -> float:
        """Drag acceleration per speed squared, k = rho C_d A / (2 m), 1/m."""
        return drag_k(self.mass, self.radius, self.drag_coefficient, self.air_density)


def drag_k(mass: float, radius: float, drag_coefficient: float = 0.47, air_density: float = 1.225) -> float:
    """Quadratic-drag constant k = rho C_d pi r^2 / (2 m) in 1/m (so a_drag = -k |v| v)."""
    return air_density * drag_coefficient * math.pi * radius**2 / (2.0 * mass)


RESTITUTION_MEANINGS = ("drop_test", "intrinsic")
"""Valid values of ``RacketParams.restitution_meaning``."""


@dataclass(frozen=True)
class RacketParams:
    """Flat disk racket rigidly mounted above the CoG, with a two-zone restitution model."""

    offset: float = 0.055
    """Height of the racket centre above the CoG along body z, m."""
    sweet_radius: float = 0.055
    """Radius of the sweet spot, m (restitution e_sweet inside)."""
    outer_radius: float = 0.055
    """Outer radius of the racket, m; the annulus sweet_radius..outer_radius uses e_outer."""
    e_sweet: float = 0.82
    """Restitution in the sweet spot (per-env values override it, see SimState.e_sweet), in the meaning
    ``restitution_meaning`` gives it."""
    e_outer: float = 0.64
    """Restitution in the outer annulus (same meaning)."""
    restitution_meaning: str = "drop_test"
    """'drop_test' (default, the paper's meaning): e is the rebound/approach speed ratio of a ball dropped
    on the free, hovering drone at that contact point, drone recoil included (the paper measured 0.82 /
    0.64 this way); the impulse is then j = (1 + e) m_ball u_n. 'intrinsic': e is the two-body impulse's
    own coefficient, j = (1 + e) u_n / k, which a drop test sees as (e - mu) / (1 + mu) with
    mu = m_ball k - 1 (0.82 -> 0.745 at the centre). Identical when the drone ignores impacts."""
    friction: float = 0.0
    """Coulomb friction coefficient mu of the ball on the racket (0: frictionless)."""

    def __post_init__(self) -> None:
        _check_nonneg(self, "offset", "friction")
        _check_positive(self, "sweet_radius", "outer_radius")
        _check_unit_interval(self, "e_sweet", "e_outer")
        if self.restitution_meaning not in RESTITUTION_MEANINGS:
            raise ValueError(f"RacketParams.restitution_meaning must be one of {', '.join(RESTITUTION_MEANINGS)} "
                             f"(got {self.restitution_meaning!r})")
        if self.sweet_radius > self.outer_radius:
            raise ValueError(
                f"RacketParams.sweet_radius must be <= outer_radius={self.outer_radius} "
                f"(got {self.sweet_radius})"
            )


@dataclass(frozen=True)
class RateControllerParams:
    """Body-rate PID (runs every physics sub-step) and mixer.

    Gains are angular-acceleration gains (1/s, 1/s^2, dimensionless); the torque is the gain times
    the axis inertia, so the same gains work for any airframe mass/inertia. With the rotor lag T_m the
    roll/pitch loop is T_m s^2 + (1 + kd) s + kp: kp = 30 /s, kd = 0.1 give w_n = 33 rad/s and damping
    0.61 (9 % overshoot, continuous model); kp ~ 19 (damping 0.7) is too slow for 90 % in 80 ms. Measured
    on the simulator (1 rad/s roll-rate step from hover, 200 Hz, tests/physics/test_quadrotor.py): 90 %
    after 67.9 ms, 11.6 % overshoot, 0.35 % error after 0.5 s. The small integral (ki = 3) removes
    steady-state error from disturbances. Yaw (kp 12) is slower: drag torques are weak. See
    ``docs/physics.md``.
    """

    kp: tuple[float, float, float] = (30.0, 30.0, 12.0)
    """Proportional gain per axis, 1/s."""
    ki: tuple[float, float, float] = (3.0, 3.0, 3.0)
    """Integral gain per axis, 1/s^2."""
    kd: tuple[float, float, float] = (0.1, 0.1, 0.0)
    """Derivative gain on the filtered measured rate, dimensionless."""
    integral_limit: float = 0.5
    """Anti-windup clamp on the integral state, rad."""
    rate_filter_alpha: float = 0.8
    """Low-pass weight of the new rate sample for the derivative (1: no filtering)."""

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd"):
            if len(getattr(self, name)) != 3:
                raise ValueError(f"RateControllerParams.{name} must have 3 entries")
        _check_nonneg(self, "kp", "ki", "kd", "integral_limit")
        if not 0.0 < self.rate_filter_alpha <= 1.0:
            raise ValueError(
                f"RateControllerParams.rate_filter_alpha must be in (0, 1] (got {self.rate_filter_alpha})"
            )


@dataclass(frozen=True)
class SimParams:
    """Everything the physics step needs: bodies, controller and integration settings."""

    quad: QuadParams = field(default_factory=QuadParams)
    """Quadrotor parameters."""
    ball: BallParams = field(default_factory=BallParams)
    """Ball parameters."""
    racket: RacketParams = field(default_factory=RacketParams)
    """Racket parameters."""
    controller: RateControllerParams = field(default_factory=RateControllerParams)
    """Rate controller and mixer parameters."""
    dt: float = 0.005
    """Physics sub-step, s."""
    control_dt: float = 0.02
    """Control period (one env step), s; must be an integer multiple of dt."""
    ball_drag: bool = True
    """Apply quadratic drag to the ball."""
    ball_reaction: bool = True
    """Apply the impact reaction impulse to the drone (False: drone has infinite mass in impacts)."""

    def __post_init__(self) -> None:
        _check_positive(self, "dt", "control_dt")
        ratio = self.control_dt / self.dt
        if abs(ratio - round(ratio)) > 1e-6 or round(ratio) < 1:
            raise ValueError(
                f"SimParams.dt must divide control_dt={self.control_dt} into an integer number of "
                f"sub-steps (got dt={self.dt})"
            )

    @property
    def substeps(self) -> int:
        """Physics sub-steps per control step."""
        return int(round(self.control_dt / self.dt))


def to_dict(obj: Any) -> Any:
    """Dataclass (nested) -> plain dict for YAML/JSON."""
    if is_dataclass(obj):
        return {k: to_dict(v) for k, v in asdict(obj).items()}
    return obj


def from_dict(cls: type, data: dict[str, Any]) -> Any:
    """Build a (nested) frozen dataclass from a dict; unknown keys raise ValueError listing valid ones."""
    valid = {f.name: f for f in fields(cls)}
    unknown = set(data) - set(valid)
    if unknown:
        raise ValueError(f"unknown {cls.__name__} field(s) {sorted(unknown)}; valid: {sorted(valid)}")
    kwargs: dict[str, Any] = {}
    for name, value in data.items():
        ftype = valid[name].type
        default = getattr(cls(), name) if not isinstance(valid[name].default, type(None)) else None
        if is_dataclass(default) and isinstance(value, dict):
            kwargs[name] = from_dict(type(default), value)
        elif isinstance(value, list):
            kwargs[name] = tuple(value)
        else:
            kwargs[name] = value
        del ftype
    return cls(**kwargs)
