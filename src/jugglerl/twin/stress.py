"""Stress sweep: the real-world protocol rerun while one twin effect moves along a range (``jugglerl experiment
stress``).

Each :class:`Axis` of :data:`AXES` sets one effect (one or a few ``TwinConfig`` fields, or the ball's mass as
``light-ball`` does) on top of a base twin (the ``paper`` preset by default); everything else stays the
base's. Latency axes add to the base's latency, the others set absolute values; none tells the estimators
(``sensing.estimator_mocap_delay_s`` stays the base's). A point equal to the base's own value gives the
base twin itself. :func:`envelope_points` draws K twins with every effect at once, uniformly inside the
envelope (:data:`ENVELOPE`).

:func:`run_stress` runs, for every point and controller, ``real-world``'s two settings (fixed and varying
release) with one seed, and caches each point's record in ``OUT/cache/<key>/result.json`` (the report's
atomic write and cache key, ``report.runner``): the key hashes the resolved twin, ball mass, controller,
trials, seed and the policy file, so a rerun or a crash redoes only missing points, and a point equal to
the base shares the nominal run. Each point is looked up again just before it runs, so several sweeps on
one ``--out`` (e.g. the same axes in another order, on another core) share the work.
"""

from __future__ import annotations

import hashlib
import json
import math
import tempfile
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from jugglerl.params import to_dict
from jugglerl.task.config import TaskConfig
from jugglerl.twin.config import TwinConfig, twin_preset, with_changes
from jugglerl.twin.plant import END_REASONS

STRESS_VERSION = 1
"""Bump when the same point config would produce a different record (invalidates the cache)."""
POINT_STAGE = "stress-point"
"""Cache name of one point (``report.runner.cache_key(POINT_STAGE, STRESS_VERSION, config, policy)``)."""
NOMINAL_TARGET = 0.75
"""The fraction of the nominal mean the plot marks (the line a point should stay above)."""
CONTROLLERS = ("policy", "mbpp")
"""Controllers a sweep can fly."""

Variant = tuple[TwinConfig, "float | None"]
"""(twin config, ball mass in kg or None for the task's own ball)."""


@dataclass(frozen=True)
class Axis:
    """One effect of the sweep and the points it takes."""

    name: str
    """Registry key, e.g. ``mocap_latency_ms``."""
    label: str
    """Axis label of the plot."""
    unit: str
    """Unit of the point values."""
    points: tuple[float, ...]
    """Default points."""
    fields: tuple[str, ...]
    """Twin fields it sets (``group.field``; ``task.sim.ball.mass`` for the ball)."""
    doc: str
    """How a value maps to the fields."""
    apply: Callable[[Variant, float], Variant]
    """(base variant, value) -> the variant at that value."""


def _set(group: str, scale: float, offset: float, *names: str) -> Callable[[Variant, float], Variant]:
    def f(v: Variant, x: float) -> Variant:
        return with_changes(v[0], **{group: {n: offset + x * scale for n in names}}), v[1]
    return f


def _add(group: str, name: str) -> Callable[[Variant, float], Variant]:
    def f(v: Variant, x: float) -> Variant:
        return with_changes(v[0], **{group: {name: getattr(getattr(v[0], group), name) + x * 1e-3}}), v[1]
    return f


LOOP_MOCAP_MAX_MS = 15.0
"""``loop_latency_ms``: the mocap takes the extra latency up to this, ms; the rest goes half to compute, half
to the command."""
LOOP_JITTER_MS = (2.0, 1.0)
"""``loop_latency_ms``: mocap and compute jitter, ms, whenever its value is > 0."""


def _loop(v: Variant, x: float) -> Variant:
    mocap = min(x, LOOP_MOCAP_MAX_MS)
    rest = (x - mocap) / 2.0
    tw = v[0]
    s, t = tw.sensing, tw.transport
    sensing = {"mocap_latency_s": s.mocap_latency_s + mocap * 1e-3}
    transport = {"compute_s": t.compute_s + rest * 1e-3, "command_latency_s": t.command_latency_s + rest * 1e-3}
    if x > 0:
        sensing["mocap_latency_jitter_s"] = LOOP_JITTER_MS[0] * 1e-3
        transport["compute_jitter_s"] = LOOP_JITTER_MS[1] * 1e-3
    return with_changes(tw, sensing=sensing, transport=transport), v[1]


