"""CAPQL and Envelope: construction, short training, act, exact resumption, config switches, presets."""

from __future__ import annotations

import copy
import dataclasses

import numpy as np
import pytest
import torch

from morlbench import checkpoint, configs, registry
from morlbench.algorithms.capql import CAPQL
from morlbench.algorithms.envelope import Envelope
from morlbench.core import config as cfgmod
from morlbench.core import weights
from morlbench.core.buffers import ReplayBuffer, Transitions
from morlbench.core.per import PrioritizedReplayBuffer
from morlbench.core.seeding import SeedBundle

TINY_CAPQL = {
    "hidden": (16, 16), "batch_size": 16, "learning_starts": 50, "buffer_size": 5000, "log_every": 40,
}
TINY_ENVELOPE = {
    "hidden": (16, 16), "batch_size": 16, "learning_starts": 30, "buffer_size": 5000, "log_every": 40,
    "target_update_every": 20,
}
CASES = [
    (CAPQL, TINY_CAPQL, "mo-mountaincarcontinuous-v0"),
    (Envelope, TINY_ENVELOPE, "dst"),
    (Envelope, {**TINY_ENVELOPE, "homotopy_decay_steps": 200}, "fruit-tree"),
]


def _logged(gen) -> list[dict]:
    """The diagnostics a train() generator yields, without the empty safe-point yields."""
    return [d for d in gen if d]


def _make(handle_factory, cls, overrides, env, *, torch_seed=0, allowance=200):
    torch.manual_seed(torch_seed)
    handle = handle_factory(env, allowance=allowance)
    return cls(cls.Config(**overrides), handle, seeds=SeedBundle(7)), handle


def _nets(algo) -> dict[str, torch.Tensor]:
    mods = ("actor", "critic", "critic_target") if isinstance(algo, CAPQL) else ("q", "q_target")
    return {f"{m}.{k}": v for m in mods for k, v in getattr(algo, m).state_dict().items()}


def _same_buffers(a: ReplayBuffer, b: ReplayBuffer) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(
        np.array_equal(sa[k], sb[k]) if isinstance(sa[k], np.ndarray) else sa[k] == sb[k] for k in sa
    )


def _obs_batch(algo, n=8):
    rng = np.random.default_rng(0)
    obs = rng.normal(size=(n, *algo.info.obs_shape)).astype(np.float32)
    return obs, rng.dirichlet(np.ones(algo.info.reward_dim), size=n).astype(np.float32)


@pytest.mark.parametrize(("cls", "overrides", "env"), CASES)
def test_train_takes_exactly_the_budget_and_acts_in_bounds(handle_factory, cls, overrides, env):
    algo, handle = _make(handle_factory, cls, overrides, env)
    diags = _logged(algo.train(200))
    assert handle.counter.steps == 200 and algo.steps == 200
    assert list(algo.train(200)) == [] and handle.counter.steps == 200
    assert len(diags) == 200 // overrides["log_every"]
    assert diags[-1]["train/updates"] == 200 - overrides["learning_starts"] + 1
    assert all(np.isfinite(v) for d in diags for v in d.values())
    obs, prefs = _obs_batch(algo)
    actions = algo.act(obs, prefs)
    if cls is CAPQL:
        assert actions.shape == (8, algo.info.action_dim)
        assert (actions >= algo.info.action_low).all() and (actions <= algo.info.action_high).all()
    else:
        assert actions.shape == (8,) and actions.dtype.kind == "i"
        assert ((actions >= 0) & (actions < algo.info.action_dim)).all()
    assert np.array_equal(actions, algo.act(obs, prefs))  # greedy: deterministic


@pytest.mark.parametrize(("cls", "overrides", "env"), CASES)
def test_state_dict_round_trip_continues_identically(handle_factory, cls, overrides, env):
    a, ha = _make(handle_factory, cls, overrides, env)
    gen = a.train(200)
    while a.steps < 80:  # stop at a yield mid-training (step 80, mid-episode on mountain car)
        next(gen)
    state = checkpoint.loads(checkpoint.dumps(a.state_dict()))  # through the checkpoint codec
    b, hb = _make(handle_factory, cls, overrides, env, torch_seed=123)  # different init, overwritten
    hb.counter.load_state_dict(ha.counter.state_dict())
    b.load_state_dict(state)
    rest_a, rest_b = list(gen), list(b.train(200))  # the same yields, safe points included
    assert rest_a == rest_b and hb.counter.steps == ha.counter.steps == 200
    na, nb = _nets(a), _nets(b)
    assert na.keys() == nb.keys() and all(torch.equal(na[k], nb[k]) for k in na)
    assert _same_buffers(a.buffer, b.buffer)
    obs, prefs = _obs_batch(a)
    assert np.array_equal(a.act(obs, prefs), b.act(obs, prefs))


