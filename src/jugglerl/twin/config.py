"""The sim-to-real twin's configuration: every effect a named, switchable field (paper/REFERENCE defaults).

One frozen :class:`TwinConfig` holds five effect groups; each has an ``enabled`` switch, so any
effect can be ablated from a YAML file or a preset:

* :class:`RacketEffects` -- the racket as the paper measured it (drop tests on a hovering drone):
  restitution 0.82 inside a 5.5 cm sweet spot and 0.64 in the outer annulus, plus a small random
  tilt of the contact normal per hit (an uneven racket surface).
* :class:`VehicleEffects` -- one physical drone per experiment: mass, inertia and rotor-lag
  perturbation and a motor-to-motor thrust spread (the flight controller's mixer does not know it),
  plus fixed (not random) factors on mass and rotor lag and a fixed per-rotor thrust offset.
* :class:`BatteryEffects` -- the battery's voltage sag over a trial, as a loss of thrust per command,
  and its flight time, which ends a trial ("battery_empty", as the paper's longest trial ended).
* :class:`SensingEffects` -- mocap at 120 Hz with noise and dropouts and an IMU at 200 Hz, fed to the
  deployment stack's own estimators (``deploy.state_estimator``), which produce the state the
  runtime's observation is built from.
* :class:`TransportEffects` -- the state transport's latency (LCP or the baseline JSON/TCP), as the
  quantiles measured by ``jugglerl deploy bench`` (docs/twin.md), plus the runtime's compute time and the
  command's latency.

``twin_preset(name)`` builds the presets (``TWIN_PRESETS``); ``load_twin_config(path)`` reads a YAML
file (``preset: NAME`` to start from, then any nested field overrides; unknown keys raise
``ValueError`` naming the valid ones); ``dump_twin_config`` writes one back.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from jugglerl.deploy.safety import SafetyConfig
from jugglerl.params import from_dict, to_dict
from jugglerl.yaml_file import read_yaml_mapping

LCP_LATENCY_QUANTILES_S: tuple[tuple[float, float], ...] = (
    (0.0, 41e-6), (0.5, 82e-6), (0.99, 2.68e-3), (1.0, 7.6e-3))
"""One-way LCP/UDP state latency (quantile, s): p50/p99/max measured on loopback, SCHED_OTHER
(``jugglerl deploy bench transport``, docs/twin.md); the p0 point (p50 / 2) is an assumption."""
BASELINE_LATENCY_QUANTILES_S: tuple[tuple[float, float], ...] = (
    (0.0, 82e-6), (0.5, 3.55e-3), (0.99, 40.5e-3), (1.0, 49.5e-3))
"""One-way baseline JSON/TCP latency (quantile, s), same table; p0 = LCP's p50 (an assumption)."""


def _check(cond: bool, name: str, what: str, value: object) -> None:
    if not cond:
        raise ValueError(f"{name} must be {what} (got {value!r})")


@dataclass(frozen=True)
class RacketEffects:
    """The racket as measured on the real drone."""

    enabled: bool = True
    """Use this racket (False: the task preset's ideal racket, restitution taken as intrinsic)."""
    sweet_radius: float = 0.055
    """Radius of the sweet spot, m (paper: 5.5 cm)."""
    outer_radius: float = 0.10
    """Outer radius of the racket face, m (the `twin` task preset's annulus)."""
    e_sweet_measured: float = 0.82
    """Sweet-spot restitution as measured by a drop test on the hovering drone (paper)."""
    e_outer_measured: float = 0.64
    """Outer-annulus restitution as measured by the same drop test (paper)."""
    measured_on_free_drone: bool = True
    """The values are drop-test values (``RacketParams.restitution_meaning = "drop_test"``: the physics
    converts them at each contact point); False takes them as the impulse's intrinsic coefficient."""
    normal_tilt_deg: float = 1.0
    """Std of the random tilt of the contact normal per hit, per axis, deg (racket unevenness; our
    assumption: 1 deg deflects a 3.7 m/s rebound by ~0.13 m/s, the paper's 0.129 m mean displacement)."""

    def __post_init__(self) -> None:
        _check(0 < self.sweet_radius <= self.outer_radius, "RacketEffects.sweet_radius",
               f"in (0, outer_radius={self.outer_radius}]", self.sweet_radius)
        for name in ("e_sweet_measured", "e_outer_measured"):
            _check(0.0 <= getattr(self, name) <= 1.0, f"RacketEffects.{name}", "in [0, 1]", getattr(self, name))
        _check(0.0 <= self.normal_tilt_deg <= 20.0, "RacketEffects.normal_tilt_deg", "in [0, 20]",
               self.normal_tilt_deg)


