"""PCN: the crowding distance, the buffer priorities and the command choice on hand-made buffers,
the command update and the supervised loss by hand (stubbed networks), the per-λ selection, the
exact budget, internal evaluation steps and bit-identical resumption; env-spec command data."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import nn

from morlbench import checkpoint, configs, envs
from morlbench.algorithms.pcn import PCN, crowding_distance, episode_priorities, next_command, returns_to_go
from morlbench.core.seeding import SeedBundle
from morlbench.evaluation import evaluate

TINY = {"hidden": 16, "batch_size": 8, "er_episodes": 3, "step_episodes": 2, "model_updates": 4,
        "buffer_episodes": 8, "eval_commands": 5, "log_every": 25}
CONTINUOUS = "mo-mountaincarcontinuous-v0"


def _make(handle_factory, env="dst", allowance=10**9, seed=3, **overrides):
    torch.manual_seed(0)
    handle = handle_factory(env, allowance=allowance)
    return PCN(PCN.Config(**{**TINY, **overrides}), handle, seeds=SeedBundle(seed)), handle


def _drain(gen) -> list[dict]:
    return [dict(d) for d in gen]


def _episode(algo, returns, length, eid, obs_dim=2):
    """A buffer episode of ``length`` steps whose rewards sum to ``returns`` (all in the last step)."""
    rewards = np.zeros((length, len(returns)), dtype=np.float32)
    rewards[-1] = returns
    return {"obs": np.arange(length * obs_dim, dtype=np.float32).reshape(length, obs_dim),
            "actions": np.arange(length, dtype=np.int64) % 4, "rtg": returns_to_go(rewards, 1.0),
            "step": 10 * (eid + 1), "id": eid}


# -- the buffer ---------------------------------------------------------------------------------
def test_crowding_distance_by_hand():
    pts = np.array([[0.0, 0.0], [1.0, 2.0], [2.0, 1.0], [3.0, 3.0]])
    # per objective (normalised by the range 3): extremes 1, inner points |neighbour gap| = 2/3
    np.testing.assert_allclose(crowding_distance(pts), [2.0, 4 / 3, 4 / 3, 2.0], rtol=1e-7)
    # ties sort stably: of three equal points the first and last of objective 0 are its extremes
    np.testing.assert_allclose(crowding_distance(np.array([[1.0, 0.0], [1.0, 1.0], [1.0, 2.0]])),
                               [1.0 + 1.0, 0.0 + 1.0, 1.0 + 1.0], atol=1e-7)
    np.testing.assert_allclose(crowding_distance(np.array([[5.0, 5.0]])), [2.0])


# Hand-made buffer: e0 (1, −1) and e1 (2, −3) non-dominated, e2 a copy of e0, e3 (0.5, −2) dominated
# (nearest front point e0 at √1.25), e4 (1.5, −3) dominated (nearest e1 at 0.5).
# Crowding (ranges 1.5 and 2): objective 0 sorted e3, e0, e2, e4, e1 -> 1, 1/3, 1/3, 2/3, 1;
# objective 1 sorted e1, e4, e3, e0, e2 -> 1, 1/2, 1, 1/2, 1. Sums: e0 5/6, e1 2, e2 4/3, e3 2, e4 7/6.
HEAP = [(1.0, -1.0), (2.0, -3.0), (1.0, -1.0), (0.5, -2.0), (1.5, -3.0)]
LENGTHS = [3, 5, 4, 2, 6]


@pytest.mark.parametrize(("threshold", "expected"), [
    (0.2, [0.0, 0.0, -1e-5, -math.sqrt(1.25) - 1e-5, -0.5 - 1e-5]),  # nothing crowded
    (1.2, [0.0, 0.0, -1e-5, -math.sqrt(1.25) - 1e-5, 2 * (-0.5 - 1e-5)]),  # e0 (0·2) and e4 crowded
    (1.4, [0.0, 0.0, -2e-5, -math.sqrt(1.25) - 1e-5, 2 * (-0.5 - 1e-5)]),  # and the duplicate e2
])
def test_priorities_by_hand_through_the_command_choice(handle_factory, threshold, expected):
    algo, _ = _make(handle_factory, crowding_threshold=threshold)
    for k, (ret, length) in enumerate(zip(HEAP, LENGTHS, strict=True)):
        algo.add_episode(_episode(algo, ret, length, k))
    assert algo.priorities == [1.0] * 5  # new episodes enter with priority 1
    np.testing.assert_allclose(crowding_distance(np.array(HEAP)), [5 / 6, 2, 4 / 3, 2, 7 / 6], rtol=1e-7)
    algo.choose_command()
    np.testing.assert_allclose(algo.priorities, expected, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(episode_priorities(np.array(HEAP), threshold), expected, rtol=1e-9, atol=1e-12)


def test_command_choice_by_hand(handle_factory):
    algo, _ = _make(handle_factory, er_episodes=3)
    for k, (ret, length) in enumerate(zip(HEAP, LENGTHS, strict=True)):
        algo.add_episode(_episode(algo, ret, length, k))
    rng = np.random.Generator(np.random.PCG64())
    rng.bit_generator.state = algo.command_rng.bit_generator.state
    desired, horizon = algo.choose_command()
    # ascending priority e3, e4, e2, e0, e1 (e0 and e1 tie at 0: the later ranks higher): top 3 =
    # e2, e0, e1; non-dominated among them e2 (the first copy of (1, −1)) and e1; std (0.5, 1.0)
    kept, lengths, std = np.array([HEAP[2], HEAP[1]]), [LENGTHS[2], LENGTHS[1]], np.array([0.5, 1.0])
    i = int(rng.integers(0, 2))
    expected = kept[i].copy()
    j = int(rng.integers(0, 2))
    expected[j] += rng.uniform(high=std[j])  # noise on one objective only
    np.testing.assert_allclose(desired, expected.astype(np.float32))
    assert horizon == np.float32(lengths[i] - 2) and desired.dtype == np.float32
    assert algo.command_rng.bit_generator.state == rng.bit_generator.state


def test_single_candidate_command_and_eviction(handle_factory):
    algo, _ = _make(handle_factory, er_episodes=1, buffer_episodes=3)
    for k, (ret, length) in enumerate(zip(HEAP[:3], LENGTHS[:3], strict=True)):
        algo.add_episode(_episode(algo, ret, length, k))
    desired, horizon = algo.choose_command()  # top 1: e1 (priority 0, newer than e0); std 0 -> no noise
    np.testing.assert_array_equal(desired, np.float32([2.0, -3.0]))
    assert horizon == np.float32(3.0)
    # full buffer: the smallest priority (e2, the duplicate) is evicted, not the oldest
    algo.add_episode(_episode(algo, HEAP[3], LENGTHS[3], 3))
    assert [ep["id"] for ep in algo.buffer] == [0, 1, 3] and algo.priorities == [0.0, 0.0, 1.0]
    # among equal priorities the oldest goes; a new episode (priority 1) stays
    algo.add_episode(_episode(algo, HEAP[4], LENGTHS[4], 4))
    assert [ep["id"] for ep in algo.buffer] == [1, 3, 4]


def test_returns_to_go_and_command_update_by_hand():
    rtg = returns_to_go(np.array([[1.0, -1.0], [0.0, -1.0], [2.0, -1.0]]), 0.5)
    np.testing.assert_allclose(rtg, [[1 + 0.5 * (0 + 0.5 * 2), -1 - 0.5 - 0.25], [1.0, -1.5], [2.0, -1.0]])
    ret, hor = next_command(np.float32([5.0, -3.0]), 4.0, np.float32([0.0, -1.0]), np.float32([23.7, -1.0]))
    np.testing.assert_array_equal(ret, np.float32([5.0, -2.0]))
    assert hor == 3.0
    ret, hor = next_command(np.float32([5.0, -1.5]), 1.0, np.float32([30.0, -1.0]), np.float32([23.7, -1.0]))
    np.testing.assert_array_equal(ret, np.float32([-25.0, -1.0]))  # −0.5 clipped to max_return −1
    assert hor == 1.0  # never below 1


class _Recorder(nn.Module):
    """Constant output (log-probabilities or actions) that records every input it gets."""

    def __init__(self, out):
        super().__init__()
        self.register_buffer("out", torch.as_tensor(out, dtype=torch.float32))
        self.p = nn.Parameter(torch.zeros(()))
        self.calls = []

    def forward(self, obs, desired_return, desired_horizon):
        self.calls.append((obs.clone(), desired_return.clone(), desired_horizon.clone()))
        return self.out.expand(obs.shape[0], -1) + 0.0 * self.p


def _stub(algo, out):
    algo.model = _Recorder(out)
    algo.opt = torch.optim.Adam(algo.model.parameters())
    return algo.model


RIGHT = torch.log_softmax(torch.tensor([[0.0, 0.0, 0.0, 50.0]]), -1)  # DST: always "right" along the surface


def test_rollouts_update_the_command_through_the_algorithm(handle_factory):
    algo, _ = _make(handle_factory)
    stub = _stub(algo, RIGHT)
    algo.phase, algo.command = "collect", (np.float32([8.2, -2.5]), np.float32(2.0))
    for _ in range(3):
        algo._env_step()
    np.testing.assert_array_equal(np.stack(algo.ep_rewards), [[0.0, -1.0]] * 3)
    seen = [(c[1][0].numpy().tolist(), float(c[2][0, 0])) for c in stub.calls]
    # R̂ − r each step, the time objective clipped to DST's max_return −1; ĥ − 1, never below 1
    assert seen == [([pytest.approx(8.2), -2.5], 2.0), ([pytest.approx(8.2), -1.5], 1.0),
                    ([pytest.approx(8.2), -1.0], 1.0)]
    assert algo.command[1] == 2.0  # the iteration's command itself is unchanged


@pytest.mark.parametrize("kind", ["discrete", "continuous"])
def test_supervised_loss_by_hand_with_a_stubbed_network(handle_factory, kind):
    env = "dst" if kind == "discrete" else CONTINUOUS
    algo, _ = _make(handle_factory, env=env, batch_size=6)
    rewards = np.array([[1.0, -1.0], [0.0, -1.0], [3.0, -1.0]], dtype=np.float32)
    if kind == "discrete":
        actions = np.array([2, 0, 1], dtype=np.int64)
        logp = torch.log_softmax(torch.tensor([[0.3, -1.0, 2.0, 0.1]]), -1)
        stub = _stub(algo, logp)
    else:
        actions = np.array([[0.5], [-0.25], [1.0]], dtype=np.float32)
        stub = _stub(algo, torch.tensor([[0.2]]))
    obs = np.array([[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]], dtype=np.float32)
    algo.add_episode({"obs": obs, "actions": actions, "rtg": returns_to_go(rewards, 1.0), "step": 3, "id": 0})
    diag = algo.update()
    o, ret, hor = stub.calls[-1]
    t = 3 - hor[:, 0].numpy().astype(int)  # h = T − t
    np.testing.assert_array_equal(o.numpy(), obs[t])
    np.testing.assert_allclose(ret.numpy(), returns_to_go(rewards, 1.0)[t])
    if kind == "discrete":
        expected = float(np.mean(-logp[0].numpy()[actions[t]]))
        entropy = float(-(logp.exp() * logp).sum())
        assert diag["train/entropy"] == pytest.approx(entropy, rel=1e-6)
    else:
        expected = float(np.mean((0.2 - actions[t, 0]) ** 2))
    assert diag["train/loss"] == pytest.approx(expected, rel=1e-6)
    assert len(set(t.tolist())) > 1  # the sampled time steps vary


# -- per-λ selection ----------------------------------------------------------------------------
class _HorizonCoded(nn.Module):
    """Discrete stub: the greedy action is the command's horizon mod 4."""

    def __init__(self):
        super().__init__()
        self.p = nn.Parameter(torch.zeros(()))

    def forward(self, obs, desired_return, desired_horizon):
        return torch.log_softmax(nn.functional.one_hot(desired_horizon[:, 0].long() % 4, 4).float() * 5, -1)