@pytest.mark.parametrize(("cls", "overrides", "env"), CASES[:2])
def test_act_does_not_advance_training_streams(handle_factory, cls, overrides, env):
    a, _ = _make(handle_factory, cls, overrides, env)
    b, _ = _make(handle_factory, cls, overrides, env)
    list(a.train(100))
    list(b.train(100))
    a.act(*_obs_batch(a, 64))
    list(a.train(160))
    list(b.train(160))
    na, nb = _nets(a), _nets(b)
    assert all(torch.equal(na[k], nb[k]) for k in na)


def test_capql_weight_samplers_and_switches(handle_factory):
    cone, _ = _make(handle_factory, CAPQL, TINY_CAPQL, "mo-mountaincarcontinuous-v0")
    list(cone.train(150))
    w = cone.buffer.pref[: len(cone.buffer)]
    # Resampled every step, within the 22.5° cone: w₁ ∈ [0.29, 0.71] for two objectives.
    assert len(np.unique(w[:, 0])) == 150 and w[:, 0].min() > 0.29 and w[:, 0].max() < 0.71
    uniform, _ = _make(handle_factory, CAPQL, {**TINY_CAPQL, "weight_sampler": "dirichlet"},
                       "mo-mountaincarcontinuous-v0")
    list(uniform.train(150))
    w = uniform.buffer.pref[: len(uniform.buffer)]
    assert w[:, 0].min() < 0.1 and w[:, 0].max() > 0.9 and np.allclose(w.sum(axis=1), 1.0, atol=1e-6)
    mean, _ = _make(handle_factory, CAPQL, {**TINY_CAPQL, "explore": "mean", "n_critics": 3,
                                            "update_every": 2, "gradient_updates": 3},
                    "mo-mountaincarcontinuous-v0")
    diags = _logged(mean.train(120))
    assert diags[-1]["train/updates"] == 3 * len(range(50, 121, 2))
    assert len(mean.critic.nets) == 3


def test_envelope_schedules_and_replay_switches(handle_factory):
    algo, _ = _make(handle_factory, Envelope, {**TINY_ENVELOPE, "homotopy_decay_steps": 100,
                                               "epsilon_start": 1.0, "epsilon_end": 0.1,
                                               "epsilon_decay_steps": 200}, "dst")
    assert algo.homotopy_lambda() == 0.0 and algo.epsilon() == 1.0
    diags = _logged(algo.train(130))
    assert algo.homotopy_lambda() == pytest.approx(1.0) and algo.epsilon() == pytest.approx(1.0 - 0.9 * 0.5)
    assert diags[1]["train/homotopy_lambda"] == pytest.approx(0.5)  # step 80
    assert isinstance(algo.buffer, PrioritizedReplayBuffer)
    assert len(np.unique(algo.buffer.priorities())) > 10  # priorities were updated
    fixed, _ = _make(handle_factory, Envelope, {**TINY_ENVELOPE, "per_offset": "fixed"}, "dst")
    list(fixed.train(100))
    assert fixed.buffer.priorities().min() < 0.01  # (|wᵀδ| + 1e-5)^0.6 can be small; running max cannot
    uniform, _ = _make(handle_factory, Envelope, {**TINY_ENVELOPE, "per": False}, "dst")
    list(uniform.train(100))
    assert type(uniform.buffer) is ReplayBuffer
    assert Envelope(Envelope.Config(), handle_factory("dst"), seeds=SeedBundle(0)).homotopy_lambda() == 0.0


@pytest.mark.parametrize(
    ("cls", "bad"),
    [
        (CAPQL, {"batch_size": 0}), (CAPQL, {"alpha": -0.1}), (CAPQL, {"angle_deg": 90.0}),
        (CAPQL, {"hidden": ()}), (Envelope, {"num_sample_w": 0}), (Envelope, {"homotopy_decay_steps": 0}),
        (Envelope, {"epsilon_start": 1.5}), (Envelope, {"max_grad_norm": 0.0}),
    ],
)
def test_config_rejects_bad_values(cls, bad):
    with pytest.raises(ValueError):
        cls.Config(**bad)


