"""``ref-capql``: morl-baselines' CAPQL (``morl_baselines/multi_policy/capql/capql.py``, release 1.3.0),
driven under morlbench's protocol: the reference for ``capql``.

How it is driven: morl-baselines' ``CAPQL.train()`` runs a whole budget in one call and evaluates and logs
on its own, so this adapter runs the body of that loop itself, one env step per iteration, with the
reference's own pieces: its ``WeightSamplerAngle`` (22.5° cone, one preference per step), its uniform
warm-up (``env.action_space.sample()`` while ``global_step < learning_starts``), its training action
(``policy.get_action``: the deterministic tanh(mean)), its ``ReplayMemory.push`` and its ``update()``
(all its gradient updates). It stops at exactly ``until_env_step`` (the harness counts the steps; the
agent's ``global_step`` is only advanced as the reference advances it) and yields after every step.
``act`` calls the agent's ``eval(obs, w)``. The agent is built with ``log=False`` and wandb disabled; it
never evaluates, saves or writes anything.

Seeds: Python's, NumPy's and torch's global generators (which the reference's buffer, cone sampler and
SAC noise draw from) are seeded from the run's seeds, and so are the agent's ``seed`` and the action
space's warm-up sampler. The runner's checkpoints save and restore those global generators.

Resuming: the reference's ``save()`` writes files of its own and its replay memory is a Python list, so
the adapter has no resumable state: a resumed run restarts from step 0 and its manifest says so
(``restarted``).

Hyperparameters are morl-baselines' defaults except where ``capql``'s preset of the same name sets a value
the reference also has; then both use it (``ref_capql.toml`` mirrors ``capql.toml``): ``alpha`` per env,
and per preset ``net_arch`` (``hidden``), ``batch_size``, ``buffer_size``, ``learning_starts``,
``learning_rate`` (``lr``), ``gamma``, ``tau``. morlbench-only knobs (``explore``, ``weight_sampler``,
``angle_deg``, ``update_every``) have no counterpart: the reference always acts with tanh(mean) and
samples the 22.5° cone.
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
    name: ClassVar[str] = "ref-capql"

    learning_rate: float = 3e-4
    """Adam learning rate of policy and Q-nets (reference default 3e-4)."""

    gamma: float = 0.99
    """Discount factor."""

    tau: float = 0.005
    """Polyak coefficient of the target Q-nets."""

    buffer_size: int = 1_000_000
    """Replay capacity."""

    net_arch: tuple[int, ...] = (256, 256)
    """Hidden widths of the policy and of each Q-net."""

    batch_size: int = 128
    """Minibatch size (reference default 128; the presets set capql's 256 / 32)."""

    num_q_nets: int = 2
    """Number of Q-nets (element-wise minimum in targets and policy loss)."""

    alpha: float = 0.2
    """Fixed entropy temperature."""

    learning_starts: int = 1000
    """Uniform-random warm-up steps."""

    gradient_updates: int = 1
    """Gradient updates per env step."""

    log_every: int = 500
    """Env steps between two yielded diagnostics."""

    def __post_init__(self) -> None:
        for key in ("buffer_size", "batch_size", "num_q_nets", "gradient_updates", "log_every"):
            if getattr(self, key) <= 0:
                raise ValueError(f"{key} must be positive")
        if self.learning_starts < 0:
            raise ValueError("learning_starts must be >= 0")
        if not self.net_arch or any(h <= 0 for h in self.net_arch):
            raise ValueError("net_arch must be a non-empty list of positive widths")


class RefCAPQL:
    """morl-baselines' CAPQL agent trained step by step on morlbench's counted env; see the module docstring."""

    Config: ClassVar[type] = Config
    action_kinds: ClassVar[frozenset[str]] = frozenset({"continuous"})
    #: the reference cannot save its state: a resumed run restarts from step 0 (the manifest says so).
    resumable: ClassVar[bool] = False

    def __init__(self, cfg: Config, env: EnvHandle, *, seeds: SeedBundle, device: str = "cpu") -> None:
        require_reference(Config.name)
        quiet()
        from morl_baselines.multi_policy.capql.capql import CAPQL, WeightSamplerAngle

        self.cfg = cfg
        self.info = env.info
        self.env = env.make()
        seed = seed_globals(seeds)
        self.agent = CAPQL(
            self.env, learning_rate=cfg.learning_rate, gamma=cfg.gamma, tau=cfg.tau, buffer_size=cfg.buffer_size,
            net_arch=list(cfg.net_arch), batch_size=cfg.batch_size, num_q_nets=cfg.num_q_nets, alpha=cfg.alpha,
            learning_starts=cfg.learning_starts, gradient_updates=cfg.gradient_updates, log=False, seed=seed,
            device=device,
        )
        self.agent.global_step = 0
        self.agent.num_episodes = 0
        # As CAPQL.train builds it: the 22.5° cone around the equal-weight direction.
        self.sampler = WeightSamplerAngle(self.info.reward_dim, torch.pi * (22.5 / 180))
        self.env.action_space.seed(seed)
        self._reset_seed: int | None = seed
        self.obs: np.ndarray | None = None
        self.steps = 0

    @property
    def warmup_steps(self) -> int:
        return int(self.cfg.learning_starts)

    def _diagnostics(self) -> dict[str, float]:
        return {"train/episodes": float(self.agent.num_episodes),
                "train/buffer_size": float(len(self.agent.replay_buffer))}

    def train(self, until_env_step: int) -> Iterator[dict[str, float]]:
        agent = self.agent
        while self.steps < until_env_step:
            if self.obs is None:
                self.obs, _ = self.env.reset(seed=self._reset_seed)
                self._reset_seed = None  # the first reset seeds the env; later ones continue its RNG
            agent.global_step += 1
            tensor_w = self.sampler.sample(1).view(-1).to(agent.device)
            w = tensor_w.detach().cpu().numpy()
            if agent.global_step < agent.learning_starts:
                action = self.env.action_space.sample()
            else:
                with torch.no_grad():
                    obs_t = torch.tensor(self.obs).float().to(agent.device)
                    action = agent.policy.get_action(obs_t, tensor_w).detach().cpu().numpy()
            next_obs, reward, terminated, truncated, _ = self.env.step(action)
            self.steps += 1
            agent.replay_buffer.push(self.obs, action, w, reward, next_obs, terminated)
            if agent.global_step >= agent.learning_starts:
                agent.update()
            if terminated or truncated:
                self.obs = None
                agent.num_episodes += 1
            else:
                self.obs = next_obs
            if self.steps % self.cfg.log_every == 0 or self.steps == until_env_step:
                yield self._diagnostics()
            else:
                yield {}

    def act(self, obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        """The reference's ``eval(obs, w)`` on the batch (deterministic tanh(mean), scaled)."""
        o = np.asarray(obs, dtype=np.float32).reshape(len(obs), -1)
        w = np.asarray(prefs, dtype=np.float32)
        return np.asarray(self.agent.eval(o, w), dtype=np.float32).reshape(len(o), -1)

    def state_dict(self) -> dict[str, Any]:
        """Only the step count: the reference has no resumable state (see ``resumable``)."""
        return {"steps": self.steps, "resumable": False}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        raise RuntimeError(f"{Config.name} cannot resume from a checkpoint (morl-baselines cannot save its "
                           "state); the runner restarts it from step 0")
