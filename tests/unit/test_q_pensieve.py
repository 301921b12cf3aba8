"""Q-Pensieve: the max over snapshots × preferences, the ω-weighted critic loss and the α step by hand
through the algorithm's own update, the batched vs looped critic evaluation, the snapshot FIFO, the
stacked-MLP core, exact resumption and the presets."""

from __future__ import annotations

import copy
import dataclasses
import math
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from torch import nn

from morlbench import checkpoint, configs, registry
from morlbench.algorithms.q_pensieve import (
    Config,
    CriticSnapshots,
    QPensieve,
    pensieve_actor_loss,
    weighted_critic_loss,
)
from morlbench.core.buffers import Transitions
from morlbench.core.nets import mlp
from morlbench.core.protocol import EnvInfo
from morlbench.core.sac import VectorCritic
from morlbench.core.seeding import SeedBundle
from morlbench.core.stacked import StackedMLP

OBS, ACT, D = 2, 2, 2
LOW, HIGH = np.array([-0.4, 0.0]), np.array([0.4, 1.0])  # scale (0.4, 0.5), bias (0, 0.5)
TINY = {"hidden": (8, 8), "batch_size": 4, "buffer_size": 100, "learning_starts": 10, "snapshot_capacity": 2,
        "pref_set_size": 3, "snapshot_after": 10**6, "gamma": 0.9, "lr": 1e-3}
ROLLOUT = {"hidden": (16, 16), "batch_size": 16, "buffer_size": 5000, "learning_starts": 40, "log_every": 30,
           "snapshot_capacity": 3, "pref_set_size": 3, "snapshot_every": 10, "snapshot_after": 20}
ENV = "mo-mountaincarcontinuous-v0"


def _fake(**overrides) -> QPensieve:
    """An algorithm on a fake env with scaled, offset action bounds (the losses never step it)."""
    info = EnvInfo(name="fake", obs_shape=(OBS,), action_kind="continuous", action_dim=ACT, action_low=LOW,
                   action_high=HIGH, reward_dim=D, gamma=0.99, max_episode_steps=10, objective_names=("a", "b"))
    torch.manual_seed(0)
    return QPensieve(Config(**{**TINY, **overrides}), SimpleNamespace(info=info, make=lambda **_: None),
                     seeds=SeedBundle(3))


@torch.no_grad()
def _affine_critic(critic: VectorCritic, params: list[tuple[np.ndarray, np.ndarray, np.ndarray]]) -> None:
    """Twin k outputs Q_k(s, a, ω') = M_k ω' + v_k·relu(s_0) + b_k (ω' ≥ 0 passes the ReLUs)."""
    for net, (m, v, b) in zip(critic.nets, params, strict=True):
        first, second, last = (x for x in net if isinstance(x, nn.Linear))
        for lin in (first, second, last):
            lin.weight.zero_()
            lin.bias.zero_()
        for j in range(D):
            first.weight[j, OBS + ACT + j] = 1.0
        first.weight[D, 0] = 1.0
        for j in range(D + 1):
            second.weight[j, j] = 1.0
        last.weight[:, :D] = torch.as_tensor(m, dtype=torch.float32)
        last.weight[:, D] = torch.as_tensor(v, dtype=torch.float32)
        last.bias[:] = torch.as_tensor(b, dtype=torch.float32)


def _affine_q(params, pref: np.ndarray, s0: np.ndarray) -> np.ndarray:
    """``(K, n, d)`` values of :func:`_affine_critic` at one critic preference ``pref (d,)``."""
    return np.stack([(m @ pref)[None] + np.maximum(s0, 0)[:, None] * v[None] + b[None] for m, v, b in params])


MU, LOG_STD = np.array([0.3, -0.5]), np.array([-0.7, 0.2])


@torch.no_grad()
def _constant_actor(algo: QPensieve) -> None:
    algo.actor.mean.weight.zero_()
    algo.actor.mean.bias.copy_(torch.as_tensor(MU, dtype=torch.float32))
    algo.actor.log_std.weight.zero_()
    algo.actor.log_std.bias.copy_(torch.as_tensor(LOG_STD, dtype=torch.float32))


