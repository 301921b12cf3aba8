"""``random``: uniform random actions, the normalisation floor of every report.

It ignores the preference. Training takes the budget's environment steps with uniform random
actions (so the budget counter and resumption are exercised like any other algorithm) and
learns nothing. ``act`` draws from its own stream, reseeded at the start of each evaluation
(``begin_evaluation``), so an evaluation's actions never depend on what ran before it.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from morlbench.core.protocol import EnvHandle
from morlbench.core.seeding import SeedBundle, generator_states, restore_generators


@dataclass(frozen=True, slots=True, kw_only=True)
class Config:
    name: ClassVar[str] = "random"

    log_every: int = 1000
    """Env steps between two yielded diagnostics."""

    def __post_init__(self) -> None:
        if self.log_every <= 0:
            raise ValueError("log_every must be positive")


class RandomPolicy:
    """Uniform random actions; see the module docstring."""

    Config: ClassVar[type] = Config
    action_kinds: ClassVar[frozenset[str]] = frozenset({"discrete", "continuous"})

    def __init__(self, cfg: Config, env: EnvHandle, *, seeds: SeedBundle, device: str = "cpu") -> None:
        self.cfg = cfg
        self.info = env.info
        self.seeds = seeds
        self.env = env.make()
        self.reset_rng = seeds.numpy("env")
        self.act_rng = seeds.numpy("act")
        self.eval_rng = seeds.numpy("eval-act", 0)
        self.obs: np.ndarray | None = None
        self.steps = 0
        self.episodes = 0

    def _random_actions(self, rng: np.random.Generator, n: int) -> np.ndarray:
        if self.info.discrete:
            return rng.integers(0, self.info.action_dim, size=n)
        low, high = self.info.action_low, self.info.action_high
        return rng.uniform(low, high, size=(n, self.info.action_dim)).astype(np.float32)

    @property
    def warmup_steps(self) -> int:
        """No warm-up: the random policy never updates."""
        return 0

    def train(self, until_env_step: int) -> Iterator[dict[str, float]]:
        while self.steps < until_env_step:
            if self.obs is None:
                self.obs, _ = self.env.reset(seed=int(self.reset_rng.integers(2**31)))
            action = self._random_actions(self.act_rng, 1)[0]
            self.obs, _, terminated, truncated, _ = self.env.step(action)
            self.steps += 1
            if terminated or truncated:
                self.obs = None
                self.episodes += 1
            if self.steps % self.cfg.log_every == 0 or self.steps == until_env_step:
                yield {"train/episodes": float(self.episodes)}
            else:
                yield {}  # a safe point: the harness may stop here within one update

    def begin_evaluation(self, seed: int) -> None:
        """Reseed the evaluation stream (called by the harness before each evaluation)."""
        self.eval_rng = self.seeds.numpy("eval-act", seed)

    def act(self, obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        return self._random_actions(self.eval_rng, len(obs))

    _RNGS = ("reset_rng", "act_rng")

    def state_dict(self) -> dict[str, Any]:
        return {
            "steps": self.steps,
            "episodes": self.episodes,
            "obs": self.obs,
            "env": self.env.get_state(),
            **generator_states(self, self._RNGS),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.steps = int(state["steps"])
        self.episodes = int(state["episodes"])
        self.obs = state["obs"]
        self.env.set_state(state["env"])
        restore_generators(self, {k: state[k] for k in self._RNGS})
