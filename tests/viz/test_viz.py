"""Episode recording, trajectory plot, video, learning curves, and the play/curves commands."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
import torch

from jugglerl.cli import main
from jugglerl.task.config import DomainRandomization, TaskConfig
from jugglerl.task.env import JuggleEnv
from jugglerl.training.checkpoints import FORMAT, Policy
from jugglerl.viz.curves import mean_curve, plot_curves, read_curve
from jugglerl.viz.plots import plot_trajectory
from jugglerl.viz.trajectory import Trajectory, rollout, successful_hit_marks
from jugglerl.viz.video import SceneRenderer, quat_to_matrix, write_video

REAL = TaskConfig.preset("real")
CENTRED = replace(REAL, dr=DomainRandomization(restitution=(), ball_z=(), ball_xy=(), quad_z=(), quad_xy=()))
"""Ball released straight above the racket centre: a hovering drone gets bounces (contacts)."""


class Hover:
    """Trivial controller: always the env's hover action."""

    def __init__(self) -> None:
        self.action = JuggleEnv(REAL, 1).hover_action

    def act(self, obs: torch.Tensor) -> torch.Tensor:
        return self.action.expand(obs.shape[0], 4)


def test_rollout_records_one_episode_until_done():
    traj = rollout(Hover(), CENTRED, seconds=5.0, seed=0)
    n = traj.steps + 1
    assert traj.drone_pos.shape == (n, 3) and traj.drone_quat.shape == (n, 4)
    assert traj.ball_pos.shape == (n, 3)
    assert traj.contact.shape == traj.hit.shape == traj.success.shape == (n,)
    assert np.allclose(traj.t, np.arange(n) * 0.02)
    assert traj.ball_pos[0, 2] == pytest.approx(CENTRED.release_height)
    assert traj.contact.any()  # the ball bounced on the racket
    assert np.isfinite(traj.contact_z[traj.contact]).all() and np.isnan(traj.contact_z[~traj.contact]).all()
    if traj.steps < 250:  # ended early: the last sample is the final state, with a cause
        assert traj.cause in ("ball_dropped", "ball_out", "drone_out", "wrong_hit")
    assert np.allclose(np.linalg.norm(traj.drone_quat, axis=1), 1.0, atol=1e-5)


def test_rollout_time_limit_and_bad_seconds():
    traj = rollout(Hover(), CENTRED, seconds=0.2, seed=0)
    assert traj.steps == 10 and traj.cause == "time_out" and traj.duration == pytest.approx(0.2)
    with pytest.raises(ValueError, match="seconds"):
        rollout(Hover(), REAL, seconds=0)


def test_successful_hit_marks_the_contact_before_the_successful_apex():
    hit = np.array([0, 1, 0, 0, 1, 0, 0, 1, 0], bool)
    success = np.array([0, 0, 0, 1, 0, 0, 0, 0, 0], bool)
    assert successful_hit_marks(hit, success).nonzero()[0].tolist() == [1]


def test_plot_and_video_files(tmp_path):
    traj = rollout(Hover(), CENTRED, seconds=3.0, seed=0)
    png = plot_trajectory(traj, tmp_path / "a" / "trajectory.png")
    assert png.exists() and png.read_bytes()[:4] == b"\x89PNG" and png.stat().st_size > 10_000
    mp4 = write_video(traj, tmp_path / "play.mp4", CENTRED)
    assert mp4.suffix in (".mp4", ".gif") and mp4.stat().st_size > 1000
    gif = write_video(traj, tmp_path / "play.mp4", CENTRED, fmt="gif")
    assert gif.suffix == ".gif" and gif.read_bytes()[:3] == b"GIF"
    with pytest.raises(ValueError, match="fmt"):
        write_video(traj, tmp_path / "x.mp4", CENTRED, fmt="avi")


def synthetic(seconds: float) -> Trajectory:
    n = round(seconds / 0.02) + 1
    t = np.arange(n) * 0.02
    z = 1.0 + 0.8 * np.abs(np.sin(np.pi * t / 1.2))
    ball = np.stack((0.05 * np.sin(t), 0.05 * np.cos(t), z), axis=1)
    drone = np.stack((0.05 * np.sin(t), 0.05 * np.cos(t), np.full(n, 0.95)), axis=1)
    quat = np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    false, nan = np.zeros(n, bool), np.full(n, np.nan)
    return Trajectory(t=t, drone_pos=drone, drone_quat=quat, drone_vel=np.zeros((n, 3)), ball_pos=ball,
                      ball_vel=np.zeros((n, 3)), action=np.zeros((n, 4)), reward=np.zeros(n), contact=false,
                      contact_z=nan, hit=false, hit_successful=false, apex=false, apex_z=nan,
                      success=(np.arange(n) % 60 == 30))


@pytest.mark.slow
def test_twenty_second_video_renders(tmp_path):
    # a functional check only: render speed is a benchmark's business, not a unit test's (a shared CI
    # machine makes wall-clock assertions flaky)
    out = write_video(synthetic(20.0), tmp_path / "long.mp4", REAL)
    assert out.stat().st_size > 10_000


