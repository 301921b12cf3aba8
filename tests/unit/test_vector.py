"""``core.vector.SyncEnvs``: lock-step stepping of counted envs, autoreset, partial steps at the
budget, and exact state capture."""

from __future__ import annotations

import numpy as np
import pytest

from morlbench import checkpoint
from morlbench.core.protocol import BudgetExceeded
from morlbench.core.vector import SyncEnvs


def _envs(handle, n=3, seed=0):
    return SyncEnvs([handle.make() for _ in range(n)], np.random.default_rng(seed))


def test_every_step_counts_and_only_the_first_k_copies_step(handle_factory):
    handle = handle_factory("dst", allowance=100)
    envs = _envs(handle, 4)
    obs, fresh = envs.observe()
    assert obs.shape == (4, 2) and obs.dtype == np.float32 and fresh.all()
    assert handle.counter.resets == 4 and handle.counter.steps == 0
    out = envs.step(np.array([3, 3, 3, 3]))
    assert handle.counter.steps == 4 and out.reward.shape == (4, 2) and out.next_obs.shape == (4, 2)
    before = [o.copy() for o in envs.obs]
    out = envs.step(np.array([3, 3]))  # a partial step: copies 0 and 1 only
    assert handle.counter.steps == 6 and len(out.reward) == 2
    np.testing.assert_array_equal(envs.obs[2], before[2])
    np.testing.assert_array_equal(envs.obs[3], before[3])
    with pytest.raises(ValueError):
        envs.step(np.array([1] * 5))


def test_autoreset_on_the_next_observe_and_terminated_kept_apart(handle_factory):
    handle = handle_factory("dst")
    envs = _envs(handle, 2)
    envs.observe()
    # DST: action 1 (down) from the start reaches the first treasure in one step (terminal)
    out = envs.step(np.array([1, 0]))
    assert out.terminated.tolist() == [True, False] and out.truncated.tolist() == [False, False]
    assert envs.episodes == 1 and envs.obs[0] is None
    np.testing.assert_array_equal(out.next_obs[0], [1.0, 0.0])  # the final observation, not the reset one
    with pytest.raises(RuntimeError):
        envs.step(np.array([1]))
    obs, fresh = envs.observe()
    assert fresh.tolist() == [True, False]
    np.testing.assert_array_equal(obs[0], [0.0, 0.0])
    assert handle.counter.resets == 3


def test_budget_is_enforced_by_the_counted_envs(handle_factory):
    handle = handle_factory("dst", allowance=5)
    envs = _envs(handle, 3)
    envs.observe()
    envs.step(np.array([0, 0, 0]))
    envs.step(np.array([0, 0]))  # exactly at the budget
    assert handle.counter.steps == 5
    with pytest.raises(BudgetExceeded):
        envs.step(np.array([0]))


def test_state_round_trip_continues_bit_identically(handle_factory):
    rng = np.random.default_rng(1)
    actions = rng.integers(0, 4, size=(60, 3))
    a = _envs(handle_factory("dst"), 3, seed=5)
    for t in range(25):
        a.observe()
        a.step(actions[t])
    state = checkpoint.loads(checkpoint.dumps(a.get_state()))
    b = _envs(handle_factory("dst"), 3, seed=99)
    b.set_state(state)
    for t in range(25, 60):
        oa, fa = a.observe()
        ob, fb = b.observe()
        np.testing.assert_array_equal(oa, ob)
        np.testing.assert_array_equal(fa, fb)
        sa, sb = a.step(actions[t]), b.step(actions[t])
        for x, y in zip(sa, sb, strict=True):
            np.testing.assert_array_equal(x, y)
    assert a.episodes == b.episodes > 0
    with pytest.raises(ValueError):
        _envs(handle_factory("dst"), 2).set_state(state)
