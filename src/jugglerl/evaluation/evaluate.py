"""The one evaluation loop: any controller, the paper's metric, identical for policy and MBPP.

``evaluate`` runs ``episodes`` envs in parallel, each for one episode of ``seconds`` (the paper: 100
episodes of 60 s), and reports successful hits per episode (mean/std/min/max), survival (episodes
that reach the time limit), mean apex error (|apex - window centre| over apexes that follow a hit),
mean contact radius of counted hits, termination causes, the cycle-limited maximum, and the longest
run of consecutive successful hits per episode (a counted hit whose apex misses the window ends a
run; the mean over episodes is ``mean_longest_streak``). An optional :class:`EpisodeRecorder` sees every
step of the same loop (``jugglerl.viz.trajectory.rollout_batch`` records trajectories with one).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field, replace
from typing import Protocol

import torch

from jugglerl.controllers import Controller, reset_controller, task_for_controller
from jugglerl.devices import ENV_BYTES, check_memory
from jugglerl.progress import progress as show_progress
from jugglerl.task.config import TaskConfig
from jugglerl.task.env import JuggleEnv, StepResult
from jugglerl.task.interface import obs_part
from jugglerl.task.terminations import TERMINATION_CAUSES


@dataclass
class EvalResult:
    """Evaluation summary (the JSON keys of ``jugglerl eval --json``)."""

    mean_successful_hits: float
    std_successful_hits: float
    min_successful_hits: float
    max_successful_hits: float
    survival_rate: float
    cycle_limited_max_hits: float
    fraction_of_cycle_limit: float
    mean_apex_error_m: float
    mean_contact_radius_m: float
    mean_hits: float
    mean_episode_s: float
    episodes: int
    seconds: float
    preset: str
    seed: int
    termination_causes: dict[str, int] = field(default_factory=dict)
    successful_hits: list[float] = field(default_factory=list)
    wall_s: float = 0.0
    survived: list[bool] = field(default_factory=list)
    """Per episode: reached the time limit."""
    start_offset_m: list[float] = field(default_factory=list)
    """Per episode: horizontal distance of the released ball from the drone at t = 0, m."""
    start_drop_height_m: list[float] = field(default_factory=list)
    """Per episode: height of the released ball above the drone's CoG at t = 0, m."""
    mean_longest_streak: float = float("nan")
    mean_apex_z_m: float = float("nan")
    """Mean height of the scored apexes (the one apex after each racket hit), m: where the hits land
    relative to the apex window (an apex error does not say on which side)."""
    apex_below_window: float = float("nan")
    """Share of the scored apexes below the apex window."""
    apex_above_window: float = float("nan")
    """Share of the scored apexes above the apex window."""
    apex_window_m: list[float] = field(default_factory=list)
    """The task's apex window [low, high], m."""

    def to_dict(self) -> dict:
        return asdict(self)


def _nan_div(a: float, b: float) -> float:
    return a / b if b > 0 else float("nan")


class EpisodeRecorder(Protocol):
    """Sees every step of :func:`evaluate`'s loop (e.g. to record trajectories); must not change the env."""

    def start(self, env: JuggleEnv) -> None:
        """Called once, after the env is built and before the first step."""
        ...

    def record(self, step: int, action: torch.Tensor, result: StepResult, ended: torch.Tensor) -> None:
        """Called after control step ``step`` (1, 2, ...): the (N, 4) ``action`` applied, the step's
        ``result``, and ``ended`` (N,) bool, the envs whose evaluated episode ended in this step (each env
        ends one episode; a finished env runs on, auto-reset, until every env has ended)."""
        ...


