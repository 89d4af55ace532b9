"""The paper's real-world experiments, reproduced in the lockstep twin (``jugglerl experiment NAME``).

Protocol (paper Sec. IV-D/E): each setting runs ``trials`` consecutive trials of juggling until
failure, with the apex window [1.6, 1.85] m of the ``real`` task. The count is the paper's metric,
successful hits (a counted hit whose next apex lies in the window). A trial ends on the task's
termination rules, an empty battery (``BatteryEffects``), or the trial cap (``TwinConfig.trial_cap_s``).
All trials of an experiment fly one airframe (``VehicleEffects``, drawn from the seed), each trial
on a fresh battery; the same seed gives the same results.

=========== ====================================================================================
experiment  settings
=========== ====================================================================================
real-world  ``fixed`` (release 1.65 m), ``varying`` (release U[1.5, 1.95] m)
baseline    ``mbpp``: the model-based baseline through the same twin, fixed release height
light-ball  ``5g``: a 5 g ball, zero-shot, fixed release height
lcp         ``lcp`` and ``baseline``: LCP vs the baseline JSON/TCP state transport, fixed height
behaviour   ``fixed`` with the trajectory recorded; plots of the longest trial
=========== ====================================================================================
"""

from __future__ import annotations

import math
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from jugglerl.params import to_dict
from jugglerl.task.config import TaskConfig
from jugglerl.twin.config import TwinConfig, with_changes
from jugglerl.twin.lockstep import ControllerPolicy, TrialResult, run_lockstep

FIXED_RELEASE_M = 1.65
"""The paper's fixed release height, m."""
VARYING_RELEASE_M = (1.5, 1.95)
"""The paper's varying release range, m."""
LIGHT_BALL_KG = 0.005
"""The paper's light ball, kg."""

PAPER = {
    "real-world": {"fixed": {"trials": [301, 290, 325, 410, 401, 165, 217, 414, 232, 355]},
                   "varying": {"trials": [454, 400, 460, 432, 460, 307, 355, 423, 462, 283]}},
    "baseline": {"mbpp": {"mean": 3.1, "max": 14.0}},
    "light-ball": {"5g": {"trials": [162, 23, 252, 494, 79, 92, 219, 77, 19, 42]}},
    "lcp": {"lcp": {"mean": 311.0, "std": 86.7}, "baseline": {"mean": 200.2, "std": 186.8}},
    "behaviour": {"fixed": {"max": 462.0, "mean_ball_xy_m": 0.129}},
}
"""The paper's real-world numbers (Tab. IV-VII, Sec. IV-E), per experiment and setting."""

EXPERIMENTS = ("real-world", "baseline", "light-ball", "lcp", "behaviour")
"""Experiment names, in the paper's order."""


MAX_TRIALS = 10_000
"""Most trials per setting: the lockstep twin holds every trial of a run in memory at once, so an
absurd count (``--trials 1000000000``) would exhaust memory instead of failing with a message."""


@dataclass(frozen=True)
class ExperimentConfig:
    """What an experiment runs on."""

    trials: int = 10
    """Trials per setting (the paper: 10 consecutive trials), at most MAX_TRIALS (they run as one batch)."""
    seed: int = 0
    """Seed of initial states, sensors, latencies and the airframe."""
    policy: str = "default"
    """Policy: 'default' (shipped for the twin's task preset), a policy.pt / model_*.pt, or a policy.onnx."""

    def __post_init__(self) -> None:
        if not 1 <= self.trials <= MAX_TRIALS:
            raise ValueError(f"ExperimentConfig.trials must be in [1, {MAX_TRIALS}] (got {self.trials})")


Setting = tuple[str, TwinConfig, TaskConfig, bool]
"""(name, twin config, task, uses MBPP)."""


