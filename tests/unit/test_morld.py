"""MORL/D: PSA, per-λ selection, scalarisations and the scalarised twin minimum by hand; the
round-robin budget, internal evaluation steps and exact resumption; presets."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import nn

from morlbench import checkpoint, configs
from morlbench.algorithms import morld
from morlbench.algorithms.morld import MORLD, psa_weights, raise_utopia, tchebycheff, weighted_sum
from morlbench.core.seeding import SeedBundle

TINY = {
    "pop_size": 2, "exchange_every": 50, "update_passes": 2, "eval_episodes": 2, "hidden": (16, 16),
    "batch_size": 16, "buffer_size": 5000, "learning_starts": 20, "log_every": 25,
    "weight_init": "random",  # pymoo's energy directions take seconds: only where they are under test
}
CONTINUOUS = "mo-mountaincarcontinuous-v0"


def _make(handle_factory, env="dst", allowance=10**9, seed=3, **overrides):
    torch.manual_seed(0)
    handle = handle_factory(env, allowance=allowance)
    cfg = MORLD.Config(**{**TINY, **overrides})
    return MORLD(cfg, handle, seeds=SeedBundle(seed)), handle


def _drain(gen) -> list[dict]:
    return [dict(d) for d in gen]


# -- PSA ----------------------------------------------------------------------------------------
def test_psa_step_by_hand():
    weights = np.array([[0.5, 0.5], [0.2, 0.8], [0.5, 0.5]])
    evals = np.array([[1.0, 2.0], [3.0, 0.0], [2.0, 0.0]])
    archive = np.array([[1.0, 2.0], [3.0, 0.0], [2.0, 1.0], [1.05, 1.99]])
    new = psa_weights(weights, evals, archive, 0.1)
    # policy 0 at (1, 2): itself (d²=0) and (1.05, 1.99) (d²=0.0026) are within 0.01; nearest beyond
    # is (2, 1) (d²=2): worse on objective 0 -> /1.1, better on 1 -> x1.1
    w0 = np.array([0.5 / 1.1, 0.5 * 1.1])
    # policy 1 at (3, 0): nearest is (2, 1) (d²=2): better on 0, worse on 1
    w1 = np.array([0.2 * 1.1, 0.8 / 1.1])
    # policy 2 at (2, 0): (3, 0) and (2, 1) both at d²=1, the first archived wins: worse on 0, and
    # equal on 1 counts as better
    w2 = np.array([0.5 / 1.1, 0.5 * 1.1])
    expected = np.stack([w0 / w0.sum(), w1 / w1.sum(), w2 / w2.sum()])
    np.testing.assert_allclose(new, expected, rtol=1e-12)
    np.testing.assert_allclose(new[0], [0.452489, 0.547511], atol=1e-6)
    # nothing beyond the 0.01 radius: the weight is only renormalised
    np.testing.assert_allclose(psa_weights(weights[:1], evals[:1], archive[:1], 0.1), weights[:1])


def test_psa_through_the_algorithm(handle_factory):
    algo, _ = _make(handle_factory)
    for m, w in zip(algo.members, ([0.5, 0.5], [0.2, 0.8]), strict=True):
        m.set_weight(np.array(w))
    for k, v in enumerate(([1.0, 2.0], [3.0, 0.0], [2.0, 1.0], [1.05, 1.99])):
        assert algo.archive.add(100 + k, v)
    algo.adapt_weights(np.array([[1.0, 2.0], [3.0, 0.0]]))
    np.testing.assert_allclose(algo.members[0].weight, [0.452489, 0.547511], atol=1e-6)
    np.testing.assert_allclose(algo.members[1].weight, [0.232246, 0.767754], atol=1e-6)
    # the critic scalarisation uses the new weight
    np.testing.assert_allclose(algo.members[1].w.numpy(), [0.232246, 0.767754], atol=1e-6)


def test_initial_weights_are_energy_directions_and_neighbours_nearest(handle_factory):
    algo, _ = _make(handle_factory, pop_size=3, neighborhood_size=1, weight_init="uniform")
    w = np.stack([m.weight for m in algo.members])
    np.testing.assert_allclose(w, morld.energy_weights(2, 3, SeedBundle(3).int("weights", bits=31)))
    np.testing.assert_allclose(w[[0, 2]], [[0.0, 1.0], [1.0, 0.0]], atol=1e-9)
    d2 = ((w[:, None] - w[None]) ** 2).sum(-1)
    assert algo.neighbours == [[1], [int(np.argsort(d2[1])[1])], [1]]
    assert morld.nearest_neighbours(np.array([[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]]), 1) == [[1], [0], [1]]  # ties: lower
    assert morld.nearest_neighbours(np.array([[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]]), 2) == [[1, 2], [0, 2], [1, 0]]
    with pytest.raises(ValueError, match="pop_size >= d"):
        _make(handle_factory, env="fruit-tree", pop_size=3, weight_init="uniform")


# -- scalarisation ------------------------------------------------------------------------------
def test_weighted_sum_and_tchebycheff_by_hand():
    x = torch.tensor([[4.0, 0.0], [1.0, -1.0]])
    w = torch.tensor([0.25, 0.75])
    np.testing.assert_allclose(weighted_sum(x, w).numpy(), [1.0, -0.5])
    z = torch.tensor([4.5, 0.5])
    # -max(0.25·|4 − 4.5|, 0.75·|0 − 0.5|) = -0.375; -max(0.25·3.5, 0.75·1.5) = -1.125
    np.testing.assert_allclose(tchebycheff(x, w, z).numpy(), [-0.375, -1.125])
    np.testing.assert_allclose(raise_utopia(np.full(2, -np.inf), x.numpy(), 0.5), [4.5, 0.5])
    np.testing.assert_allclose(raise_utopia(np.array([5.0, 0.0]), x.numpy(), 0.5), [5.0, 0.5])


def test_scalarise_through_the_algorithm_shares_the_utopia(handle_factory):
    ws, _ = _make(handle_factory)
    tch, _ = _make(handle_factory, scalarisation="tch")
    for algo in (ws, tch):
        algo.members[0].set_weight(np.array([0.25, 0.75]))
        algo.members[1].set_weight(np.array([0.5, 0.5]))
    x = torch.tensor([[4.0, 0.0], [1.0, -1.0]])
    np.testing.assert_allclose(ws.scalarise(x, ws.members[0].w).numpy(), [1.0, -0.5])
    np.testing.assert_allclose(tch.scalarise(x, tch.members[0].w).numpy(), [-0.375, -1.125])
    np.testing.assert_allclose(tch.utopia, [4.5, 0.5])
    # a second call by the other member raises the same (population-wide) utopia point first
    y = torch.tensor([[0.0, 2.0]])
    np.testing.assert_allclose(tch.scalarise(y, tch.members[1].w).numpy(), [-2.25])  # z = (4.5, 2.5)
    np.testing.assert_allclose(tch.utopia, [4.5, 2.5])
    assert np.all(np.isinf(ws.utopia))  # the weighted sum never touches it


class _ConstQ(nn.Module):
    """Twin discrete critics returning fixed Q (2, A, d) for every observation."""

    def __init__(self, q):
        super().__init__()
        self.register_buffer("q", torch.as_tensor(q, dtype=torch.float32))
        self.p = nn.Parameter(torch.zeros(()))

    def forward(self, obs):
        return self.q.unsqueeze(1).expand(-1, obs.shape[0], -1, -1) + 0.0 * self.p


class _UniformActor(nn.Module):
    def __init__(self, n_actions):
        super().__init__()
        self.n = n_actions
        self.p = nn.Parameter(torch.zeros(()))

    def forward(self, obs):
        return torch.zeros(obs.shape[0], self.n) + 0.0 * self.p


def _stub_member(algo, q_target):
    m = algo.members[0]
    m.set_weight(np.array([0.5, 0.5]))
    m.critic, m.critic_target, m.actor = _ConstQ(np.zeros((2, 4, 2))), _ConstQ(q_target), _UniformActor(4)
    m.critic_opt = torch.optim.Adam(m.critic.parameters())
    m.actor_opt = torch.optim.Adam(m.actor.parameters())
    m.global_step = 1  # not a target-update step
    for _ in range(4):
        m.buffer.add(np.zeros(2), 1, np.array([1.0, -1.0]), np.zeros(2), False)
    return m


@pytest.mark.parametrize("scalarisation", ["ws", "tch"])
def test_discrete_target_scalarises_each_twin_before_the_minimum(handle_factory, scalarisation):
    algo, _ = _make(handle_factory, scalarisation=scalarisation)
    q_target = np.stack([np.tile([4.0, 0.0], (4, 1)), np.tile([0.0, 2.0], (4, 1))])  # (2, A=4, d=2)
    m = _stub_member(algo, q_target)
    diag = algo.update(m)
    gamma, soft = 0.995, math.log(4.0)  # α = exp(0) = 1; -α·E_π[log π] = log 4 under the uniform π
    if scalarisation == "ws":
        # twins 2 and 1 -> min 1 (the element-wise min (0, 0) would give 0); s(r) = 0; s(Q) = 0
        y = 0.0 + gamma * (1.0 + soft)
        q_now = 0.0
    else:
        # z = (4.5, 0.5) after twin 1: s = -0.25; z = (4.5, 2.5) after twin 2: s = -2.25 -> min -2.25
        y = -max(0.5 * 3.5, 0.5 * 3.5) + gamma * (-2.25 + soft)
        q_now = -max(0.5 * 4.5, 0.5 * 2.5)
    assert diag["train/critic_loss"] == pytest.approx(2 * (q_now - y) ** 2, rel=1e-5)


class _ConstCritic(nn.Module):
    """Twin continuous critics returning fixed Q (2, d) for every (obs, action)."""

    def __init__(self, q):
        super().__init__()
        self.register_buffer("q", torch.as_tensor(q, dtype=torch.float32))
        self.p = nn.Parameter(torch.zeros(()))

    def forward(self, obs, action):
        return self.q.unsqueeze(1).expand(-1, obs.shape[0], -1) + 0.0 * self.p


class _FixedActor(nn.Module):
    """Samples action 0 with log π = -1.5 (no randomness)."""

    def __init__(self):
        super().__init__()
        self.p = nn.Parameter(torch.zeros(()))

    def sample(self, obs, pref, generator):
        n = obs.shape[0]
        return torch.zeros(n, 1) + 0.0 * self.p, torch.full((n,), -1.5) + 0.0 * self.p


@pytest.mark.parametrize("terminated", [False, True])
def test_continuous_target_scalarises_each_twin_before_the_minimum(handle_factory, terminated):
    algo, _ = _make(handle_factory, env=CONTINUOUS)
    m = algo.members[0]
    m.set_weight(np.array([0.5, 0.5]))
    m.critic, m.critic_target = _ConstCritic(np.zeros((2, 2))), _ConstCritic([[4.0, 0.0], [0.0, 2.0]])
    m.actor = _FixedActor()
    m.critic_opt = torch.optim.Adam(m.critic.parameters())
    m.global_step = 1  # no actor or α step this update (policy_freq 2)
    for _ in range(3):
        m.buffer.add(np.zeros(2), np.zeros(1), np.array([3.0, -1.0]), np.zeros(2), terminated)
    diag = algo.update(m)
    # s(r) = 1; twins scalarise to 2 and 1 -> min 1 (the element-wise min (0, 0) would give 0);
    # soft value 1 - α·log π' = 1 + 1.5 (α = exp(0)); a terminated row keeps only s(r)
    y = 1.0 + (0.0 if terminated else 0.995 * (1.0 + 1.5))
    assert diag["train/critic_loss"] == pytest.approx(2 * (0.0 - y) ** 2, rel=1e-5)
    assert "train/actor_loss" not in diag


# -- per-λ selection ----------------------------------------------------------------------------
def _discrete_payload(algo, action):
    state = {k: torch.zeros_like(v) for k, v in algo.members[0].actor.state_dict().items()}
    last_bias = [k for k in state if k.endswith("bias")][-1]
    state[last_bias][action] = 1.0
    return state


def test_act_uses_the_archived_policy_maximising_the_scalarised_value(handle_factory):
    algo, handle = _make(handle_factory)
    algo.archive.add(10, [10.0, -5.0], _discrete_payload(algo, 1))
    algo.archive.add(11, [1.0, -1.0], _discrete_payload(algo, 3))
    algo.archive.add(12, [5.0, -3.0], _discrete_payload(algo, 2))
    prefs = np.array([[0.9, 0.1], [0.1, 0.9], [0.5, 0.5], [0.2, 0.8]], dtype=np.float32)
    # λ·v̂: [8.5, 0.8, 4.2] [-3.5, -0.8, -2.2] [2.5, 0, 1] [-2, -0.6, -1.4]
    np.testing.assert_array_equal(algo.policy_ids(prefs), [10, 11, 10, 11])
    obs = np.stack([handle.make().reset(seed=i)[0] for i in range(4)]).astype(np.float32)
    np.testing.assert_array_equal(algo.act(obs, prefs), [1, 3, 1, 3])


def test_continuous_selection_and_the_fallback_before_any_evaluation(handle_factory):
    algo, _ = _make(handle_factory, env=CONTINUOUS)
    obs = np.zeros((3, 2), dtype=np.float32)
    prefs = np.array([[0.9, 0.1], [0.1, 0.9], [0.6, 0.4]], dtype=np.float32)
    algo.members[0].set_weight(np.array([0.0, 1.0]))
    algo.members[1].set_weight(np.array([1.0, 0.0]))
    # empty archive: the member with the closest weight
    np.testing.assert_array_equal(algo.policy_ids(prefs), [-2, -1, -2])
    for k, (value, mean) in enumerate((([0.0, 1.0], 0.5), ([1.0, 0.0], -2.0))):
        state = {key: v.clone() for key, v in algo.members[0].actor.state_dict().items()}
        for name, _ in algo.members[0].actor.named_parameters():
            state[name].zero_()
        state["mean.bias"][:] = mean
        algo.archive.add(20 + k, value, state)
    np.testing.assert_array_equal(algo.policy_ids(prefs), [21, 20, 21])
    np.testing.assert_allclose(algo.act(obs, prefs)[:, 0], np.tanh([-2.0, 0.5, -2.0]), rtol=1e-6)


# -- the loop -----------------------------------------------------------------------------------
def test_round_robin_budget_is_exact_and_evaluations_are_internal(handle_factory):
    algo, handle = _make(handle_factory, shared_buffer=False)
    c = handle.counter
    for until in (0, 37, 50, 120, 250):
        c.allowance = until  # a single step beyond would raise BudgetExceeded
        _drain(algo.train(until))
        assert c.steps == until == algo.steps
    # initial evaluation + the exchanges after steps 50, 100, 150, 200, 250
    assert algo.exchanges == 6
    assert c.internal_resets == 6 * 2 * 2  # exchanges x pop x eval_episodes
    assert 0 < c.internal_steps <= c.internal_resets * 50  # DST episodes last at most 50 steps
    # turns: member 0 (0-50), 1 (50-100), 0, 1, 0: its own buffers hold what each one collected
    assert [len(m.buffer) for m in algo.members] == [150, 100]
    assert algo.iteration == 2 and algo.current == 0
    assert algo.archive.ids.min() >= 0 and algo.archive.ids.max() < 6 * 2


def test_other_policies_get_update_passes_after_each_turn(handle_factory):
    algo, _ = _make(handle_factory, update_passes=3, learning_starts=1000)  # the training policy never updates
    _drain(algo.train(50))
    assert algo.updates == 3  # member 1, three passes, on the shared buffer
    _drain(algo.train(100))
    assert algo.updates == 6


def test_transfer_copies_the_first_turns_actor_into_the_neighbour(handle_factory):
    algo, _ = _make(handle_factory, transfer=True, learning_starts=10)
    _drain(algo.train(50))
    a0, a1 = (dict(m.actor.named_parameters()) for m in algo.members)
    assert all(torch.equal(a0[k], a1[k]) for k in a0)
    plain, _ = _make(handle_factory, learning_starts=10)
    _drain(plain.train(50))
    b0, b1 = (dict(m.actor.named_parameters()) for m in plain.members)
    assert not all(torch.equal(b0[k], b1[k]) for k in b0)


def _snapshot(algo):
    nets = {f"{i}.{k}": v.clone() for i, m in enumerate(algo.members) for k, v in m.actor.state_dict().items()}
    return nets, algo.archive.ids.tolist(), [m.weight.copy() for m in algo.members]


@pytest.mark.parametrize(("env", "extra"), [("dst", {}), ("hopper2d", {"scalarisation": "tch", "learning_starts": 40})])
def test_resume_mid_turn_and_mid_exchange_is_bit_identical(handle_factory, env, extra):
    a, ha = _make(handle_factory, env=env, **extra)
    _drain(a.train(37))  # mid-turn
    gen = a.train(100)
    for _ in gen:  # stop inside the exchange after step 50, between two policy evaluations
        if a.phase == "evaluate" and a.cursor == 1:
            break
    gen.close()
    for mid in (True, False):
        state = checkpoint.loads(checkpoint.dumps(a.state_dict()))
        b, hb = _make(handle_factory, env=env, **extra)
        b.load_state_dict(state)
        hb.counter.steps = ha.counter.steps
        da, db = _drain(a.train(a.steps + 45)), _drain(b.train(b.steps + 45))  # each crosses an exchange
        assert da == db and any(da)
        na, ids_a, wa = _snapshot(a)
        nb, ids_b, wb = _snapshot(b)
        assert ids_a == ids_b and all(torch.equal(na[k], nb[k]) for k in na)
        np.testing.assert_array_equal(np.stack(wa), np.stack(wb))
        np.testing.assert_array_equal(a.utopia, b.utopia)
        obs = np.stack([ha.make().reset(seed=i)[0] for i in range(6)]).astype(np.float32)
        prefs = np.random.default_rng(1).dirichlet(np.ones(2), size=6).astype(np.float32)
        prefs[:2] = [[1.0, 0.0], [0.0, 1.0]]
        np.testing.assert_array_equal(a.act(obs, prefs), b.act(obs, prefs))
        np.testing.assert_array_equal(a.policy_ids(prefs), b.policy_ids(prefs))
        assert mid or a.phase == "train"


def _rng_states(algo):
    state = algo.state_dict()
    out = {k: state[k] for k in algo._RNGS}
    for i, m in enumerate(state["members"]):
        out.update({f"{i}.{k}": m[k].tolist() for k in ("act_gen", "update_gen", "eval_gen")})
    out["buffer"] = state["buffers"][0]["rng"]
    return out


def test_act_touches_no_random_stream(handle_factory):
    algo, handle = _make(handle_factory)
    _drain(algo.train(60))
    before = _rng_states(algo)
    obs = np.stack([handle.make().reset(seed=i)[0] for i in range(5)]).astype(np.float32)
    prefs = np.full((5, 2), 0.5, dtype=np.float32)
    first = algo.act(obs, prefs)
    np.testing.assert_array_equal(first, algo.act(obs, prefs))
    algo.policy_ids(prefs)
    assert _rng_states(algo) == before


# -- config and presets -------------------------------------------------------------------------
def test_kind_defaults_and_presets():
    cfg = MORLD.Config()
    assert cfg.learner("continuous") == {"learning_starts": 1000, "tau": 0.005, "update_every": 1,
                                         "target_every": 1, "adam_eps": 1e-8}
    assert cfg.learner("discrete") == {"learning_starts": 20000, "tau": 1.0, "update_every": 4,
                                       "target_every": 2000, "adam_eps": 1e-4}
    assert configs.resolve(MORLD, "morld", "hopper3d", "paper", {}) == cfg
    assert configs.resolve(MORLD, "morld", "dst", "paper", {}) == cfg
    assert configs.resolve(MORLD, "morld", "hopper3d", "smoke", {}).pop_size == 3
    cpu = configs.resolve(MORLD, "morld", "walker2d", "cpu", {})
    assert 200_000 % cpu.exchange_every == 0 and cpu.pop_size == 6 and cpu.lr == 0.0013
    with pytest.raises(ValueError, match="pop_size"):
        MORLD.Config(pop_size=1)
    assert configs.validate_all("morld", MORLD) == []
