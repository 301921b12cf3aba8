"""The batched evaluator: returns equal a plain per-episode rollout, whatever the pool width."""

from __future__ import annotations

import numpy as np
import pytest

from morlbench import envs
from morlbench.evaluation import _clone, evaluate


def _policy(n_actions: int):
    def act(obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        # deterministic, row-independent: depends on the observation and the preference only
        return ((obs.sum(axis=1) * 7 + prefs[:, 0] * 11).astype(np.int64)) % n_actions

    return act


def _manual(spec, act, prefs, episodes, gamma, *, seeds=None, max_steps=None):
    """One fresh env per (λ, episode e), reset with seed ``seeds[e]`` (default e), stepped to its end."""
    seeds = list(range(episodes)) if seeds is None else list(seeds)
    out_g = np.zeros((len(prefs), episodes, spec.reward_dim))
    out_d = np.zeros_like(out_g)
    lengths = np.zeros((len(prefs), episodes), dtype=int)
    for i, lam in enumerate(prefs):
        for e in range(episodes):
            env = envs.make(spec)
            obs, _ = env.reset(seed=seeds[e])
            t = 0
            while True:
                a = act(np.asarray(obs, np.float32)[None], lam[None].astype(np.float32))[0]
                obs, r, term, trunc, _ = env.step(a)
                out_g[i, e] += r
                out_d[i, e] += gamma**t * np.asarray(r, float)
                t += 1
                if term or trunc or t == max_steps:
                    break
            lengths[i, e] = t
    return out_g, out_d, lengths


@pytest.mark.parametrize("width", [1, 3, 500])
def test_matches_manual_rollout_on_dst(width):
    spec = envs.resolve("dst")
    prefs = envs.eval_prefs(spec)[:6]
    act = _policy(4)
    res = evaluate(act, lambda: envs.make(spec), prefs, 2, gamma=0.9, max_episode_steps=50, width=width)
    g, d, lengths = _manual(spec, act, prefs, 2, 0.9)
    np.testing.assert_allclose(res.returns, g)
    np.testing.assert_allclose(res.disc_returns, d)
    np.testing.assert_array_equal(res.lengths, lengths)
    assert res.env_steps == lengths.sum()
    assert res.returns.shape == (6, 2, 2)


def _hopper_policy(obs: np.ndarray, lam: np.ndarray) -> np.ndarray:
    # deterministic and row-independent, but sensitive to the reset noise through the observation
    return np.tanh(-obs[:, 5:8] * 2.0 + lam * 0.3).astype(np.float32)  # falls after 21-30 steps


@pytest.mark.parametrize(("width", "seeds"), [(2, None), (500, None), (3, [5, 0, 11])])
def test_matches_manual_rollout_on_stochastic_hopper(width, seeds):
    """Hopper's reset noise depends on the seed: episode e must be reset with seed e (or reset_seeds[e])."""
    spec = envs.resolve("hopper3d")
    prefs = envs.eval_prefs(spec)[:3]
    kw = {} if seeds is None else {"reset_seeds": np.array(seeds)}
    res = evaluate(_hopper_policy, lambda: envs.make(spec), prefs, 3, gamma=0.9, max_episode_steps=80,
                   width=width, **kw)
    g, d, lengths = _manual(spec, _hopper_policy, prefs, 3, 0.9, seeds=seeds, max_steps=80)
    np.testing.assert_array_equal(res.lengths, lengths)
    np.testing.assert_allclose(res.returns, g, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(res.disc_returns, d, rtol=1e-12, atol=1e-12)
    assert res.env_steps == lengths.sum()
    assert len(np.unique(lengths)) > 1, "the policy should end episodes at different times (pool reuse)"
    assert len(np.unique(g[0, :, 0])) == 3, "the three reset seeds give three different returns"


def test_width_does_not_change_results_on_mujoco():
    spec = envs.resolve("hopper3d")
    prefs = envs.eval_prefs(spec)[:4]

    def act(obs, lam):
        return np.tanh(obs[:, :3] * lam[:, :1] * 3).astype(np.float32)

    a = evaluate(act, lambda: envs.make(spec), prefs, 2, gamma=0.99, max_episode_steps=60, width=8)
    b = evaluate(act, lambda: envs.make(spec), prefs, 2, gamma=0.99, max_episode_steps=60, width=3)
    np.testing.assert_array_equal(a.returns, b.returns)
    np.testing.assert_array_equal(a.lengths, b.lengths)
    assert a.lengths.max() <= 60


def test_cloned_env_equals_fresh_env():
    spec = envs.resolve("walker2d")
    template = envs.make(spec)
    clone = _clone(template, lambda: envs.make(spec))
    fresh = envs.make(spec)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(40, 6)).astype(np.float32)
    outs = []
    for env in (clone, fresh):
        env.reset(seed=3)
        outs.append([env.step(a)[:2] for a in actions])
    for (o1, r1), (o2, r2) in zip(*outs, strict=True):
        np.testing.assert_array_equal(o1, o2)
        np.testing.assert_array_equal(r1, r2)


def test_env_cache_is_reused_and_selected_ids_recorded():
    spec = envs.resolve("dst")
    prefs = envs.eval_prefs(spec)[:3]
    cache: list = []
    res = evaluate(_policy(4), lambda: envs.make(spec), prefs, 2, gamma=1.0, max_episode_steps=50,
                   width=4, envs=cache, select=lambda p: np.arange(len(p)) + 10)
    assert len(cache) == 4
    first = list(cache)
    evaluate(_policy(4), lambda: envs.make(spec), prefs, 1, gamma=1.0, max_episode_steps=50, width=2, envs=cache)
    assert cache[:4] == first
    np.testing.assert_array_equal(res.policy_ids, [10, 11, 12])
    np.testing.assert_allclose(res.returns, res.disc_returns)  # gamma = 1


def test_reset_seeds_are_episode_indices():
    spec = envs.resolve("hopper3d")
    prefs = envs.eval_prefs(spec)[:1]
    zero = lambda obs, lam: np.zeros((len(obs), 3), np.float32)  # noqa: E731
    res = evaluate(zero, lambda: envs.make(spec), prefs, 3, gamma=1.0, max_episode_steps=5)
    again = evaluate(zero, lambda: envs.make(spec), prefs, 3, gamma=1.0, max_episode_steps=5,
                     reset_seeds=np.array([0, 1, 2]))
    np.testing.assert_array_equal(res.returns, again.returns)
    assert not np.array_equal(res.returns[0, 0], res.returns[0, 1])  # different reset noise