def _task(twin: TwinConfig, release: float | tuple[float, float], ball_mass: float | None = None) -> TaskConfig:
    task = TaskConfig.preset(twin.task_preset)
    if isinstance(release, tuple):
        task = replace(task, dr=replace(task.dr, ball_z=release))
    else:
        task = replace(task, release_height=release, dr=replace(task.dr, ball_z=()))
    if ball_mass is not None:
        task = replace(task, sim=replace(task.sim, ball=replace(task.sim.ball, mass=ball_mass)))
    return task


def _settings(name: str, twin: TwinConfig) -> list[Setting]:
    """(setting, twin config, task, uses MBPP) for experiment ``name``."""
    fixed = _task(twin, FIXED_RELEASE_M)
    if name == "real-world":
        return [("fixed", twin, fixed, False), ("varying", twin, _task(twin, VARYING_RELEASE_M), False)]
    if name == "baseline":
        return [("mbpp", twin, fixed, True)]
    if name == "light-ball":
        return [("5g", twin, _task(twin, FIXED_RELEASE_M, LIGHT_BALL_KG), False)]
    if name == "lcp":
        return [("lcp", with_changes(twin, transport={"kind": "lcp"}), fixed, False),
                ("baseline", with_changes(twin, transport={"kind": "baseline"}), fixed, False)]
    if name == "behaviour":
        return [("fixed", twin, fixed, False)]
    raise ValueError(f"unknown experiment {name!r}; valid: {', '.join(EXPERIMENTS)}")


def onnx_policy_file(policy: str, preset: str, folder: Path) -> Path:
    """The policy as an ONNX file the runtime loads: ``policy`` itself if it is one, else exported
    (``deploy.export.export_onnx``, as ``jugglerl export`` does) into ``folder``."""
    from jugglerl.deploy.export import export_onnx

    if str(policy).endswith(".onnx"):
        return Path(policy)
    out = folder / "policy.onnx"
    export_onnx(policy, out, preset=preset)
    return out


def stats(trials: list[float]) -> dict[str, float]:
    """mean / std (sample, ddof 1, as the paper's 86.7 for its fixed-height trials) / max / min of hit counts."""
    a = np.asarray(trials, float)
    std = float(a.std(ddof=1)) if a.size > 1 else 0.0
    return {"mean": float(a.mean()), "std": std, "max": float(a.max()), "min": float(a.min())}


def _same_but_release(a: TaskConfig, b: TaskConfig) -> bool:
    return replace(b, release_height=a.release_height, dr=replace(b.dr, ball_z=a.dr.ball_z)) == a


def _batches(settings: list[Setting]) -> list[list[Setting]]:
    """Settings grouped into lockstep batches: consecutive policy settings on the same twin whose tasks differ
    only in the release (``real-world``'s fixed and varying heights) run as one batch of trials."""
    out: list[list] = []
    for st in settings:
        last = out[-1][-1] if out else None
        if (last is not None and not st[3] and not last[3] and st[1] is last[1]
                and _same_but_release(last[2], st[2])):
            out[-1].append(st)
        else:
            out.append([st])
    return out


def _with(settings: list[Setting], controller: str, ball_mass_kg: float | None) -> list[Setting]:
    """``settings`` flown by MBPP (``controller == "mbpp"``) and with a ``ball_mass_kg`` ball (None: as they are)."""
    if controller not in ("policy", "mbpp"):
        raise ValueError(f"unknown controller {controller!r}; valid: policy, mbpp")
    out = []
    for name, tw, task, mbpp in settings:
        if ball_mass_kg is not None:
            task = replace(task, sim=replace(task.sim, ball=replace(task.sim.ball, mass=ball_mass_kg)))
        out.append((name, tw, task, mbpp or controller == "mbpp"))
    return out