THRUST_SPREAD_PATTERN = (1.0, 1.0, -1.0, -1.0)
"""Sign of each rotor's fixed thrust offset (``VehicleEffects.thrust_spread_pattern``), rotors in
``physics.consts.ROTOR_ANGLES_DEG`` order (45, 135, 225, 315 deg): +y side up, -y side down."""


@dataclass(frozen=True)
class VehicleEffects:
    """One perturbed airframe per experiment (sampled from the seed; all trials fly the same drone)."""

    enabled: bool = True
    """Perturb the airframe (False: the paper's nominal parameters)."""
    mass_rel_sigma: float = 0.02
    """Relative std of the mass (paper 1.090 kg vs the reference code's 1.0975 kg: 0.7 %)."""
    inertia_rel_sigma: float = 0.10
    """Relative std of each diagonal inertia entry."""
    motor_time_constant_rel_sigma: float = 0.05
    """Relative std of the rotor lag T_m (the paper identified T_m = 27.2 ms by SysID; other models use
    25-50 ms). The shipped policy is sensitive to it: +9 % already drops trials (docs/twin.md)."""
    thrust_spread_rel_sigma: float = 0.03
    """Relative std of each rotor's thrust coefficient (motor-to-motor spread; the mixer uses nominal)."""
    motor_time_constant_scale: float = 1.0
    """Fixed factor on the rotor lag T_m, in [0.5, 2], on top of the sampled perturbation (no random draw)."""
    mass_scale: float = 1.0
    """Fixed factor on the mass, in [0.5, 1.5], on top of the sampled perturbation; the runtime's action
    mapping keeps the nominal mass."""
    thrust_spread_pattern: float = 0.0
    """Fixed per-rotor thrust offset s, in [0, 0.3], on top of the sampled spread: rotor j's thrust
    coefficient x (1 + s * THRUST_SPREAD_PATTERN[j]), i.e. the two rotors on the body +y side stronger,
    the two on the -y side weaker: the same total thrust and no yaw torque, a pure roll torque the
    controller must hold against (the worst case of a +-s spread for one axis)."""

    def __post_init__(self) -> None:
        for name in ("mass_rel_sigma", "inertia_rel_sigma", "motor_time_constant_rel_sigma",
                     "thrust_spread_rel_sigma"):
            _check(0.0 <= getattr(self, name) <= 0.3, f"VehicleEffects.{name}", "in [0, 0.3]", getattr(self, name))
        _check(0.5 <= self.motor_time_constant_scale <= 2.0, "VehicleEffects.motor_time_constant_scale",
               "in [0.5, 2]", self.motor_time_constant_scale)
        _check(0.5 <= self.mass_scale <= 1.5, "VehicleEffects.mass_scale", "in [0.5, 1.5]", self.mass_scale)
        _check(0.0 <= self.thrust_spread_pattern <= 0.3, "VehicleEffects.thrust_spread_pattern", "in [0, 0.3]",
               self.thrust_spread_pattern)


@dataclass(frozen=True)
class BatteryEffects:
    """Flight-time model: a fresh pack per trial, thrust per command falling linearly with time."""

    enabled: bool = True
    """Model the battery (False: constant thrust, no flight-time limit)."""
    flight_time_s: float = 360.0
    """Juggling time on one pack, s; the trial ends (``battery_empty``) when it is used up. The paper's
    longest trial, 462 hits at ~0.75 s per hit (~350 s), ended on an empty battery."""
    thrust_sag: float = 0.10
    """Fraction of thrust per command lost at the end of the pack (voltage sag, linear in time)."""

    def __post_init__(self) -> None:
        _check(self.flight_time_s > 0, "BatteryEffects.flight_time_s", "> 0", self.flight_time_s)
        _check(0.0 <= self.thrust_sag < 0.5, "BatteryEffects.thrust_sag", "in [0, 0.5)", self.thrust_sag)

    def thrust_scale(self, t: float) -> float:
        """Thrust delivered per thrust commanded at trial time ``t`` (s)."""
        if not self.enabled:
            return 1.0
        return 1.0 - self.thrust_sag * min(max(t, 0.0) / self.flight_time_s, 1.0)


