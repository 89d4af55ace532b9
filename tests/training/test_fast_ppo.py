"""FastPPO's update computes what rsl_rl's PPO.update computes (same data, same seed)."""

from __future__ import annotations

import contextlib
import copy
import io
import shutil
from dataclasses import replace

import pytest
import torch
from rsl_rl.algorithms import PPO

from jugglerl.task.config import TaskConfig
from jugglerl.training.config import TrainConfig
from jugglerl.training.fast_ppo import FastPPO
from jugglerl.training.train import build_runner


def _rollout_runner(cfg: TrainConfig):
    with contextlib.redirect_stdout(io.StringIO()):
        _, runner = build_runner(cfg, TaskConfig.preset("real"))
    alg, env = runner.alg, runner.env
    obs = env.get_observations()
    with torch.inference_mode():
        for _ in range(cfg.steps_per_env):
            actions = alg.act(obs)
            obs, rewards, dones, extras = env.step(actions)
            alg.process_env_step(obs, rewards * cfg.reward_scale, dones, extras)
        alg.compute_returns(obs)
    return alg


def _update_as(alg, cls, fused: bool = False, **attrs) -> dict:
    """Run one update of ``alg`` as class ``cls`` on a copy of its state and stored rollout (a fresh
    Adam, ``fused`` or rsl_rl's kind)."""
    alg = copy.copy(alg)
    alg.__class__ = cls
    alg.actor, alg.critic = copy.deepcopy(alg._raw_actor), copy.deepcopy(alg._raw_critic)
    alg._raw_actor, alg._raw_critic = alg.actor, alg.critic
    alg.optimizer = torch.optim.Adam(list(alg.actor.parameters()) + list(alg.critic.parameters()),
                                     lr=alg.learning_rate, **({"fused": True} if fused else {}))
    st = alg.storage = copy.copy(alg.storage)
    for name in ("actions", "values", "advantages", "returns", "actions_log_prob", "rewards", "dones"):
        setattr(st, name, getattr(st, name).clone())
    st.observations = st.observations.clone()
    st.distribution_params = tuple(p.clone() for p in st.distribution_params)
    alg._loss_fns, alg._pool = None, None
    for k, v in attrs.items():
        setattr(alg, k, v)
    torch.manual_seed(7)
    losses = alg.update()
    params = torch.cat([p.detach().flatten() for p in (*alg.actor.parameters(), *alg.critic.parameters())])
    return {"losses": losses, "params": params, "lr": alg.learning_rate,
            "norm": alg.actor.obs_normalizer._mean.clone(), "stored": st.step,
            "norm_std": torch.cat([m.obs_normalizer._std.flatten() for m in (alg.actor, alg.critic)]),
            "count": int(alg.critic.obs_normalizer.count)}


# float32: these tests compare FastPPO with rsl_rl's float32 arithmetic ('auto' picks bfloat16 on AMX CPUs)
CFG = TrainConfig(num_envs=256, steps_per_env=8, num_minibatches=4, num_epochs=3, hidden_dims=(32, 32),
                  threads=1, compiled_physics=False, update_precision="float32")


@pytest.mark.parametrize("parallel", [False, True])
def test_fast_update_matches_rsl_rl(parallel: bool) -> None:
    alg = _rollout_runner(CFG)
    assert isinstance(alg, FastPPO) and alg.fast_path_supported()
    ref = _update_as(alg, PPO)
    new = _update_as(alg, FastPPO, compile_update=False, parallel_actor_critic=parallel)
    start = torch.cat([p.detach().flatten() for p in (*alg.actor.parameters(), *alg.critic.parameters())])
    assert float((ref["params"] - start).abs().max()) > 1e-4  # the update moved the parameters
    assert torch.allclose(new["params"], ref["params"], atol=1e-6, rtol=1e-5)
    assert new["lr"] == ref["lr"] and new["stored"] == ref["stored"] == 0
    assert torch.allclose(new["norm"], ref["norm"])
    # the normalisers' running std (batch variance in two passes vs torch.var): same to rounding
    assert torch.allclose(new["norm_std"], ref["norm_std"], rtol=1e-5, atol=1e-7)
    assert new["count"] == ref["count"] > 0
    for k in ("value", "surrogate", "entropy"):
        assert new["losses"][k] == pytest.approx(ref["losses"][k], rel=1e-5, abs=1e-7), k


@pytest.mark.compiled
@pytest.mark.skipif(shutil.which("g++") is None and shutil.which("gcc") is None,
                    reason="torch.compile on CPU needs a C++ compiler")
def test_compiled_parallel_update_matches_rsl_rl() -> None:
    alg = _rollout_runner(CFG)
    ref = _update_as(alg, PPO)
    new = _update_as(alg, FastPPO, compile_update=True, parallel_actor_critic=True)
    # Inductor fuses and reorders float32 arithmetic: equal up to rounding, amplified a little by Adam
    assert torch.allclose(new["params"], ref["params"], atol=2e-5, rtol=1e-4)
    assert new["lr"] == ref["lr"]
    for k in ("value", "surrogate", "entropy"):
        assert new["losses"][k] == pytest.approx(ref["losses"][k], rel=1e-4, abs=1e-6), k