def test_config_switches_are_typed():
    with pytest.raises(cfgmod.ConfigError):
        cfgmod.replace(CAPQL.Config(), {"weight_sampler": "uniform"})
    with pytest.raises(cfgmod.ConfigError):
        cfgmod.replace(Envelope.Config(), {"per_offset": "max"})
    cfg = cfgmod.replace(Envelope.Config(), {"homotopy_decay_steps": "none", "max_grad_norm": "none"})
    assert cfg.homotopy_decay_steps is None and cfg.max_grad_norm is None
    for cls in (CAPQL, Envelope):
        docs = cfgmod.field_docs(cls.Config)
        assert all(docs.get(f.name) for f in dataclasses.fields(cls.Config)), "every field has a docstring"


def test_registry_and_presets():
    for name, cls in (("capql", CAPQL), ("envelope", Envelope)):
        assert registry.load(name) is cls and cls.Config.name == name
        assert configs.validate_all(name, cls) == []
    alphas = {"halfcheetah2d": 0.1, "walker2d": 0.05, "hopper3d": 0.2, "ant3d": 0.2,
              "humanoid2d": 0.005, "humanoid5d": 0.005}
    for env, alpha in alphas.items():
        for preset in configs.PRESETS:
            assert configs.resolve(CAPQL, "capql", env, preset, {}).alpha == alpha
    paper = configs.resolve(CAPQL, "capql", "walker2d", "paper", {})
    assert (paper.batch_size, paper.hidden, paper.lr) == (256, (256, 256), 3e-4)
    assert (paper.tau, paper.gamma, paper.learning_starts) == (0.005, 0.99, 1000)
    assert configs.resolve(CAPQL, "capql", "hopper3d", "cpu", {}).hidden == (128, 128)
    env_paper = configs.resolve(Envelope, "envelope", "dst", "paper", {})
    assert env_paper.homotopy_decay_steps == 1_000_000 and env_paper.hidden == (256,) * 4
    assert Envelope.Config().homotopy_decay_steps is None  # morl-baselines' default: pure L_A
    smoke = configs.resolve(Envelope, "envelope", "fruit-tree", "smoke", {})
    assert smoke.learning_starts < 2000
    assert configs.resolve(CAPQL, "capql", "hopper3d", "smoke", {}).learning_starts < 2000


# ---------------------------------------------------------------------------- the updates, by hand
# Stubbed networks of known outputs replace the MLPs; the algorithm's own ``update`` (and Envelope's
# ``_learn``) runs unchanged, with SGD(lr = 1) so each parameter moves by exactly minus its gradient.


def _t(x) -> torch.Tensor:
    return torch.as_tensor(x, dtype=torch.float32)


class _StubActor(torch.nn.Module):
    """π with known outputs: a = 0.1·s₀ (one action dim), log π(a | s) = s₀ + 0.5 + p, p = 0 at start."""

    def __init__(self) -> None:
        super().__init__()
        self.p = torch.nn.Parameter(torch.zeros(()))

    def sample(self, obs, pref, generator):
        return 0.1 * obs[:, :1], obs[:, 0] + 0.5 + self.p


class _StubCritic(torch.nn.Module):
    """Q_k(s, a, w) = table[k] + (s₀ + 10·a₀) + p for the two batch rows; ``table`` is (K=2, n=2, d=2)."""

    def __init__(self, table) -> None:
        super().__init__()
        self.register_buffer("table", _t(table))
        self.p = torch.nn.Parameter(torch.zeros(()))

    def forward(self, obs, action, pref):
        return self.table + (obs[:, :1] + 10.0 * action[:, :1]) + self.p