def _unit_log_prob(noise: np.ndarray) -> np.ndarray:
    """log-density of tanh(u) on [-1, 1], u = μ + σ·noise: the official entropy, no action scale."""
    u = MU + np.exp(LOG_STD) * noise
    gauss = -0.5 * noise**2 - LOG_STD - 0.5 * math.log(2 * math.pi)
    return (gauss - np.log(1.0 - np.tanh(u) ** 2)).sum(axis=1)


def _setup(algo: QPensieve, rng: np.random.Generator):
    """Two snapshots and a current critic, each twin affine with random coefficients; returns them."""
    def draw():
        return [(rng.normal(size=(D, D)), rng.normal(size=D), rng.normal(size=D)) for _ in range(2)]

    critics = [draw(), draw(), draw()]  # snapshot 0, snapshot 1, current
    for params in critics[:2]:
        _affine_critic(algo.critic, params)
        algo.take_snapshot()
    _affine_critic(algo.critic, critics[2])
    algo.critic_target.load_state_dict(algo.critic.state_dict())
    _constant_actor(algo)
    return [critics[2], critics[0], critics[1]]  # c = 0 current, then the snapshots in slot order


OMEGA = np.array([0.8, 0.2])
PREFSET = np.array([OMEGA, [0.1, 0.9], [0.5, 0.5]])
S0 = np.array([-1.0, 0.5, 2.0, 1.0])


def _batch(n: int = 4) -> Transitions:
    obs = np.stack([S0, np.linspace(-1, 1, n)], axis=1)
    next_obs = np.stack([S0[::-1] * 1.5, np.zeros(n)], axis=1)
    action = np.tile([[0.1, 0.7]], (n, 1))
    reward = np.array([[1.0, -0.5], [0.0, 2.0], [-1.0, 1.0], [0.5, 0.5]])[:n]
    term = np.array([0.0, 1.0, 0.0, 0.0])[:n]
    return Transitions(*(torch.as_tensor(x, dtype=torch.float32) for x in (obs, action, reward, next_obs, term)))


def _hand_actor(critics, noise, alpha):
    """Hand value of the actor loss and the per-row (c, w) maximising ωᵀQ."""
    q = np.stack([np.stack([_affine_q(p, w, S0) for w in PREFSET], axis=1) for p in critics])  # (C, K, W, n, d)
    value = (q @ OMEGA).min(axis=1)  # (C, W, n)
    best = value.reshape(-1, len(S0)).max(axis=0)
    loss = np.mean(alpha * _unit_log_prob(noise) - best)
    return loss, value.reshape(-1, len(S0)).argmax(axis=0), q


def _hand_critic(critics, noise, alpha, gamma):
    batch = _batch()
    next_s0 = batch.next_obs[:, 0].numpy().astype(np.float64)
    qn = _affine_q(critics[0], OMEGA, next_s0)  # target = current critic here
    pick = (qn @ OMEGA).argmin(axis=0)
    chosen = qn[pick, np.arange(len(S0))]
    r, t = batch.reward.numpy(), batch.terminated.numpy()
    y = r + gamma * (1 - t)[:, None] * (chosen - alpha * _unit_log_prob(noise)[:, None])
    q = _affine_q(critics[0], OMEGA, S0)
    loss = sum(np.mean(((q[k] - y) ** 2) @ OMEGA) for k in range(2))
    elementwise = r + gamma * (1 - t)[:, None] * (qn.min(axis=0) - alpha * _unit_log_prob(noise)[:, None])
    return loss, y, elementwise, q


def _noises(gen: torch.Generator, count: int, n: int = 4) -> list[np.ndarray]:
    g = torch.Generator()
    g.set_state(gen.get_state())
    return [torch.randn((n, ACT), generator=g).numpy().astype(np.float64) for _ in range(count)]


