"""``FastPPO``: rsl_rl's PPO with a faster ``update()`` that computes the same thing.

rsl_rl stays the algorithm of record (its actor/critic models, storage, returns/GAE, adaptive-KL
schedule, checkpoints and export are used unchanged); only the minibatch loop of
:meth:`rsl_rl.algorithms.PPO.update` is rewritten, for feed-forward ``MLPModel`` actor/critic with a
``GaussianDistribution`` (every other configuration -- recurrent models, RND, symmetry, other
distributions, per-minibatch advantage normalisation, mixed precision -- falls back to rsl_rl's own
``update``). ``update_precision='bfloat16'`` (``TrainConfig.update_precision``; its default 'auto' picks
it on CPUs with AMX bfloat16 tiles) runs the hidden layers of the losses under autocast: a rounding
change, not rsl_rl's arithmetic. Per PPO update, the same maths as rsl_rl 5.5:

* one ``torch.randperm`` of the batch, shared by all epochs (as in rsl_rl); the rollout data are
  gathered into that order **once** per update with ``index_select`` (rsl_rl gathers every field of
  every minibatch of every epoch with advanced indexing, ~5x the bytes and ~4x slower per byte), so
  each minibatch is a contiguous slice (a view);
* per minibatch: normaliser -> MLP -> Gaussian log-prob/entropy (the closed forms of
  ``torch.distributions.Normal``), KL(old || new) for the adaptive learning rate *before* the step,
  clipped surrogate + clipped value loss - entropy bonus, backward, the two grad-norm clips, Adam;
* the observation normalisers are updated afterwards from the whole rollout, as rsl_rl does (the
  batch variance as mean((x - mean)^2), two passes, instead of ``torch.var(x, dim=0)``, whose CPU
  kernel over the batch axis is ~5x slower on this shape: same statistic, rounding apart).

The rollout's :meth:`act` (same fast-path condition) computes what rsl_rl's ``PPO.act`` does --
actions sampled from the Gaussian head with the same random draws, their log-probabilities, values,
distribution parameters -- with the actor's and critic's normaliser + MLP forward optionally
``torch.compile``-d for inference (``compile_act``; eager, it is rsl_rl's arithmetic exactly).

The per-minibatch loss (forward and, through AOTAutograd, backward) optionally runs through
``torch.compile``, which fuses the elementwise work (normaliser, ELU and its gradient, log-prob,
losses) into a few loops around the matrix products. Floating-point results differ from rsl_rl's
only by rounding (``tests/training/test_fast_ppo.py`` compares one update against rsl_rl's on the
same data). One deliberate difference: rsl_rl's update draws (and discards) an action sample per
minibatch (``actor(..., stochastic_output=True)``); FastPPO does not, so the global random stream
after the first update differs from an rsl_rl run with the same seed (the algorithm does not).
"""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import torch
from rsl_rl.algorithms import PPO
from rsl_rl.models import MLPModel
from rsl_rl.modules.distribution import GaussianDistribution
from rsl_rl.modules.normalization import EmpiricalNormalization
from torch import nn

_AUTOCAST_DTYPES: dict[str, torch.dtype | None] = {"float32": None, "bfloat16": torch.bfloat16}
"""``update_precision`` -> the autocast dtype of the losses' hidden layers (None: plain float32)."""
_LOG_SQRT_2PI = math.log(math.sqrt(2.0 * math.pi))
_ENTROPY_CONST = 0.5 + 0.5 * math.log(2.0 * math.pi)


def _gaussian_std(dist: GaussianDistribution) -> torch.Tensor:
    """(A,) standard deviation of rsl_rl's Gaussian head, as ``GaussianDistribution.update`` clamps it."""
    if dist.std_type == "scalar":
        return dist.std_param.clamp(dist.std_range[0], dist.std_range[1])
    return torch.exp(dist.log_std_param.clamp(dist.log_std_range[0], dist.log_std_range[1]))