def test_act_uses_the_evaluated_command_maximising_the_scalarised_return(handle_factory):
    algo, _ = _make(handle_factory, eval_commands=4)
    algo.model = _HorizonCoded()
    rets = [(23.7, -19.0), (1.0, -1.0), (8.2, -3.0), (0.5, -2.0)]
    lens = [21, 3, 5, 4]  # commands' horizons 19, 1, 3, 2
    for k, (ret, length) in enumerate(zip(rets, lens, strict=True)):
        algo.add_episode(_episode(algo, ret, length, 10 + k))
    # the evaluated returns differ from the recorded ones: the 23.7 command gets only (8.2, −3)
    evaluated = {19.0: (8.2, -3.0), 1.0: (1.0, -1.0), 3.0: (8.2, -5.0), 2.0: (0.0, -1.0)}
    algo.rollout_commands = lambda ret, hor: np.array([evaluated[float(h)] for h in hor])
    algo.begin_evaluation(0)
    # (8.2, −5) is dominated by (8.2, −3); (0, −1) by (1, −1)
    assert sorted(algo.archive.ids.tolist()) == [10, 11]
    prefs = np.array([[0.9, 0.1], [0.1, 0.9], [0.5, 0.5], [0.2, 0.8]], dtype=np.float32)
    # λᵀv̂ for (8.2, −3) and (1, −1): 7.08 / 0.8; −1.88 / −0.8; 2.6 / 0; −0.76 / −0.6
    np.testing.assert_array_equal(algo.policy_ids(prefs), [10, 11, 10, 11])
    obs = np.zeros((4, 2), dtype=np.float32)
    np.testing.assert_array_equal(algo.act(obs, prefs), [19 % 4, 1, 19 % 4, 1])
    # before any evaluation: the buffer's non-dominated recorded returns; without episodes: id −1
    fresh, _ = _make(handle_factory)
    np.testing.assert_array_equal(fresh.policy_ids(prefs), [-1] * 4)
    for k, (ret, length) in enumerate(zip(rets, lens, strict=True)):
        fresh.add_episode(_episode(fresh, ret, length, 10 + k))
    # λᵀR: 19.43 / 0.8 / 7.08; −14.73 / −0.8 / −1.88; 2.35 / 0 / 2.6; −10.46 / −0.6 / −0.76
    np.testing.assert_array_equal(fresh.policy_ids(prefs), [10, 11, 12, 11])