@pytest.mark.parametrize("actor_eval", ["batched", "loop"])
def test_update_losses_by_hand(actor_eval):
    algo = _fake(actor_eval=actor_eval)
    critics = _setup(algo, np.random.default_rng(5))
    with torch.no_grad():
        algo.log_alpha.fill_(math.log(0.3))
    omega, prefset = torch.as_tensor(OMEGA, dtype=torch.float32), torch.as_tensor(PREFSET, dtype=torch.float32)
    algo.update_prefs = lambda: (omega, prefset)  # the one ω of the batch and W, fixed for the check
    target_noise, actor_noise, alpha_noise = _noises(algo.update_gen, 3)
    diag = algo.update(_batch())

    want_pi, best, q = _hand_actor(critics, actor_noise, 0.3)
    assert diag["train/actor_loss"] == pytest.approx(want_pi, rel=1e-5, abs=1e-5)
    assert diag["train/max_from_current"] == pytest.approx(np.mean(best < 3))
    assert diag["train/max_at_omega"] == pytest.approx(np.mean(best % 3 == 0))
    # The fixture is discriminating: the max comes from a snapshot and from some ω' ≠ ω on some rows,
    # and neither the current critic alone, nor ω' instead of ω as scalariser, nor no max gives it.
    assert (best >= 3).any() and (best % 3 != 0).any()
    logp = 0.3 * _unit_log_prob(actor_noise)
    assert abs(np.mean(logp - (q[0, :, 0] @ OMEGA).min(axis=0)) - want_pi) > 1e-3
    assert abs(np.mean(logp - (q[:, :, 0] @ OMEGA).min(axis=1).max(axis=0)) - want_pi) > 1e-3
    own = np.einsum("ckwnd,wd->ckwn", q, PREFSET).min(axis=1).reshape(-1, 4).max(axis=0)
    assert abs(np.mean(logp - own) - want_pi) > 1e-3

    want_q, y, elementwise, qs = _hand_critic(critics, target_noise, 0.3, 0.9)
    assert diag["train/critic_loss"] == pytest.approx(want_q, rel=1e-5)
    assert not np.allclose(y, elementwise)  # the scalarised twin choice matters here
    unweighted = sum(np.mean((qs[k] - y) ** 2) for k in range(2))
    assert abs(unweighted - want_q) > 1e-3  # and so does the ω weighting

    # α: the first Adam step moves log α by lr against the sign of its gradient, which comes from
    # a fresh sample (the third draw) of the pre-step policy: d/dlogα = −mean(H̄ + log π).
    grad = -np.mean(algo.target_entropy + _unit_log_prob(alpha_noise))
    assert float(algo.log_alpha.detach()) == pytest.approx(math.log(0.3) - 1e-3 * np.sign(grad), abs=1e-6)
    assert algo.target_entropy == -ACT and algo.log_scale == pytest.approx(math.log(0.4) + math.log(0.5))


def test_loss_functions_on_tiny_tensors():
    q = torch.tensor([[[1.0, 2.0]], [[0.0, 4.0]]])  # (K=2, n=1, d=2)
    y = torch.tensor([[2.0, 1.0]])
    w = torch.tensor([0.25, 0.75])
    # twin 0: 0.25·1 + 0.75·1 = 1; twin 1: 0.25·4 + 0.75·9 = 7.75
    assert float(weighted_critic_loss(q, y, w)) == pytest.approx(8.75)
    # C=2 critics, K=2, W=2 prefs, n=2 rows, d=2.
    qa = torch.zeros(2, 2, 2, 2, 2)
    qa[0, 0, 0] = torch.tensor([[1.0, 1.0], [0.0, 0.0]])
    qa[0, 1, 0] = torch.tensor([[2.0, 2.0], [0.0, 0.0]])  # twin min keeps 1 (row 0)
    qa[1, 0, 1] = torch.tensor([[0.0, 0.0], [3.0, 4.0]])
    qa[1, 1, 1] = torch.tensor([[0.0, 0.0], [4.0, 4.0]])  # row 1: ωᵀ = 3.5 vs 4.0 -> 3.5
    loss, best = pensieve_actor_loss(qa, torch.tensor([0.0, 2.0]), torch.tensor([0.5, 0.5]), 0.5)
    assert float(loss) == pytest.approx(((0 - 1.0) + (0.5 * 2.0 - 3.5)) / 2)
    assert best.tolist() == [0, 3]  # (c=0, w=0) and (c=1, w=1)