def test_capql_update_matches_a_hand_computed_target_and_losses(handle_factory):
    algo, _ = _make(handle_factory, CAPQL, {**TINY_CAPQL, "alpha": 0.2, "gamma": 0.5, "tau": 0.25},
                    "mo-mountaincarcontinuous-v0")
    algo.actor = _StubActor()
    algo.critic = _StubCritic([[[2, 2], [0, 1]], [[3, 1], [1, 0]]])
    algo.critic_target = _StubCritic([[[1, 5], [4, 0]], [[3, 2], [2, 6]]])
    algo.actor_opt = torch.optim.SGD(algo.actor.parameters(), lr=1.0)
    algo.critic_opt = torch.optim.SGD(algo.critic.parameters(), lr=1.0)
    batch = Transitions(
        obs=_t([[0, 0], [1, 0]]), action=_t([[0.2], [-0.1]]), reward=_t([[1, 0], [0, 1]]),
        next_obs=_t([[1, 0], [2, 0]]), terminated=_t([0, 1]), pref=_t([[0.5, 0.5], [0.25, 0.75]]),
    )
    diag = algo.update(batch)
    # Target: a' = 0.1·s'₀ = [0.1, 0.2], log π' = s'₀ + 0.5 = [1.5, 2.5], shift s'₀ + 10a' = [2, 4]:
    #   Q̄₁ = [[3, 7], [8, 4]], Q̄₂ = [[5, 4], [6, 10]]; min per objective [[3, 4], [6, 4]]
    #   (the max would be [[5, 7], [8, 10]]; the min-wᵀQ twin [[5, 4], [8, 4]]);
    #   y = r + γ(1 − done)(min − α log π') = [[1 + .5·2.7, .5·3.7], [0, 1]] = [[2.35, 1.85], [0, 1]].
    # Critic at the stored actions, shift s₀ + 10a = [2, 0]: Q₁ = [[4, 4], [0, 1]], Q₂ = [[5, 3], [1, 0]];
    #   Q − y = [[1.65, 2.15], [0, 0]] and [[2.65, 1.15], [1, −1]] -> mean square 17.69 / 8.
    assert diag["train/critic_loss"] == pytest.approx(17.69 / 8, rel=1e-6)
    #   dL/dp = mean 2(Q − y) = 2·7.6/8 = 1.9, so SGD(lr 1) moves the critic's p to −1.9.
    assert algo.critic.p.item() == pytest.approx(-1.9, rel=1e-6)
    # Actor, on the *updated* critic: a = 0.1·s₀ = [0, 0.1], log π = [0.5, 1.5], shift [0, 2]:
    #   Q₁ = [[.1, .1], [.1, 1.1]], Q₂ = [[1.1, −.9], [1.1, .1]]; min [[.1, −.9], [.1, .1]];
    #   wᵀmin = [−0.4, 0.1]; loss = mean(α log π − wᵀmin) = mean(0.1 + 0.4, 0.3 − 0.1) = 0.35.
    assert diag["train/actor_loss"] == pytest.approx(0.35, rel=1e-6)
    assert diag["train/log_prob"] == pytest.approx(1.0, rel=1e-6)
    assert algo.actor.p.item() == pytest.approx(-0.2, rel=1e-6)  # d/dp mean(α log π) = α
    # Polyak step after the update: p̄ = (1 − τ)·0 + τ·(−1.9).
    assert algo.critic_target.p.item() == pytest.approx(-0.475, rel=1e-6)
    assert algo.updates == 1


class _StubQ(torch.nn.Module):
    """Q(s, w)[a] = gain[a] @ w + offset[a] + s₀·slope[a] + p, shape (…, A, d); gain is (A, d, d)."""

    def __init__(self, gain, offset, slope) -> None:
        super().__init__()
        for name, value in (("gain", gain), ("offset", offset), ("slope", slope)):
            self.register_buffer(name, _t(value))
        self.p = torch.nn.Parameter(torch.zeros(()))

    def forward(self, obs, pref):
        q_w = torch.einsum("adk,...k->...ad", self.gain, pref)
        return q_w + self.offset + obs[..., :1].unsqueeze(-1) * self.slope + self.p

    def value(self, s: np.ndarray, a: int, w: np.ndarray) -> np.ndarray:
        g, o, sl = (getattr(self, k).numpy().astype(np.float64) for k in ("gain", "offset", "slope"))
        return g[a] @ w + o[a] + s[0] * sl[a] + float(self.p.item())


# Action 0's value grows with the *other* objective's weight, so the envelope over W' can prefer
# another candidate than the row's own w (asserted below).
_ONLINE = ([[[0, 4], [0, 0]], [[0, 0], [1, 0]], [[1, 0], [0, 1]], [[0, 0], [0, 0]]],
           [[0, 0], [1, -1], [-1, 1], [0.5, 0.5]],
           [[1, 0], [0, 1], [0.5, 0.5], [-1, -1]])
_TARGET = ([[[1, 0], [0, 1]], [[0, 0], [0, 0]], [[2, 0], [0, 0]], [[0, 0], [3, 0]]],
           [[1, 0], [0, 1], [0, 0], [-1, 2]],
           [[0, 1], [1, 0], [1, 1], [0, 0]])


def _envelope_reference(online, target, s, a, r, s2, done, cands, gamma, lam):
    """Envelope's loss, TD errors and dL/dp, written out with loops (Yang et al. 2019)."""
    rows, picks = [], []  # row k·B + i: transition i with candidate w_k
    for k, w in enumerate(cands):
        for i in range(len(s)):
            best = max(((float(w @ online.value(s2[i], b, w2)), b, j) for j, w2 in enumerate(cands)
                        for b in range(4)), key=lambda x: x[0])  # first maximum on ties, like argmax
            _, b_star, j_star = best
            picks.append((k, j_star))
            y = r[i] + gamma * (1.0 - done[i]) * target.value(s2[i], b_star, cands[j_star])
            rows.append((w, online.value(s[i], int(a[i]), w) - y))
    diff = np.array([d for _, d in rows])
    wdiff = np.array([w @ d for w, d in rows])
    loss = (1 - lam) * np.mean(diff**2) + (lam * np.mean(wdiff**2) if lam > 0 else 0.0)
    grad = (1 - lam) * 2 * np.mean(diff) + (lam * 2 * np.mean(wdiff * np.array([w.sum() for w, _ in rows]))
                                            if lam > 0 else 0.0)
    return loss, wdiff[: len(s)], grad, picks


