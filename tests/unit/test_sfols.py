"""SFOLS: the SF-DQN target and the older-policy update by hand through the algorithm's own update
with stubbed ψ networks, PER priorities, GPI acting and policy ids with stubbed policies (discrete
and continuous), the OLS iteration bookkeeping on a hand-made case, budget exactness, internal
evaluation steps outside the budget, exact resumption, and the presets."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from morlbench import checkpoint, configs
from morlbench.algorithms.sfols import SFOLS, Member, huber
from morlbench.core.buffers import Transitions
from morlbench.core.per import PrioritizedReplayBuffer
from morlbench.core.protocol import BudgetExceeded
from morlbench.core.seeding import SeedBundle

CONTINUOUS = "mo-mountaincarcontinuous-v0"
TINY = {
    "steps_per_iteration": 100, "hidden": (16, 16), "batch_size": 8, "buffer_size": 2000, "learning_starts": 20,
    "eval_episodes": 2, "eval_max_steps": 60, "log_every": 50, "target_update_every": 1000,
}


def _make(handle_factory, env="dst", allowance=10**9, seed=3, **overrides):
    handle = handle_factory(env, allowance=allowance)
    torch.manual_seed(0)
    return SFOLS(SFOLS.Config(**{**TINY, **overrides}), handle, seeds=SeedBundle(seed)), handle


def _drain(gen) -> list[dict]:
    return [dict(d) for d in gen]


class Const(nn.Module):
    """ψ(s, ·) = one fixed ``(A, d)`` table for every state (a learnable parameter)."""

    def __init__(self, table) -> None:
        super().__init__()
        self.table = nn.Parameter(torch.tensor(table, dtype=torch.float32))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.table.expand(obs.shape[0], *self.table.shape)


def _sf_member(pid, w, table, target_table) -> Member:
    psi = Const(table)
    return Member(pid, np.asarray(w, dtype=np.float64), {
        "psi": psi, "psi_target": Const(target_table).requires_grad_(False),
        "opt": torch.optim.Adam(psi.parameters(), lr=1e-3),
    })


# Two actions padded to DST's four with very negative ψ, so only actions 0 and 1 can win.
PAD = [[-50.0, -50.0], [-50.0, -50.0]]
T0, T0_BAR = [[0.0, 0.0], [3.0, 1.0], *PAD], [[5.0, 5.0], [7.0, 9.0], *PAD]
T1, T1_BAR = [[1.0, 1.0], [0.0, 0.0], *PAD], [[10.0, 20.0], [30.0, 40.0], *PAD]


def _stubbed(handle_factory, **overrides):
    algo, handle = _make(handle_factory, gamma=0.5, min_priority=1.0, **overrides)
    algo.members = [_sf_member(0, [1.0, 0.0], T0, T0_BAR), _sf_member(1, [0.5, 0.5], T1, T1_BAR)]
    algo.steps = 7  # not a target-copy step
    batch = Transitions(
        obs=torch.zeros(2, 2), action=torch.tensor([0, 1]), reward=torch.tensor([[1.0, -1.0], [2.0, 0.0]]),
        next_obs=torch.zeros(2, 2), terminated=torch.tensor([0.0, 1.0]),
    )
    return algo, handle, batch


# -- the SF-DQN update ----------------------------------------------------------------------------
def test_sf_dqn_target_is_the_gpi_action_of_all_policies_scored_by_the_new_target_net(handle_factory):
    algo, _, batch = _stubbed(handle_factory)
    diag = algo.update_discrete(batch)
    # a' = GPI at s' under w_1 = (0.5, 0.5) over {ψ_0, ψ_1}: ψ_0(s', a1) scores 2 > ψ_1(s', a0) = 1,
    # so a' = 1 although the new policy alone would pick a0; ψ̄_1(s', 1) = (30, 40) from its TARGET net.
    # y = (1, −1) + 0.5·(30, 40) = (16, 19); row 2 terminated: y = (2, 0).
    # ψ_1(s, a) = (1, 1) and (0, 0): |TD| = 15, 18, 2, 0 -> δ·x, δ·x, δ·x, ½x² (δ = 1) -> mean 35/4.
    assert diag["train/loss"] == pytest.approx(35.0 / 4.0)
    assert "train/gpi_policy_loss" not in diag  # no greedy GPI choice yet
    torch.testing.assert_close(algo.members[1].psi_target.table, torch.tensor(T1_BAR))  # no copy at step 7
    torch.testing.assert_close(algo.members[0].psi.table, torch.tensor(T0))  # the older policy untouched
    assert not torch.equal(algo.members[1].psi.table.detach(), torch.tensor(T1))  # the new one stepped


def test_the_older_policy_gpi_chose_gets_one_update_toward_its_own_weight(handle_factory):
    algo, _, batch = _stubbed(handle_factory)
    algo.gpi_choice = 0
    diag = algo.update_discrete(batch)
    # policy 0, w_0 = (1, 0): GPI at s' picks ψ_0(s', a1) = 3; its own target ψ̄_0(s', 1) = (7, 9):
    # y = (1, −1) + 0.5·(7, 9) = (4.5, 3.5) and (2, 0); ψ_0(s, a) = (0, 0) and (3, 1):
    # |TD| = 4.5, 3.5, 1, 1, all >= δ = 1 (x = δ is linear: δ·x) -> mean 10/4
    assert diag["train/gpi_policy_loss"] == pytest.approx(2.5)
    assert diag["train/loss"] == pytest.approx(35.0 / 4.0)
    assert not torch.equal(algo.members[0].psi.table.detach(), torch.tensor(T0))
    torch.testing.assert_close(algo.members[0].psi_target.table, torch.tensor(T0_BAR))
    assert algo.members[0].timesteps == 1 and algo.updates == 2
    # the current policy is never "the older one"
    algo2, _, batch = _stubbed(handle_factory)
    algo2.gpi_choice = 1
    assert "train/gpi_policy_loss" not in algo2.update_discrete(batch)


def test_huber_is_the_official_piecewise_form():
    x = torch.tensor([0.5, 1.0, 3.0])
    assert float(huber(x, 1.0)) == pytest.approx((0.125 + 1.0 + 3.0) / 3)
    assert float(huber(x, 0.01)) == pytest.approx(0.01 * 4.5 / 3)


def test_per_priority_is_the_clipped_scalarised_td_error(handle_factory):
    algo, _, batch = _stubbed(handle_factory, per=True)
    assert isinstance(algo.buffer, PrioritizedReplayBuffer)
    for _ in range(2):
        algo.buffer.add(np.zeros(2), 0, np.zeros(2), np.zeros(2), False)
    assert algo.buffer.max_priority == pytest.approx(0.1)  # the official buffer's initial priority
    algo.update_discrete(batch, np.array([0, 1]))
    # w_1ᵀ(ψ − y) = −16.5 and −1 -> max(|·|, δ = 1)^0.6
    np.testing.assert_allclose(algo.buffer.priorities(), [16.5**0.6, 1.0], rtol=1e-6)


# -- GPI acting -------------------------------------------------------------------------------------
def test_act_and_policy_ids_are_gpi_over_the_set(handle_factory):
    algo, _ = _make(handle_factory)
    algo.members = [_sf_member(3, [1.0, 0.0], T0, T0), _sf_member(7, [0.0, 1.0], [[0.0, 2.0], [0.0, 0.0], *PAD], T0)]
    prefs = np.array([[1.0, 0.0], [0.5, 0.5], [0.0, 1.0], [0.2, 0.8], [0.25, 0.75]], dtype=np.float32)
    obs = np.zeros((5, 2), dtype=np.float32)
    # ψ_3(s, a1)·λ = 1 + 2λ_1 against ψ_7(s, a0)·λ = 2λ_2: policy 3 for λ_1 = 1 and 0.5, policy 7
    # for λ_1 = 0 and 0.2, a tie (1.5) at λ_1 = 0.25 goes to the first policy
    np.testing.assert_array_equal(algo.act(obs, prefs), [1, 1, 0, 0, 1])
    np.testing.assert_array_equal(algo.policy_ids(prefs), [3, 3, 7, 7, 3])
    algo.members[1] = _sf_member(7, [0.5, 0.5], [[4.0, 4.0], [0.0, 0.0], *PAD], T1)
    # now ψ_7(s, a0) = (4, 4) wins for every λ
    np.testing.assert_array_equal(algo.act(obs, prefs), [0, 0, 0, 0, 0])
    np.testing.assert_array_equal(algo.policy_ids(prefs), [7, 7, 7, 7, 7])


class _Actor(nn.Module):
    def __init__(self, action: float) -> None:
        super().__init__()
        self.action = action

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.full((obs.shape[0], 1), self.action)


class _Critic(nn.Module):
    """First twin ψ(s, a) = a·u + b (the action is the last input column)."""

    def __init__(self, u, b) -> None:
        super().__init__()
        u, b = torch.tensor(u), torch.tensor(b)
        self.nets = nn.ModuleList([_Affine(u, b)])


class _Affine(nn.Module):
    def __init__(self, u: torch.Tensor, b: torch.Tensor) -> None:
        super().__init__()
        self.u, self.b = u, b

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x[:, -1:] * self.u + self.b


def test_continuous_gpi_scores_every_candidate_action_with_every_critic(handle_factory):
    algo, _ = _make(handle_factory, env=CONTINUOUS)
    algo.members = [
        Member(0, np.array([1.0, 0.0]), {"actor": _Actor(-0.5), "critic": _Critic([1.0, 0.0], [0.0, 0.1])}),
        Member(5, np.array([0.0, 1.0]), {"actor": _Actor(0.5), "critic": _Critic([0.0, -1.0], [0.0, 0.3])}),
    ]
    # ψ_0(s, −0.5) = (−0.5, 0.1), ψ_0(s, 0.5) = (0.5, 0.1); ψ_1(s, −0.5) = (0, 0.8), ψ_1(s, 0.5) = (0, −0.2)
    # λ = (1, 0): candidate 0.5 (0.5 by ψ_0); λ = (0, 1): −0.5 (0.8 by ψ_1); λ = (0.5, 0.5): −0.5 (0.4 by ψ_1)
    prefs = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]], dtype=np.float32)
    np.testing.assert_allclose(algo.act(np.zeros((3, 2), dtype=np.float32), prefs), [[0.5], [-0.5], [-0.5]])
    np.testing.assert_array_equal(algo.policy_ids(prefs), [5, 0, 0])  # the actor whose action is taken


# -- OLS iterations -----------------------------------------------------------------------------------
def test_ols_iterations_by_hand(handle_factory, monkeypatch):
    algo, _ = _make(handle_factory)
    values = {(1.0, 0.0): [1.0, 0.0], (0.0, 1.0): [0.0, 1.0], (0.5, 0.5): [0.6, 0.6],
              (0.4, 0.6): [0.3, 0.55], (0.6, 0.4): [0.7, 0.7]}
    seen = []

    def evaluate(w):
        seen.append(tuple(np.round(w, 6)))
        return np.asarray(values[seen[-1]])

    monkeypatch.setattr(algo, "evaluate", evaluate)
    pids = [[m.pid for m in algo.members]]
    for _ in range(5):
        algo.finish_iteration()
        pids.append([m.pid for m in algo.members])
    assert seen == [(1.0, 0.0), (0.0, 1.0), (0.5, 0.5), (0.4, 0.6), (0.6, 0.4)]
    # (0.3, 0.55) is dominated by (0.6, 0.6): policy 3 is dropped; (0.7, 0.7) makes (0.6, 0.6) obsolete:
    # policy 2 is dropped; each finished iteration appends the next one's fresh policy
    assert pids == [[0], [0, 1], [0, 1, 2], [0, 1, 2, 3], [0, 1, 2, 4], [0, 1, 4, 5]]
    np.testing.assert_allclose(algo.ls.values, [[1, 0], [0, 1], [0.7, 0.7]])
    np.testing.assert_allclose(algo.current.w, [0.3, 0.7])  # corner priority 0.075 (first of a tie)
    assert algo.iterations == 6 and not algo.ended


def test_ols_end_keeps_training_the_newest_policy(handle_factory, monkeypatch):
    algo, handle = _make(handle_factory, max_iterations=2)
    calls = []
    monkeypatch.setattr(algo, "evaluate", lambda w: calls.append(algo.steps) or np.asarray(w, dtype=float))
    _drain(algo.train(200))
    assert calls == [100, 200] and algo.ended and [m.pid for m in algo.members] == [0, 1]
    before = algo.current.updates
    _drain(algo.train(350))
    assert calls == [100, 200] and handle.counter.steps == 350
    assert algo.current.updates == before + 150 and algo.current.pid == 1


# -- budget, internal steps, resumption ------------------------------------------------------------
def test_budget_is_exact_and_evaluations_are_internal(handle_factory):
    algo, handle = _make(handle_factory, allowance=250)
    for until in (37, 100, 180, 250):
        _drain(algo.train(until))
        assert handle.counter.steps == until
        if until == 37:
            assert handle.counter.internal_steps == 0
    # the OLS evaluations after steps 100 and 200 stepped internal envs only, within the allowance
    assert algo.ls.iteration == 2
    assert 2 <= handle.counter.internal_steps <= 2 * 2 * 60
    assert handle.counter.internal_resets == 4
    with pytest.raises(BudgetExceeded):
        _drain(algo.train(251))
    assert handle.counter.steps == 250


@pytest.mark.parametrize("env", ["dst", CONTINUOUS])
def test_resume_at_an_iteration_boundary_is_bit_identical(handle_factory, env):
    extra = {"per": True} if env == "dst" else {}
    a, _ = _make(handle_factory, env=env, **extra)
    gen = a.train(150)
    while not a.pending_eval:  # stop right after the iteration's last step, before its evaluation
        next(gen)
    state = checkpoint.loads(checkpoint.dumps(a.state_dict()))
    b, hb = _make(handle_factory, env=env, **extra)
    b.load_state_dict(state)
    hb.counter.steps = 100
    da, db = [dict(d) for d in gen], _drain(b.train(150))
    assert da == db and a.steps == b.steps == 150
    np.testing.assert_array_equal(a.ls.values, b.ls.values)
    for ma, mb in zip(a.members, b.members, strict=True):
        assert ma.pid == mb.pid
        for (ka, va), (kb, vb) in zip(ma.modules.items(), mb.modules.items(), strict=True):
            if isinstance(va, nn.Module):
                for pa, pb in zip(va.state_dict().values(), vb.state_dict().values(), strict=True):
                    assert ka == kb and torch.equal(pa, pb)
    obs = np.zeros((3, a.info.obs_dim), dtype=np.float32)
    prefs = np.array([[1.0, 0.0], [0.5, 0.5], [0.2, 0.8]], dtype=np.float32)
    np.testing.assert_array_equal(a.act(obs, prefs), b.act(obs, prefs))


# -- config and presets ------------------------------------------------------------------------------
def test_kind_defaults_and_presets():
    cfg = SFOLS.Config()
    assert cfg.resolved("continuous") == {"lr": 6e-4, "hidden": (1024, 1024), "learning_starts": 25_000,
                                          "steps_per_iteration": 200_000}
    assert cfg.resolved("discrete")["lr"] == 3e-4 and cfg.resolved("discrete")["hidden"] == (256, 256)
    paper = configs.resolve(SFOLS, "sfols", "hopper3d", "paper", {})
    assert (paper.batch_size, paper.tau, paper.expl_noise, paper.policy_noise) == (256, 0.0061, 0.1736, 0.4232)
    assert paper.resolved("continuous")["lr"] == 6e-4 and paper.max_iterations == 15
    dst = configs.resolve(SFOLS, "sfols", "dst", "paper", {})
    assert (dst.steps_per_iteration, dst.per, dst.ols_epsilon, dst.epsilon_start) == (100_000, True, 0.01, 1.0)
    smoke = configs.resolve(SFOLS, "sfols", "dst", "smoke", {})
    assert smoke.steps_per_iteration == 100 and smoke.hidden == (32, 32)
    assert configs.validate_all("sfols", SFOLS) == []
    with pytest.raises(ValueError, match="steps_per_iteration"):
        SFOLS.Config(steps_per_iteration=0)


def test_per_is_refused_for_continuous_actions(handle_factory):
    with pytest.raises(ValueError, match="per is an option"):
        _make(handle_factory, env=CONTINUOUS, per=True)