def test_command_evaluation_runs_on_internal_envs_only_when_something_changed(handle_factory):
    algo, handle = _make(handle_factory)
    c = handle.counter
    c.allowance = 120
    _drain(algo.train(120))
    assert c.steps == 120 and c.internal_steps == 0
    algo.begin_evaluation(0)
    n = min(TINY["eval_commands"], len(algo.buffer))
    assert c.internal_resets == n and 0 < c.internal_steps <= n * 50 and c.steps == 120
    assert 0 < len(algo.archive) <= n
    before = c.internal_steps
    algo.begin_evaluation(1)  # nothing changed: the archive stands
    assert c.internal_steps == before
    c.allowance = 121
    _drain(algo.train(121))
    algo.begin_evaluation(2)
    assert c.internal_steps > before and c.steps == 121


def test_updated_and_fixed_command_evaluations(handle_factory):
    algo, handle = _make(handle_factory)
    stub = _stub(algo, RIGHT)
    values = algo.rollout_commands(np.float32([[8.2, -2.5]]), np.float32([2.0]))
    np.testing.assert_array_equal(values, [[0.0, -50.0]])  # 50 steps along the surface
    assert [float(c[2][0, 0]) for c in stub.calls] == [2.0] + [1.0] * 49  # PCN's rollout: ĥ − 1, >= 1
    assert [float(c[1][0, 1]) for c in stub.calls] == [-2.5, -1.5] + [-1.0] * 48  # R̂ − r, clipped at −1
    stub.calls.clear()
    algo.cfg = PCN.Config(**{**TINY, "command_eval": "fixed"})
    algo.rollout_commands(np.float32([[8.2, -2.5]]), np.float32([2.0]))
    assert len(stub.calls) == 50 and {float(c[2][0, 0]) for c in stub.calls} == {2.0}
    assert {float(c[1][0, 1]) for c in stub.calls} == {-2.5}
    assert handle.counter.steps == 0 and handle.counter.internal_steps == 100


