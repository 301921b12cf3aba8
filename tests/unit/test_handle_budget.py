"""The budget-counted env: a training env steps exactly up to its allowance and refuses the next step."""

from __future__ import annotations

import numpy as np
import pytest

from morlbench.core.protocol import BudgetExceeded

from conftest import make_handle


def _step_until_refused(env, limit: int) -> int:
    """Steps taken before ``BudgetExceeded`` (at most ``limit``), resetting at episode ends."""
    env.reset(seed=0)
    for taken in range(limit):
        try:
            _, _, terminated, truncated, _ = env.step(0)
        except BudgetExceeded:
            return taken
        if terminated or truncated:
            env.reset(seed=taken)
    return limit


@pytest.mark.parametrize("allowance", [0, 1, 7])
def test_training_env_steps_exactly_to_its_allowance(allowance):
    handle = make_handle("dst", allowance)
    env = handle.make()
    assert _step_until_refused(env, allowance + 5) == allowance
    assert handle.counter.steps == allowance
    with pytest.raises(BudgetExceeded, match=f"step {allowance + 1} requested.*until step {allowance}"):
        env.step(0)
    assert handle.counter.steps == allowance, "a refused step is not counted"


def test_raising_the_allowance_lets_exactly_that_many_more_steps_through():
    handle = make_handle("dst", 3)
    env = handle.make()
    assert _step_until_refused(env, 10) == 3
    handle.counter.allowance = 5
    assert _step_until_refused(env, 10) == 2
    assert handle.counter.steps == 5


def test_all_training_envs_share_one_budget_and_internal_envs_are_outside_it():
    handle = make_handle("dst", 4)
    a, b, internal = handle.make(), handle.make(), handle.make(internal=True)
    for env in (a, b, internal):
        env.reset(seed=0)
    for env in (a, b, a, b):
        env.step(0)  # "up" at the top edge: DST stays put, no episode ends
    with pytest.raises(BudgetExceeded):
        a.step(0)
    with pytest.raises(BudgetExceeded):
        b.step(0)
    for _ in range(6):  # selection rollouts are counted beside the budget, never refused
        internal.step(0)
    c = handle.counter
    assert (c.steps, c.resets, c.internal_steps, c.internal_resets) == (4, 2, 6, 1)


def test_step_returns_a_float32_reward_vector():
    env = make_handle("dst", 1).make()
    env.reset(seed=0)
    _, reward, terminated, truncated, _ = env.step(1)
    assert reward.dtype == np.float32 and reward.shape == (2,)
    assert type(terminated) is bool and type(truncated) is bool
