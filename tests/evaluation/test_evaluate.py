"""The one evaluation loop: a recorder sees every step and changes nothing."""

from __future__ import annotations

import json
import math

import torch

from jugglerl.evaluation.evaluate import evaluate
from jugglerl.task.config import TaskConfig
from jugglerl.task.env import JuggleEnv, StepResult
from jugglerl.task.interface import hover_action
from jugglerl.viz.trajectory import TrajectoryRecorder

TASK = TaskConfig.preset("real")


class Hover:
    """Always the hover action."""

    def act(self, obs: torch.Tensor) -> torch.Tensor:
        return hover_action(TASK).expand(obs.shape[0], 4)


class Counter:
    """An EpisodeRecorder that logs what the loop hands it."""

    def __init__(self) -> None:
        self.started: JuggleEnv | None = None
        self.steps: list[int] = []
        self.ended: list[torch.Tensor] = []
        self.hits = torch.zeros(0)

    def start(self, env: JuggleEnv) -> None:
        self.started = env
        self.hits = torch.zeros(env.num_envs)

    def record(self, step: int, action: torch.Tensor, result: StepResult, ended: torch.Tensor) -> None:
        assert action.shape == (self.started.num_envs, 4) and action.dtype == torch.float32
        self.steps.append(step)
        self.ended.append(ended.clone())
        # successful hits of each env's evaluated episode: count until (and including) its end step
        done_before = torch.stack(self.ended[:-1]).any(0) if len(self.ended) > 1 else torch.zeros_like(ended)
        self.hits += torch.where(done_before, 0.0, result.events.success.float())


def test_a_recorder_sees_every_step_and_changes_nothing():
    from jugglerl.training.checkpoints import load_policy

    plain = evaluate(load_policy("default", preset="real"), TASK, episodes=3, seconds=2.0, seed=4)
    rec = Counter()
    seen = evaluate(load_policy("default", preset="real"), TASK, episodes=3, seconds=2.0, seed=4, recorder=rec)
    a, b = plain.to_dict(), seen.to_dict()
    a.pop("wall_s"), b.pop("wall_s")
    assert json.dumps(a) == json.dumps(b)  # NaN-safe equality
    assert plain.mean_successful_hits > 0  # the policy juggles: the comparison has content
    assert rec.started is not None and rec.started.cfg.episode_length == 100
    assert rec.steps == list(range(1, len(rec.steps) + 1)) and len(rec.steps) <= 100
    ended = torch.stack(rec.ended)
    assert ended.sum(0).tolist() == [1, 1, 1]  # each env ends its evaluated episode exactly once
    assert rec.hits.tolist() == plain.successful_hits


def test_trajectory_recorder_ends_each_recording_with_its_episode():
    rec = TrajectoryRecorder()
    res = evaluate(Hover(), TASK, episodes=2, seconds=1.0, seed=0, recorder=rec)
    trajs = rec.trajectories(seed=0)
    assert [t.successful_hits for t in trajs] == [int(x) for x in res.successful_hits]
    for i, (t, survived) in enumerate(zip(trajs, res.survived, strict=True)):
        assert (t.cause == "time_out") == survived
        assert t.steps <= 50 and math.isclose(t.duration, t.steps * TASK.control_dt)
        assert t.meta == {"seed": 0, "episode": i, "episodes": 2}
