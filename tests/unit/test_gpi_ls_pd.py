"""GPI-LS and GPI-PD (``morlbench.core.gpi_ls``), the dynamics ensemble (``morlbench.core.dynamics``)
and the env specs' termination rules (``morlbench.core.termination``)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from torch import nn

from morlbench import checkpoint, configs, envs, registry
from morlbench.core import per
from morlbench.core.buffers import Transitions
from morlbench.core.dynamics import ProbabilisticEnsemble, rollout
from morlbench.core.linear_support import LinearSupport
from morlbench.core.protocol import BudgetExceeded
from morlbench.core.seeding import SeedBundle
from morlbench.core.termination import ObsBounds, TerminationRule, cell, terminated

from conftest import make_handle


#: Shorter than the smoke preset, so each test trains for a second or two: 40-step iterations, one
#: update per step; GPI-PD fits its model every 30 steps and rolls out from step 40 on.
FAST = {"steps_per_iteration": 40, "learning_starts": 20, "gradient_updates": 1}
PD_FAST = FAST | {"dynamics_train_every": 30, "dynamics_rollout_starts": 40, "dynamics_rollout_every": 30}


def build(name: str, env: str = "dst", allowance: int = 10**9, **overrides):
    cls = registry.load(name)
    cfg = configs.resolve(cls, name, env, "smoke", (PD_FAST if name == "gpi-pd" else FAST) | overrides)
    handle = make_handle(env, allowance)
    torch.manual_seed(0)
    return cls(cfg, handle, seeds=SeedBundle(0), device="cpu"), handle


# -- termination rules ----------------------------------------------------------------------------
TERMINATION_ENVS = ["hopper2d", "hopper3d", "hopper4d", "walker2d", "halfcheetah2d", "ant3d", "humanoid2d",
                    "humanoid5d", "dst", "fruit-tree", "mo-mountaincarcontinuous-v0"]


def record(name: str, episodes: int = 6, horizon: int = 150):
    """(next_obs, terminated) of random-action transitions of the env itself, plus forced ones
    (Mountain Car started next to its goal, which random actions never reach)."""
    spec = envs.resolve(name)
    env = envs.make(spec)
    rng = np.random.default_rng(0)
    space = env.action_space
    nxt, flags = [], []

    def act():
        if hasattr(space, "n"):
            return int(rng.integers(space.n))
        return rng.uniform(space.low, space.high).astype(np.float32)

    for ep in range(episodes):
        env.reset(seed=ep)
        if name.startswith("mo-mountaincar"):
            env.unwrapped.state = np.array([0.449, 0.02 * ep - 0.04])
        for _ in range(horizon):
            o, _, term, trunc, _ = env.step(np.array([1.0], dtype=np.float32) if name.startswith("mo-mountain")
                                            else act())
            nxt.append(np.asarray(o, dtype=np.float64))
            flags.append(bool(term))
            if term or trunc:
                break
    env.close()
    return envs.env_info(spec).termination, np.array(nxt), np.array(flags)


@pytest.mark.parametrize("name", TERMINATION_ENVS)
def test_termination_rule_reproduces_the_envs_terminated(name):
    rule, nxt, flags = record(name)
    assert rule is not None, f"{name} has no termination rule in its spec"
    if name != "halfcheetah2d":
        assert flags.any() and not flags.all(), "the recording must hold terminal and non-terminal steps"
    np.testing.assert_array_equal(terminated(rule, nxt), flags)
    np.testing.assert_array_equal(terminated(rule, nxt.astype(np.float32)), flags)  # as a replay buffer stores it
    out = terminated(rule, torch.as_tensor(nxt, dtype=torch.float32))
    assert out.dtype == torch.bool
    np.testing.assert_array_equal(out.numpy(), flags)


def test_termination_rule_semantics_by_hand():
    x = np.array([[0.5, 0.0], [0.2, 0.0], [1.0, 0.0], [np.nan, 0.0], [0.5, np.inf]])
    open_rule = TerminationRule(healthy=(ObsBounds((0,), 0.2, 1.0),))
    closed_rule = TerminationRule(healthy=(ObsBounds((0,), 0.2, 1.0, closed=True),), finite=True)
    np.testing.assert_array_equal(terminated(open_rule, x), [False, True, True, True, False])
    np.testing.assert_array_equal(terminated(closed_rule, x), [False, False, False, True, True])
    goals = TerminationRule(goals=(cell(1, 0), cell(2, 1)))
    grid = np.array([[1, 0], [0.9, 0.2], [2, 1], [1, 1], [1.6, 0]], dtype=float)
    np.testing.assert_array_equal(terminated(goals, grid), [True, True, True, False, False])
    assert TerminationRule().never and not terminated(TerminationRule(), grid).any()
    with pytest.raises(ValueError, match="index"):
        terminated(TerminationRule(healthy=(ObsBounds((5,), 0.0),)), grid)


# -- the ensemble -----------------------------------------------------------------------------------
def test_ensemble_fits_a_known_linear_system():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((600, 3)).astype(np.float32)
    a = np.array([[1.0, -2.0], [0.5, 0.0], [0.0, 3.0]], dtype=np.float32)
    y = x @ a + 0.01 * rng.standard_normal((600, 2)).astype(np.float32)
    torch.manual_seed(0)
    model = ProbabilisticEnsemble(3, 2, (32,), ensemble_size=5, num_elites=2, normalize_inputs=True)
    result = model.fit(x, y, np.random.default_rng(1), lr=1e-2, batch_size=64, max_epochs=40)
    var_y = y.var(axis=0)
    assert result.mean_holdout_loss < 0.02 * float(var_y.mean())
    xt = torch.as_tensor(rng.standard_normal((200, 3)), dtype=torch.float32)
    with torch.no_grad():
        mean, logvar = model(xt)
    err = ((mean[list(result.elites)] - xt @ torch.as_tensor(a)) ** 2).mean(dim=(0, 1)).numpy()
    assert (err < 0.02 * var_y).all(), "the elites' means fit the linear map on fresh inputs"
    assert (logvar.exp().mean(dim=(0, 1)).numpy() < 0.1 * var_y).all(), "small predicted noise"


def test_elites_are_the_best_members_on_the_holdout_set():
    rng = np.random.default_rng(0)
    x = rng.standard_normal((400, 2)).astype(np.float32)
    y = (x[:, :1] - x[:, 1:]).astype(np.float32)
    torch.manual_seed(0)
    model = ProbabilisticEnsemble(2, 1, (16,), ensemble_size=5, num_elites=2, normalize_inputs=False)
    with torch.no_grad():  # members 0 and 1 predict garbage and cannot recover in one tiny step
        model.layers[-1].weight[:2] *= 1000.0
    fit_rng = np.random.default_rng(3)
    holdout = np.random.default_rng(3).permutation(400)[:40]  # fit's first draw: the holdout split
    result = model.fit(x, y, fit_rng, lr=1e-9, max_epochs=1)
    mse = model.mse(torch.as_tensor(x[holdout]), torch.as_tensor(y[holdout])).numpy()
    np.testing.assert_allclose(result.holdout_losses, mse, rtol=1e-5)
    assert list(result.elites) == list(np.argsort(mse)[:2])
    assert not {0, 1} & set(result.elites)
    assert model.elites.tolist() == list(result.elites)


def test_uncertainty_is_the_mixture_std_and_draws_come_from_elites():
    model = ProbabilisticEnsemble(1, 2, (4,), ensemble_size=3, num_elites=1, normalize_inputs=False)
    mu = torch.tensor([[1.0, 0.0], [3.0, 0.0], [5.0, 10.0]])
    logvar = torch.tensor([[-2.0, -2.0], [-2.0, -2.0], [-4.0, -4.0]])
    with torch.no_grad():
        for layer in model.layers:
            layer.weight.zero_()
            layer.bias.zero_()
        model.layers[-1].bias[:, 0, :2] = mu
        model.layers[-1].bias[:, 0, 2:] = logvar  # inside the soft bounds, barely changed by them
        model.elites.fill_(2)
    _, lv = model(torch.zeros(1, 1))
    var = lv[:, 0].exp()
    m = mu.mean(0)
    mixture = ((mu**2 + var).mean(0) - m**2).sqrt().sum()
    draws, unc = model.sample(torch.zeros(4000, 1), torch.Generator().manual_seed(0))
    torch.testing.assert_close(unc, mixture.expand(4000), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(draws.mean(0), mu[2], atol=0.02, rtol=0)
    torch.testing.assert_close(draws.std(0), var[2].sqrt(), atol=0.02, rtol=0)


class StubModel:
    """Δs = (0, +1) every step, reward = obs[:, :1]; uncertainty = obs[:, 0]."""

    def sample(self, x, generator):
        obs = x[:, :2]
        draw = torch.cat((obs[:, :1], torch.zeros(len(x), 1), torch.ones(len(x), 1)), dim=1)
        return draw, obs[:, 0].clone()


def test_rollout_keeps_certain_transitions_and_continues_from_non_terminal_ones():
    rule = TerminationRule(goals=((ObsBounds((1,), 2.0, closed=True),),))  # terminal once obs[1] >= 2
    start = torch.tensor([[0.1, 0.0], [0.9, 0.0], [0.2, 1.0], [0.3, -5.0]])
    out = rollout(StubModel(), start, lambda o: (o[:, 0] * 0, torch.zeros(len(o), 1)), horizon=3, reward_dim=1,
                  rule=rule, max_uncertainty=0.5, generator=torch.Generator())
    # step 1: 4 proposed, row 1 uncertain (0.9) is not kept; row 2 reaches obs[1] = 2 (terminal).
    # step 2: rows 0, 1, 3 continue (row 1 too: an uncertain row still continues); rows 0 and 1
    # terminate, row 1 is again not kept. step 3: row 3 alone.
    assert out.proposed == 4 + 3 + 1
    np.testing.assert_allclose(out.obs[:, 0], [0.1, 0.2, 0.3, 0.1, 0.3, 0.3])
    np.testing.assert_allclose(out.terminated, [0, 1, 0, 1, 0, 0])
    np.testing.assert_allclose(out.next_obs[:, 1], out.obs[:, 1] + 1)
    np.testing.assert_allclose(out.reward[:, 0], out.obs[:, 0])


# -- GPI action selection ------------------------------------------------------------------------------
class TableQ(nn.Module):
    """Q(s, ·, w) from a table per weight (rows of ``weights``); any other weight gives ``other``."""

    def __init__(self, weights, tables, other):
        super().__init__()
        self.weights = torch.as_tensor(np.asarray(weights), dtype=torch.float32)
        self.tables = torch.as_tensor(np.asarray(tables), dtype=torch.float32)  # (P, A, d)
        self.other = torch.as_tensor(np.asarray(other), dtype=torch.float32)
        self.scale = nn.Parameter(torch.ones(()))

    def forward(self, obs, pref):
        flat = pref.reshape(-1, pref.shape[-1])
        hit = (flat[:, None, :] - self.weights[None]).abs().sum(-1) < 1e-6  # (N, P)
        out = torch.where(hit.any(1)[:, None, None], self.tables[hit.float().argmax(1)], self.other)
        return (self.scale * out).reshape(*pref.shape[:-1], *out.shape[1:])


W1, W2 = [1.0, 0.0], [0.0, 1.0]
Q_W1 = [[2.0, 0.0], [0.0, 0.0], [1.2, 1.2], [0.0, 0.0]]
Q_W2 = [[0.0, 0.0], [0.0, 2.0], [0.0, 0.0], [0.0, 0.0]]
Q_OTHER = [[0.0, 0.0], [0.0, 0.0], [0.0, 0.0], [9.0, 9.0]]  # what a non-GPI greedy policy would follow


def stub_discrete(algo, support, tables, other=Q_OTHER, targets=None):
    algo.q_nets = nn.ModuleList([TableQ(support, tables, other) for _ in range(2)])
    algo.q_targets = nn.ModuleList(targets or [TableQ(support, tables, other) for _ in range(2)])
    algo._nets = [algo.q_nets, algo.q_targets]
    algo.opt = torch.optim.SGD(algo.q_nets.parameters(), lr=0.0)
    algo.support = np.asarray(support, dtype=np.float64)


def test_gpi_acting_over_the_support_set():
    algo, _ = build("gpi-ls")
    stub_discrete(algo, [W1, W2], [Q_W1, Q_W2])
    prefs = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5], [0.8, 0.2], [0.2, 0.8]], dtype=np.float32)
    obs = np.zeros((len(prefs), 2), dtype=np.float32)
    # λ = (.5, .5): policy 1 scores [1, 0, 1.2, 0], policy 2 [0, 1, 0, 0] -> action 2 of policy 1;
    # λ = (.8, .2): policy 1 scores [1.6, 0, 1.2, 0] -> 0; λ = (.2, .8): policy 2's action 1 scores 1.6.
    np.testing.assert_array_equal(algo.act(obs, prefs), [0, 1, 2, 0, 1])
    algo.support = np.asarray([W1])  # GPI over one policy: its own greedy action by λ
    np.testing.assert_array_equal(algo.act(obs[:2], prefs[1:3]), [2, 2])


def test_act_is_greedy_and_leaves_the_dropout_stream_alone():
    algo, _ = build("gpi-ls")
    obs = np.zeros((4, 2), dtype=np.float32)
    prefs = np.random.default_rng(0).dirichlet([1.0, 1.0], 4).astype(np.float32)
    before = algo.dropout_gen.get_state().clone()
    first = algo.act(obs, prefs)
    torch.testing.assert_close(algo.dropout_gen.get_state(), before)
    np.testing.assert_array_equal(algo.act(obs, prefs), first)
    assert all(m.training for m in algo._nets), "act restores training mode (dropout on in updates)"


def test_seeded_dropout_is_reproducible_and_off_in_eval_mode():
    from morlbench.core.nets import SeededDropout, set_dropout_generator

    drop = set_dropout_generator(nn.Sequential(SeededDropout(0.5)), torch.Generator().manual_seed(3))
    x = torch.ones(2, 1000)
    a = drop(x)
    drop[0].generator.manual_seed(3)
    torch.testing.assert_close(drop(x), a)
    assert set(a.unique().tolist()) == {0.0, 2.0} and 0.45 < float((a == 0).float().mean()) < 0.55
    torch.testing.assert_close(drop.eval()(x), x)
    rare = set_dropout_generator(nn.Sequential(SeededDropout(0.01)), torch.Generator().manual_seed(0)).train()
    big = torch.ones(400, 1000, requires_grad=True)
    out = rare(big)
    assert 0.009 < float((out == 0).float().mean()) < 0.011, "each entry dropped with probability p"
    out.sum().backward()
    torch.testing.assert_close(big.grad, out.detach(), msg="the gradient is the mask times 1/(1 - p)")


def test_continuous_gpi_picks_the_best_candidate_of_the_support_policies():
    algo, _ = build("gpi-ls", "mo-mountaincarcontinuous-v0")
    # Two support weights; π(s, w1) = -1, π(s, w2) = +1; critic i scores actions by w_i-dependent vectors.
    class Actor(nn.Module):
        def forward(self, obs, pref):
            return (pref[..., 1:2] - pref[..., 0:1]).expand(*obs.shape[:-1], 1)

    class Critic(nn.Module):
        def forward(self, x):  # x = [obs(2) ‖ a(1) ‖ w(2)]
            a, w = x[..., 2:3], x[..., 3:5]
            return torch.cat((-a * w[..., :1] * 2.0, a * w[..., 1:2]), dim=-1)  # (…, 2)

    algo.actor = Actor()
    algo.critic.nets[0] = Critic()
    obs = torch.zeros(3, 2)
    support = torch.tensor([W1, W2])
    # candidate a=-1: critic w1 -> (2, 0), critic w2 -> (0, -1); candidate a=+1: (-2, 0), (0, 1).
    prefs = torch.tensor([[1.0, 0.0], [0.0, 1.0], [0.4, 0.6]])
    actions = algo.gpi_continuous(obs, prefs, support)
    # λ = (.4, .6): a=-1 scores max(0.8, -0.6) = 0.8, a=+1 scores max(-0.8, 0.6) = 0.6 -> -1.
    np.testing.assert_allclose(actions[:, 0].numpy(), [-1.0, 1.0, -1.0])


# -- priorities ---------------------------------------------------------------------------------------
def test_gpi_pd_priority_by_hand():
    algo, _ = build("gpi-pd", per=True)
    support = [W1, W2]
    targets = [TableQ(support, [[[1, 0], [0, 0], [0, 0], [0, 0]], [[0, 0], [0, 2], [0, 0], [0, 0]]], Q_OTHER),
               TableQ(support, [[[3, 0], [0, 0], [0, 0], [0, 0]], [[0, 0], [0, 0.5], [0, 0], [0, 0]]], Q_OTHER)]
    stub_discrete(algo, support, [Q_W1, Q_W2], targets=targets)
    algo.behaviour_w = np.array([0.3, 0.7])  # not in M: the online nets give Q_OTHER for it
    buf = algo.buffer
    assert isinstance(buf, per.PrioritizedReplayBuffer)
    buf.size = buf.ptr = 0
    buf.add(np.zeros((2, 2), np.float32), np.array([3, 0]), np.array([[1.0, -1.0], [0.0, -1.0]], np.float32),
            np.zeros((2, 2), np.float32), np.array([0.0, 1.0], np.float32))
    batch = buf.get(np.array([0, 1])).to_torch()
    algo.update_discrete(batch, np.array([0, 1]), 2)
    # y_GPI = r + γ(1 − term)·b, b at argmax over (w', a) of wᵀ min_k Q̄_k(s', a, w'), w = (.3, .7):
    # at w1, action 0: net 1's (1, 0) (wᵀ 0.3 < 0.9); at w2, action 1: net 2's (0, 0.5) (0.35 < 1.4);
    # 0.35 > 0.3, so b = (0, 0.5), a vector no single net or weight maximises alone.
    w = np.array([0.3, 0.7])
    boot = np.array([0.0, 0.5])
    gamma, alpha, min_p = algo.cfg.gamma, algo.cfg.per_alpha, algo.p["min_priority"]
    y = np.array([[1.0, -1.0], [0.0, -1.0]]) + gamma * np.array([[1.0], [0.0]]) * boot
    q = np.array([Q_OTHER[3], Q_OTHER[0]])  # Q(s, a, w) of the taken actions (both nets alike)
    expected = np.maximum(np.abs(q - y) @ w, min_p) ** alpha
    np.testing.assert_allclose(buf.priorities(), expected, rtol=1e-5)


def test_gpi_ls_priority_uses_the_td_target():
    algo, _ = build("gpi-ls")
    support = [W1, W2]
    stub_discrete(algo, support, [Q_W1, Q_W2])
    algo.behaviour_w = np.array([1.0, 0.0])
    buf = algo.buffer
    buf.size = buf.ptr = 0
    buf.add(np.zeros((1, 2), np.float32), np.array([2]), np.array([[1.0, -1.0]], np.float32),
            np.zeros((1, 2), np.float32), np.array([0.0], np.float32))
    algo.update_discrete(buf.get(np.array([0])).to_torch(), np.array([0]), 1)
    # target nets at w1: action 0 (2, 0) is greedy by w1 -> y = (1, -1) + γ(2, 0); Q(s, 2, w1) = (1.2, 1.2).
    y = np.array([1.0, -1.0]) + algo.cfg.gamma * np.array([2.0, 0.0])
    expected = max(abs(1.2 - y[0]), algo.p["min_priority"]) ** algo.cfg.per_alpha
    np.testing.assert_allclose(buf.priorities(), [expected], rtol=1e-5)


# -- the support-set batch mix and GPI linear support ---------------------------------------------
def test_support_set_batch_mix():
    algo, _ = build("gpi-ls")
    support = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]])
    algo.support, algo.behaviour_w = support, np.array([0.25, 0.75])
    batch = Transitions(*(torch.arange(8.0).reshape(4, 2),) * 2, torch.zeros(4, 2), torch.zeros(4, 2),
                        torch.zeros(4))
    clone = np.random.Generator(np.random.PCG64())
    clone.bit_generator.state = algo.weight_rng.bit_generator.state
    doubled, w = algo._batch_weights(batch)
    assert doubled.obs.shape[0] == 8
    torch.testing.assert_close(doubled.obs[4:], batch.obs)
    np.testing.assert_allclose(w[:4].numpy(), np.tile([0.25, 0.75], (4, 1)))
    np.testing.assert_allclose(w[4:].numpy(), support[clone.integers(3, size=4)], rtol=1e-6)
    algo.support = support[:1]
    single, w1 = algo._batch_weights(batch)
    assert single.obs.shape[0] == 4 and np.allclose(w1.numpy(), [0.25, 0.75])


def test_iteration_evaluates_each_corner_once_and_builds_the_training_set():
    algo, _ = build("gpi-ls", top_k=1)
    ls = algo.ls
    for v, w in (([10.0, 0.0], [1.0, 0.0]), ([0.0, 10.0], [0.0, 1.0])):
        ls.add_solution(np.array(v), np.array(w))
    calls = []

    def fake_evaluate(weights, policy):
        calls.append(np.array(weights))
        return np.array([[10.0, 0.0], [6.0, 6.0], [0.0, 10.0]])[: len(weights)]

    algo.evaluate = fake_evaluate
    algo.begin_iteration()
    assert len(calls) == 1, "the GPI policy is evaluated once per iteration, all corners together"
    np.testing.assert_allclose(calls[0], [[0.0, 1.0], [0.5, 0.5], [1.0, 0.0]])  # the corners, each once
    # priorities: corner (.5, .5): max over V_GPI 6 − CCS best 5 = 1; the extrema 0 -> w = (.5, .5).
    np.testing.assert_allclose(algo.w, [0.5, 0.5])
    assert algo.last_priority == pytest.approx(1.0)
    # M = CCS support {e1, e2} ∪ the next top_k = 1 queued corner (e2 first by the tie rule) ∪ {w}.
    np.testing.assert_allclose(algo.support, [[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]])
    np.testing.assert_allclose(algo.behaviour_w, algo.w)
    assert algo.obs is None and algo.fresh_iteration


def test_zero_top_priority_shuffles_the_queue():
    algo, _ = build("gpi-ls")
    algo.ls.add_solution(np.array([1.0, 1.0]), np.array([1.0, 0.0]))
    algo.evaluate = lambda weights, policy: np.ones((len(weights), 2))  # GPI equals the CCS: all priorities 0
    seen = set()
    for _ in range(8):
        algo.begin_iteration()
        seen.add(tuple(algo.w))
    assert len(seen) == 2, "with every priority 0 the queue is shuffled, not always the same corner first"


# -- budget, internal steps, resume -------------------------------------------------------------------
@pytest.mark.parametrize("name", ["gpi-ls", "gpi-pd"])
def test_budget_is_exact_and_internal_evaluations_are_outside_it(name):
    algo, handle = build(name, allowance=100)
    for _ in algo.train(100):
        assert handle.counter.steps <= 100
    assert handle.counter.steps == 100
    assert algo.iterations == 3, "two iterations ended inside 100 steps (40 each) and a third began"
    assert handle.counter.internal_steps > 0 and len(algo.ls.ccs) > 0
    with pytest.raises(BudgetExceeded):
        for _ in algo.train(101):
            pass
    assert handle.counter.steps == 100


def test_gpi_pd_trains_on_model_rows_and_needs_a_termination_rule():
    algo, handle = build("gpi-pd", "hopper3d")
    for _ in algo.train(100):
        pass
    assert algo.model_fitted and len(algo.model_buffer) > 0
    batch, idx, n_real = algo._sample()
    assert n_real == int(algo.cfg.batch_size * algo.p["real_ratio"]) and len(idx) == n_real
    assert batch.obs.shape[0] == algo.cfg.batch_size
    info = dataclasses.replace(handle.info, termination=None)
    handle.info = info
    with pytest.raises(ValueError, match="termination rule"):
        registry.load("gpi-pd")(algo.cfg, handle, seeds=SeedBundle(0))
    registry.load("gpi-pd")(dataclasses.replace(algo.cfg, dyna=False), handle, seeds=SeedBundle(0))


@pytest.mark.parametrize(("name", "env"), [("gpi-ls", "dst"), ("gpi-pd", "dst"), ("gpi-pd", "hopper3d")])
def test_resume_between_two_updates_is_bit_identical(name, env):
    a, _ = build(name, env, gradient_updates=2)
    it = a.train(90)
    for _ in it:
        if a.steps >= 50 and a.pending_updates == 1:  # inside a step's updates
            break
    state = checkpoint.loads(checkpoint.dumps(a.state_dict()))
    b, hb = build(name, env, gradient_updates=2)
    b.load_state_dict(state)
    hb.counter.steps = a.steps
    da = [dict(x) for x in it]
    db = [dict(x) for x in b.train(90)]
    assert da == db
    np.testing.assert_array_equal(a.buffer.priorities(), b.buffer.priorities())
    obs = np.zeros((5, a.info.obs_dim), dtype=np.float32)
    prefs = np.random.default_rng(0).dirichlet(np.ones(a.info.reward_dim), 5).astype(np.float32)
    np.testing.assert_array_equal(a.act(obs, prefs), b.act(obs, prefs))
    assert a.ls.state_dict()["ccs"].tolist() == b.ls.state_dict()["ccs"].tolist()


def test_gpi_ls_corner_evaluation_is_unthresholded():
    algo, _ = build("gpi-ls")
    assert isinstance(algo.ls, LinearSupport) and algo.ls.rule == "morl-baselines"
    algo.ls.add_solution(np.array([1.0, 1.0]), np.array([1.0, 0.0]))
    algo.evaluate = lambda weights, policy: np.zeros((len(weights), 2))  # GPI worse than the CCS everywhere
    algo.begin_iteration()
    assert len(algo.ls.queue) == 1, "negative priorities stay queued (morl-baselines: epsilon None)"
