"""PPO training on the juggling task with rsl_rl's OnPolicyRunner.

:class:`JuggleRunner` keeps rsl_rl's algorithm, storage, logger, save/load and export, and replaces
two things: the learning loop (a progress bar, a wall-clock budget, atomic checkpoints, a CSV
learning curve, and a non-finite check that names the offending term) and the distributed
initialisation (gloo on CPU, nccl on CUDA; rsl_rl itself hard-codes nccl).
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import os
import time
from collections.abc import Callable
from pathlib import Path

import torch
from rsl_rl.runners import OnPolicyRunner

from jugglerl.adapters.rsl_rl import RslRlVecEnv
from jugglerl.progress import progress as show_progress
from jugglerl.task.interface import OBS_NAMES


def _all_finite(x: torch.Tensor) -> bool:
    """Every element of ``x`` is finite. A NaN or infinity anywhere makes the sum non-finite, so a
    finite sum (one reduction) proves it; only a non-finite sum (or a float32 overflow of a sum of
    huge finite values) needs the elementwise check, which is ~20x slower on a CPU."""
    return bool(torch.isfinite(x.sum())) or bool(torch.isfinite(x).all())


class TrainingDiverged(RuntimeError):
    """A non-finite observation, reward or loss appeared; the message names the iteration and term."""


class JuggleRunner(OnPolicyRunner):
    """OnPolicyRunner with a readable loop for jugglerl (see module docstring)."""

    def __init__(self, env: RslRlVecEnv, train_cfg: dict, log_dir: str | None, device: str,
                 reward_scale: float = 1.0) -> None:
        self.reward_scale = reward_scale
        super().__init__(env, train_cfg, log_dir=log_dir, device=device)
        self.wall_offset_s = 0.0
        """Training wall time of the run's earlier processes (a resumed run continues its clock), s."""
        self.env_steps_done = 0
        """Env steps of the run's iterations done by earlier processes (summed over processes)."""
        self._progress = (0.0, 0)

    # -- distributed ---------------------------------------------------------------------------
    def _configure_multi_gpu(self) -> None:
        world = int(os.getenv("WORLD_SIZE", "1"))
        if world <= 1 or torch.device(self.device).type == "cuda":
            return super()._configure_multi_gpu()
        # CPU multi-process training (torchrun + gloo): same collectives as rsl_rl's multi-GPU path
        self.gpu_world_size = world
        self.is_distributed = True
        self.gpu_local_rank = int(os.getenv("LOCAL_RANK", "0"))
        self.gpu_global_rank = int(os.getenv("RANK", "0"))
        self.cfg["multi_gpu"] = {"global_rank": self.gpu_global_rank, "local_rank": self.gpu_local_rank,
                                 "world_size": world}
        if not torch.distributed.is_initialized():
            torch.distributed.init_process_group(backend="gloo", rank=self.gpu_global_rank, world_size=world)

    # -- checks --------------------------------------------------------------------------------
    def _check_step(self, it: int, obs, rewards: torch.Tensor) -> None:
        for group in obs.keys():  # noqa: SIM118 (iterating a TensorDict walks its batch dim)
            if _all_finite(obs[group]):
                continue
            bad = ~torch.isfinite(obs[group])
            if bool(bad.any()):
                col = int(bad.any(0).nonzero()[0])
                name = OBS_NAMES[col] if col < len(OBS_NAMES) else f"column {col}"
                raise TrainingDiverged(f"iteration {it}: non-finite observation '{group}/{name}'")
        if not _all_finite(rewards):
            terms = self.env.last_result.terms if self.env.last_result is not None else {}
            bad_terms = [k for k, v in terms.items() if not bool(torch.isfinite(v).all())]
            raise TrainingDiverged(f"iteration {it}: non-finite reward term(s) {bad_terms or ['total']}")

    # -- loop ----------------------------------------------------------------------------------
    def learn_for(
        self,
        iterations: int | None = None,
        minutes: float | None = None,
        progress: bool = True,
        on_iteration: Callable[[dict], None] | None = None,
        checkpoint_path: Callable[[int], list[Path]] | None = None,
    ) -> dict:
        """Train for ``iterations`` PPO iterations or until ``minutes`` of wall clock have passed.

        ``iterations`` and ``minutes`` count from this call (``train`` turns a resumed run's totals
        into what is left). ``on_iteration`` receives a dict of metrics after every iteration;
        ``checkpoint_path(it)`` lists the paths to save (atomically) after the first iteration (so a
        run killed before ``save_interval`` can be resumed), every ``save_interval`` iterations and at
        the end. Returns the metrics of the last iteration.
        """
        if iterations is None and minutes is None:
            raise ValueError("give iterations or minutes")
        budget_s = math.inf if minutes is None else 60.0 * minutes
        n_steps = self.cfg["num_steps_per_env"]
        world = getattr(self, "gpu_world_size", 1)
        obs = self.env.get_observations().to(self.device)
        self.alg.train_mode()
        if self.is_distributed:
            self.alg.broadcast_parameters()
        self.logger.init_logging_writer()
        start_it = self.current_learning_iteration
        total = iterations if iterations is not None else None
        bar = show_progress(total=total, enabled=progress and self.gpu_global_rank == 0, unit="it", desc="train")
        t_start = time.time()
        hits_window: list[float] = []
        metrics: dict = {}
        it = start_it
        done_iters = 0
        saved = -1  # the iteration of the last checkpoint this call wrote
        while True:
            if iterations is not None and done_iters >= iterations:
                break
            if time.time() - t_start >= budget_s:
                break
            it = start_it + done_iters
            t0 = time.time()
            ep_hits: list[torch.Tensor] = []
            with torch.inference_mode():
                for _ in range(n_steps):
                    actions = self.alg.act(obs)
                    obs, rewards, dones, extras = self.env.step(actions.to(self.env.device))
                    self._check_step(it, obs, rewards)
                    rewards = rewards * self.reward_scale
                    obs, rewards, dones = obs.to(self.device), rewards.to(self.device), dones.to(self.device)
                    self.alg.process_env_step(obs, rewards, dones, extras)
                    self.logger.process_env_step(rewards, dones, extras, None)
                    if "/episode/successful_hits" in extras["log"]:
                        ep_hits.append(extras["log"]["/episode/successful_hits"])
                t1 = time.time()
                self.alg.compute_returns(obs)
            losses = self.alg.update()
            for k, v in losses.items():
                if not math.isfinite(float(v)):
                    raise TrainingDiverged(f"iteration {it}: non-finite loss '{k}' ({v})")
            t2 = time.time()
            self.current_learning_iteration = it
            with contextlib.redirect_stdout(io.StringIO()):  # rsl_rl prints a page per iteration
                self.logger.log(it=it, start_it=start_it, total_it=start_it + (iterations or 10**9),
                                collect_time=t1 - t0, learn_time=t2 - t1, loss_dict=losses,
                                learning_rate=self.alg.learning_rate,
                                action_std=self.alg.get_policy().output_std, rnd_weight=None)
            if ep_hits:
                hits_window.append(float(torch.cat(ep_hits).float().mean()))
                hits_window = hits_window[-10:]
            done_iters += 1
            steps = n_steps * self.env.num_envs * world
            metrics = {
                "iteration": it + 1,
                "env_steps": self.env_steps_done + done_iters * steps,
                "wall_s": self.wall_offset_s + (time.time() - t_start),
                "env_steps_per_s": steps / (t2 - t0),
                "rollout_s": t1 - t0,
                "update_s": t2 - t1,
                "mean_successful_hits": hits_window[-1] if hits_window else float("nan"),
                "smoothed_successful_hits": sum(hits_window) / len(hits_window) if hits_window else float("nan"),
                "action_std": float(self.alg.get_policy().output_std.detach().mean()),
                **{f"loss_{k}": float(v) for k, v in losses.items()},
            }
            self._progress = (metrics["wall_s"], metrics["env_steps"])
            if on_iteration is not None:
                on_iteration(metrics)
            remaining = (iterations - done_iters) * (t2 - t0) if iterations else budget_s - (time.time() - t_start)
            bar.set_postfix(steps_s=f"{metrics['env_steps_per_s'] / 1e3:.0f}k",
                            hits=f"{metrics['smoothed_successful_hits']:.1f}",
                            eta=f"{max(remaining, 0) / 60:.1f}m", refresh=False)
            bar.update(1)
            if checkpoint_path is not None and (done_iters == 1 or (it + 1) % self.cfg["save_interval"] == 0):
                self.save_atomic(checkpoint_path(it + 1))
                saved = it + 1
        bar.close()
        if checkpoint_path is not None and done_iters > 0 and saved != self.current_learning_iteration + 1:
            self.save_atomic(checkpoint_path(self.current_learning_iteration + 1))
        self.wall_offset_s, self.env_steps_done = self._progress
        self.logger.stop_logging_writer()
        return metrics

    def save_atomic(self, paths: list[Path]) -> None:
        """Save the training state to each path via a temp file + rename (a crash never leaves a
        half-written checkpoint). Only rank 0 writes."""
        if self.gpu_global_rank != 0:
            return
        state = self.alg.save()
        state["iter"] = self.current_learning_iteration + 1
        state["infos"] = None
        state["wall_s"], state["env_steps"] = float(self._progress[0]), int(self._progress[1])
        for p in paths:
            tmp = p.with_suffix(p.suffix + ".tmp")
            torch.save(state, tmp)
            os.replace(tmp, p)

    def load_checkpoint(self, path: Path) -> None:
        """Resume from a checkpoint written by :meth:`save_atomic`."""
        from jugglerl.training.checkpoints import safe_torch_load

        state = safe_torch_load(path, "training checkpoint", self.device)
        if not isinstance(state, dict) or "iter" not in state:
            raise ValueError(f"{path} is not a jugglerl training checkpoint (no iteration counter)")
        self.alg.load(state, None, strict=True)
        self.current_learning_iteration = int(state["iter"])
        steps = self.cfg["num_steps_per_env"] * self.env.num_envs * getattr(self, "gpu_world_size", 1)
        self.wall_offset_s = float(state.get("wall_s", 0.0))  # checkpoints before the field: see train()
        self.env_steps_done = int(state.get("env_steps", self.current_learning_iteration * steps))
        self._progress = (self.wall_offset_s, self.env_steps_done)