@dataclass(frozen=True)
class SensingEffects:
    """Sensors feeding the deployment estimators (drone ESKF mocap + IMU, ball tracker)."""

    enabled: bool = True
    """Sense and estimate (False: the runtime receives the true state, the ideal simulator)."""
    mocap_rate: float = 120.0
    """Mocap rate, Hz (paper); the IMU runs at the physics sub-step rate (200 Hz, paper)."""
    mocap_pos_sigma: float = 1e-3
    """Mocap drone position noise std, m."""
    mocap_att_sigma: float = 5e-3
    """Mocap drone attitude noise std per axis, rad."""
    ball_marker_sigma: float = 1e-3
    """Mocap ball marker noise std, m."""
    mocap_dropout: float = 0.01
    """Probability that a drone pose sample is lost."""
    ball_dropout: float = 0.02
    """Probability that a ball marker sample is lost (occlusion)."""
    mocap_latency_s: float = 0.0
    """Mocap pipeline latency (sample time -> estimator), s: the true one, the estimators' input is late by it."""
    mocap_latency_jitter_s: float = 0.0
    """Mocap latency jitter, s, in [0, 0.1]: each sample's latency is ``mocap_latency_s`` + U[0, this] (drawn
    per sample from its own stream, only when > 0). Samples reach the estimators in arrival order; one
    taken before a sample of the same kind already delivered is dropped (``SensorSuite.reordered``)."""
    estimator_mocap_delay_s: float = 0.0
    """Mocap delay the estimators are told, s, in [0, 0.2] (``measurement_delay_s`` of the drone filter and
    the ball tracker, ``estimation.delay``): each sample is fused at its receive time minus this; set it
    to the measured ``mocap_latency_s`` to compensate (0: fused at its receive time)."""
    accel_sigma: float = 0.05
    """Accelerometer noise std per sample, m/s^2."""
    gyro_sigma: float = 5e-3
    """Gyro noise std per sample, rad/s."""
    accel_bias: tuple[float, float, float] = (0.05, -0.04, 0.08)
    """Constant accelerometer bias, m/s^2."""
    gyro_bias: tuple[float, float, float] = (0.01, -0.006, 0.004)
    """Constant gyro bias, rad/s."""
    warmup_s: float = 0.5
    """Sensing time before the ball is released (ball held, drone hovering) so the filters settle, s."""

    def __post_init__(self) -> None:
        _check(0 < self.mocap_rate <= 1000, "SensingEffects.mocap_rate", "in (0, 1000] Hz", self.mocap_rate)
        for name in ("mocap_pos_sigma", "mocap_att_sigma", "ball_marker_sigma", "accel_sigma", "gyro_sigma",
                     "mocap_latency_s", "warmup_s"):
            _check(getattr(self, name) >= 0, f"SensingEffects.{name}", ">= 0", getattr(self, name))
        for name in ("mocap_dropout", "ball_dropout"):
            _check(0.0 <= getattr(self, name) < 1.0, f"SensingEffects.{name}", "in [0, 1)", getattr(self, name))
        _check(0.0 <= self.mocap_latency_jitter_s <= 0.1, "SensingEffects.mocap_latency_jitter_s", "in [0, 0.1] s",
               self.mocap_latency_jitter_s)
        _check(0.0 <= self.estimator_mocap_delay_s <= 0.2, "SensingEffects.estimator_mocap_delay_s",
               "a finite delay in [0, 0.2] s", self.estimator_mocap_delay_s)  # NaN and inf fail the comparison


TRANSPORTS = ("lcp", "baseline")
"""State transports the twin can model."""


@dataclass(frozen=True)
class TransportEffects:
    """State transport from the estimator (200 Hz) to the 50 Hz runtime, and the command path back."""

    enabled: bool = True
    """Delay the state (False: zero latency)."""
    kind: str = "lcp"
    """``lcp`` (UDP datagrams, a late one never blocks a newer one) or ``baseline`` (JSON over TCP:
    in order, so one late message holds back all that follow)."""
    latency_quantiles_s: tuple[tuple[float, float], ...] = ()
    """(quantile, latency s) points of the one-way latency, log-interpolated; () takes the table measured
    for ``kind`` (LCP_LATENCY_QUANTILES_S / BASELINE_LATENCY_QUANTILES_S)."""
    compute_s: float = 0.9e-3
    """Runtime cycle compute before the command leaves, s (in-loop median 0.7-0.9 ms, docs/twin.md)."""
    command_latency_s: float = 82e-6
    """Command latency runtime -> flight controller, s (LCP p50)."""
    compute_jitter_s: float = 0.0
    """Compute-time jitter, s, in [0, 0.015]: each cycle's compute is ``compute_s`` + U[0, this] (drawn per
    cycle from its own stream, only when > 0; below the 20 ms period, so commands stay in order)."""

    def __post_init__(self) -> None:
        _check(self.kind in TRANSPORTS, "TransportEffects.kind", f"one of {TRANSPORTS}", self.kind)
        q = self.quantiles()
        ok = len(q) >= 2 and q[0][0] == 0.0 and q[-1][0] == 1.0 and all(
            a[0] < b[0] and 0 < a[1] <= b[1] for a, b in zip(q, q[1:], strict=False))
        _check(ok, "TransportEffects.latency_quantiles_s",
               "increasing (quantile, latency > 0) pairs from quantile 0 to 1", self.latency_quantiles_s)
        _check(self.compute_s >= 0 and self.command_latency_s >= 0, "TransportEffects.compute_s/command_latency_s",
               ">= 0", (self.compute_s, self.command_latency_s))
        _check(0.0 <= self.compute_jitter_s <= 0.015, "TransportEffects.compute_jitter_s", "in [0, 0.015] s",
               self.compute_jitter_s)

    def quantiles(self) -> tuple[tuple[float, float], ...]:
        """The latency quantile table in use."""
        if self.latency_quantiles_s:
            return tuple(tuple(p) for p in self.latency_quantiles_s)
        return LCP_LATENCY_QUANTILES_S if self.kind == "lcp" else BASELINE_LATENCY_QUANTILES_S