def test_envelope_learn_matches_the_envelope_target_by_hand(handle_factory):
    overrides = {**TINY_ENVELOPE, "batch_size": 3, "num_sample_w": 2, "gamma": 0.9, "max_grad_norm": None,
                 "learning_starts": 0, "homotopy_decay_steps": 10, "per_alpha": 0.5}
    algo, _ = _make(handle_factory, Envelope, overrides, "dst")
    algo.q, algo.q_target = _StubQ(*_ONLINE), _StubQ(*_TARGET)
    algo.opt = torch.optim.SGD(algo.q.parameters(), lr=1.0)
    algo.steps = 5  # λ_h = 5/10
    s = np.array([[0, 1], [2, 3], [1, 0]], np.float32)
    a = np.array([0, 2, 3])
    r = np.array([[0, -1], [5, -1], [1, -1]], np.float32)
    s2 = np.array([[1, 1], [3, 3], [2, 0]], np.float32)
    done = np.array([0.0, 1.0, 0.0])
    algo.buffer.max_priority = 0.5  # as after earlier updates: the running-max offset is not per_min_priority
    for i in range(3):
        algo.buffer.add(s[i], a[i], r[i], s2[i], bool(done[i]))
    pref_rng = copy.deepcopy(algo.pref_rng)  # the candidates W' _learn will draw
    sampled = []
    real_indices = algo.buffer.indices
    algo.buffer.indices = lambda n: sampled.append(real_indices(n)) or sampled[-1]
    max_priority = algo.buffer.max_priority
    algo._learn()
    idx = sampled[0]
    cands = weights.abs_normal(pref_rng, 2, 2).astype(np.float32).astype(np.float64)
    loss, td, grad, picks = _envelope_reference(_StubQ(*_ONLINE), _StubQ(*_TARGET), s[idx], a[idx], r[idx],
                                                s2[idx], done[idx], cands, 0.9, 0.5)
    # The case is sensitive: for some row the envelope's w* is another candidate than the row's own w.
    assert any(k != j for k, j in picks), picks
    assert algo._window[1] == 1 and algo._window[0] == pytest.approx(loss, rel=1e-5)
    assert algo.q.p.item() == pytest.approx(-grad, rel=1e-5, abs=1e-6)
    # PER: priority (|wᵀ(Q − y)| of the first copy + running max)^α at the sampled slots.
    assert max_priority == 0.5
    expected = (np.abs(td) + max_priority) ** 0.5
    np.testing.assert_allclose(algo.buffer.priorities()[idx], expected, rtol=1e-5)


def test_envelope_update_vector_loss_only_without_homotopy(handle_factory):
    overrides = {**TINY_ENVELOPE, "batch_size": 2, "num_sample_w": 2, "gamma": 0.5, "max_grad_norm": None}
    algo, _ = _make(handle_factory, Envelope, overrides, "dst")
    algo.q, algo.q_target = _StubQ(*_ONLINE), _StubQ(*_TARGET)
    algo.opt = torch.optim.SGD(algo.q.parameters(), lr=1.0)
    s, a = np.array([[0, 1], [2, 0]], np.float32), np.array([1, 3])
    r, s2, done = np.array([[1, -1], [0, -1]], np.float32), np.array([[1, 1], [3, 0]], np.float32), np.zeros(2)
    cands = np.array([[0.8, 0.2], [0.3, 0.7]])
    batch = Transitions(_t(s), torch.as_tensor(a), _t(r), _t(s2), _t(done))
    for lam in (0.0, 1.0):
        algo.q.p.data.zero_()
        loss, td = algo.update(batch, _t(cands), lam)
        ref_loss, ref_td, ref_grad, picks = _envelope_reference(_StubQ(*_ONLINE), _StubQ(*_TARGET), s, a, r, s2, done,
                                                         cands, 0.5, lam)
        assert loss == pytest.approx(ref_loss, rel=1e-5)
        np.testing.assert_allclose(td, ref_td, rtol=1e-5, atol=1e-6)
        assert algo.q.p.item() == pytest.approx(-ref_grad, rel=1e-5, abs=1e-6)
        assert any(k != j for k, j in picks), picks
