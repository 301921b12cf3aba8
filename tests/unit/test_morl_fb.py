"""``morl-fb`` and ``fb``: every ablation switch trains on a tiny env, resumption is exact, ``act`` is
history-free. Tiny networks (overrides below) keep the file to seconds. What each switch changes (the z
drawn, the loss terms, B's input), checked by hand: ``test_ablation_switches.py``."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from morlbench import checkpoint, configs, registry
from morlbench.core.config import ConfigError
from morlbench.core.seeding import SeedBundle

TINY = {"start_steps": 50, "batch_size": 16, "z_dim": 8, "inference_size": 32, "hidden_dim": 16,
        "feature_dim": 8, "update_every": 2, "log_every": 50}
TINY_FB = {**TINY, "backward_hidden_dim": 16}
STEPS = 150


def build(handle_factory, algo, env, overrides=None, seed=0, allowance=10**9):
    cls = registry.load(algo)
    base = TINY_FB if algo == "fb" else TINY
    cfg = configs.resolve(cls, algo, env, "smoke", {**base, **(overrides or {})})
    handle = handle_factory(env, allowance)
    torch.manual_seed(SeedBundle(seed).int("torch-init"))
    return cls(cfg, handle, seeds=SeedBundle(seed), device="cpu"), handle


def probe(handle, n=6, seed=0):
    rng = np.random.default_rng(seed)
    obs = np.stack([handle.make().reset(seed=i)[0] for i in range(n)]).astype(np.float32)
    return obs, rng.dirichlet(np.ones(handle.info.reward_dim), size=n).astype(np.float32)


def check_trains(handle_factory, algo, env, overrides):
    a, handle = build(handle_factory, algo, env, overrides, allowance=STEPS)
    diags = list(a.train(STEPS))
    assert handle.counter.steps == STEPS
    last = diags[-1]
    assert last["train/updates"] > 0
    assert all(np.isfinite(v) for d in diags for v in d.values())
    obs, prefs = probe(handle)
    a.begin_evaluation(1)
    actions = np.asarray(a.act(obs, prefs))
    info = handle.info
    if info.discrete:
        assert actions.shape == (len(obs),) and actions.min() >= 0 and actions.max() < info.action_dim
    else:
        assert actions.shape == (len(obs), info.action_dim)
        assert np.all(actions >= info.action_low) and np.all(actions <= info.action_high)
    return a, last


SWITCHES = [
    {},
    {"z_sampling": "gaussian"},
    {"q_loss": "pseudo"},
    {"q_loss": "none"},
    {"measure_loss": False},
    {"backward_input": "sa"},
    {"z_dim": 4},
    {"q_loss_coef": 0.25},
    {"scalarization": "tchebycheff", "tch_mu": 0.1, "tch_ref": [1.0, -1.0]},
    {"reward_noise_std": 0.5},
    {"train_prefs": "constrained"},
    {"eval_cosine_weighting": False},
    {"pg_explore_bf16": True},
]


@pytest.mark.parametrize("overrides", SWITCHES, ids=lambda o: ",".join(f"{k}={v}" for k, v in o.items()) or "default")
@pytest.mark.parametrize("env", ["dst", "walker2d"])
def test_morl_fb_switch_trains(handle_factory, env, overrides):
    _, last = check_trains(handle_factory, "morl-fb", env, overrides)
    assert ("train/loss_q" in last) == (overrides.get("q_loss", "reward") != "none")
    if env == "walker2d":
        assert "train/loss_actor" in last


@pytest.mark.parametrize("overrides", [{}, {"q_loss": "pseudo"}, {"mix_ratio": 0.0}],
                         ids=["default", "pseudo", "nomix"])
@pytest.mark.parametrize("env", ["dst", "walker2d"])
def test_fb_trains(handle_factory, env, overrides):
    check_trains(handle_factory, "fb", env, overrides)


@pytest.mark.parametrize(("algo", "env"), [("morl-fb", "dst"), ("morl-fb", "walker2d"), ("fb", "dst"),
                                           ("fb", "walker2d")])
def test_state_dict_round_trip_continues_identically(handle_factory, algo, env):
    a, _ = build(handle_factory, algo, env)
    half = 101  # after warm-up, between two updates
    list(a.train(half))
    state = checkpoint.loads(checkpoint.dumps(a.state_dict()))
    b, hb = build(handle_factory, algo, env)
    b.load_state_dict(state)
    hb.counter.steps = half
    da, db = list(a.train(STEPS)), list(b.train(STEPS))
    assert da == db
    for (ka, va), (kb, vb) in zip(a.forward_net.state_dict().items(), b.forward_net.state_dict().items(), strict=True):
        assert ka == kb and torch.equal(va, vb)
    obs, prefs = probe(hb, seed=1)
    a.begin_evaluation(7)
    b.begin_evaluation(7)
    np.testing.assert_array_equal(a.act(obs, prefs), b.act(obs, prefs))


@pytest.mark.parametrize("algo", ["morl-fb", "fb"])
def test_act_is_history_free_and_order_free(handle_factory, algo):
    a, handle = build(handle_factory, algo, "walker2d")
    list(a.train(STEPS))
    obs, prefs = probe(handle, n=8)
    a.begin_evaluation(3)
    first = a.act(obs, prefs)
    a.act(obs[::-1], prefs[::-1])  # other calls in between
    a.begin_evaluation(3)
    np.testing.assert_array_equal(a.act(obs, prefs), first)
    a.begin_evaluation(3)
    perm = np.random.default_rng(0).permutation(len(obs))
    np.testing.assert_array_equal(a.act(obs[perm], prefs[perm]), first[perm])
    explore = a.act_rng.bit_generator.state
    a.act(obs, prefs)
    assert a.act_rng.bit_generator.state == explore  # act never advances a training stream


def test_discrete_relabels_store_behaviour_and_fresh_prefs(handle_factory):
    a, _ = build(handle_factory, "morl-fb", "dst", {"start_steps": 10**6})
    list(a.train(10))
    assert len(a.memory) == 40  # behaviour λ + 3 relabels per step
    rows = a.memory.get(np.arange(4))
    assert np.all(rows.obs == rows.obs[0]) and np.all(rows.reward == rows.reward[0])
    assert len(np.unique(rows.pref, axis=0)) == 4
    np.testing.assert_allclose(rows.pref.sum(1), 1.0, rtol=1e-6)


def test_continuous_z_memory_holds_non_terminal_only(handle_factory):
    a, _ = build(handle_factory, "morl-fb", "walker2d", {"start_steps": 10**6})
    list(a.train(STEPS))
    assert len(a.memory) == STEPS
    assert len(a.z_memory) == STEPS - int(a.memory.terminated[:STEPS].sum())
    assert not a.z_memory.terminated[: len(a.z_memory)].any()


def test_reward_noise_changes_stored_rewards_only(handle_factory):
    clean, _ = build(handle_factory, "morl-fb", "walker2d", {"start_steps": 10**6})
    noisy, _ = build(handle_factory, "morl-fb", "walker2d", {"start_steps": 10**6, "reward_noise_std": 1.0})
    list(clean.train(50))
    list(noisy.train(50))
    np.testing.assert_array_equal(clean.memory.obs[:50], noisy.memory.obs[:50])  # same trajectory
    diff = noisy.memory.reward[:50] - clean.memory.reward[:50]
    assert 0.5 < diff.std() < 1.5


def test_constrained_prefs_come_from_the_small_set(handle_factory):
    a, _ = build(handle_factory, "morl-fb", "dst", {"train_prefs": "constrained", "start_steps": 10**6})
    list(a.train(20))
    allowed = {(1.0, 0.0), (0.0, 1.0), (0.5, 0.5)}
    assert {tuple(p) for p in a.memory.pref[: len(a.memory)].tolist()} <= allowed


@pytest.mark.parametrize("env", ["dst", "walker2d"])
def test_bf16_pg_explore_is_close_to_float32_and_test_time_stays_float32(handle_factory, env):
    a, handle = build(handle_factory, "morl-fb", env, {"pg_explore_bf16": True})
    list(a.train(STEPS))
    idx = np.random.default_rng(0).integers(0, len(a._inference_buffer), size=32)
    prefs = np.random.default_rng(1).dirichlet(np.ones(handle.info.reward_dim), size=8).astype(np.float32)
    with torch.no_grad():
        z32, z16 = a._infer(prefs, idx), a._infer(prefs, idx, bf16=True)
    assert z16.dtype == torch.float32 and not torch.equal(z16, z32)
    rel = ((z16 - z32).norm(dim=1) / z32.norm(dim=1)).max().item()
    assert rel < 0.05  # bf16 rounding, far below the sampling noise of one inference sample
    fp32, _ = build(handle_factory, "morl-fb", env)
    fp32.load_state_dict(a.state_dict())
    obs, p = probe(handle)
    a.begin_evaluation(2)
    fp32.begin_evaluation(2)
    np.testing.assert_array_equal(a.act(obs, p), fp32.act(obs, p))  # test-time inference is float32


def test_config_validation():
    cls = registry.load("morl-fb")
    with pytest.raises(ConfigError):
        configs.resolve(cls, "morl-fb", "dst", "paper", {"z_sampling": "uniform"})
    with pytest.raises(ConfigError):
        configs.resolve(cls, "morl-fb", "dst", "paper", {"tau": 0.0})
    assert configs.resolve(cls, "morl-fb", "walker2d", "paper", {}).z_dim == 300
    dst = configs.resolve(cls, "morl-fb", "dst", "paper", {})
    assert (dst.z_dim, dst.batch_size, dst.update_every, dst.gamma) == (100, 256, 5, 0.995)
    assert configs.validate_all("morl-fb", cls) == []
    assert configs.validate_all("fb", registry.load("fb")) == []