def test_the_evaluators_observe_hook_reports_rewards_ends_and_kept_rows():
    calls = []
    down = lambda obs, prefs: np.ones(len(obs), dtype=np.int64)  # noqa: E731  (the 0.7 treasure at step 1)
    spec = envs.resolve("dst")
    res = evaluate(down, lambda: envs.make(spec), np.full((3, 2), 0.5), 1, gamma=0.99, max_episode_steps=50,
                   width=2, observe=lambda r, e, k: calls.append((r.tolist(), e.tolist(), k.tolist())))
    r = [float(np.float32(0.7)), -1.0]
    assert res.returns.reshape(3, 2).tolist() == [r] * 3
    # step 1: both slots end, slot 0 takes the third pair, slot 1 has none left; step 2: slot 0 ends
    assert calls == [([r, r], [True, True], [True, False]), ([r], [True], [False])]


def test_act_follows_each_rows_command_through_observe(handle_factory):
    algo, _ = _make(handle_factory)
    stub = _stub(algo, RIGHT)
    for k, (ret, length) in enumerate(zip(HEAP[:2], LENGTHS[:2], strict=True)):
        algo.add_episode(_episode(algo, ret, length, k))  # commands (1, −1, ĥ 1) and (2, −3, ĥ 3)
    prefs = np.array([[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]])
    obs = np.zeros((3, 2), dtype=np.float32)
    algo.begin_evaluation(0)
    algo.archive = type(algo.archive)(2)
    algo.archive.add(0, [1.0, -1.0], {"return": np.float32([1.0, -1.0]), "horizon": np.float32(1.0)})
    algo.archive.add(1, [2.0, -3.0], {"return": np.float32([2.0, -3.0]), "horizon": np.float32(3.0)})
    algo._archive_commands = None
    np.testing.assert_array_equal(algo.policy_ids(prefs), [1, 0, 1])
    algo.act(obs, prefs)
    algo.observe(np.array([[0.5, -1.0], [0.0, -1.0], [0.0, -1.0]]), np.array([False, True, False]),
                 np.array([True, True, False]))
    algo.act(obs[:2], prefs[:2])  # row 0 continues, row 1 starts a new episode, row 2 is gone
    _, ret, hor = stub.calls[-1]
    np.testing.assert_allclose(ret.numpy(), [[1.5, -2.0], [1.0, -1.0]])
    np.testing.assert_allclose(hor.numpy()[:, 0], [2.0, 1.0])
    algo.act(obs[:2], prefs[:2])  # no report in between: every row starts from its λ's command
    np.testing.assert_allclose(stub.calls[-1][1].numpy(), [[2.0, -3.0], [1.0, -1.0]])