def _ball(v: Variant, x: float) -> Variant:
    own = TaskConfig.preset(v[0].task_preset).sim.ball.mass
    kg = x * 1e-3
    return v[0], None if abs(kg - own) < 1e-9 else kg


def _axes(*axes: Axis) -> dict[str, Axis]:
    return {a.name: a for a in axes}


AXES: dict[str, Axis] = _axes(
    Axis("mocap_latency_ms", "extra mocap latency (ms)", "ms", (0, 5, 10, 15), ("sensing.mocap_latency_s",),
         "added to the base's mocap latency (the estimators are not told)", _add("sensing", "mocap_latency_s")),
    Axis("compute_latency_ms", "extra compute time (ms)", "ms", (0, 2.5, 5), ("transport.compute_s",),
         "added to the runtime's compute time per cycle", _add("transport", "compute_s")),
    Axis("command_latency_ms", "extra command latency (ms)", "ms", (0, 2.5, 5), ("transport.command_latency_s",),
         "added to the command's latency to the flight controller", _add("transport", "command_latency_s")),
    Axis("loop_latency_ms", "extra loop latency (ms)", "ms", (0, 10, 18, 25),
         ("sensing.mocap_latency_s", "transport.compute_s", "transport.command_latency_s",
          "sensing.mocap_latency_jitter_s", "transport.compute_jitter_s"),
         f"total extra latency: mocap up to {LOOP_MOCAP_MAX_MS:g} ms, the rest half compute, half command; "
         f"above 0 also {LOOP_JITTER_MS[0]:g} ms mocap and {LOOP_JITTER_MS[1]:g} ms compute jitter", _loop),
    Axis("mocap_jitter_ms", "mocap latency jitter (ms)", "ms", (0, 2, 5), ("sensing.mocap_latency_jitter_s",),
         "each mocap sample's latency + U[0, value]", _set("sensing", 1e-3, 0.0, "mocap_latency_jitter_s")),
    Axis("compute_jitter_ms", "compute jitter (ms)", "ms", (0, 2, 5), ("transport.compute_jitter_s",),
         "each cycle's compute time + U[0, value]", _set("transport", 1e-3, 0.0, "compute_jitter_s")),
    Axis("racket_e_sweet", "sweet-spot restitution (drop test)", "", (0.76, 0.82, 0.88),
         ("racket.e_sweet_measured",), "the sweet spot's drop-test restitution",
         _set("racket", 1.0, 0.0, "e_sweet_measured")),
    Axis("racket_e_outer", "outer-annulus restitution (drop test)", "", (0.58, 0.64, 0.70),
         ("racket.e_outer_measured",), "the outer annulus' drop-test restitution",
         _set("racket", 1.0, 0.0, "e_outer_measured")),
    Axis("racket_tilt_deg", "racket normal tilt std (deg)", "deg", (0, 1, 2, 3), ("racket.normal_tilt_deg",),
         "std of the contact normal's random tilt per hit", _set("racket", 1.0, 0.0, "normal_tilt_deg")),
    Axis("dropout_pct", "mocap dropout (%)", "%", (0, 5, 10), ("sensing.mocap_dropout", "sensing.ball_dropout"),
         "drone pose and ball marker samples lost, both", _set("sensing", 0.01, 0.0, "mocap_dropout", "ball_dropout")),
    Axis("position_noise_mm", "mocap position noise (mm)", "mm", (1, 2, 3),
         ("sensing.mocap_pos_sigma", "sensing.ball_marker_sigma"), "position noise std of drone and ball markers",
         _set("sensing", 1e-3, 0.0, "mocap_pos_sigma", "ball_marker_sigma")),
    Axis("rotor_lag_pct", "rotor lag change (%)", "%", (-25, 0, 25), ("vehicle.motor_time_constant_scale",),
         "rotor lag T_m x (1 + value / 100)", _set("vehicle", 0.01, 1.0, "motor_time_constant_scale")),
    Axis("thrust_spread_pct", "per-rotor thrust offset (%)", "%", (0, 4, 8), ("vehicle.thrust_spread_pattern",),
         "rotors on one side +value %, the other side -value %", _set("vehicle", 0.01, 0.0, "thrust_spread_pattern")),
    Axis("mass_pct", "mass change (%)", "%", (-5, 0, 5), ("vehicle.mass_scale",),
         "mass x (1 + value / 100), unknown to the runtime", _set("vehicle", 0.01, 1.0, "mass_scale")),
    Axis("battery_sag_pct", "battery thrust sag (%)", "%", (0, 10, 20), ("battery.thrust_sag",),
         "thrust lost at the end of the pack", _set("battery", 0.01, 0.0, "thrust_sag")),
    Axis("ball_mass_g", "ball mass (g)", "g", (5, 47.2, 60), ("task.sim.ball.mass",),
         "the ball's mass (drag from the mass), as light-ball sets it; 47.2 g is the task's own ball", _ball),
)
"""The sweep's axes, by name (module docstring)."""