def test_renderer_frame_and_geometry():
    r = SceneRenderer(TaskConfig.preset("twin"))
    img = r.frame(np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.6]),
                  None, 0.0, 0)
    assert img.shape == (450, 800, 3) and img.dtype == np.uint8 and img.std() > 0
    q = np.array([np.cos(0.25), 0.0, 0.0, np.sin(0.25)])  # 0.5 rad yaw
    rot = quat_to_matrix(q)
    assert np.allclose(rot @ rot.T, np.eye(3)) and rot[0, 1] == pytest.approx(-np.sin(0.5))


def write_curve(path, rate: float, n: int = 20) -> None:
    path.mkdir(parents=True)
    rows = ["iteration,env_steps,wall_s,env_steps_per_s,mean_successful_hits,smoothed_successful_hits,"
            "action_std"]
    for i in range(1, n + 1):
        steps = i * 1000
        hits = "nan" if i == 1 else f"{i * 0.5:.2f}"
        rows.append(f"{i},{steps},{steps / rate},{rate},{hits},{hits},0.5")
    (path / "curve.csv").write_text("\n".join(rows) + "\n")


def test_curves_read_mean_and_plot(tmp_path):
    write_curve(tmp_path / "s0", 100.0)
    write_curve(tmp_path / "s1", 200.0, n=15)
    c = read_curve(tmp_path / "s0")
    assert c.name == "s0" and c.env_steps.shape == (20,) and np.isnan(c.hits[0])
    grid, mean = mean_curve([np.array([0.0, 1, 2]), np.array([0.0, 1, 2, 3])],
                            [np.array([0.0, 1, 2]), np.array([2.0, 3, 4, 5])], points=3)
    assert np.allclose(grid, [0, 1, 2]) and np.allclose(mean, [1, 2, 3])
    out = plot_curves([tmp_path / "s0", tmp_path / "s1"], tmp_path / "docs" / "lc.png")
    assert out.read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(FileNotFoundError, match="no learning curve"):
        read_curve(tmp_path / "missing")
    (tmp_path / "bad").mkdir()
    (tmp_path / "bad" / "curve.csv").write_text("iteration,foo\n1,2\n")
    with pytest.raises(ValueError, match="lacks column"):
        read_curve(tmp_path / "bad")


def test_curves_command(tmp_path, capsys):
    write_curve(tmp_path / "r", 100.0)
    out = tmp_path / "lc.png"
    assert main(["curves", str(tmp_path / "r"), "--out", str(out)]) == 0
    assert out.exists() and str(out) in capsys.readouterr().out
    assert main(["curves", str(tmp_path / "nope"), "--out", str(out)]) == 2


@pytest.fixture
def tiny_policy(tmp_path):
    torch.manual_seed(0)
    policy = Policy([64, 64], "elu")
    path = tmp_path / "policy.pt"
    torch.save({"format": FORMAT, "actor_state_dict": policy.actor.state_dict(), "hidden_dims": [64, 64],
                "activation": "elu", "obs_dim": 24, "preset": "real", "info": {"command": "test"}}, path)
    return path


def test_play_command_end_to_end(tmp_path, tiny_policy, capsys):
    out = tmp_path / "play"
    assert main(["play", "--checkpoint", str(tiny_policy), "--seconds", "2", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "successful hits:" in text and "ended:" in text and "trajectory.png" in text
    assert (out / "trajectory.png").stat().st_size > 0
    videos = list(out.glob("play.*"))
    assert len(videos) == 1 and videos[0].stat().st_size > 0 and str(videos[0]) in text

    quiet = tmp_path / "quiet"
    assert main(["play", "--checkpoint", str(tiny_policy), "--seconds", "1", "--out", str(quiet),
                 "--no-video"]) == 0
    assert (quiet / "trajectory.png").exists() and not list(quiet.glob("play.*"))


def test_play_command_errors(tmp_path, tiny_policy, capsys):
    assert main(["play", "--checkpoint", str(tmp_path / "missing.pt"), "--out", str(tmp_path)]) == 2
    assert "checkpoint not found" in capsys.readouterr().err
    assert main(["play", "--checkpoint", str(tiny_policy), "--seconds", "-1"]) == 2
    with pytest.raises(SystemExit) as exc:
        main(["play", "--preset", "nope"])
    assert exc.value.code == 2
    assert "invalid choice" in capsys.readouterr().err


@pytest.mark.usefixtures("eager_training")
def test_rollout_gives_a_bounce_feature_policy_its_26d_observation(tmp_path):
    """`play` / `rollout` build the env with the observation the loaded policy was trained on."""
    from jugglerl.task.config import TaskConfig
    from jugglerl.training.checkpoints import load_policy
    from jugglerl.training.config import TrainConfig
    from jugglerl.training.train import train
    from jugglerl.viz.trajectory import rollout

    train(TrainConfig(num_envs=16, steps_per_env=4, recipe="adaptive", threads=1), tmp_path / "r", iterations=1,
          progress=False)
    policy = load_policy(tmp_path / "r" / "policy.pt")
    assert policy.obs_dim == 26
    traj = rollout(policy, TaskConfig.preset("real"), seconds=0.5)
    assert len(traj.t) >= 25
