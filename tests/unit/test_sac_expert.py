"""sac-expert: the λ-scalarised SAC target through the algorithm's own update, weight validation, act ignores λ."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import numpy as np
import pytest
import torch
from typer.testing import CliRunner

from morlbench.algorithms.sac_expert import SACExpert
from morlbench.cli import app
from morlbench.core.buffers import Transitions
from morlbench.core.config import parse_assignments
from morlbench.core.seeding import SeedBundle

ENV = "mo-mountaincarcontinuous-v0"  # d = 2, one action dimension
TINY = {"hidden": (8, 8), "batch_size": 4, "learning_starts": 10, "buffer_size": 100, "log_every": 20}


def _make(handle_factory, **overrides):
    torch.manual_seed(0)
    cfg = SACExpert.Config(**{**TINY, **overrides})
    return SACExpert(cfg, handle_factory(ENV, allowance=10**6), seeds=SeedBundle(3))


def _batch(n=4):
    g = torch.Generator().manual_seed(1)
    obs, next_obs = torch.randn(n, 2, generator=g), torch.randn(n, 2, generator=g)
    action = torch.rand(n, 1, generator=g) * 2 - 1
    reward = torch.tensor([[1.0, -2.0], [0.5, 3.0], [-1.0, 0.0], [2.0, 2.0]])
    terminated = torch.tensor([0.0, 1.0, 0.0, 0.0])
    return Transitions(obs, action, reward, next_obs, terminated, None)


def _expected_critic_loss(algo, batch, lam, alpha, gamma):
    """(1/K)·Σ_k mean (Q_k(s, a) − y)², y = λᵀr + γ(1 − t)(min_k Q̄_k(s', a') − α log π(a'|s')), by hand."""
    gen = torch.Generator().set_state(algo.update_gen.get_state())
    with torch.no_grad():
        a2, logp2 = algo.actor.sample(batch.next_obs, None, gen)
        x2 = torch.cat([batch.next_obs, a2], dim=-1)
        q2 = torch.stack([net(x2)[:, 0] for net in algo.critic_target.nets]).min(dim=0).values
        r = batch.reward[:, 0] * lam[0] + batch.reward[:, 1] * lam[1]
        y = r + gamma * (1 - batch.terminated) * (q2 - alpha * logp2)
        x = torch.cat([batch.obs, batch.action], dim=-1)
        return float(np.mean([((net(x)[:, 0] - y) ** 2).mean().item() for net in algo.critic.nets]))


def test_update_trains_the_critic_on_the_scalarised_reward(handle_factory):
    algo = _make(handle_factory, weight=(0.3, 0.7), autotune=False, alpha=0.2, gamma=0.9)
    batch = _batch()
    want = _expected_critic_loss(algo, batch, (0.3, 0.7), 0.2, 0.9)
    other = _expected_critic_loss(algo, batch, (0.5, 0.5), 0.2, 0.9)
    diag = algo.update(batch)
    assert diag["train/critic_loss"] == pytest.approx(want, rel=1e-5)
    assert abs(want - other) > 1e-3  # the check tells the weights apart
    assert diag["train/alpha"] == pytest.approx(0.2)


def test_autotune_moves_alpha_towards_the_target_entropy(handle_factory):
    algo = _make(handle_factory, weight=(1.0, 0.0))
    before = algo.alpha
    log_prob = algo.update(_batch())["train/log_prob"]
    # d(loss)/d(log α) = −(log π + H̄): α falls when the entropy −log π is above the target −m.
    target = -1.0
    assert (algo.alpha < before) == (-log_prob > target)
    fixed = _make(handle_factory, weight=(1.0, 0.0), autotune=False)
    fixed.update(_batch())
    assert fixed.alpha == pytest.approx(1.0)


def test_act_ignores_the_preference_and_touches_no_rng(handle_factory):
    algo = _make(handle_factory, weight=(0.2, 0.8))
    obs = np.random.default_rng(0).normal(size=(5, 2)).astype(np.float32)
    states = [algo.act_gen.get_state(), algo.update_gen.get_state()]
    a = algo.act(obs, np.tile([1.0, 0.0], (5, 1)).astype(np.float32))
    b = algo.act(obs, np.tile([0.0, 1.0], (5, 1)).astype(np.float32))
    np.testing.assert_array_equal(a, b)
    assert torch.equal(states[0], algo.act_gen.get_state()) and torch.equal(states[1], algo.update_gen.get_state())


def test_weight_is_checked_on_the_simplex_and_against_d(handle_factory):
    with pytest.raises(ValueError, match="sum to 1"):
        SACExpert.Config(weight=(0.5, 0.6))
    with pytest.raises(ValueError, match="non-negative"):
        SACExpert.Config(weight=(-0.5, 1.5))
    with pytest.raises(ValueError, match="3 objectives"):
        SACExpert.check_config(SACExpert.Config(weight=(0.5, 0.5)), 3)
    algo = _make(handle_factory)  # empty weight: equal weights
    np.testing.assert_allclose(algo.weight, [0.5, 0.5])
    assert parse_assignments(["weight=0.3,0.7"]) == {"weight": [0.3, 0.7]}


@pytest.mark.parametrize("weight", ["0.5,0.5", "0.5,0.6,0.1", "-1,1,1"])
def test_bad_weight_exits_2_before_any_compute(tmp_path, weight):
    res = CliRunner().invoke(app, ["--results", str(tmp_path), "run", "--algo", "sac-expert", "--env", "hopper3d",
                                   "--budget", "smoke", "--set", f"weight={weight}"])
    assert res.exit_code == 2, res.output
    assert "weight" in res.output
    assert not any(tmp_path.rglob("manifest.json"))


def test_expert_topline_is_the_best_expert_per_preference():
    path = Path(__file__).resolve().parents[2] / "benchmarks" / "make_normalisation.py"
    spec = importlib.util.spec_from_file_location("make_normalisation", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    experts = [{"G": [10.0, 0.0]}, {"G": [0.0, 10.0]}, {"G": [4.0, 4.0]}]
    prefs = np.array([[1.0, 0.0], [0.5, 0.5], [0.2, 0.8]])
    np.testing.assert_allclose(mod.expert_topline(prefs, experts), [10.0, 5.0, 8.0])


def test_the_experts_sweep_grid_fits_every_mujoco_env():
    from morlbench import envs, sweep
    from morlbench.envs.specs import SPECS

    spec = sweep.load_sweep("experts")
    per_env: dict[str, list[tuple[float, ...]]] = {}
    for var in spec.variants:
        assert var.algo == "sac-expert"
        for env in var.envs:
            w = tuple(var.overrides["weight"])
            SACExpert.check_config(SACExpert.Config(weight=w), envs.resolve(env).reward_dim)
            per_env.setdefault(env, []).append(w)
    assert set(per_env) == {s.name for s in SPECS if s.action_kind == "continuous"}
    for env, grid in per_env.items():
        d = envs.resolve(env).reward_dim
        assert len(set(grid)) == len(grid) == (6 if d == 2 else d + 1), env
        if d == 2:
            assert sorted(round(w[0], 6) for w in grid) == [0.0, 0.2, 0.4, 0.6, 0.8, 1.0]
        else:
            assert any(np.allclose(w, 1.0 / d) for w in grid), env  # the centre
            assert sum(1 for w in grid if max(w) == 1.0) == d, env  # the vertices