ENVELOPE: dict[str, tuple[float, float]] = {
    "mocap_latency_ms": (0.0, LOOP_MOCAP_MAX_MS), "racket_e_sweet": (0.76, 0.88), "racket_e_outer": (0.58, 0.70),
    "racket_tilt_deg": (0.0, 3.0), "dropout_pct": (0.0, 10.0), "position_noise_mm": (1.0, 3.0),
    "rotor_lag_pct": (-25.0, 25.0), "thrust_spread_pct": (0.0, 8.0), "mass_pct": (-5.0, 5.0),
    "battery_sag_pct": (0.0, 20.0)}
"""Uniform ranges of the envelope's twins per axis; besides these, compute + command latency U[0, 10] ms
(half each) and the loop's jitter (``LOOP_JITTER_MS``)."""
ENVELOPE_COMPUTE_COMMAND_MS = (0.0, 10.0)
"""The envelope's extra compute + command latency range, ms (split evenly)."""


def check_axes(names: Iterable[str]) -> list[str]:
    """``names`` as a list; ValueError naming the valid axes for an unknown one."""
    out = list(names)
    for n in out:
        if n not in AXES:
            raise ValueError(f"unknown stress axis {n!r}; valid: {', '.join(AXES)}")
    return out


def variant(base: TwinConfig, values: Mapping[str, float]) -> Variant:
    """The base twin with each ``axis: value`` of ``values`` applied (in :data:`AXES` order)."""
    check_axes(values)
    v: Variant = (base, None)
    for name, axis in AXES.items():
        if name in values:
            v = axis.apply(v, float(values[name]))
    return v


def envelope_points(k: int, seed: int) -> list[dict[str, float]]:
    """``k`` envelope twins as ``{axis: value}`` (drawn from ``seed``, every axis at once)."""
    rng = np.random.default_rng([int(seed), 0x57E5])
    out = []
    for _ in range(k):
        d = {a: float(rng.uniform(lo, hi)) for a, (lo, hi) in ENVELOPE.items()}
        cc = float(rng.uniform(*ENVELOPE_COMPUTE_COMMAND_MS)) / 2.0
        d.update(compute_latency_ms=cc, command_latency_ms=cc, mocap_jitter_ms=LOOP_JITTER_MS[0],
                 compute_jitter_ms=LOOP_JITTER_MS[1])
        out.append(d)
    return out


def changes(base: TwinConfig, v: Variant) -> dict[str, Any]:
    """The fields of ``v`` that differ from ``base`` (``group.field: value``; ``task.sim.ball.mass`` in kg)."""
    a, b = to_dict(base), to_dict(v[0])
    out = {f"{g}.{k}": val for g, grp in b.items() if isinstance(grp, dict)
           for k, val in grp.items() if a[g][k] != val}
    out.update({k: val for k, val in b.items() if not isinstance(val, dict) and a[k] != val})
    if v[1] is not None:
        out["task.sim.ball.mass"] = v[1]
    return out