def test_fused_adam_update_matches_rsl_rl() -> None:
    alg = _rollout_runner(CFG)
    assert alg.optimizer.defaults["fused"] is True  # TrainConfig.fused_optimizer, on by default
    off = _rollout_runner(replace(CFG, fused_optimizer=False))
    assert not off.optimizer.defaults.get("fused")
    ref = _update_as(alg, PPO)
    new = _update_as(alg, FastPPO, fused=True, compile_update=False, parallel_actor_critic=False)
    assert torch.allclose(new["params"], ref["params"], atol=1e-6, rtol=1e-5)
    for k in ("value", "surrogate", "entropy"):
        assert new["losses"][k] == pytest.approx(ref["losses"][k], rel=1e-5, abs=1e-7), k


def test_bfloat16_update_is_rsl_rls_up_to_bfloat16_rounding() -> None:
    alg = _rollout_runner(CFG)
    assert alg.update_precision == "float32"
    ref = _update_as(alg, PPO)
    f32 = _update_as(alg, FastPPO, compile_update=False, parallel_actor_critic=True)
    bf16 = _update_as(alg, FastPPO, compile_update=False, parallel_actor_critic=True, update_precision="bfloat16")
    start = torch.cat([p.detach().flatten() for p in (*alg.actor.parameters(), *alg.critic.parameters())])
    step, step_bf16 = ref["params"] - start, bf16["params"] - start
    # the rounding shows (it is not the float32 update), but the update keeps its direction and size
    # (Adam divides each gradient by its own scale, so the rounding of the smallest ones is amplified:
    # ~10 % of the step's norm over these 12 minibatches)
    assert float((bf16["params"] - f32["params"]).abs().max()) > 1e-6
    cos = float(torch.nn.functional.cosine_similarity(step, step_bf16, dim=0))
    assert cos > 0.99, cos
    assert float(step_bf16.norm() / step.norm()) == pytest.approx(1.0, abs=0.1)
    for k in ("value", "entropy"):
        assert bf16["losses"][k] == pytest.approx(ref["losses"][k], rel=0.02), k
    # the surrogate is a mean of near-cancelling terms (~1e-2): compared absolutely
    assert bf16["losses"]["surrogate"] == pytest.approx(ref["losses"]["surrogate"], abs=5e-3)


def test_bfloat16_hidden_layers_and_float32_output() -> None:
    alg = _rollout_runner(CFG)
    mlp = alg._raw_actor.mlp
    x = torch.randn(512, mlp[0].in_features)
    alg.update_precision = "bfloat16"
    seen: list[tuple[str, torch.dtype]] = []
    hooks = [m.register_forward_hook(lambda m, i, o, n=n: seen.append((n, o.dtype)))
             for n, m in mlp.named_children() if isinstance(m, torch.nn.Linear)]
    out = alg._mlp(mlp, x)
    for h in hooks:
        h.remove()
    last = max(int(n) for n, _ in seen)
    assert out.dtype == torch.float32
    assert all(d == (torch.float32 if int(n) == last else torch.bfloat16) for n, d in seen), seen
    exact = mlp(x)
    assert not torch.equal(out, exact)
    assert torch.allclose(out, exact, rtol=0.02, atol=0.02 * float(exact.abs().mean()))


def test_update_precision_is_checked() -> None:
    with pytest.raises(ValueError, match="update_precision"):
        TrainConfig(update_precision="float16")
    with pytest.raises(ValueError, match="fast_update"):
        TrainConfig(update_precision="bfloat16", fast_update=False)
    cfg = replace(CFG, update_precision="bfloat16")
    assert cfg.to_rsl_rl()["algorithm"]["update_precision"] == "bfloat16"


def test_auto_update_precision_follows_the_cpus_bfloat16_tiles(monkeypatch: pytest.MonkeyPatch) -> None:
    from jugglerl.training import config as config_module

    for amx, expected in ((True, "bfloat16"), (False, "float32")):
        monkeypatch.setattr(torch.cpu, "get_capabilities", lambda amx=amx: {"amx_bf16": amx, "avx512_bf16": True})
        assert config_module.auto_update_precision("cpu") == expected
        cfg = replace(CFG, update_precision="auto")
        assert cfg.resolved("cpu").update_precision == expected
        assert cfg.to_rsl_rl("cpu")["algorithm"]["update_precision"] == expected
        # a GPU: not measured there, so float32
        assert cfg.resolved("cuda").update_precision == "float32"
        # an explicit choice is kept
        assert replace(CFG, update_precision="float32").resolved("cpu").update_precision == "float32"
        # rsl_rl's own update: float32 (no error for the default)
        assert replace(cfg, fast_update=False).resolved("cpu").update_precision == "float32"
    assert TrainConfig().update_precision == "auto"  # the default (docs/training.md)