def run_experiment(name: str, twin: TwinConfig, cfg: ExperimentConfig | None = None,
                   progress: Callable[[str, dict], None] | None = None, controller: str = "policy",
                   ball_mass_kg: float | None = None) -> tuple[dict, dict[str, list[TrialResult]]]:
    """Run experiment ``name``; returns (the JSON-able result, trial results per setting).

    Settings that differ only in the release height run as one lockstep batch (``_batches``): their
    ``wall_s`` is the batch's, and ``batch`` names the settings that shared it. ``controller``: who flies
    the policy's settings, ``policy`` or ``mbpp`` (MBPP through the same twin, as in ``baseline``);
    ``ball_mass_kg``: the ball of every setting, kg, the way ``light-ball`` sets it (None: the task's)."""
    from jugglerl.baseline import MBPPConfig, MBPPController
    from jugglerl.deploy.export import OnnxPolicy

    cfg = cfg or ExperimentConfig()
    out: dict = {"experiment": name, "settings": {}, "paper": PAPER[name]}
    trials_by_setting: dict[str, list[TrialResult]] = {}
    t_start = time.time()
    m = cfg.trials
    with tempfile.TemporaryDirectory() as tmp:
        onnx = None
        for group in _batches(_with(_settings(name, twin), controller, ball_mass_kg)):
            _, tw, task, mbpp = group[0]
            names = [g[0] for g in group]
            if mbpp:
                def make(i: int, task: TaskConfig = task):
                    return ControllerPolicy(MBPPController(task, 1, MBPPConfig(mocap_sigma=0.0, seed=cfg.seed + i)))
                controller = "mbpp"
            else:
                onnx = onnx or OnnxPolicy(onnx_policy_file(cfg.policy, twin.task_preset, Path(tmp)))

                def make(i: int, pol=onnx):
                    return pol
                controller = str(cfg.policy)

            def report(e: dict, names: list[str] = names) -> None:
                if e["event"] == "trial_end":  # the trial's own setting and its index in that setting
                    progress(names[e["trial"] // m], {**e, "trial": e["trial"] % m})
                else:
                    progress("+".join(names), e)

            t0 = time.time()
            res = run_lockstep(tw, task, make, m * len(group), seed=cfg.seed, vehicle_seed=cfg.seed,
                               record=name == "behaviour", progress=None if progress is None else report,
                               start_tasks=[g[2] for g in group for _ in range(m)] if len(group) > 1 else None)
            wall = time.time() - t0
            for k, (setting, _, stask, _) in enumerate(group):
                mine = res[k * m:(k + 1) * m]
                trials_by_setting[setting] = mine
                hits = [r.successful_hits for r in mine]
                out["settings"][setting] = {
                    "trials": hits, **stats(hits), "controller": controller,
                    "transport": tw.transport.kind if tw.transport.enabled else "none",
                    "release_m": list(stask.dr.ball_z) if stask.dr.ball_z else stask.release_height,
                    "ball_mass_kg": stask.sim.ball.mass, "wall_s": wall, "batch": names,
                    "trial_seconds": [r.seconds for r in mine], "ends": [r.end for r in mine],
                    "mean_ball_xy_m": float(np.mean([r.mean_ball_xy_m for r in mine])),
                    "details": [r.summary() for r in mine], **outcome_counts(mine)}
    out["protocol"] = protocol(twin, cfg)
    out["wall_s"] = time.time() - t_start
    return out, trials_by_setting


CRASH_ENDS = ("drone_out",)
"""Trial ends that are crashes: the drone left the arena."""
DROP_ENDS = ("ball_dropped", "ball_out")
"""Trial ends that are dropped balls (the drone stayed in the arena)."""


def outcome_counts(trials: list[TrialResult]) -> dict:
    """``crashes`` (trials ended by ``CRASH_ENDS``), ``balls_dropped`` (by ``DROP_ENDS``) and
    ``safety_triggers`` (trigger -> trials whose runtime fail-safe latched on it) of a setting's trials."""
    triggers: dict[str, int] = {}
    for r in trials:
        if r.safety_trigger is not None:
            triggers[r.safety_trigger] = triggers.get(r.safety_trigger, 0) + 1
    return {"crashes": sum(r.end in CRASH_ENDS for r in trials),
            "balls_dropped": sum(r.end in DROP_ENDS for r in trials), "safety_triggers": triggers}


def protocol(twin: TwinConfig, cfg: ExperimentConfig) -> dict:
    """The stated protocol: trials, cap, battery model, apex window, seed, the twin config."""
    task = TaskConfig.preset(twin.task_preset)
    b = twin.battery
    battery = "off (no flight-time limit)"
    if b.enabled:
        battery = (f"fresh pack per trial; thrust per command falls linearly to {1 - b.thrust_sag:.2f} over "
                   f"{b.flight_time_s:g} s, then the trial ends (battery_empty)")
    return {"trials_per_setting": cfg.trials, "seed": cfg.seed, "policy": cfg.policy,
            "trial_cap_s": twin.trial_cap_s, "trial_limit_s": twin.trial_limit_s(), "battery": battery,
            "apex_window_m": list(task.apex_window), "contact_window_m": list(task.contact_window),
            "metric": "successful hits until failure (counted hit whose next apex is in the apex window)",
            "twin": to_dict(twin)}


def _fmt(x: float) -> str:
    return "—" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.1f}"


def markdown(result: dict) -> str:
    """The result as a Markdown table with the paper's numbers beside ours."""
    name, p = result["experiment"], result["protocol"]
    lines = [f"# `jugglerl experiment {name}` (lockstep twin `{p['twin']['name']}`)", "",
             f"{p['trials_per_setting']} trials per setting until failure, seed {p['seed']}, policy `{p['policy']}`; "
             f"apex window {p['apex_window_m']} m; trial cap {p['trial_cap_s']:g} s; battery: {p['battery']}.", "",
             "| setting | our trials (successful hits) | mean | std | max | min | paper trials | paper mean "
             "| paper std | paper max | paper min |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for s, r in result["settings"].items():
        pp = result["paper"].get(s, {})
        pt = pp.get("trials")
        ps = stats(pt) if pt else {k: pp.get(k) for k in ("mean", "std", "max", "min")}
        ours = ", ".join(str(h) for h in r["trials"])
        theirs = ", ".join(str(h) for h in pt) if pt else "—"
        paper = " | ".join(_fmt(ps.get(k)) for k in ("mean", "std", "max", "min"))
        lines.append(f"| {s} | {ours} | {r['mean']:.1f} | {r['std']:.1f} | {r['max']:.0f} | {r['min']:.0f} | "
                     f"{theirs} | "
                     f"{paper} |")
    lines += ["", "| setting | controller | transport | trial ends | mean trial length (s) | mean ball horizontal "
              "distance (m) | wall (s) | crashes (drone out) | balls dropped | fail-safe latched |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    for s, r in result["settings"].items():
        ends: dict[str, int] = {}
        for e in r["ends"]:
            ends[e] = ends.get(e, 0) + 1
        ends_text = ", ".join(f"{k} {v}" for k, v in ends.items())
        length = np.mean(r["trial_seconds"])
        latched = ", ".join(f"{k} {v}" for k, v in r.get("safety_triggers", {}).items()) or "0"
        lines.append(f"| {s} | {r['controller']} | {r['transport']} | {ends_text} | {length:.1f} | "
                     f"{r['mean_ball_xy_m']:.3f} | {r['wall_s']:.0f} | {r.get('crashes', '—')} | "
                     f"{r.get('balls_dropped', '—')} | {latched} |")
    if name == "behaviour":
        b = result.get("behaviour", {})
        lines += ["", f"Longest trial: {b.get('hits')} successful hits over {b.get('seconds', 0):.1f} s (paper: 462); "
                  f"mean horizontal distance of the ball from the origin {b.get('mean_ball_xy_m', math.nan):.3f} m "
                  f"(paper: 0.129 m); {100 * b.get('sweet_spot_fraction', math.nan):.0f} % of its hits in the "
                  "sweet spot; "
                  f"{100 * b.get('apex_in_window_fraction', math.nan):.0f} % of its apexes in the window."]
    return "\n".join(lines) + "\n"
