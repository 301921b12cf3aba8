"""PGMORL and its MO-PPO learner: the distinctive computations by hand, through their own code."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch

from morlbench import checkpoint
from morlbench.algorithms import pgmorl
from morlbench.algorithms.pgmorl import (
    PGMORL,
    PerformanceBuffer,
    PerformancePredictor,
    buffer_directions,
    fit_hyperbolic,
    greedy_select,
    hyperbolic,
    nearest_weights,
    sparsity,
)
from morlbench.core.ppo import RunningMeanStd, gae, ppo_loss, scalarised_advantage
from morlbench.core.seeding import SeedBundle

CONTINUOUS = "mo-mountaincarcontinuous-v0"
TINY = {
    "weight_divisions": 1, "num_envs": 2, "steps_per_iteration": 10, "warmup_iterations": 2,
    "evolution_iterations": 1, "num_weight_candidates": 2, "buffer_bins": 6, "eval_episodes": 1,
    "hidden": (8, 8), "num_minibatches": 2, "update_epochs": 1, "log_every": 20,
}


def _make(handle_factory, allowance=10**9, seed=3, **overrides):
    torch.manual_seed(0)
    handle = handle_factory(CONTINUOUS, allowance=allowance)
    cfg = PGMORL.Config(**{**TINY, **overrides})
    algo = PGMORL(cfg, handle, seeds=SeedBundle(seed))
    # short internal evaluations: mountain car episodes last up to 999 steps
    algo.info = dataclasses.replace(algo.info, max_episode_steps=30)
    return algo, handle


def _drain(gen) -> list[dict]:
    return [dict(d) for d in gen]


# -- MO-PPO -------------------------------------------------------------------------------------
def test_gae_by_hand_on_a_tiny_trajectory():
    g, lam = 0.9, 0.5
    rewards = torch.tensor([[[1.0, 0.0]], [[0.0, 2.0]], [[1.0, 1.0]]])  # (T=3, E=1, d=2)
    values = torch.tensor([[[0.5, 0.5]], [[1.0, 0.0]], [[0.0, 1.0]]])
    dones = torch.tensor([[0.0], [1.0], [0.0]])  # the episode ends after step 1
    nxt = torch.tensor([[2.0, 3.0]])
    adv, ret = gae(rewards, values, dones, nxt, g, lam)
    d2 = np.array([1.0, 1.0]) + g * np.array([2.0, 3.0]) - np.array([0.0, 1.0])  # [2.8, 2.7]
    d1 = np.array([0.0, 2.0]) - np.array([1.0, 0.0])  # no bootstrap across the end: [-1, 2]
    a1 = d1  # the next advantage is masked too
    d0 = np.array([1.0, 0.0]) + g * np.array([1.0, 0.0]) - np.array([0.5, 0.5])  # [1.4, -0.5]
    a0 = d0 + g * lam * a1
    np.testing.assert_allclose(adv[:, 0].numpy(), np.stack([a0, a1, d2]), rtol=1e-6)
    np.testing.assert_allclose(ret.numpy(), (adv + values).numpy())


def test_advantage_is_scalarised_by_the_weight_then_normalised():
    adv_vec = torch.tensor([[1.0, 3.0], [2.0, 0.0], [0.0, 0.0]])
    w = torch.tensor([0.25, 0.75])
    raw = scalarised_advantage(adv_vec, w, normalise=False)
    np.testing.assert_allclose(raw.numpy(), [2.5, 0.5, 0.0])
    x = np.array([2.5, 0.5, 0.0])
    np.testing.assert_allclose(scalarised_advantage(adv_vec, w).numpy(), (x - x.mean()) / (x.std(ddof=1) + 1e-8),
                               rtol=1e-5)


def test_clipped_surrogate_and_clipped_value_loss_by_hand():
    old = torch.zeros(2)
    new = torch.log(torch.tensor([1.5, 0.5]))  # ratios 1.5 and 0.5
    adv = torch.tensor([1.0, -1.0])
    # sample 0: min(1.5, 1.2)·1 = 1.2; sample 1: min(0.5·−1, 0.8·−1) = −0.8; pg = −mean = −0.2
    new_v = torch.tensor([[1.0, 0.0], [0.0, 0.0]])
    old_v = torch.tensor([[0.0, 0.0], [0.0, 0.0]])
    ret = torch.tensor([[0.0, 0.0], [1.0, 0.0]])
    # value: v_clip = old + clamp(new - old, ±0.2) = [[0.2, 0], [0, 0]];
    # max((new-ret)², (v_clip-ret)²) = [[1, 0], [1, 0]]; 0.5·mean = 0.25
    loss, diag = ppo_loss(new, old, adv, new_v, old_v, ret, torch.zeros(2), clip=0.2, vf_coef=0.5, ent_coef=0.0)
    assert diag["train/pg_loss"] == pytest.approx(-0.2)
    assert diag["train/v_loss"] == pytest.approx(0.25)
    assert float(loss) == pytest.approx(-0.2 + 0.5 * 0.25)


def test_running_statistics_match_the_data_and_freeze():
    rms = RunningMeanStd((2,), epsilon=0.0)
    data = np.random.default_rng(0).normal(size=(50, 2))
    rms.update(data[:20])
    rms.update(data[20:])
    np.testing.assert_allclose(rms.mean, data.mean(0))
    np.testing.assert_allclose(rms.var, data.var(0))
    rms.frozen = True
    rms.update(data * 10)
    np.testing.assert_allclose(rms.mean, data.mean(0))


# -- the prediction model -----------------------------------------------------------------------
def test_hyperbolic_fit_recovers_known_parameters():
    true = (3.0, 5.0, 0.4, 1.0)
    x = np.linspace(0.0, 1.0, 21)
    y = hyperbolic(x, *true)
    fit = fit_hyperbolic(x, y, np.ones_like(x))
    np.testing.assert_allclose(fit, true, rtol=1e-3, atol=1e-3)
    assert hyperbolic(np.array(0.4), *true) == pytest.approx(1.0)  # A·tanh(0) + c


def test_predictor_neighbourhood_doubles_until_four_samples():
    p = PerformancePredictor(threshold=0.1)
    v = np.array([10.0, 10.0])
    for k, scale in enumerate([1.05, 1.05, 1.15, 1.3, 3.0]):  # relative distances 0.05, 0.05, 0.15, 0.3, 2
        p.add(np.array([0.5, 0.5]), v * scale, v * scale + k + 1)
    idx, sigma = p.neighbours(v)
    assert idx == [0, 1, 2, 3]  # threshold 0.1 -> 2, 0.2 -> 3, 0.4 -> 4 samples
    assert sigma == pytest.approx(0.03 * 4)


def test_predictor_predicts_the_fitted_delta():
    p = PerformancePredictor()
    v = np.array([1000.0, 1000.0])  # deltas small against |v|: every kernel weight near 1
    for w0 in np.linspace(0.0, 1.0, 11):
        w = np.array([w0, 1 - w0])
        p.add(w, v, v + hyperbolic(w, 3.0, 5.0, 0.5, 1.0))  # Δ_j = f(w_j)
    pred = p.predict(np.array([0.8, 0.2]), v)
    np.testing.assert_allclose(pred, v + hyperbolic(np.array([0.8, 0.2]), 3.0, 5.0, 0.5, 1.0), atol=1e-2)


# -- the greedy selection -----------------------------------------------------------------------
def test_greedy_selection_2d_by_hand():
    preds = np.array([[3.0, 1.0], [1.0, 3.0], [2.0, 2.1]])
    # HV alone: 3, 3, 4.2 -> C; then with C: A adds (3-2)·1 = 1, B adds 1·(3-2.1) = 0.9 -> A; then B
    assert greedy_select(np.zeros((0, 2)), preds, 3, np.zeros(2), 0.0) == [2, 0, 1]
    # a fourth slot starts a new round over all candidates: each adds nothing now, the tie goes to 0
    assert greedy_select(np.zeros((0, 2)), preds, 4, np.zeros(2), 0.0) == [2, 0, 1, 0]


def test_greedy_selection_3d_by_hand_and_the_sparsity_term():
    preds = np.array([[1.0, 1.0, 1.0], [2.0, 0.5, 0.5], [0.9, 0.9, 0.9], [1.5, 1.5, 0.3]])
    ref = np.zeros(3)
    # first P0 (HV 1); then P1 adds 0.5 - 0.25, P3 adds 0.675 - 0.3 = 0.375, P2 nothing -> P3
    assert greedy_select(np.zeros((0, 3)), preds, 2, ref, 0.0) == [0, 3]
    # sparsity {P0, P3} = 0.25 + 0.25 + 0.49 = 0.99; {P0, P1} = 1.5; P2 is dominated (front {P0}: 0)
    assert sparsity(preds[[0, 3]]) == pytest.approx(0.99)
    assert sparsity(preds[[0, 1]]) == pytest.approx(1.5)
    assert greedy_select(np.zeros((0, 3)), preds, 2, ref, -1e6) == [0, 2]
    # an existing front counts: with P0 already there the first pick is P3
    assert greedy_select(preds[[0]], preds, 1, ref, 0.0) == [3]


def test_candidate_weights_are_the_nearest_of_the_half_step_grid():
    grid = pgmorl.simplex_grid(2, 10)
    got = nearest_weights(grid, np.array([0.2, 0.8]), 3)
    np.testing.assert_allclose(got, [[0.2, 0.8], [0.1, 0.9], [0.3, 0.7]])


# -- the performance buffer ---------------------------------------------------------------------
def test_buffer_2d_angular_bins_and_largest_norms():
    buf = PerformanceBuffer(2, 4, 2)  # bins of π/8 over [0, π/2], angle from objective 1
    buf.origin = np.zeros(2)
    assert buf.bin_of(np.array([0.0, 1.0])) == 0
    assert buf.bin_of(np.array([1.0, 1.0])) == 2
    assert buf.bin_of(np.array([1.0, 0.2])) == 3
    assert buf.bin_of(np.array([-1.0, -1.0])) is None  # centred at 0: nothing to bin
    for k, n in enumerate([2.0, 1.0, 3.0]):
        assert buf.add(k, np.array([0.0, n]), {"k": k})
    assert sorted(i for i, _, _ in buf.bins[0]) == [0, 2]  # the two largest norms stay (the smallest goes)
    assert not buf.add(9, np.array([0.0, 0.5]), None)
    buf.origin = np.array([-1.0, 0.0])  # the origin shifts the centred point
    assert buf.bin_of(np.array([0.0, 1.0])) == 2


def test_buffer_3d_directions_and_binning():
    dirs = buffer_directions(3, 210)
    assert dirs.shape == (210, 3)  # exactly the 19-division grid, the original's 210 bins
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0)
    buf = PerformanceBuffer(3, 3, 2)  # the three vertices
    buf.origin = np.zeros(3)
    e0 = int(np.argmax(buf.directions[:, 0]))
    assert buf.bin_of(np.array([2.0, 1.0, 0.0])) == e0
    assert buf.bin_of(np.array([0.0, 1.0, 3.0])) == int(np.argmax(buf.directions[:, 2]))
    mid = PerformanceBuffer(3, 210, 2)
    mid.origin = np.zeros(3)
    k = mid.bin_of(np.array([1.0, 1.0, 1.0]))
    assert np.all(mid.directions[k] > 0.5)  # a direction near the diagonal


def test_buffer_5d_has_550_spread_directions():
    dirs = buffer_directions(5, 550)
    assert dirs.shape == (550, 5)
    np.testing.assert_allclose(np.linalg.norm(dirs, axis=1), 1.0)
    assert len(np.unique(np.round(dirs, 9), axis=0)) == 550
    for j in range(5):  # every vertex direction is kept (the farthest points come first)
        assert np.any(np.all(np.isclose(dirs, np.eye(5)[j]), axis=1))
    buf = PerformanceBuffer(5, 550, 2)
    buf.origin = np.zeros(5)
    k = buf.bin_of(np.array([0.0, 0.0, 0.0, 5.0, 0.1]))
    assert int(np.argmax(buf.directions[k])) == 3
    # each point goes to the direction of largest cosine
    x = np.array([1.0, 2.0, 0.5, 0.0, 1.0])
    assert buf.bin_of(x) == int(np.argmax(dirs @ (x / np.linalg.norm(x))))


def test_per_d_defaults_follow_the_papers_table():
    cfg = PGMORL.Config()
    assert [len(pgmorl.simplex_grid(d, cfg.resolved(d)["weight_divisions"])) for d in (2, 3, 5)] == [6, 15, 35]
    assert [cfg.resolved(d)["buffer_bins"] for d in (2, 3, 5)] == [100, 210, 550]
    assert cfg.resolved(2)["sparsity_coef"] == -1.0 and cfg.resolved(5)["sparsity_coef"] == -1e6


# -- the loop -----------------------------------------------------------------------------------
def test_budget_is_exact_and_evaluations_are_internal(handle_factory):
    algo, handle = _make(handle_factory)
    c = handle.counter
    for until in (0, 7, 40, 41, 95):
        c.allowance = until  # a single step beyond would raise BudgetExceeded
        _drain(algo.train(until))
        assert c.steps == until == algo.steps
    # 2 slots x 2 warm-up iterations x 20 steps = 80, then the evaluation and one evolutionary task
    assert algo.generation == 2 and algo.phase == "train"
    assert c.internal_resets == 2 * 2  # two population evaluations of two policies, one episode each
    assert 0 < c.internal_steps <= 4 * 30
    assert algo.updates == 4
    assert len(algo.predictor.before) == 2  # one sample per trained warm-up task


def test_selection_loads_the_chosen_policy_and_weight(handle_factory):
    algo, _ = _make(handle_factory)
    _drain(algo.train(80))  # the warm-up ends; its evaluation and the selection follow
    gen = algo.train(81)
    for _ in gen:
        if algo.phase == "train":
            break
    gen.close()
    grid = pgmorl.simplex_grid(2, 2)
    for s in algo.slots:
        assert any(np.allclose(s.weight, w) for w in grid)


@pytest.mark.parametrize("where", ["mid-rollout", "mid-evaluation"])
def test_resume_is_bit_identical(handle_factory, where):
    a, ha = _make(handle_factory)
    _drain(a.train(33))  # inside a rollout, after a column of one copy
    if where == "mid-evaluation":  # between the two policy evaluations that end the warm-up
        gen = a.train(100)
        for _ in gen:
            if a.phase == "evaluate" and a.cursor == 1 and a.generation == 1:
                break
        gen.close()
        assert a.steps == 80
    state = checkpoint.loads(checkpoint.dumps(a.state_dict()))
    b, hb = _make(handle_factory)
    b.load_state_dict(state)
    hb.counter.steps = ha.counter.steps
    da, db = _drain(a.train(130)), _drain(b.train(130))
    assert da == db and any(da)
    assert a.archive.ids.tolist() == b.archive.ids.tolist()
    np.testing.assert_array_equal(a.archive.values, b.archive.values)
    for sa, sb in zip(a.slots, b.slots, strict=True):
        for (k, va), vb in zip(sa.model.state_dict().items(), sb.model.state_dict().values(), strict=True):
            assert torch.equal(va, vb), k
    obs = np.random.default_rng(0).normal(size=(5, 2)).astype(np.float32)
    prefs = np.random.default_rng(1).dirichlet(np.ones(2), size=5)
    np.testing.assert_array_equal(a.act(obs, prefs), b.act(obs, prefs))
    np.testing.assert_array_equal(a.policy_ids(prefs), b.policy_ids(prefs))


def test_act_picks_the_archived_policy_maximising_the_scalarised_value(handle_factory):
    algo, _ = _make(handle_factory)
    prefs = np.array([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]])
    assert algo.policy_ids(prefs).tolist()[:2] == [-2, -1]  # before any evaluation: the slot weights
    payload = {"model": algo.slots[0].model.state_dict(), "obs_rms": algo.slots[0].obs_rms.state_dict()}
    algo.archive.add(10, [3.0, 0.0], payload)
    algo.archive.add(11, [0.0, 2.0], payload)
    algo.archive.add(12, [2.0, 1.5], payload)
    assert algo.policy_ids(prefs).tolist() == [10, 11, 12]
    gens = [s.act_gen.get_state() for s in algo.slots]
    out = algo.act(np.zeros((3, 2), np.float32), prefs)
    assert out.shape == (3, 1) and math.isfinite(float(out.sum()))
    assert all(torch.equal(g, s.act_gen.get_state()) for g, s in zip(gens, algo.slots, strict=True))


def test_discrete_envs_are_refused(handle_factory):
    with pytest.raises(ValueError, match="continuous"):
        PGMORL(PGMORL.Config(**TINY), handle_factory("dst"), seeds=SeedBundle(0))