def test_harness_returns_are_the_archived_evaluations(handle_factory):
    algo, _ = _make(handle_factory, hidden=32, er_episodes=10, buffer_episodes=20, eval_commands=20)
    _drain(algo.train(800))
    algo.begin_evaluation(0)
    spec = envs.resolve("dst")
    prefs = envs.eval_prefs(spec)[:40]
    res = evaluate(algo.act, lambda: envs.make(spec), prefs, 1, gamma=0.99, max_episode_steps=50, width=16,
                   select=algo.policy_ids, observe=algo.observe)
    values = {int(i): v for i, v in zip(algo.archive.ids, algo.archive.values, strict=True)}
    assert len(values) > 1
    # DST is deterministic: each λ's episode returns exactly the evaluated return of its command
    np.testing.assert_allclose(res.returns[:, 0], [values[int(i)] for i in res.policy_ids], rtol=1e-6)


# -- the loop -----------------------------------------------------------------------------------
def test_budget_is_exact_across_episode_and_iteration_boundaries(handle_factory):
    algo, handle = _make(handle_factory)
    c = handle.counter
    for until in (0, 7, 37, 120, 250):
        c.allowance = until  # a single step beyond would raise BudgetExceeded
        _drain(algo.train(until))
        assert c.steps == until == algo.steps
    assert algo.updates > 0 and algo.episodes >= TINY["er_episodes"]
    assert len(algo.buffer) == min(algo.episodes, TINY["buffer_episodes"])
    # every iteration: model_updates updates, then step_episodes episodes
    iterations = (algo.episodes - TINY["er_episodes"]) // TINY["step_episodes"]
    assert algo.updates in (iterations * 4, (iterations + 1) * 4)


def _snapshot(algo):
    params = {k: v.clone() for k, v in algo.model.state_dict().items()}
    return params, [ep["id"] for ep in algo.buffer], list(algo.priorities)


@pytest.mark.parametrize("env", ["dst", "hopper3d"])
def test_resume_mid_episode_and_mid_update_is_bit_identical(handle_factory, env):
    a, ha = _make(handle_factory, env=env)
    _drain(a.train(61))
    gen = a.train(400)
    for _ in gen:  # stop inside an iteration's updates
        if a.phase == "update" and a.cursor == 2:
            break
    gen.close()
    for _ in range(2):  # from inside the updates, then from inside an episode
        state = checkpoint.loads(checkpoint.dumps(a.state_dict()))
        b, hb = _make(handle_factory, env=env)
        b.load_state_dict(state)
        hb.counter.steps = ha.counter.steps
        until = a.steps + 83
        da, db = _drain(a.train(until)), _drain(b.train(until))
        assert da == db and any(da)
        pa, ia, qa = _snapshot(a)
        pb, ib, qb = _snapshot(b)
        assert ia == ib and qa == qb and all(torch.equal(pa[k], pb[k]) for k in pa)
        for algo in (a, b):
            algo.begin_evaluation(5)
        np.testing.assert_array_equal(a.archive.values, b.archive.values)
        obs = np.stack([ha.make().reset(seed=i)[0] for i in range(6)]).astype(np.float32)
        prefs = np.random.default_rng(1).dirichlet(np.ones(ha.info.reward_dim), size=6)
        np.testing.assert_array_equal(a.act(obs, prefs), b.act(obs, prefs))
        np.testing.assert_array_equal(a.policy_ids(prefs), b.policy_ids(prefs))


