"""Budget-counted environments: the only envs an algorithm ever touches.

:class:`StepCounter` is shared by every env of a run; :class:`CountedEnv` wraps each env an
algorithm gets from :class:`Handle.make` and counts (and caps) its steps and resets, as brax
counts ``reset``/``step`` calls (the budget is counted by the harness, never trusted from the algorithm).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np

from morlbench.core.protocol import BudgetExceeded, EnvInfo
from morlbench.envs import state as env_state


@dataclass
class StepCounter:
    """Counts of one run. ``allowance`` is the training step the algorithm may reach now.

    Attributes:
        steps: training env steps taken.
        resets: training env resets.
        internal_steps: steps of internal (selection) rollouts, reported beside the budget.
        internal_resets: resets of internal rollouts.
        allowance: ``steps`` may not exceed it; a step beyond raises :class:`BudgetExceeded`.
    """

    steps: int = 0
    resets: int = 0
    internal_steps: int = 0
    internal_resets: int = 0
    allowance: int = 0

    def state_dict(self) -> dict[str, int]:
        return {
            "steps": self.steps,
            "resets": self.resets,
            "internal_steps": self.internal_steps,
            "internal_resets": self.internal_resets,
        }

    def load_state_dict(self, state: dict[str, int]) -> None:
        self.steps = int(state["steps"])
        self.resets = int(state["resets"])
        self.internal_steps = int(state["internal_steps"])
        self.internal_resets = int(state["internal_resets"])


class CountedEnv(gym.Wrapper):
    """Counts every step and reset against a :class:`StepCounter`.

    Training envs (``internal=False``) refuse a step beyond ``counter.allowance``. The reward
    is returned as a float32 vector. ``get_state``/``set_state`` capture the whole env state.
    """

    def __init__(self, env: gym.Env, counter: StepCounter, *, internal: bool = False) -> None:
        super().__init__(env)
        self.counter = counter
        self.internal = internal

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        if self.internal:
            self.counter.internal_resets += 1
        else:
            self.counter.resets += 1
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, info

    def step(self, action: Any) -> tuple[Any, np.ndarray, bool, bool, dict]:
        c = self.counter
        if self.internal:
            c.internal_steps += 1
        else:
            if c.steps >= c.allowance:
                raise BudgetExceeded(
                    f"training env step {c.steps + 1} requested, but the algorithm was asked to train "
                    f"until step {c.allowance}"
                )
            c.steps += 1
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, np.asarray(reward, dtype=np.float32), bool(terminated), bool(truncated), info

    def get_state(self) -> dict[str, Any]:
        return env_state.get_state(self.env)

    def set_state(self, state: dict[str, Any]) -> None:
        env_state.set_state(self.env, state)


class Handle:
    """The :class:`morlbench.core.protocol.EnvHandle` the runner gives an algorithm."""

    def __init__(self, info: EnvInfo, factory: Any, counter: StepCounter) -> None:
        self.info = info
        self._factory = factory
        self.counter = counter

    def make(self, *, internal: bool = False) -> CountedEnv:
        return CountedEnv(self._factory(), self.counter, internal=internal)