def summarise(result: dict) -> dict:
    """A ``real-world`` result (``run_experiment``) as a point record: per setting mean / min / trials /
    ends, over both the mean and min hits per trial, the trial-end causes counted (``END_REASONS``),
    crashes (``drone_out``), drops (``ball_dropped``) and ``latched`` (fail-safe trigger -> trials it latched)."""
    rec: dict[str, Any] = {}
    hits: list[int] = []
    causes = dict.fromkeys(END_REASONS, 0)
    latched: dict[str, int] = {}
    for s in ("fixed", "varying"):
        r = result["settings"][s]
        for k, n in r.get("safety_triggers", {}).items():
            latched[k] = latched.get(k, 0) + n
        rec[s] = {"mean": r["mean"], "min": r["min"], "max": r["max"], "trials": r["trials"], "ends": r["ends"]}
        hits += r["trials"]
        for e in r["ends"]:
            causes[e] = causes.get(e, 0) + 1
    rec.update(mean=float(np.mean(hits)), min=float(np.min(hits)), causes=causes, crashes=causes["drone_out"],
               drops=causes["ball_dropped"], latched=latched, wall_s=result.get("wall_s"))
    return rec


def run_point(twin: TwinConfig, ball_mass_kg: float | None, controller: str, trials: int, seed: int,
              policy: str) -> dict:
    """One point: ``real-world`` (fixed and varying release) flown by ``controller``; its :func:`summarise`."""
    from jugglerl.twin.experiments import ExperimentConfig, run_experiment

    result, _ = run_experiment("real-world", twin, ExperimentConfig(trials=trials, seed=seed, policy=policy),
                               controller=controller, ball_mass_kg=ball_mass_kg)
    return summarise(result)


def policy_fingerprint(checkpoint: str, preset: str) -> str:
    """SHA-256 (16 hex) of the policy file (the shipped one for 'default'); 'missing' when there is none."""
    from jugglerl.training.checkpoints import shipped_policy_path

    path = shipped_policy_path(preset) if checkpoint == "default" else Path(checkpoint)
    return hashlib.sha256(path.read_bytes()).hexdigest()[:16] if path.is_file() else "missing"


@dataclass(frozen=True)
class _Job:
    key: str
    twin: TwinConfig
    ball: float | None
    controller: str


def _ratio(x: float, nominal: float) -> float | None:
    return None if nominal <= 0 else x / nominal