def test_act_touches_no_random_stream(handle_factory):
    algo, handle = _make(handle_factory)
    _drain(algo.train(90))
    algo.begin_evaluation(0)
    before = {k: algo.state_dict()[k] for k in algo._RNGS}
    obs = np.stack([handle.make().reset(seed=i)[0] for i in range(5)]).astype(np.float32)
    prefs = np.full((5, 2), 0.5)
    first = algo.act(obs, prefs)
    np.testing.assert_array_equal(first, algo.act(obs, prefs))
    algo.policy_ids(prefs)
    algo.begin_evaluation(1)
    assert {k: algo.state_dict()[k] for k in algo._RNGS} == before


def test_continuous_actions_stay_within_bounds(handle_factory):
    algo, _ = _make(handle_factory, env=CONTINUOUS)
    _stub(algo, torch.tensor([[7.0]]))
    algo.phase = "collect"
    algo._env_step()
    assert algo.ep_actions[-1][0] == pytest.approx(1.0)  # 7 + noise, clipped
    obs = np.zeros((2, 2), dtype=np.float32)
    np.testing.assert_array_equal(algo.act(obs, np.full((2, 2), 0.5)), [[1.0], [1.0]])


# -- env data and config ------------------------------------------------------------------------
def test_every_listed_env_has_command_bounds_and_scales():
    for spec in envs.SPECS:
        assert spec.max_return is not None and len(spec.max_return) == spec.reward_dim, spec.name
        assert spec.return_scale is not None and len(spec.return_scale) == spec.reward_dim, spec.name
        assert all(s > 0 and math.isfinite(s) for s in spec.return_scale)
        front = envs.known_front(spec)
        if front is not None:
            assert np.all(front <= np.asarray(spec.max_return)), spec.name
        if spec.custom or spec.gym_id.startswith("mo-"):  # MuJoCo: never the reference's 100
            assert 100.0 not in spec.max_return and all(s >= 1000 for s in spec.return_scale)


def test_command_data_come_from_the_env_spec(handle_factory):
    algo, _ = _make(handle_factory, env="hopper3d")
    np.testing.assert_array_equal(algo.max_return, np.float32([np.inf, np.inf, 1000.0]))
    np.testing.assert_allclose(algo.scaling, [1e-3] * 4)
    algo, _ = _make(handle_factory)
    np.testing.assert_allclose(algo.scaling, [1 / 23.7, 1 / 50, 1 / 50], rtol=1e-6)
    np.testing.assert_allclose(algo.model.scaling.numpy(), algo.scaling)
    algo, _ = _make(handle_factory, scaling_factor=(1.0, 1.0, 0.1), max_return=(100.0, 0.0))
    np.testing.assert_allclose(algo.scaling, [1.0, 1.0, 0.1])
    np.testing.assert_array_equal(algo.max_return, [100.0, 0.0])
    algo, _ = _make(handle_factory, env=CONTINUOUS)  # no spec data: no clipping, 1 / time limit
    assert np.all(np.isinf(algo.max_return))
    np.testing.assert_allclose(algo.scaling, [1 / 999] * 3, rtol=1e-6)
    with pytest.raises(ValueError, match="d \\+ 1"):
        _make(handle_factory, scaling_factor=(1.0, 1.0))


def test_presets():
    assert configs.resolve(PCN, "pcn", "hopper3d", "paper", {}) == PCN.Config()
    cfg = PCN.Config()
    assert (cfg.lr, cfg.batch_size, cfg.hidden) == (0.0023, 64, 1024)
    assert configs.validate_all("pcn", PCN) == []
    with pytest.raises(ValueError, match="er_episodes"):
        PCN.Config(er_episodes=0)
