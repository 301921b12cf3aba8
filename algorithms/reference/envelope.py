"""``ref-envelope``: morl-baselines' Envelope Q-learning (``morl_baselines/multi_policy/envelope/envelope.py``,
release 1.3.0), driven under morlbench's protocol: the reference for ``envelope``.

How it is driven: morl-baselines' ``Envelope.train()`` runs a whole budget in one call and evaluates and
logs on its own, so this adapter runs the body of that loop itself, one env step per iteration, with the
reference's own pieces: a Gaussian-direction preference drawn with ``random_weights`` from the agent's
``np_random`` at the start and after every episode, its uniform warm-up (``env.action_space.sample()``
while ``global_step < learning_starts``), its ε-greedy ``act``, its prioritised replay buffer's ``add``
and its ``update()`` (envelope target, homotopy loss, target-net copies, ε / λ schedules). It stops at
exactly ``until_env_step`` (the harness counts the steps) and yields after every step. ``act`` calls the
agent's ``eval(obs, w)`` row by row (the reference's greedy action selection takes one pair at a time).
The agent is built with ``log=False`` and wandb disabled; it never evaluates, saves or writes anything.

Seeds: Python's, NumPy's and torch's global generators (the reference's buffers sample with
``np.random``) are seeded from the run's seeds, and so are the agent's ``seed`` (its ``np_random``) and
the action space's sampler. The runner's checkpoints save and restore the global generators.

Resuming: the reference's ``save()`` writes files of its own and does not cover its generators, so the
adapter has no resumable state: a resumed run restarts from step 0 and its manifest says so
(``restarted``).

Hyperparameters are morl-baselines' defaults except where ``envelope``'s preset of the same name sets a
value the reference also has; then both use it (``ref_envelope.toml`` mirrors ``envelope.toml``): per
preset ``net_arch`` (``hidden``), ``batch_size``, ``buffer_size``, ``learning_starts``,
``target_net_update_freq`` (``target_update_every``), ``homotopy_decay_steps``. morlbench-only knobs
(``update_every``, ``per_offset``, ``per_min_priority``) have no counterpart.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import torch

from morlbench.algorithms.reference._common import quiet, require_reference, seed_globals
from morlbench.core.protocol import EnvHandle
from morlbench.core.seeding import SeedBundle


@dataclass(frozen=True, slots=True, kw_only=True)
class Config:
    name: ClassVar[str] = "ref-envelope"

    learning_rate: float = 3e-4
    """Adam learning rate."""

    initial_epsilon: float = 0.01
    """ε of the ε-greedy training action at the start."""

    final_epsilon: float = 0.01
    """ε at the end of its decay."""

    epsilon_decay_steps: int | None = None
    """Steps of the linear ε decay (None: fixed ε)."""

    tau: float = 1.0
    """Target-net update coefficient (1: hard copies every target_net_update_freq steps)."""

    target_net_update_freq: int = 200
    """Env steps between hard target copies."""

    buffer_size: int = 1_000_000
    """Replay capacity."""

    net_arch: tuple[int, ...] = (256, 256, 256, 256)
    """Hidden widths of the Q-net."""

    batch_size: int = 256
    """Minibatch size."""

    learning_starts: int = 100
    """Uniform-random warm-up steps."""

    gradient_updates: int = 1
    """Gradient updates per env step."""

    gamma: float = 0.99
    """Discount factor."""

    max_grad_norm: float | None = 1.0
    """Gradient-norm clip (None: none)."""

    num_sample_w: int = 4
    """Preferences sampled per update for the envelope target."""

    per: bool = True
    """Prioritised replay."""

    per_alpha: float = 0.6
    """Priority exponent."""

    initial_homotopy_lambda: float = 0.0
    """Weight of the scalarised (homotopy) loss at the start."""

    final_homotopy_lambda: float = 1.0
    """Weight of the homotopy loss at the end of its decay."""

    homotopy_decay_steps: int | None = None
    """Steps of the linear homotopy schedule (None: fixed at the initial value)."""

    log_every: int = 500
    """Env steps between two yielded diagnostics."""

    def __post_init__(self) -> None:
        for key in ("target_net_update_freq", "buffer_size", "batch_size", "gradient_updates", "num_sample_w",
                    "log_every"):
            if getattr(self, key) <= 0:
                raise ValueError(f"{key} must be positive")
        if self.learning_starts < 0:
            raise ValueError("learning_starts must be >= 0")
        if not self.net_arch or any(h <= 0 for h in self.net_arch):
            raise ValueError("net_arch must be a non-empty list of positive widths")


class RefEnvelope:
    """morl-baselines' Envelope agent trained step by step on morlbench's counted env; see the module docstring."""

    Config: ClassVar[type] = Config
    action_kinds: ClassVar[frozenset[str]] = frozenset({"discrete"})
    #: the reference cannot save its state: a resumed run restarts from step 0 (the manifest says so).
    resumable: ClassVar[bool] = False

    def __init__(self, cfg: Config, env: EnvHandle, *, seeds: SeedBundle, device: str = "cpu") -> None:
        require_reference(Config.name)
        quiet()
        from morl_baselines.common.weights import random_weights
        from morl_baselines.multi_policy.envelope.envelope import Envelope

        self.cfg = cfg
        self.info = env.info
        self.env = env.make()
        seed = seed_globals(seeds)
        self.agent = Envelope(
            self.env, learning_rate=cfg.learning_rate, initial_epsilon=cfg.initial_epsilon,
            final_epsilon=cfg.final_epsilon, epsilon_decay_steps=cfg.epsilon_decay_steps, tau=cfg.tau,
            target_net_update_freq=cfg.target_net_update_freq, buffer_size=cfg.buffer_size,
            net_arch=list(cfg.net_arch), batch_size=cfg.batch_size, learning_starts=cfg.learning_starts,
            gradient_updates=cfg.gradient_updates, gamma=cfg.gamma, max_grad_norm=cfg.max_grad_norm,
            envelope=True, num_sample_w=cfg.num_sample_w, per=cfg.per, per_alpha=cfg.per_alpha,
            initial_homotopy_lambda=cfg.initial_homotopy_lambda, final_homotopy_lambda=cfg.final_homotopy_lambda,
            homotopy_decay_steps=cfg.homotopy_decay_steps, log=False, seed=seed, device=device,
        )
        self.agent.global_step = 0
        self.agent.num_episodes = 0
        self._random_weights = random_weights
        self.env.action_space.seed(seed)
        self._reset_seed: int | None = seed
        self.obs: Any = None
        self.tensor_w: torch.Tensor | None = None
        self.steps = 0

    @property
    def warmup_steps(self) -> int:
        return int(self.cfg.learning_starts)

    def _new_weight(self) -> None:
        w = self._random_weights(self.info.reward_dim, 1, dist="gaussian", rng=self.agent.np_random)
        self.tensor_w = torch.tensor(w).float().to(self.agent.device)

    def _diagnostics(self) -> dict[str, float]:
        agent = self.agent
        return {"train/episodes": float(agent.num_episodes), "train/epsilon": float(agent.epsilon),
                "train/homotopy_lambda": float(agent.homotopy_lambda)}

    def train(self, until_env_step: int) -> Iterator[dict[str, float]]:
        agent = self.agent
        while self.steps < until_env_step:
            if self.obs is None:
                self.obs, _ = self.env.reset(seed=self._reset_seed)
                self._reset_seed = None  # the first reset seeds the env; later ones continue its RNG
                if self.tensor_w is None:
                    self._new_weight()
            if agent.global_step < agent.learning_starts:
                action = self.env.action_space.sample()
            else:
                action = agent.act(torch.as_tensor(self.obs).float().to(agent.device), self.tensor_w)
            next_obs, reward, terminated, truncated, _ = self.env.step(action)
            self.steps += 1
            agent.global_step += 1
            agent.replay_buffer.add(self.obs, action, reward, next_obs, terminated)
            if agent.global_step >= agent.learning_starts:
                agent.update()
            if terminated or truncated:
                self.obs = None
                agent.num_episodes += 1
                self._new_weight()  # the reference draws a new preference after every episode
            else:
                self.obs = next_obs
            if self.steps % self.cfg.log_every == 0 or self.steps == until_env_step:
                yield self._diagnostics()
            else:
                yield {}

    def act(self, obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        """The reference's greedy ``eval(obs, w)``, one row at a time."""
        o = np.asarray(obs, dtype=np.float32)
        w = np.asarray(prefs, dtype=np.float32)
        return np.array([int(self.agent.eval(o[i], w[i])) for i in range(len(o))], dtype=np.int64)

    def state_dict(self) -> dict[str, Any]:
        """Only the step count: the reference has no resumable state (see ``resumable``)."""
        return {"steps": self.steps, "resumable": False}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        raise RuntimeError(f"{Config.name} cannot resume from a checkpoint (morl-baselines cannot save its "
                           "state); the runner restarts it from step 0")