def run_stress(checkpoint: str = "default", axes: Sequence[str] | None = None,
               controllers: Sequence[str] = CONTROLLERS, trials: int = 3, cap_s: float = 60.0, seed: int = 41,
               out_dir: str | Path = "runs/stress", points: Mapping[str, Sequence[float]] | None = None,
               envelope: int = 0, base: TwinConfig | None = None,
               progress: Callable[[str], None] | None = None) -> dict:
    """Run the sweep (module docstring); returns the ``stress.json`` dict. ``points`` overrides axes' points;
    ``envelope``: that many envelope twins besides the axes; ``base``: the twin (default ``paper``)."""
    from jugglerl.report.runner import cache_key, read_cached_result, write_atomic

    say = progress or (lambda msg: None)
    axes = check_axes(AXES if axes is None else axes)
    points = dict(points or {})
    check_axes(points)
    for c in controllers:
        if c not in CONTROLLERS:
            raise ValueError(f"unknown controller {c!r}; valid: {', '.join(CONTROLLERS)}")
    base = replace(base or twin_preset("paper"), trial_cap_s=float(cap_s))
    fp = policy_fingerprint(checkpoint, base.task_preset)
    cache = Path(out_dir) / "cache"
    jobs: dict[str, _Job] = {}

    def job(v: Variant, controller: str) -> str:
        config = {"twin": to_dict(v[0]), "ball_mass_kg": v[1], "controller": controller, "trials": trials,
                  "seed": seed, "experiment": "real-world"}
        key = cache_key(POINT_STAGE, STRESS_VERSION, config, fp if controller == "policy" else None)
        jobs.setdefault(key, _Job(key, v[0], v[1], controller))
        return key

    plan: list[tuple[str, str, float | None, dict, str]] = []  # (section, axis, value, changes, key) per job
    for c in controllers:
        plan.append(("nominal", "", None, {}, job((base, None), c)))
    for name in axes:
        for x in points.get(name, AXES[name].points):
            try:
                v = AXES[name].apply((base, None), float(x))
            except ValueError as exc:
                raise ValueError(f"{name}={x:g}: {exc}") from None
            for c in controllers:
                plan.append(("axes", name, float(x), changes(base, v), job(v, c)))
    for i, values in enumerate(envelope_points(envelope, seed)):
        v = variant(base, values)
        for c in controllers:
            plan.append(("envelope", str(i), None, {"values": values, "changes": changes(base, v)}, job(v, c)))

    records: dict[str, dict] = {}
    todo = []
    for key in jobs:
        f = cache / key / "result.json"
        rec = read_cached_result(f) if f.is_file() else None
        if rec is not None:
            records[key] = rec
        else:
            todo.append(key)
    say(f"stress: {len(jobs)} points x controller ({len(jobs) - len(todo)} cached), {trials} trials per setting, "
        f"cap {cap_s:g} s, seed {seed}, out {out_dir}")
    with tempfile.TemporaryDirectory() as tmp:
        onnx: list[str] = []

        def policy_file() -> str:
            if not onnx:
                from jugglerl.twin.experiments import onnx_policy_file
                onnx.append(str(onnx_policy_file(checkpoint, base.task_preset, Path(tmp))))
            return onnx[0]

        for n, key in enumerate(todo, 1):
            jb = jobs[key]
            f = cache / key / "result.json"
            rec = read_cached_result(f) if f.is_file() else None  # another run on the same --out did it
            if rec is not None:
                records[key] = rec
                continue
            rec = run_point(jb.twin, jb.ball, jb.controller, trials, seed,
                            policy_file() if jb.controller == "policy" else checkpoint)
            rec = {**rec, "key": key, "controller": jb.controller}
            (cache / key).mkdir(parents=True, exist_ok=True)
            write_atomic(cache / key / "result.json", json.dumps(rec, indent=1, default=float) + "\n")
            records[key] = rec
            say(f"stress: [{n}/{len(todo)}] {jb.controller} {_where(plan, key)}: {rec['mean']:.1f} hits per trial "
                f"(fixed {rec['fixed']['mean']:.1f}, varying {rec['varying']['mean']:.1f}), crashes {rec['crashes']}, "
                f"drops {rec['drops']}")
    return _assemble(plan, records, base, checkpoint, controllers, trials, cap_s, seed, envelope)


def _where(plan: list, key: str) -> str:
    for section, axis, value, _, k in plan:
        if k == key:
            return "nominal" if section == "nominal" else (f"{axis}={value:g}" if section == "axes" else
                                                           f"envelope #{axis}")
    return key


def _point(rec: dict, nominal: dict, extra: dict) -> dict:
    out = {**extra, **{k: rec[k] for k in ("controller", "mean", "min", "fixed", "varying", "causes", "crashes",
                                           "drops", "key")}}
    out["latched"] = rec.get("latched")  # None: a point cached before the count was kept
    out["ratio"] = _ratio(rec["mean"], nominal["mean"])
    out["ratio_fixed"] = _ratio(rec["fixed"]["mean"], nominal["fixed"]["mean"])
    out["ratio_varying"] = _ratio(rec["varying"]["mean"], nominal["varying"]["mean"])
    return out


def _assemble(plan: list, records: dict[str, dict], base: TwinConfig, checkpoint: str, controllers: Sequence[str],
              trials: int, cap_s: float, seed: int, envelope: int) -> dict:
    nominal = {records[k]["controller"]: records[k] for s, _, _, _, k in plan if s == "nominal"}
    out: dict[str, Any] = {
        "protocol": {"experiment": "real-world", "settings": ["fixed", "varying"], "checkpoint": checkpoint,
                     "base_twin": base.name, "controllers": list(controllers), "trials_per_setting": trials,
                     "trial_cap_s": cap_s, "seed": seed, "envelope": envelope, "nominal_target": NOMINAL_TARGET,
                     "twin": to_dict(base)},
        "nominal": {c: _point(r, r, {}) for c, r in nominal.items()}, "axes": {}, "envelope": []}
    for section, axis, value, ch, key in plan:
        rec = records[key]
        c = rec["controller"]
        if section == "axes":
            a = AXES[axis]
            entry = out["axes"].setdefault(axis, {"label": a.label, "unit": a.unit, "fields": list(a.fields),
                                                  "doc": a.doc, "points": [], "results": {}})
            if value not in entry["points"]:
                entry["points"].append(value)
            entry["results"].setdefault(c, []).append(_point(rec, nominal[c], {"value": value, "changes": ch}))
        elif section == "envelope":
            i = int(axis)
            if len(out["envelope"]) <= i:
                out["envelope"].append({"values": ch["values"], "changes": ch["changes"], "results": {}})
            out["envelope"][i]["results"][c] = _point(rec, nominal[c], {})
    return out


