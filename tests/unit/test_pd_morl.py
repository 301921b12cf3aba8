"""PD-MORL: the angle term and the cosine-weighted discrete target checked by hand through the
algorithm's own update code (stub networks with known outputs), the RBF interpolator on DST, HER
relabelling, the exploration-grid split, budget exactness with 10 copies, bit-identical resume."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import nn

from morlbench import checkpoint, configs
from morlbench.algorithms import pd_morl
from morlbench.algorithms.pd_morl import PDMORL
from morlbench.core import weights
from morlbench.core.buffers import Transitions
from morlbench.core.protocol import BudgetExceeded
from morlbench.core.seeding import SeedBundle

CONT = "mo-mountaincarcontinuous-v0"
TINY = {"hidden": (16, 16), "batch_size": 8, "buffer_size": 5000, "random_steps": 30, "learning_starts": 40,
        "log_every": 50}
ACOS_MAX_DEG = math.degrees(math.acos(0.9999))  # 0.810°: the clamp's floor


def make(handle_factory, env, *, allowance=10**9, seed=3, **overrides):
    torch.manual_seed(0)
    handle = handle_factory(env, allowance=allowance)
    return PDMORL(PDMORL.Config(**{**TINY, **overrides}), handle, seeds=SeedBundle(seed)), handle


class FixedCritic(nn.Module):
    def __init__(self, q):
        super().__init__()
        self.q = q

    def forward(self, obs, action, pref=None):
        return self.q


class FixedActor(nn.Module):
    def __init__(self, n, m=1):
        super().__init__()
        self.low, self.high = -torch.ones(m), torch.ones(m)
        self.scale, self.bias = torch.ones(m), torch.zeros(m)
        self.n, self.m = n, m

    def forward(self, obs, pref=None):
        return torch.zeros(len(obs), self.m)


class FixedQ(nn.Module):
    def __init__(self, table):
        super().__init__()
        self.table = table

    def forward(self, obs, pref):
        return self.table


def _batch(n, obs_dim, action, reward, terminated, pref):
    return Transitions(torch.zeros(n, obs_dim), action, torch.tensor(reward), torch.zeros(n, obs_dim),
                       torch.tensor(terminated), torch.tensor(pref))


# -- continuous: the angle term ---------------------------------------------------------------------
def test_critic_objective_angle_term_in_degrees_by_hand(handle_factory):
    algo, _ = make(handle_factory, CONT)
    assert algo.interp is None  # identity on a continuous task without a known front
    q = torch.tensor([[[1.0, 0.0], [0.0, 1.0]],     # twin 0
                      [[1.0, 1.0], [-1.0, 0.0]]])   # twin 1
    q_next = torch.tensor([[[5.0, 5.0], [2.0, 0.0]],
                           [[3.0, 9.0], [1.0, 7.0]]])
    algo.critic, algo.critic_target, algo.actor_target = FixedCritic(q), FixedCritic(q_next), FixedActor(2)
    batch = _batch(2, 2, torch.zeros(2, 1), [[1.0, 1.0], [0.0, 0.0]], [1.0, 0.0], [[1.0, 0.0], [1.0, 0.0]])
    loss, diag = algo.critic_objective(batch)
    # y: row 0 terminal -> r; row 1: w = (1, 0) keeps twin 1's (1, 7) -> 0.995·(1, 7)
    y = [[1.0, 1.0], [0.995, 6.965]]

    def huber(x):
        return 0.5 * x * x if abs(x) < 1 else abs(x) - 0.5

    flat_y = [v for row in y for v in row]
    td0 = sum(huber(a - b) for a, b in zip([1, 0, 0, 1], flat_y, strict=True)) / 4
    td1 = sum(huber(a - b) for a, b in zip([1, 1, -1, 0], flat_y, strict=True)) / 4
    # angles to w = (1, 0): (1, 0) -> clamp 0.9999 -> 0.81°; (0, 1) -> 90°; (1, 1) -> 45°; (-1, 0) -> clamp 0 -> 90°
    angle0, angle1 = (ACOS_MAX_DEG + 90.0) / 2, (45.0 + 90.0) / 2
    assert loss.item() == pytest.approx(td0 + td1 + angle0 + angle1, rel=1e-5)
    assert diag["train/angle_deg"] == pytest.approx((angle0 + angle1) / 2, rel=1e-5)
    assert diag["train/critic_td"] == pytest.approx(td0 + td1, rel=1e-5)


def test_actor_objective_by_hand(handle_factory):
    algo, _ = make(handle_factory, CONT)
    q = torch.tensor([[[1.0, 0.0], [0.0, 1.0]], [[9.0, 9.0], [9.0, 9.0]]])
    algo.critic, algo.actor = FixedCritic(q), FixedActor(2)
    pref = torch.tensor([[1.0, 0.0], [1.0, 0.0]])
    loss = algo.actor_objective(torch.zeros(2, 2), pref)
    # only twin 0: −mean wᵀQ_1 = −(1 + 0)/2; c_act = 10 times its mean angle
    assert loss.item() == pytest.approx(-0.5 + 10.0 * (ACOS_MAX_DEG + 90.0) / 2, rel=1e-5)


def test_identity_angle_has_no_gradient_where_the_cosine_is_negative():
    # pitfall of I(w) = w with a negative objective: cos ≤ 0 clamps to 0, the angle is 90° and flat
    q = torch.tensor([[0.5, -2.0]], requires_grad=True)
    angle = pd_morl.angle_deg(q, torch.tensor([[0.5, 0.5]]))
    angle.sum().backward()
    assert angle.item() == pytest.approx(90.0)
    assert torch.all(q.grad == 0)
    q2 = torch.tensor([[2.0, 1.0]], requires_grad=True)
    pd_morl.angle_deg(q2, torch.tensor([[0.5, 0.5]])).sum().backward()
    assert torch.any(q2.grad != 0)


# -- discrete: the cosine-weighted target ------------------------------------------------------------
TABLE = torch.tensor([[[10.0, -8.0], [1.0, 0.5], [-1.0, -1.0], [0.2, 0.2]]])  # (1, A = 4, d = 2)


def _cos(u, v):
    return (u[0] * v[0] + u[1] * v[1]) / math.hypot(*u) / math.hypot(*v)


def test_discrete_target_picks_the_cosine_weighted_action_by_hand(handle_factory):
    algo, _ = make(handle_factory, "dst", interpolator="identity")
    assert algo.shift is None and algo.interp is None
    algo.q_target = FixedQ(TABLE)
    w = (0.5, 0.5)
    rows = [tuple(a) for a in TABLE[0].tolist()]
    scores = [max(0.0, min(0.9999, _cos(w, a))) * (w[0] * a[0] + w[1] * a[1]) for a in rows]
    assert int(np.argmax(scores)) == 1  # 0.711 for (1, 0.5); plain argmax wᵀQ would take action 0
    y = algo.discrete_target(torch.tensor([[1.0, -1.0]]), torch.zeros(1, 2), torch.tensor([0.0]), torch.tensor([w]))
    torch.testing.assert_close(y, torch.tensor([[1.0 + 0.99 * 1.0, -1.0 + 0.99 * 0.5]]))
    # terminal: y = r
    y = algo.discrete_target(torch.tensor([[1.0, -1.0]]), torch.zeros(1, 2), torch.tensor([1.0]), torch.tensor([w]))
    torch.testing.assert_close(y, torch.tensor([[1.0, -1.0]]))
    # DST's +19 on time before the cosine (not in the scalarisation) moves the choice to action 0
    algo.shift = torch.tensor([0.0, 19.0])
    scores = [max(0.0, min(0.9999, _cos(w, (a[0], a[1] + 19)))) * (w[0] * a[0] + w[1] * a[1]) for a in rows]
    assert int(np.argmax(scores)) == 0
    y = algo.discrete_target(torch.tensor([[0.0, 0.0]]), torch.zeros(1, 2), torch.tensor([0.0]), torch.tensor([w]))
    torch.testing.assert_close(y, torch.tensor([[0.99 * 10.0, 0.99 * -8.0]]))


def test_cosine_weighted_target_scalarises_the_unshifted_q(handle_factory):
    algo, _ = make(handle_factory, "dst", interpolator="identity", cosine_shift=(0.0, 19.0))
    table = torch.tensor([[[10.5, -8.5], [20.125, -16.125], [-5.0, -30.0], [-1.0, -25.0]]])
    algo.q_target = FixedQ(table)
    w = (0.5, 0.5)
    rows = [tuple(a) for a in table[0].tolist()]
    cos = [max(0.0, min(0.9999, _cos(w, (a[0], a[1] + 19)))) for a in rows]  # 0.9999, 0.800, 0, 0
    right = [c * (w[0] * a[0] + w[1] * a[1]) for c, a in zip(cos, rows, strict=True)]  # 1.0, 1.6, 0, 0
    wrong = [c * (w[0] * a[0] + w[1] * (a[1] + 19)) for c, a in zip(cos, rows, strict=True)]  # 10.5, 9.2
    assert int(np.argmax(right)) == 1 and int(np.argmax(wrong)) == 0
    y = algo.discrete_target(torch.zeros(1, 2), torch.zeros(1, 2), torch.tensor([0.0]), torch.tensor([w]))
    torch.testing.assert_close(y, 0.99 * table[:, 1])


def test_discrete_loss_is_smooth_l1_on_the_taken_action(handle_factory):
    algo, _ = make(handle_factory, "dst", interpolator="identity")
    algo.q_target = FixedQ(TABLE)
    algo.q = FixedQ(torch.tensor([[[0.0, 0.0], [0.0, 0.0], [3.0, 1.0], [0.0, 0.0]]]))
    batch = _batch(1, 2, torch.tensor([2]), [[1.0, -1.0]], [0.0], [[0.5, 0.5]])
    y = (1.0 + 0.99, -1.0 + 0.495)  # action 1 of TABLE, as above
    diffs = (3.0 - y[0], 1.0 - y[1])
    expected = sum(0.5 * x * x if abs(x) < 1 else abs(x) - 0.5 for x in diffs) / 2
    assert algo.discrete_loss(batch).item() == pytest.approx(expected, rel=1e-5)


def test_cosine_weighted_actions_all_clamped_takes_the_first():
    q = torch.tensor([[[-1.0, -1.0], [-2.0, -3.0]]])
    w = torch.tensor([[0.5, 0.5]])
    assert pd_morl.cosine_weighted_actions(q, w, w).tolist() == [0]


def test_rbf_interpolator_on_dst_matches_the_discounted_shifted_front(handle_factory):
    algo, _ = make(handle_factory, "dst", cosine_shift=(0.0, 19.0))
    assert isinstance(algo.interp, pd_morl.RBFDirection)
    g = 0.99

    def unit(x, t):  # treasure x reached after t steps, discounted, time shifted by +19
        v = np.array([x * g ** (t - 1), 19.0 - (1 - g**t) / (1 - g)])
        return v / np.linalg.norm(v)

    # keys e_1, e_2, (0.5, 0.5): the best points are 23.7 @ 19 steps, 0.7 @ 1, and 14 @ 7 (discounted)
    keys = torch.tensor([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5]])
    expected = np.stack([unit(23.7, 19), unit(0.7, 1), unit(14.0, 7)])
    np.testing.assert_allclose(algo.direction(keys).numpy(), expected, rtol=1e-5)
    between = algo.direction(torch.tensor([[0.75, 0.25]])).numpy()[0]
    assert expected[2, 1] > between[1] > expected[0, 1]
    ftn, _ = make(handle_factory, "fruit-tree")
    assert ftn.interp is not None and ftn.interp.keys.shape == (7, 6)
    with pytest.raises(ValueError, match="known Pareto front"):
        make(handle_factory, CONT, interpolator="rbf")
    with pytest.raises(ValueError, match="cosine_shift"):
        make(handle_factory, "dst", cosine_shift=(1.0,))


# -- collection: HER, preferences, budget --------------------------------------------------------
def test_her_copies_after_the_random_phase(handle_factory):
    algo, _ = make(handle_factory, "dst", random_steps=20, learning_starts=10**9, num_her=3)
    for _ in algo.train(40):
        pass
    buf = algo.buffer
    assert len(buf) == 20 + 20 * 4 and algo.updates == 0
    rng = SeedBundle(3).numpy("her")
    for j in range(20):
        rows = slice(20 + 4 * j, 24 + 4 * j)
        for field in (buf.obs, buf.action, buf.reward, buf.next_obs, buf.terminated):
            assert np.all(field[rows] == field[rows][0])
        np.testing.assert_array_equal(buf.pref[rows][1:], pd_morl.relabel_prefs(rng, 2, 3))
    relabels = buf.pref[20:100].reshape(20, 4, 2)[:, 1:].reshape(-1, 2)
    assert np.all(relabels >= 0) and np.allclose(relabels.sum(axis=1), 1.0, atol=2e-3)
    np.testing.assert_array_equal(relabels, np.round(relabels.astype(np.float64), 3).astype(np.float32))


def test_grid_split_keeps_every_lattice_point():
    parts = pd_morl.exploration_slices(2, 10, 0.001)
    assert [len(p) for p in parts] == [101] + [100] * 9
    grid = np.concatenate(parts)
    ticks = np.round(grid * 1000)
    assert np.allclose(grid * 1000, ticks) and np.all(ticks.sum(axis=1) == 1000)
    assert len(np.unique(ticks, axis=0)) == 1001  # all 1001 points, none dropped, none shared
    assert np.all(np.diff(grid[:, 0]) > 0)  # contiguous slices in lexicographic order
    np.testing.assert_array_equal(grid[0], [0.0, 1.0])
    np.testing.assert_array_equal(grid[-1], [1.0, 0.0])
    assert all(len(p) == 0 for p in pd_morl.exploration_slices(3, 10, 0.001))


def test_each_copy_explores_its_own_slice(handle_factory):
    algo, _ = make(handle_factory, "dst", learning_starts=10**9)
    seen = [set() for _ in range(10)]
    gen = algo.train(600)
    for _ in gen:
        for i in range(10):
            seen[i].add(tuple(algo.prefs[i].tolist()))
    for i, part in enumerate(algo.slices):
        allowed = {tuple(np.float32(np.round(w, 3)).tolist()) for w in part}
        assert seen[i] <= allowed and len(seen[i]) > 1
    ftn, _ = make(handle_factory, "fruit-tree", learning_starts=10**9)
    for _ in ftn.train(60):
        pass
    assert np.allclose(ftn.prefs.sum(axis=1), 1.0, atol=5e-3) and len(np.unique(ftn.prefs, axis=0)) == 10


def test_budget_exact_with_ten_copies(handle_factory):
    algo, handle = make(handle_factory, "dst", allowance=503)
    assert algo.envs.num_envs == 10
    yields = sum(1 for _ in algo.train(503))
    assert handle.counter.steps == algo.steps == 503
    assert yields >= algo.updates > 0 and algo.pending == 0  # a safe point after every gradient step
    handle.counter.allowance = 510
    for _ in algo.train(510):
        pass
    assert handle.counter.steps == 510
    handle.counter.allowance = 515
    with pytest.raises(BudgetExceeded):
        for _ in algo.train(520):
            pass


@pytest.mark.parametrize("env", ["dst", CONT])
def test_resume_mid_updates_is_bit_identical(handle_factory, env):
    a, ha = make(handle_factory, env, policy_freq=2)
    for _ in a.train(300):
        if a.steps >= 120 and a.pending > 0:
            break
    assert 0 < a.pending < 10
    state = checkpoint.loads(checkpoint.dumps(a.state_dict()))
    b, hb = make(handle_factory, env, policy_freq=2, seed=3)
    b.load_state_dict(state)
    hb.counter.steps = ha.counter.steps
    da, db = list(a.train(260)), list(b.train(260))
    assert da == db and any(da)
    for (name, pa), (_, pb) in zip(a._modules().items(), b._modules().items(), strict=True):
        if isinstance(pa, nn.Module):
            for x, y in zip(pa.state_dict().values(), pb.state_dict().values(), strict=True):
                assert torch.equal(x, y), name
    obs = np.zeros((4, 2), dtype=np.float32)
    prefs = weights.dirichlet(np.random.default_rng(0), 2, 4).astype(np.float32)
    np.testing.assert_array_equal(a.act(obs, prefs), b.act(obs, prefs))


def test_presets_resolve_by_task():
    cls = PDMORL
    dst = configs.resolve(cls, "pd-morl", "dst", "paper", {})
    assert dst.cosine_shift == (0.0, 19.0) and pd_morl.resolved(dst, True)["hidden"] == (256,) * 4
    assert pd_morl.resolved(configs.resolve(cls, "pd-morl", "fruit-tree", "paper", {}), True)["hidden"] == (512,) * 4
    walker = configs.resolve(cls, "pd-morl", "walker2d", "paper", {})
    assert (walker.expl_noise, walker.policy_noise, walker.policy_freq, walker.lr) == (0.15, 0.25, 10, 3e-4)
    assert pd_morl.resolved(walker, False) == {
        "gamma": 0.995, "batch_size": 256, "hidden": (400, 400), "buffer_size": 2_000_000, "random_steps": 100_000,
        "grid_step": 0.001, "learning_starts": 2 * 256 * 3}
    assert configs.resolve(cls, "pd-morl", "hopper3d", "cpu", {}).policy_freq == 20  # official Hopper delay
    assert configs.resolve(cls, "pd-morl", "hopper3d", "paper", {}).policy_freq == 10  # paper-tuned
    with pytest.raises(ValueError):
        PDMORL.Config(grid_step=0.3)