class CsvCurve:
    """Append-only learning-curve CSV (one row per iteration), flushed every row."""

    FIELDS = ("iteration", "env_steps", "wall_s", "env_steps_per_s", "mean_successful_hits",
              "smoothed_successful_hits", "action_std")

    @classmethod
    def truncate(cls, path: Path, last_iteration: int) -> dict | None:
        """Drop the rows after ``last_iteration`` (iterations a killed run logged past its last
        checkpoint, which a resume repeats); returns the last kept row (None if none). Atomic."""
        if not path.exists():
            return None
        with path.open(newline="") as f:
            rows = [r for r in csv.DictReader(f) if r.get("iteration", "").isdigit()]
        kept = [r for r in rows if int(r["iteration"]) <= last_iteration]
        tmp = path.with_suffix(".csv.tmp")
        with tmp.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=cls.FIELDS, extrasaction="ignore")
            w.writeheader()
            w.writerows(kept)
        os.replace(tmp, path)
        return kept[-1] if kept else None

    def __init__(self, path: Path) -> None:
        new = not path.exists()
        self._f = path.open("a", newline="")
        self._w = csv.DictWriter(self._f, fieldnames=self.FIELDS, extrasaction="ignore")
        if new:
            self._w.writeheader()

    def __call__(self, metrics: dict) -> None:
        self._w.writerow(metrics)
        self._f.flush()

    def close(self) -> None:
        self._f.close()