@torch.no_grad()
def evaluate(
    controller: Controller,
    task: TaskConfig,
    episodes: int = 100,
    seconds: float = 60.0,
    seed: int = 0,
    device: str | torch.device = "cpu",
    progress: bool = False,
    recorder: EpisodeRecorder | None = None,
) -> EvalResult:
    """Run ``episodes`` episodes of ``seconds`` each with ``controller`` (deterministic actions).

    The controller's (N, 4) actions are applied as float32 tensors on the env's device. ``recorder`` sees
    every step (:class:`EpisodeRecorder`); ``progress``: report the steps on stderr.
    """
    if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
        raise ValueError(f"episodes (--episodes) must be an integer >= 1 (got {episodes})")
    if not 0 < seconds < math.inf:
        raise ValueError(f"seconds (--seconds) must be a finite number > 0 (got {seconds})")
    check_memory(episodes, ENV_BYTES, device, "episodes (--episodes, one env each)")
    steps = int(round(seconds / task.control_dt))
    if steps < 1:
        raise ValueError(f"seconds must be >= {task.control_dt} (got {seconds})")
    task = replace(task_for_controller(controller, task), episode_length=steps)
    env = JuggleEnv(task, episodes, device=device, seed=seed)
    if recorder is not None:
        recorder.start(env)
    obs, _ = env.observations()
    rel0 = obs_part(obs, "rel_pos")  # ball - drone at release
    finished = torch.zeros(episodes, dtype=torch.bool, device=env.device)
    stats: dict[str, torch.Tensor] = {}
    causes = {c: 0 for c in (*TERMINATION_CAUSES, "time_out")}
    streak = torch.zeros(episodes, device=env.device)
    longest = torch.zeros(episodes, device=env.device)
    alo, ahi = task.apex_window
    apex_sums = torch.zeros(4, dtype=torch.float64, device=env.device)  # count, height sum, below, above
    t0 = time.time()
    bar = show_progress(total=steps, desc="eval" if recorder is None else "recording", unit="step",
                        enabled=progress, leave=False)
    for k in range(1, steps + 1):
        bar.update(1)
        action = torch.as_tensor(controller.act(obs), dtype=torch.float32, device=env.device).reshape(episodes, 4)
        r = env.step(action)
        obs = r.obs
        ev = r.events
        streak = torch.where(ev.success, streak + 1, torch.where(ev.scored_apex, 0.0, streak))
        longest = torch.where(finished, longest, torch.maximum(longest, streak))
        streak = torch.where(r.done, 0.0, streak)
        scored = ev.scored_apex & ~finished  # this episode's apexes (a finished row runs a new one)
        z = ev.apex_z.double()
        apex_sums += torch.stack((scored.sum(), torch.where(scored, z, 0.0).sum(), (scored & (z < alo)).sum(),
                                  (scored & (z > ahi)).sum())).double()
        new = r.done & ~finished
        if recorder is not None:
            recorder.record(k, action, r, new)
        if bool(new.any()):
            for key, v in r.episode.items():
                stats.setdefault(key, torch.zeros(episodes, device=env.device))
                stats[key] = torch.where(new, v, stats[key])
            for c, m in r.causes.items():
                causes[c] += int((m & new).sum())
            finished |= new
            reset_controller(controller, r.done)
        if bool(finished.all()):
            break
    bar.close()
    hits = stats["successful_hits"].double()
    limit = task.cycle_limited_max_hits(seconds)
    mean_hits = float(hits.mean())
    return EvalResult(
        mean_successful_hits=mean_hits,
        std_successful_hits=float(hits.std(unbiased=False)),
        min_successful_hits=float(hits.min()),
        max_successful_hits=float(hits.max()),
        survival_rate=float(stats["survived"].mean()),
        cycle_limited_max_hits=limit,
        fraction_of_cycle_limit=mean_hits / limit,
        mean_apex_error_m=_nan_div(float(stats["apex_error_sum"].sum()), float(stats["apexes"].sum())),
        mean_contact_radius_m=_nan_div(float(stats["contact_radius_sum"].sum()), float(stats["hits"].sum())),
        mean_hits=float(stats["hits"].double().mean()),
        mean_episode_s=float(stats["length"].double().mean()) * task.control_dt,
        episodes=episodes,
        seconds=seconds,
        preset=task.name,
        seed=seed,
        termination_causes=causes,
        successful_hits=[float(x) for x in hits.tolist()],
        wall_s=time.time() - t0,
        mean_longest_streak=float(longest.double().mean()),
        survived=[bool(x) for x in (stats["survived"] > 0.5).tolist()],
        start_offset_m=[float(x) for x in rel0[:, :2].norm(dim=1).tolist()],
        start_drop_height_m=[float(x) for x in rel0[:, 2].tolist()],
        mean_apex_z_m=_nan_div(float(apex_sums[1]), float(apex_sums[0])),
        apex_below_window=_nan_div(float(apex_sums[2]), float(apex_sums[0])),
        apex_above_window=_nan_div(float(apex_sums[3]), float(apex_sums[0])),
        apex_window_m=[float(alo), float(ahi)],
    )