@dataclass(frozen=True)
class TwinConfig:
    """The twin: task preset, effects, trial protocol."""

    name: str = "paper"
    """Preset name this config was derived from."""
    task_preset: str = "real"
    """Task preset for windows, gates, termination and the action mapping."""
    racket: RacketEffects = field(default_factory=RacketEffects)
    """Racket effects."""
    vehicle: VehicleEffects = field(default_factory=VehicleEffects)
    """Airframe effects."""
    battery: BatteryEffects = field(default_factory=BatteryEffects)
    """Battery effects."""
    sensing: SensingEffects = field(default_factory=SensingEffects)
    """Sensing and estimation effects."""
    transport: TransportEffects = field(default_factory=TransportEffects)
    """State transport effects."""
    trial_cap_s: float = 600.0
    """Longest trial, s of simulated flight (the battery usually ends a trial first)."""
    stale_after_s: float = 0.05
    """Runtime failsafe: state older than this sends a level hover (RuntimeConfig.stale_after)."""
    hover_gain: float = 4.0
    """Flight controller attitude gain in the runtime's hover (failsafe) mode, 1/s."""
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    """The runtime's fail-safe (``deploy.safety``: soft box and its look-ahead, tilt, speed, ball lost -> hold,
    then land). A trial whose fail-safe latched ends as ``ball_dropped`` when its hold ends (``hold_s`` after the latch:
    the juggling has stopped, and the twin has no floor to land on) unless the task's rules end it first."""

    def __post_init__(self) -> None:
        _check(self.trial_cap_s > 0, "TwinConfig.trial_cap_s", "> 0", self.trial_cap_s)
        _check(self.stale_after_s > 0, "TwinConfig.stale_after_s", "> 0", self.stale_after_s)
        _check(self.hover_gain > 0, "TwinConfig.hover_gain", "> 0", self.hover_gain)

    def trial_limit_s(self) -> float:
        """Simulated seconds after which a trial stops: the cap, or the battery's flight time."""
        if self.battery.enabled:
            return min(self.trial_cap_s, self.battery.flight_time_s)
        return self.trial_cap_s


def _ideal() -> TwinConfig:
    """Every effect off: the ideal simulator behind the deployment runtime."""
    return TwinConfig(name="ideal", racket=RacketEffects(enabled=False), vehicle=VehicleEffects(enabled=False),
                      battery=BatteryEffects(enabled=False), sensing=SensingEffects(enabled=False),
                      transport=TransportEffects(enabled=False))


TWIN_PRESETS = {"paper": TwinConfig, "ideal": _ideal}
"""Twin preset name -> factory: ``paper`` (every effect on, LCP), ``ideal`` (every effect off)."""


def twin_preset(name: str) -> TwinConfig:
    """A named twin preset; unknown names raise ValueError listing the valid ones."""
    if name not in TWIN_PRESETS:
        raise ValueError(f"unknown twin preset {name!r}; valid: {', '.join(sorted(TWIN_PRESETS))}")
    return TWIN_PRESETS[name]()


def _merge(base: dict[str, Any], over: dict[str, Any], where: str) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        if k not in base:
            raise ValueError(f"unknown twin config field {where}{k!r}; valid: {', '.join(sorted(base))}")
        out[k] = (_merge(base[k], v, f"{where}{k}.") if isinstance(base[k], dict) and isinstance(v, dict)
                  else _leaf(base[k], v, f"{where}{k}"))
    return out