def test_batched_and_loop_give_the_same_actor_loss_and_gradient():
    losses, grads = [], []
    for mode in ("batched", "loop"):
        algo = _fake(actor_eval=mode, hidden=(32, 32), snapshot_capacity=3, pref_set_size=4)
        for _ in range(3):
            with torch.no_grad():
                for p in algo.critic.parameters():
                    p.add_(0.1 * torch.ones_like(p))
            algo.take_snapshot()
        with torch.no_grad():
            for p in algo.critic.parameters():
                p.mul_(1.1)
        obs = torch.linspace(-1, 1, 2 * 16).reshape(16, 2)
        prefset = torch.tensor([[0.7, 0.3], [0.2, 0.8], [0.5, 0.5], [0.9, 0.1]])
        loss, _, _ = algo.actor_loss(obs, prefset[0], prefset, 0.2)
        loss.backward()
        losses.append(loss.item())
        grads.append([p.grad.clone() for p in algo.actor.parameters()])
        assert all(p.grad is None for p in algo.critic.parameters())
    assert losses[0] == pytest.approx(losses[1], rel=1e-5)
    for a, b in zip(*grads, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-4, atol=1e-6)


@pytest.mark.parametrize("actor_eval", ["batched", "loop"])
def test_critic_set_values_are_frozen_and_differentiable_in_the_action(actor_eval):
    algo = _fake(actor_eval=actor_eval)
    algo.take_snapshot()
    obs = torch.zeros(3, OBS)
    action = torch.full((3, ACT), 0.2, requires_grad=True)
    q = algo.critic_set_values(obs, action, torch.tensor([[0.5, 0.5], [0.1, 0.9]]))
    assert q.shape == (2, 2, 2, 3, D)
    q.sum().backward()
    assert action.grad is not None and action.grad.abs().sum() > 0
    for net in (algo.critic, *algo.snapshots.slots):
        assert all(p.grad is None for p in net.parameters())
    assert all(not p.requires_grad for p in algo.snapshots.slots[0].parameters())
    assert all(p.requires_grad for p in algo.critic.parameters())  # frozen only inside the actor step


def test_snapshot_fifo_capacity_order_and_copies():
    fifo = CriticSnapshots(3)
    critic = VectorCritic(2, 1, 2, 2, (4,))
    for i in range(5):
        with torch.no_grad():
            critic.nets[0][-1].bias.fill_(float(i))
        assert fifo.push(critic) == i % 3
    def tags(nets):
        return [float(n.nets[0][-1].bias[0]) for n in nets]
    assert len(fifo) == 3 and tags(fifo.ordered()) == [2.0, 3.0, 4.0] and tags(fifo.slots) == [3.0, 4.0, 2.0]
    with torch.no_grad():
        critic.nets[0][-1].bias.fill_(99.0)
    assert tags(fifo.ordered()) == [2.0, 3.0, 4.0]  # deep copies
    assert not any(p.requires_grad for s in fifo.slots for p in s.parameters())
    restored = CriticSnapshots(3)
    restored.load_state_dict(fifo.state_dict(), critic)
    assert tags(restored.ordered()) == [2.0, 3.0, 4.0] and restored.ptr == fifo.ptr
    empty = CriticSnapshots(0)
    assert empty.push(critic) == -1 and len(empty) == 0


def test_snapshot_timing_and_stacked_slots(handle_factory):
    torch.manual_seed(0)
    algo = QPensieve(Config(**ROLLOUT), handle_factory(ENV, allowance=200), seeds=SeedBundle(1))
    taken, before = [], []
    push = algo.take_snapshot

    def record():
        taken.append(algo.updates)
        before.append(copy.deepcopy(algo.critic.state_dict()))
        push()

    algo.take_snapshot = record
    list(algo.train(100))
    # learning steps 1..61 (from env step 40); snapshots at u > 20 with u % 10 == 0
    assert algo.updates == 61 and taken == [30, 40, 50, 60]
    assert len(algo.snapshots) == 3
    newest = algo.snapshots.ordered()[-1].state_dict()
    assert all(torch.equal(newest[k], before[-1][k]) for k in newest)  # the critic before step 60's update
    k = algo.n_twins
    for slot, snap in enumerate(algo.snapshots.slots):
        for twin, net in enumerate(snap.nets):
            assert torch.equal(algo.stack.weight[1][k * (1 + slot) + twin], net[2].weight.T)