def _fmt(x: float | None, f: str = ".2f") -> str:
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else format(x, f)


def _causes(c: dict) -> str:
    return ", ".join(f"{k} {v}" for k, v in c.items() if v) or "—"


def _latched(r: dict) -> str:
    got = r.get("latched")
    return "—" if got is None else (", ".join(f"{k} {v}" for k, v in got.items()) or "0")


def markdown(result: dict) -> str:
    """``stress.md``: the nominal twin, a table per axis and the envelope's twins."""
    p = result["protocol"]
    lines = [f"# `jugglerl experiment stress` (base twin `{p['base_twin']}`)", "",
             f"`real-world` protocol (fixed 1.65 m and varying U[1.5, 1.95] m release), {p['trials_per_setting']} "
             f"trials per setting, trial cap {p['trial_cap_s']:g} s, seed {p['seed']}, checkpoint `{p['checkpoint']}`. "
             "Hits = mean successful hits per trial; ratio = the point's mean / the nominal twin's (same controller); "
             "crashes = trials ended `drone_out`, drops = `ball_dropped`, fail-safe = trials its trigger latched "
             "(docs/deploy.md, 'Fail-safe').", "",
             "## Nominal", "", "| controller | fixed | varying | mean | min | crashes | drops | fail-safe | causes |",
             "|---|---|---|---|---|---|---|---|---|"]
    for c, r in result["nominal"].items():
        lines.append(f"| {c} | {r['fixed']['mean']:.1f} | {r['varying']['mean']:.1f} | {r['mean']:.1f} | "
                     f"{r['min']:.0f} | {r['crashes']} | {r['drops']} | {_latched(r)} | {_causes(r['causes'])} |")
    for name, a in result["axes"].items():
        lines += ["", f"## {name}: {a['label']}", "", f"{a['doc']} ({', '.join(f'`{f}`' for f in a['fields'])}).", "",
                  "| point | controller | fixed | varying | ratio | crashes | drops | fail-safe | causes |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for c, recs in a["results"].items():
            for r in recs:
                lines.append(f"| {r['value']:g} {a['unit']} | {c} | {r['fixed']['mean']:.1f} | "
                             f"{r['varying']['mean']:.1f} | {_fmt(r['ratio'])} | {r['crashes']} | {r['drops']} | "
                             f"{_latched(r)} | {_causes(r['causes'])} |")
    if result["envelope"]:
        lines += ["", "## Envelope", "", "Every effect at once, drawn uniformly inside the envelope.", "",
                  "| # | controller | fixed | varying | ratio | crashes | drops | fail-safe | values |",
                  "|---|---|---|---|---|---|---|---|---|"]
        for i, e in enumerate(result["envelope"]):
            vals = ", ".join(f"{k} {v:.3g}" for k, v in e["values"].items())
            for c, r in e["results"].items():
                lines.append(f"| {i} | {c} | {r['fixed']['mean']:.1f} | {r['varying']['mean']:.1f} | "
                             f"{_fmt(r['ratio'])} | {r['crashes']} | {r['drops']} | {_latched(r)} | {vals} |")
    return "\n".join(lines) + "\n"


def write_outputs(result: dict, out_dir: str | Path) -> list[Path]:
    """Write ``stress.json``, ``stress.md`` and ``stress.png`` into ``out_dir``; returns their paths."""
    from jugglerl.report.runner import write_atomic
    from jugglerl.twin.plots import plot_stress

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_atomic(out / "stress.json", json.dumps(result, indent=1, default=float) + "\n")
    write_atomic(out / "stress.md", markdown(result))
    return [out / "stress.json", out / "stress.md", plot_stress(result, out / "stress.png")]
