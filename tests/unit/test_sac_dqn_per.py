"""Shared cores of the first baselines: sum tree / PER, SAC and DQN losses, preference samplers.

Loss values are computed by hand on tiny synthetic batches (rliable-style fixtures).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from morlbench import checkpoint
from morlbench.core import dqn, sac, weights
from morlbench.core.per import PrioritizedReplayBuffer, SumTree, clipped_priority, offset_priority

# ---------------------------------------------------------------------------- sum tree / PER


def _consistent(tree: SumTree) -> bool:
    inner = np.arange(1, tree.offset)
    return bool(np.array_equal(tree.nodes[inner], tree.nodes[2 * inner] + tree.nodes[2 * inner + 1]))


@pytest.mark.parametrize("capacity", [1, 5, 8, 13])
def test_sum_tree_updates_and_search(capacity):
    tree = SumTree(capacity)
    values = np.arange(1.0, capacity + 1.0)
    tree.update(np.arange(capacity), values)
    assert tree.total == values.sum()
    assert _consistent(tree)
    cum = np.concatenate([[0.0], np.cumsum(values)])
    # Each leaf owns [cum[j], cum[j+1]): both ends of every interval map to the right leaf.
    assert np.array_equal(tree.find(cum[:-1]), np.arange(capacity))
    assert np.array_equal(tree.find(cum[1:] - 1e-9), np.arange(capacity))
    # Repeated indices in one batch: the last value wins, the tree stays consistent.
    tree.update(np.array([0, capacity - 1, 0]), np.array([7.0, 2.0, 0.5]))
    assert tree.leaves[0] == 0.5 and tree.leaves[-1] == (2.0 if capacity > 1 else 0.5) and _consistent(tree)


def test_sum_tree_never_returns_a_zero_leaf():
    tree = SumTree(6)
    tree.update(np.arange(6), np.array([0.0, 1.0, 0.0, 0.0, 2.0, 0.0]))
    masses = np.linspace(0.0, tree.total, 1001)  # includes the total itself (rounding edge)
    assert set(tree.find(masses)) <= {1, 4}
    with pytest.raises(ValueError):
        tree.update(np.array([1]), np.array([-1.0]))


def _per(capacity=8, alpha_seed=0, **kw):
    return PrioritizedReplayBuffer(capacity, (2,), (), 2, np.random.default_rng(alpha_seed),
                                   action_dtype=np.int64, **kw)


def _fill(buf, n):
    for i in range(n):
        obs = np.full(2, i, np.float32)
        buf.add(obs, i % 3, np.array([i, -i], np.float32), np.zeros(2, np.float32), False)


def test_per_samples_proportionally():
    buf = _per()
    _fill(buf, 4)
    buf.update_priorities(np.arange(4), np.array([1.0, 2.0, 3.0, 4.0]))
    idx = buf.indices(200_000)
    freq = np.bincount(idx, minlength=4) / len(idx)
    assert np.abs(freq - np.array([0.1, 0.2, 0.3, 0.4])).max() < 0.005
    buf.update_priorities(np.array([3]), np.array([0.0]))  # a zero priority is never drawn
    freq = np.bincount(buf.indices(60_000), minlength=4) / 60_000
    assert freq[3] == 0.0 and np.abs(freq[:3] - np.array([1, 2, 3]) / 6).max() < 0.01
    batch = buf.get(np.array([2, 0]))
    assert batch.action.tolist() == [2, 0] and batch.reward[0].tolist() == [2.0, -2.0]


def test_per_new_items_get_the_running_max_priority():
    buf = _per(capacity=4, initial_priority=0.5)
    _fill(buf, 2)
    assert buf.priorities().tolist() == [0.5, 0.5]
    buf.update_priorities(np.array([0, 1]), np.array([3.0, 0.25]))
    assert buf.max_priority == 3.0
    _fill(buf, 1)
    assert buf.priorities().tolist() == [3.0, 0.25, 3.0]
    buf.update_priorities(np.array([2]), np.array([1.0]))  # lower values never lower the max
    assert buf.max_priority == 3.0
    _fill(buf, 3)  # the ring wraps: overwritten slots take the new item's priority
    assert buf.priorities().tolist() == [3.0, 3.0, 1.0, 3.0] and len(buf) == 4
    with pytest.raises(IndexError):
        _per(capacity=4).update_priorities(np.array([0]), np.array([1.0]))  # empty slot


def test_per_state_round_trip_is_exact():
    buf = _per(capacity=13, alpha_seed=3)
    _fill(buf, 11)
    rng = np.random.default_rng(1)
    for _ in range(5):
        idx = buf.indices(6)
        buf.update_priorities(idx, offset_priority(rng.normal(size=6), buf.max_priority, 0.6))
    state = checkpoint.loads(checkpoint.dumps(buf.state_dict()))
    other = _per(capacity=13, alpha_seed=99)
    other.load_state_dict(state)
    assert np.array_equal(other.tree.nodes, buf.tree.nodes)  # rebuilt from the leaves, bit for bit
    assert other.max_priority == buf.max_priority
    assert np.array_equal(other.indices(50), buf.indices(50))
    _fill(buf, 1)
    _fill(other, 1)
    assert np.array_equal(other.tree.nodes, buf.tree.nodes) and other.ptr == buf.ptr


def test_priority_rules():
    td = np.array([-2.0, 0.0, 0.5])
    assert np.allclose(offset_priority(td, 0.01, 0.6), (np.abs(td) + 0.01) ** 0.6)
    assert np.allclose(clipped_priority(td, 0.1, 0.5), np.sqrt([2.0, 0.1, 0.5]))


# ---------------------------------------------------------------------------- SAC core


def test_soft_target_by_hand():
    reward = torch.tensor([[1.0, 2.0], [1.0, 2.0]])
    y = sac.soft_target(reward, torch.tensor([0.0, 1.0]), torch.tensor([[3.0, 4.0], [3.0, 4.0]]),
                        torch.tensor([0.5, 0.5]), gamma=0.9, alpha=0.2)
    # (3 − 0.2·0.5, 4 − 0.1)·0.9 + r on every component; the terminated row is r alone.
    assert torch.allclose(y, torch.tensor([[3.61, 5.51], [1.0, 2.0]]))


def test_twin_reductions_by_hand():
    q = torch.tensor([[[1.0, 5.0]], [[2.0, 3.0]]])  # (K=2, n=1, d=2)
    assert sac.twin_reduce(q, "elementwise").tolist() == [[1.0, 3.0]]
    assert sac.twin_reduce(q, "scalarised", torch.tensor([[0.5, 0.5]])).tolist() == [[2.0, 3.0]]
    assert sac.twin_reduce(q, "scalarised", torch.tensor([[1.0, 0.0]])).tolist() == [[1.0, 5.0]]


def test_critic_and_actor_losses_by_hand():
    q = torch.tensor([[[1.0, 5.0]], [[2.0, 3.0]]])
    assert sac.critic_loss(q, torch.tensor([[2.0, 4.0]])).item() == pytest.approx(0.75)  # (1 + 0.5) / 2
    loss = sac.actor_loss(torch.tensor([[2.0, 4.0], [0.0, 1.0]]), torch.tensor([0.5, -1.0]),
                          torch.tensor([[0.5, 0.5], [1.0, 0.0]]), alpha=0.2)
    assert loss.item() == pytest.approx(((0.1 - 3.0) + (-0.2 - 0.0)) / 2)


def test_squashed_log_prob_matches_the_change_of_variables():
    gen = torch.Generator().manual_seed(0)
    mean = torch.randn(64, 3, generator=gen, dtype=torch.float64)
    log_std = torch.randn(64, 3, generator=gen, dtype=torch.float64).clamp(-2, 1)
    noise = torch.randn(64, 3, generator=gen, dtype=torch.float64)
    u = mean + log_std.exp() * noise
    scale = torch.tensor([0.4, 1.0, 2.0], dtype=torch.float64)
    naive = torch.distributions.Normal(mean, log_std.exp()).log_prob(u).sum(-1)
    naive = naive - torch.log(scale * (1 - torch.tanh(u) ** 2)).sum(-1)
    assert torch.allclose(sac.squashed_log_prob(noise, log_std, u, scale), naive, atol=1e-9)


def test_actor_bounds_determinism_and_explicit_generator():
    torch.manual_seed(0)
    low, high = np.array([-0.4, 0.0]), np.array([0.4, 2.0])
    actor = sac.TanhGaussianActor(3, 2, 2, (16,), low, high)
    obs, pref = torch.randn(100, 3) * 10, torch.full((100, 2), 0.5)
    state = torch.get_rng_state()
    a1, lp1 = actor.sample(obs, pref, torch.Generator().manual_seed(5))
    a2, lp2 = actor.sample(obs, pref, torch.Generator().manual_seed(5))
    assert torch.equal(torch.get_rng_state(), state)  # the global RNG is untouched
    assert torch.equal(a1, a2) and torch.equal(lp1, lp2) and lp1.shape == (100,)
    for a in (a1, actor.deterministic(obs, pref)):
        assert (a >= torch.tensor(low, dtype=torch.float32)).all()
        assert (a <= torch.tensor(high, dtype=torch.float32)).all()
    mean, log_std = actor(obs, pref)
    assert torch.allclose(actor.deterministic(obs, pref), torch.tanh(mean) * torch.tensor([0.4, 1.0]) +
                          torch.tensor([0.0, 1.0]))
    assert log_std.min() >= sac.LOG_STD_MIN and log_std.max() <= sac.LOG_STD_MAX


def test_vector_critic_and_frozen():
    torch.manual_seed(0)
    critic = sac.VectorCritic(3, 2, 2, 2, (8,), n_critics=2)
    actor = sac.TanhGaussianActor(3, 2, 2, (8,), -np.ones(2), np.ones(2))
    obs, pref = torch.randn(4, 3), torch.full((4, 2), 0.5)
    with sac.frozen(critic):
        a, lp = actor.sample(obs, pref, torch.Generator().manual_seed(0))
        q = critic(obs, a, pref)
        assert q.shape == (2, 4, 2)
        sac.actor_loss(sac.twin_reduce(q), lp, pref, 0.1).backward()
    assert all(p.grad is None for p in critic.parameters())
    assert all(p.requires_grad for p in critic.parameters())
    assert all(p.grad is not None for p in actor.parameters())


# ---------------------------------------------------------------------------- DQN core


def test_vector_q_network_and_greedy():
    torch.manual_seed(0)
    net = dqn.VectorQNetwork(2, 4, 3, (8, 8))
    assert net(torch.zeros(5, 2), torch.full((5, 3), 1 / 3)).shape == (5, 4, 3)
    q = torch.tensor([[[1.0, 0.0], [0.0, 1.0], [0.75, 0.75]]])  # (n=1, A=3, d=2)
    assert dqn.greedy_actions(q, torch.tensor([[1.0, 0.0]])).tolist() == [0]
    assert dqn.greedy_actions(q, torch.tensor([[0.0, 1.0]])).tolist() == [1]
    assert dqn.greedy_actions(q, torch.tensor([[0.5, 0.5]])).tolist() == [2]
    assert dqn.gather_actions(q.repeat(2, 1, 1), torch.tensor([2, 1])).tolist() == [[0.75, 0.75], [0.0, 1.0]]


def test_envelope_target_on_a_hand_made_table():
    # One next state, K = 2 candidate preferences, A = 2 actions, d = 2.
    table = torch.tensor([[[1.0, 0.0], [0.0, 1.0]],     # Q(s', ·, w'_0)
                          [[0.0, 0.0], [3.0, -1.0]]])   # Q(s', ·, w'_1)
    q_online = table.unsqueeze(0).repeat(2, 1, 1, 1)   # the same s' for two rows
    q_target = q_online + 10.0                          # tell the two nets apart
    pref = torch.tensor([[1.0, 0.0], [0.0, 1.0]])
    cands = torch.tensor([[0.5, 0.5], [0.9, 0.1]])
    boot = dqn.envelope_target(q_online, q_target, pref, cands)
    # Row 0 scores wᵀQ = [[1, 0], [0, 3]] → (w'_1, a_1); row 1 [[0, 1], [0, −1]] → (w'_0, a_1).
    assert boot.tolist() == [[13.0, 9.0], [10.0, 11.0]]
    # Without the envelope over w', row 0 would take its own-w greedy action on one table only.
    assert dqn.scalarised_greedy_target(table[:1], table[:1] + 10, pref[:1]).tolist() == [[11.0, 10.0]]
    y = dqn.td_target(torch.tensor([[1.0, -1.0], [0.0, -1.0]]), torch.tensor([0.0, 1.0]), boot, 0.5)
    assert y.tolist() == [[7.5, 3.5], [0.0, -1.0]]


def test_homotopy_loss_by_hand():
    q, y, w = torch.tensor([[1.0, 2.0]]), torch.zeros(1, 2), torch.tensor([[0.5, 0.5]])
    # L_A = (1 + 4) / 2 = 2.5, L_B = (0.5 + 1)^2 = 2.25.
    for lam, expected in ((0.0, 2.5), (1.0, 2.25), (0.5, 2.375)):
        assert dqn.homotopy_loss(q, y, w, lam).item() == pytest.approx(expected)


def test_epsilon_greedy_and_schedule():
    greedy = np.full(10_000, 2)
    rng0, rng1 = np.random.default_rng(0), np.random.default_rng(0)
    assert (dqn.epsilon_greedy(greedy, 4, 0.0, rng0) == 2).all()
    uniform = dqn.epsilon_greedy(greedy, 4, 1.0, rng1)
    assert np.abs(np.bincount(uniform, minlength=4) / 1e4 - 0.25).max() < 0.02
    assert rng0.bit_generator.state == rng1.bit_generator.state  # same draws for any ε
    assert dqn.linear_schedule(0.0, 1.0, None, 50) == 0.0
    ts = (-5, 0, 25, 100, 500)
    assert [dqn.linear_schedule(1.0, 0.0, 100, t) for t in ts] == [1.0, 1.0, 0.75, 0.0, 0.0]


# ---------------------------------------------------------------------------- preference samplers


def _angle_deg(w: np.ndarray) -> np.ndarray:
    d = w.shape[1]
    cos = w.sum(axis=1) / (np.linalg.norm(w, axis=1) * math.sqrt(d))
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))


@pytest.mark.parametrize("d", [2, 3, 5, 6, 9])
def test_samplers_stay_on_the_simplex(d):
    rng = np.random.default_rng(d)
    for w in (weights.cone(rng, d, 2000), weights.dirichlet(rng, d, 2000), weights.abs_normal(rng, d, 2000)):
        assert w.shape == (2000, d) and (w >= 0).all() and np.allclose(w.sum(axis=1), 1.0)


@pytest.mark.parametrize("d", [2, 3, 5])
def test_cone_sampler_angles(d):
    w = weights.cone(np.random.default_rng(0), d, 5000, angle_deg=22.5)
    angles = _angle_deg(w)
    assert angles.max() <= 22.5 + 1e-6 and angles.max() > 21.0
    assert (w > 0).all()
    if d == 2:  # the cone covers only w₁ ∈ [0.29, 0.71] (never the simplex edges)
        assert w[:, 0].min() >= 0.5 - math.tan(math.radians(22.5)) / 2 - 1e-9
        assert w[:, 0].max() <= 0.5 + math.tan(math.radians(22.5)) / 2 + 1e-9
    assert _angle_deg(weights.cone(np.random.default_rng(1), d, 500, angle_deg=5.0)).max() <= 5.0 + 1e-6