def test_update_at_two_threads_uses_the_kernels_not_a_second_stream(monkeypatch: pytest.MonkeyPatch) -> None:
    """``parallel_actor_critic`` puts the critic on a second stream only at one torch thread; at two
    the update's kernels use both (docs/training.md, "Speed") -- and compute the same update."""
    alg = _rollout_runner(CFG)
    ref = _update_as(alg, PPO)
    streams: list[int] = []
    real_stream = FastPPO._stream
    monkeypatch.setattr(FastPPO, "_stream", lambda self: streams.append(torch.get_num_threads()) or real_stream(self))
    threads = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        new = _update_as(alg, FastPPO, compile_update=False, parallel_actor_critic=True)
        assert torch.get_num_threads() == 2 and streams == []  # no second stream, threads left as they were
        torch.set_num_threads(1)
        _update_as(alg, FastPPO, compile_update=False, parallel_actor_critic=True)
        assert streams  # at one thread: the second stream (so the check above can fail)
    finally:
        torch.set_num_threads(threads)
    assert torch.allclose(new["params"], ref["params"], atol=1e-6, rtol=1e-5)
    for k in ("value", "surrogate", "entropy"):
        assert new["losses"][k] == pytest.approx(ref["losses"][k], rel=1e-5, abs=1e-7), k


def test_unsupported_configurations_fall_back_to_rsl_rl() -> None:
    alg = _rollout_runner(TrainConfig(num_envs=64, steps_per_env=4, hidden_dims=(8,), threads=1,
                                      compiled_physics=False))
    alg.normalize_advantage_per_mini_batch = True
    assert not alg.fast_path_supported()
    assert set(alg.update()) == {"value", "surrogate", "entropy"}


def _act_as(alg, cls, obs, **attrs) -> dict:
    """One ``act`` of ``alg`` as class ``cls`` (same models), from a fixed random state."""
    alg = copy.copy(alg)
    alg.__class__ = cls
    alg.transition = type(alg.transition)()
    alg._act_fn = None
    for k, v in attrs.items():
        setattr(alg, k, v)
    torch.manual_seed(11)
    with torch.inference_mode():
        actions = alg.act(obs)
    t = alg.transition
    return {"actions": actions, "values": t.values, "log_prob": t.actions_log_prob,
            "mean": t.distribution_params[0], "std": t.distribution_params[1], "obs": t.observations}


def test_act_matches_rsl_rl_exactly() -> None:
    alg = _rollout_runner(CFG)  # a normaliser that has seen a rollout: not the identity
    env_obs = alg.storage.observations[3]
    ref = _act_as(alg, PPO, env_obs)
    new = _act_as(alg, FastPPO, env_obs, compile_act=False)
    for k in ("actions", "values", "log_prob", "mean", "std"):
        assert ref[k].shape == new[k].shape, k
        assert torch.equal(ref[k], new[k]), k  # same draws, same arithmetic
    assert new["obs"] is env_obs
    assert float(ref["actions"].std()) > 0.01 and float(ref["values"].std()) > 0.0


@pytest.mark.compiled
@pytest.mark.skipif(shutil.which("g++") is None and shutil.which("gcc") is None,
                    reason="torch.compile on CPU needs a C++ compiler")
def test_compiled_act_matches_rsl_rl() -> None:
    alg = _rollout_runner(CFG)
    env_obs = alg.storage.observations[3]
    ref = _act_as(alg, PPO, env_obs)
    new = _act_as(alg, FastPPO, env_obs, compile_act=True)
    for k in ("actions", "values", "log_prob", "mean"):
        assert torch.allclose(new[k], ref[k], atol=1e-5, rtol=1e-5), k
    assert torch.equal(new["std"], ref["std"])


def test_act_on_two_streams_matches_rsl_rl_exactly() -> None:
    """A single-threaded rollout runs the critic's forward on the second stream: same values."""
    alg = _rollout_runner(CFG)
    env_obs = alg.storage.observations[3]
    ref = _act_as(alg, PPO, env_obs)
    fast = copy.copy(alg)
    fast.__class__ = FastPPO
    fast.transition, fast._act_fn, fast._pool, fast.compile_act = type(alg.transition)(), None, None, False
    assert fast.parallel_act  # TrainConfig.parallel_act, on by default
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        with torch.inference_mode():
            fast.act(env_obs)  # the first call runs on one thread
        assert fast._act_warm and fast._pool is None
        calls = []
        pool = fast._stream()
        real_submit = pool.submit
        pool.submit = lambda *a, **k: calls.append(a) or real_submit(*a, **k)
        torch.manual_seed(11)
        with torch.inference_mode():
            actions = fast.act(env_obs)
    finally:
        torch.set_num_threads(threads)
    assert len(calls) == 1  # the critic's forward ran on the second stream
    t = fast.transition
    new = {"actions": actions, "values": t.values, "log_prob": t.actions_log_prob, "mean": t.distribution_params[0]}
    for k, v in new.items():
        assert torch.equal(ref[k], v), k
    assert not t.values.requires_grad  # the caller's inference mode held on the other thread