def test_resume_is_bit_identical(handle_factory):
    cfg = {**ROLLOUT, "gradient_updates": 2}

    def make(seed):
        torch.manual_seed(seed)
        handle = handle_factory(ENV, allowance=400)
        return QPensieve(Config(**cfg), handle, seeds=SeedBundle(4)), handle

    a, ha = make(0)
    gen = a.train(140)
    for _ in range(110):  # past the first snapshots, stopped between the two updates of a round
        next(gen)
    assert a.pending == 1 and len(a.snapshots) >= 1
    state = checkpoint.loads(checkpoint.dumps(a.state_dict()))
    b, hb = make(123)
    hb.counter.load_state_dict(ha.counter.state_dict())
    b.load_state_dict(state)
    assert list(gen) == list(b.train(140))
    for name in ("actor", "critic", "critic_target"):
        sa, sb = getattr(a, name).state_dict(), getattr(b, name).state_dict()
        assert all(torch.equal(sa[k], sb[k]) for k in sa)
    assert torch.equal(a.log_alpha, b.log_alpha) and a.snapshots.ptr == b.snapshots.ptr
    for x, y in zip(a.snapshots.slots, b.snapshots.slots, strict=True):
        assert all(torch.equal(p, q) for p, q in zip(x.parameters(), y.parameters(), strict=True))
    assert all(torch.equal(u, v) for u, v in zip(a.stack.weight, b.stack.weight, strict=True))
    obs = np.random.default_rng(0).normal(size=(5, 2)).astype(np.float32)
    prefs = np.full((5, 2), 0.5, dtype=np.float32)
    assert np.array_equal(a.act(obs, prefs), b.act(obs, prefs))


def test_behaviour_one_preference_per_episode_and_act_in_bounds(handle_factory):
    torch.manual_seed(0)
    algo = QPensieve(Config(**ROLLOUT), handle_factory(ENV, allowance=400), seeds=SeedBundle(2))
    gen = algo.train(300)
    seen = set()
    for _ in range(60):
        next(gen)
        if algo.episode_pref is not None:
            seen.add(tuple(algo.episode_pref))
    assert len(seen) == 1  # mountain car episodes last longer than 60 steps
    omega, prefset = algo.update_prefs()
    assert prefset.shape == (3, 2) and torch.equal(prefset[0], omega)
    assert torch.allclose(prefset.sum(dim=1), torch.ones(3)) and (prefset > 0).all()
    fake = _fake()
    actions = fake.act(np.zeros((6, OBS)), np.full((6, D), 0.5))
    assert (actions >= LOW).all() and (actions <= HIGH).all()
    state = fake.update_gen.get_state()
    fake.act(np.zeros((6, OBS)), np.full((6, D), 0.5))
    assert torch.equal(state, fake.update_gen.get_state())


def test_stacked_mlp_matches_each_network():
    torch.manual_seed(0)
    nets = [mlp(5, (7, 6), 3, activation=nn.Tanh) for _ in range(4)]
    stack = StackedMLP(nets[0], 5)
    assert stack.load_many_(0, nets) == 4
    x = torch.randn(9, 5)
    want = torch.stack([n(x) for n in nets])
    torch.testing.assert_close(stack(x, count=4), want)
    xs = torch.randn(4, 9, 5)
    torch.testing.assert_close(stack(xs, count=4), torch.stack([n(xi) for n, xi in zip(nets, xs, strict=True)]))
    with pytest.raises(ValueError, match="LayerNorm"):
        StackedMLP(mlp(5, (7,), 3, layernorm=True), 2)
    with pytest.raises(ValueError, match="count"):
        stack(x, count=6)


@pytest.mark.parametrize("bad", [{"pref_set_size": 0}, {"snapshot_capacity": -1}, {"batch_size": 0},
                                 {"buffer_size": 256}, {"tau": 0.0}, {"snapshot_every": 0}])
def test_config_rejects_bad_values(bad):
    with pytest.raises(ValueError):
        Config(**bad)


def test_config_rejects_unknown_actor_eval():
    with pytest.raises(configs.ConfigError):
        configs.resolve(QPensieve, "q-pensieve", "walker2d", "paper", {"actor_eval": "vmap"})


def test_presets():
    assert registry.load("q-pensieve") is QPensieve
    paper = configs.resolve(QPensieve, "q-pensieve", "humanoid2d", "paper", {})
    assert paper == Config()
    assert (paper.lr, paper.snapshot_capacity, paper.pref_set_size) == (1e-4, 4, 4)  # tab:qp_tuning
    for preset in ("smoke", "cpu"):
        cfg = configs.resolve(QPensieve, "q-pensieve", "walker2d", preset, {})
        assert cfg.hidden != paper.hidden and dataclasses.replace(cfg, hidden=paper.hidden) != cfg