class FastPPO(PPO):
    """rsl_rl PPO with a gather-once, optionally compiled minibatch update (see module docstring).

    Args (in addition to rsl_rl's ``PPO``):
        compile_update: run the per-minibatch losses (forward + backward) through ``torch.compile``.
        parallel_actor_critic: on a CPU at one torch thread (``torch.get_num_threads() == 1``),
            compute the critic's loss and gradient on a second single-threaded thread while the
            actor's run on the calling one; at more threads the update's kernels use them instead.
        fused_optimizer: on CPU, replace rsl_rl's Adam by the same Adam with ``fused=True`` (one
            kernel per step for all parameters; same update rule and hyperparameters, same state
            layout in checkpoints).
        compile_act: run the rollout's actor and critic forward (normaliser + MLP) through
            ``torch.compile`` (eager PyTorch's ELU alone is about half of that forward on a CPU).
        parallel_act: when the rollout runs single-threaded on a CPU, compute the critic's forward
            (the values) on the second thread while the actor's runs on the calling one.
        update_precision: 'float32' (default) or 'bfloat16': the dtype of the hidden layers' matrix
            products in the update's losses (autocast; see :meth:`_mlp`).
    """

    def __init__(self, *args, compile_update: bool = False, parallel_actor_critic: bool = False,
                 fused_optimizer: bool = False, compile_act: bool = False, parallel_act: bool = False,
                 update_precision: str = "float32", **kwargs) -> None:
        super().__init__(*args, **kwargs)
        if update_precision not in _AUTOCAST_DTYPES:
            raise ValueError(f"update_precision must be one of {', '.join(_AUTOCAST_DTYPES)} "
                             f"(got {update_precision!r})")
        if update_precision != "float32" and not self.fast_path_supported():
            raise ValueError(f"update_precision={update_precision!r} needs FastPPO's fast path (feed-forward "
                             "MLPModel actor/critic, Gaussian head, no RND/symmetry/mixed precision)")
        self.update_precision = update_precision
        opt = self.optimizer
        if fused_optimizer and torch.device(self.device).type == "cpu" and type(opt) is torch.optim.Adam:
            d = opt.defaults
            self.optimizer = torch.optim.Adam(
                [{k: v for k, v in g.items() if k not in ("fused", "foreach")} for g in opt.param_groups],
                lr=d["lr"], betas=d["betas"], eps=d["eps"], weight_decay=d["weight_decay"], amsgrad=d["amsgrad"],
                fused=True)
        self.compile_update = compile_update
        self.parallel_actor_critic = parallel_actor_critic
        self.compile_act = compile_act
        self.parallel_act = parallel_act
        self._act_fn = None
        self._loss_fns: tuple | None = None
        self._pool: ThreadPoolExecutor | None = None
        self._losses_warm = False  # the loss functions have run once (compiled, if compile_update)
        self._act_warm = False  # the same for the rollout's forward functions

    # ----------------------------------------------------------------------------------------------
    def fast_path_supported(self) -> bool:
        """Whether :meth:`update` can use the fast minibatch loop for this configuration."""
        a, c = self._raw_actor, self._raw_critic
        return (type(a) is MLPModel and type(c) is MLPModel and type(a.distribution) is GaussianDistribution
                and c.distribution is None and self.rnd is None and self.symmetry is None
                and not self.normalize_advantage_per_mini_batch and not self.use_mixed_precision)

    def _actor_loss(self, obs_a: torch.Tensor, actions: torch.Tensor, advantages: torch.Tensor,
                    old_log_prob: torch.Tensor, old_mean: torch.Tensor, old_std: torch.Tensor,
                    ) -> tuple[torch.Tensor, ...]:
        """Actor part of the PPO loss of one minibatch of B samples: surrogate - entropy bonus.

        obs_a: (B, Da) actor input (observation groups concatenated, not normalised); actions,
        old_mean, old_std: (B, A); advantages, old_log_prob: (B, 1). Returns (actor loss, surrogate
        loss, mean entropy, mean KL(old || new)), scalars, all but the first detached.
        """
        actor = self._raw_actor
        mean = self._mlp(actor.mlp, actor.obs_normalizer(obs_a))
        std_a = _gaussian_std(actor.distribution)
        std = std_a.expand_as(mean)
        log_std = std.log()
        log_prob = (-((actions - mean) ** 2) / (2.0 * std**2) - log_std - _LOG_SQRT_2PI).sum(-1)
        # the std is state-independent, so every sample has the same entropy: the batch mean is that
        # value (exactly; a float32 mean over B equal values is not)
        entropy_mean = (_ENTROPY_CONST + std_a.log()).sum()
        # KL(old || new) of the diagonal Gaussians (torch.distributions' closed form), no gradient
        m, s = mean.detach(), std.detach()
        var_ratio = (old_std / s) ** 2
        kl_mean = (0.5 * (var_ratio + ((old_mean - m) / s) ** 2 - 1.0 - var_ratio.log())).sum(-1).mean()
        ratio = torch.exp(log_prob - old_log_prob.squeeze(-1))
        adv = advantages.squeeze(-1)
        surrogate = -adv * ratio
        surrogate_clipped = -adv * ratio.clamp(1.0 - self.clip_param, 1.0 + self.clip_param)
        surrogate_loss = torch.max(surrogate, surrogate_clipped).mean()
        loss = surrogate_loss - self.entropy_coef * entropy_mean
        return loss, surrogate_loss.detach(), entropy_mean.detach(), kl_mean

    def _critic_loss(self, obs_c: torch.Tensor, old_values: torch.Tensor, returns: torch.Tensor,
                     ) -> tuple[torch.Tensor, torch.Tensor]:
        """Critic part of the PPO loss: ``value_loss_coef`` x (clipped) value loss.

        obs_c: (B, Dc) critic input; old_values, returns: (B, 1). Returns (critic loss, value loss
        (detached)). Actor and critic share no parameters, so the gradients of actor loss + critic
        loss are exactly those of rsl_rl's single loss.
        """
        critic = self._raw_critic
        values = self._mlp(critic.mlp, critic.obs_normalizer(obs_c))
        if self.use_clipped_value_loss:
            value_clipped = old_values + (values - old_values).clamp(-self.clip_param, self.clip_param)
            value_loss = torch.max((values - returns) ** 2, (value_clipped - returns) ** 2).mean()
        else:
            value_loss = ((returns - values) ** 2).mean()
        return self.value_loss_coef * value_loss, value_loss.detach()

    def _mlp(self, mlp: nn.Sequential, x: torch.Tensor) -> torch.Tensor:
        """(B, out) = ``mlp(x)`` for (B, in) float32 ``x``; with a lower ``update_precision`` the layers
        before the last ``nn.Linear`` run under autocast (products in that dtype, float32 accumulation)
        and the output layer and everything after it in float32."""
        dtype = _AUTOCAST_DTYPES[self.update_precision]
        if dtype is None:
            return mlp(x)
        layers = list(mlp)
        last = max(i for i, m in enumerate(layers) if isinstance(m, nn.Linear))
        with torch.autocast(device_type=x.device.type, dtype=dtype):
            for m in layers[:last]:
                x = m(x)
        x = x.float()
        for m in layers[last:]:
            x = m(x)
        return x

    def _losses(self) -> tuple:
        if self._loss_fns is None:
            fns = (self._actor_loss, self._critic_loss)
            if self.compile_update:
                fns = tuple(torch.compile(f, dynamic=False) for f in fns)
            self._loss_fns, self._losses_warm = fns, False
        return self._loss_fns

    def _actor_forward(self, obs_a: torch.Tensor) -> torch.Tensor:
        """(B, A) action mean of (B, Da) actor inputs (normaliser + MLP)."""
        return self._raw_actor.mlp(self._raw_actor.obs_normalizer(obs_a))

    def _critic_forward(self, obs_c: torch.Tensor) -> torch.Tensor:
        """(B, 1) value of (B, Dc) critic inputs (normaliser + MLP)."""
        return self._raw_critic.mlp(self._raw_critic.obs_normalizer(obs_c))

    def _stream(self) -> ThreadPoolExecutor:
        """The second, single-threaded stream (created on first use)."""
        if self._pool is None:
            self._pool = ThreadPoolExecutor(1, initializer=torch.set_num_threads, initargs=(1,))
        return self._pool

    def act(self, obs) -> torch.Tensor:
        """rsl_rl's ``PPO.act`` (sample actions, store the transition's data; see the module docstring).

        obs: TensorDict of (N, D_group) observation groups. Returns the (N, A) sampled actions.
        """
        if not self.fast_path_supported():
            return super().act(obs)
        actor, critic = self._raw_actor, self._raw_critic
        if self._act_fn is None:
            fns = (self._actor_forward, self._critic_forward)
            self._act_fn = tuple(torch.compile(f, dynamic=False) for f in fns) if self.compile_act else fns
            self._act_warm = False
        actor_fn, critic_fn = self._act_fn
        obs_a = torch.cat([obs[g] for g in actor.obs_groups], dim=-1)
        obs_c = torch.cat([obs[g] for g in critic.obs_groups], dim=-1)
        # a single-threaded rollout on a CPU: the critic's forward on the update's second thread
        # while the actor's runs here (the same values; the first call compiles on this thread)
        pool = self._stream() if (self.parallel_act and self._act_warm and torch.get_num_threads() == 1
                                   and torch.device(self.device).type == "cpu") else None
        if pool is not None:
            modes = (torch.is_inference_mode_enabled(), torch.is_grad_enabled())
            future = pool.submit(_in_modes, modes, critic_fn, obs_c)
        mean = actor_fn(obs_a).detach()
        values = (future.result() if pool is not None else critic_fn(obs_c)).detach()
        self._act_warm = True
        dist = actor.distribution
        dist.update(mean)
        actions = dist.sample()  # the same draw as rsl_rl's (torch.normal of the expanded mean and std)
        # torch.distributions.Normal.log_prob's arithmetic on the (A,) std instead of its (N, A)
        # expansion: the same values, without a log over N rows of an expanded tensor
        std = _gaussian_std(dist).detach()
        log_prob = (-((actions - mean) ** 2) / (2 * std**2) - std.log() - _LOG_SQRT_2PI).sum(-1)
        t = self.transition
        t.hidden_states = (None, None)
        t.actions = actions
        t.values = values
        t.actions_log_prob = log_prob
        t.distribution_params = tuple(p.detach() for p in dist.params)
        t.observations = obs
        return actions

    def _adapt_learning_rate(self, kl_mean: torch.Tensor) -> None:
        """rsl_rl's adaptive-KL schedule (same thresholds, factors, bounds and multi-process sync)."""
        if self.is_multi_gpu:
            torch.distributed.all_reduce(kl_mean, op=torch.distributed.ReduceOp.SUM)
            kl_mean /= self.gpu_world_size
        if self.gpu_global_rank == 0:
            kl = float(kl_mean)
            if kl > self.desired_kl * 2.0:
                self.learning_rate = max(1e-5, self.learning_rate / 1.5)
            elif self.desired_kl / 2.0 > kl > 0.0:
                self.learning_rate = min(1e-2, self.learning_rate * 1.5)
        if self.is_multi_gpu:
            lr_tensor = torch.tensor(self.learning_rate, device=self.device)
            torch.distributed.broadcast(lr_tensor, src=0)
            self.learning_rate = lr_tensor.item()
        for group in self.optimizer.param_groups:
            group["lr"] = self.learning_rate

    # ----------------------------------------------------------------------------------------------
    def update(self) -> dict[str, float]:
        """One PPO update over the stored rollout; returns the mean losses (rsl_rl's keys).

        With ``parallel_actor_critic`` on a CPU at one torch thread, everything that touches only the
        critic runs on the second thread while the actor's counterpart runs on the calling one:
        gathering its rollout fields, its loss and gradient, its grad-norm clip and its normaliser
        update (with several processes the clips wait for the gradient reduction and the normaliser
        updates, which all-reduce, run one after the other, as in rsl_rl). Actor and critic share no
        parameters, so this is the same arithmetic as one serial update (which runs at more threads).
        """
        if not self.fast_path_supported():
            return super().update()
        st = self.storage
        n_mb = self.num_mini_batches
        mb = st.num_envs * st.num_transitions_per_env // n_mb
        order = torch.randperm(n_mb * mb, requires_grad=False, device=self.device)
        obs = st.observations.flatten(0, 1)
        actor, critic = self._raw_actor, self._raw_critic
        actor_loss_fn, critic_loss_fn = self._losses()
        adaptive = self.desired_kl is not None and self.schedule == "adaptive"
        threads = torch.get_num_threads()
        # two single-threaded streams only where the kernels run single-threaded anyway: with more
        # threads the kernels themselves use the cores (faster on an idle machine: docs/training.md, "Speed")
        parallel = self.parallel_actor_critic and torch.device(self.device).type == "cpu" and threads == 1
        clip_in_stream = not self.is_multi_gpu  # the critic clips its own gradient right after computing it
        pool = self._stream() if parallel else None
        if pool is not None:
            torch.set_num_threads(1)

        def gather(x: torch.Tensor) -> torch.Tensor:
            return x.flatten(0, 1).index_select(0, order)

        # (sample order fixed for the whole update, as rsl_rl's generator): gathered once, sliced per minibatch
        def critic_gather() -> tuple[torch.Tensor, ...]:
            return (torch.cat([obs[g] for g in critic.obs_groups], -1).index_select(0, order),
                    gather(st.values), gather(st.returns))

        def critic_step(batch: list[torch.Tensor]) -> torch.Tensor:
            loss, value_loss = critic_loss_fn(*batch)
            loss.backward()
            if clip_in_stream:
                nn.utils.clip_grad_norm_(critic.parameters(), self.max_grad_norm)
            return value_loss

        sums = torch.zeros(3, device=self.device)
        try:
            future = pool.submit(critic_gather) if pool is not None else None
            actor_fields = (torch.cat([obs[g] for g in actor.obs_groups], -1).index_select(0, order),
                            gather(st.actions), gather(st.advantages), gather(st.actions_log_prob),
                            gather(st.distribution_params[0]), gather(st.distribution_params[1]))
            critic_fields = future.result() if future is not None else critic_gather()
            for _ in range(self.num_learning_epochs):
                for i in range(n_mb):
                    a_batch = [f[i * mb:(i + 1) * mb] for f in actor_fields]
                    c_batch = [f[i * mb:(i + 1) * mb] for f in critic_fields]
                    self.optimizer.zero_grad()
                    # the very first call of a run compiles: keep it on the calling thread
                    stream = pool if self._losses_warm else None
                    future = stream.submit(critic_step, c_batch) if stream is not None else None
                    loss, surrogate_loss, entropy, kl_mean = actor_loss_fn(*a_batch)
                    loss.backward()
                    if clip_in_stream:
                        nn.utils.clip_grad_norm_(actor.parameters(), self.max_grad_norm)
                    value_loss = future.result() if future is not None else critic_step(c_batch)
                    self._losses_warm = True
                    if adaptive:
                        self._adapt_learning_rate(kl_mean)
                    if self.is_multi_gpu:
                        self.reduce_parameters()
                    if not clip_in_stream:
                        nn.utils.clip_grad_norm_(actor.parameters(), self.max_grad_norm)
                        nn.utils.clip_grad_norm_(critic.parameters(), self.max_grad_norm)
                    self.optimizer.step()
                    sums += torch.stack((value_loss, surrogate_loss, entropy))
            with torch.no_grad():  # rsl_rl's update leaves the actor's distribution set (logged action std)
                actor.distribution.update(actor.mlp(actor.obs_normalizer(actor_fields[0][:1])))
            # (several processes: rsl_rl's normaliser update all-reduces; collectives stay in one order on one thread)
            future = (pool.submit(_update_normalization, critic, obs)
                      if pool is not None and not torch.distributed.is_initialized() else None)
            _update_normalization(actor, obs)
            future.result() if future is not None else _update_normalization(critic, obs)
        finally:
            if parallel:
                torch.set_num_threads(threads)
        value, surrogate, entropy = (sums / (self.num_learning_epochs * n_mb)).tolist()
        st.clear()
        return {"value": value, "surrogate": surrogate, "entropy": entropy}