def _leaf(default: Any, value: Any, name: str) -> Any:
    """``value`` for the field ``name`` whose default is ``default``; ValueError if a number or flag is
    given as something else (YAML reads ``inf`` as text: infinity is ``.inf``)."""
    if isinstance(default, bool):
        if not isinstance(value, bool):
            raise ValueError(f"twin config field {name} must be true or false (got {value!r})")
    elif isinstance(default, (int, float)) and (isinstance(value, bool) or not isinstance(value, (int, float))):
        hint = ("; YAML writes infinity and not-a-number as .inf and .nan"
                if str(value).strip().lower().lstrip("+-") in ("inf", "infinity", "nan") else "")
        raise ValueError(f"twin config field {name} must be a number (got {value!r}{hint})")
    return value


def twin_config_from_dict(data: dict[str, Any]) -> TwinConfig:
    """``{"preset": NAME, field: value, group: {field: value}}`` -> TwinConfig (preset default ``paper``)."""
    data = dict(data or {})
    base = twin_preset(str(data.pop("preset", "paper")))
    merged = _merge(to_dict(base), data, "")
    if isinstance(merged["safety"].get("box_z"), list):
        merged["safety"]["box_z"] = tuple(float(x) for x in merged["safety"]["box_z"])
    for group in ("transport",):
        q = merged[group].get("latency_quantiles_s")
        if q:
            merged[group]["latency_quantiles_s"] = tuple(tuple(float(x) for x in p) for p in q)
    return from_dict(TwinConfig, merged)


def load_twin_config(path: str | Path) -> TwinConfig:
    """Read a twin YAML file (see module docstring) with :func:`jugglerl.yaml_file.read_yaml_mapping` (at
    most 1 MiB, UTF-8, no YAML aliases); FileNotFoundError / ValueError naming the file."""
    path = Path(path)
    data = read_yaml_mapping(path, "twin config file", "a mapping of fields") or {}
    try:
        return twin_config_from_dict(data)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{path}: {exc}") from None



def load_twin(spec: str) -> TwinConfig:
    """A twin preset name (``TWIN_PRESETS``) or a YAML twin config file -> TwinConfig (the ``--twin`` of
    ``jugglerl experiment`` and ``jugglerl deploy twin``). ValueError for anything else, naming the valid
    presets."""
    if spec in TWIN_PRESETS:
        return twin_preset(spec)
    if spec.endswith((".yaml", ".yml")) or Path(spec).exists():
        return load_twin_config(spec)
    raise ValueError(f"--twin: unknown preset {spec!r}; valid: {', '.join(sorted(TWIN_PRESETS))} or a YAML file")

def dump_twin_config(cfg: TwinConfig) -> str:
    """The config as YAML text (readable by ``load_twin_config``)."""
    d = to_dict(cfg)
    d["preset"] = d.pop("name")
    return yaml.safe_dump(d, sort_keys=False)


def with_changes(cfg: TwinConfig, **groups: dict[str, Any]) -> TwinConfig:
    """``cfg`` with fields of effect groups replaced, e.g. ``with_changes(cfg, transport={"kind": "baseline"})``."""
    return replace(cfg, **{g: replace(getattr(cfg, g), **ch) for g, ch in groups.items()})


def sample_latencies(quantiles: tuple[tuple[float, float], ...], u: np.ndarray) -> np.ndarray:
    """Inverse CDF of the latency table at uniforms ``u`` (k,) in [0, 1]: log-linear between points, s (k,)."""
    q = np.array([p for p, _ in quantiles], dtype=float)
    log_l = np.log(np.array([lat for _, lat in quantiles], dtype=float))
    u = np.asarray(u, dtype=float)
    seg = np.searchsorted(q[1:], u, side="left")  # first segment whose upper quantile is >= u
    beyond = seg >= len(q) - 1
    seg = np.minimum(seg, len(q) - 2)
    q0, q1 = q[seg], q[seg + 1]
    w = np.where(q1 == q0, 0.0, (u - q0) / np.where(q1 == q0, 1.0, q1 - q0))
    out = np.exp(log_l[seg] + w * (log_l[seg + 1] - log_l[seg]))
    return np.where(beyond, np.exp(log_l[-1]), out)


def sample_latency(quantiles: tuple[tuple[float, float], ...], u: float) -> float:
    """Inverse CDF of the latency table at uniform ``u`` in [0, 1]: log-linear between points, s."""
    return float(sample_latencies(quantiles, np.array([u]))[0])