OFFSET_BINS_M = (0.0, 0.05, 0.09, 0.12, 0.15, math.inf)
DROP_BINS_M = (-math.inf, 0.65, 0.8, math.inf)


def losses_by_start(r: EvalResult) -> list[tuple[str, str, int, int]]:
    """Lost episodes by release condition: rows (offset bin, drop-height bin, lost, episodes), non-empty
    bins only. Offset = horizontal ball-drone distance at release, drop height = ball above the drone."""
    def label(bins: tuple[float, ...], i: int, unit: float, name: str) -> str:
        lo, hi = bins[i], bins[i + 1]
        if math.isinf(lo):
            return f"< {hi * unit:g} {name}"
        if math.isinf(hi):
            return f">= {lo * unit:g} {name}"
        return f"{lo * unit:g}-{hi * unit:g} {name}"

    rows = []
    for i in range(len(OFFSET_BINS_M) - 1):
        for j in range(len(DROP_BINS_M) - 1):
            idx = [k for k, (o, d) in enumerate(zip(r.start_offset_m, r.start_drop_height_m, strict=True))
                   if OFFSET_BINS_M[i] <= o < OFFSET_BINS_M[i + 1] and DROP_BINS_M[j] <= d < DROP_BINS_M[j + 1]]
            if idx:
                lost = sum(not r.survived[k] for k in idx)
                rows.append((label(OFFSET_BINS_M, i, 100, "cm"), label(DROP_BINS_M, j, 1, "m"), lost, len(idx)))
    return rows


def _apex_line(r: EvalResult) -> str:
    if math.isnan(r.mean_apex_z_m):
        return "apex height: n/a (no hit)"
    window = f"window {r.apex_window_m[0]:g}-{r.apex_window_m[1]:g} m; " if len(r.apex_window_m) == 2 else ""
    return (f"apex height: mean {r.mean_apex_z_m:.3f} m ({window}{100 * r.apex_below_window:.0f}% below, "
            f"{100 * r.apex_above_window:.0f}% above)")


def format_result(r: EvalResult) -> str:
    """Human-readable summary."""
    causes = ", ".join(f"{k} {v}" for k, v in r.termination_causes.items() if v)
    apex = "n/a" if math.isnan(r.mean_apex_error_m) else f"{r.mean_apex_error_m * 100:.1f} cm"
    rad = "n/a" if math.isnan(r.mean_contact_radius_m) else f"{r.mean_contact_radius_m * 100:.1f} cm"
    return (
        f"preset {r.preset}, {r.episodes} episodes x {r.seconds:g} s, seed {r.seed}\n"
        f"successful hits: mean {r.mean_successful_hits:.1f}  std {r.std_successful_hits:.1f}  "
        f"min {r.min_successful_hits:.0f}  max {r.max_successful_hits:.0f}  "
        f"({100 * r.fraction_of_cycle_limit:.0f}% of the cycle-limited max {r.cycle_limited_max_hits:.1f})\n"
        f"survival: {100 * r.survival_rate:.0f}%  mean episode {r.mean_episode_s:.1f} s  "
        f"apex error {apex}  contact radius {rad}\n"
        f"longest run of consecutive successful hits: mean {r.mean_longest_streak:.1f}\n"
        f"{_apex_line(r)}\n"
        f"episode ends: {causes}"
    )