def _in_modes(modes: tuple[bool, bool], fn, *args):
    """``fn(*args)`` under the caller's (inference mode, grad mode): both are thread-local."""
    inference, grad = modes
    with torch.inference_mode(inference), torch.set_grad_enabled(grad):
        return fn(*args)


def _update_normalization(model: MLPModel, obs) -> None:
    """``model.update_normalization(obs)`` (rsl_rl's ``EmpiricalNormalization.update``: the running
    mean and variance merged with the batch's), with the batch variance computed in two passes.

    Falls back to rsl_rl's own update where it does more (multi-process reduction, ``until``).
    """
    norm = model.obs_normalizer
    if not model.obs_normalization:
        return
    if (type(norm) is not EmpiricalNormalization or norm.until is not None or not norm.training
            or torch.distributed.is_initialized()):
        model.update_normalization(obs)
        return
    x = torch.cat([obs[g] for g in model.obs_groups], dim=-1)
    count_x = torch.tensor(x.shape[0], dtype=norm.count.dtype, device=norm.count.device)
    mean_x = torch.mean(x, dim=0, keepdim=True)
    var_x = torch.mean((x - mean_x).square(), dim=0, keepdim=True)
    norm.count += count_x
    rate = count_x / norm.count
    delta_mean = mean_x - norm._mean
    norm._mean += rate * delta_mean
    norm._var += rate * (var_x - norm._var + delta_mean * (mean_x - norm._mean))
    norm._std = torch.sqrt(norm._var)
