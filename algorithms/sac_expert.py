"""``sac-expert``: a single-objective SAC expert on the λ-scalarised reward λᵀr, for one fixed λ.

The topline of the normalised utility (MORL-FB paper §4, D4RL-style: random policy = 0, a SAC
expert trained on the λ-scalarised reward = 100). Soft Actor-Critic with automatic entropy tuning
(Haarnoja et al., "Soft Actor-Critic Algorithms and Applications", 2018) on the shared SAC core
(``morlbench.core.sac``) with ``pref_dim = 0`` and a one-dimensional critic:

- reward  r_λ = λᵀr, computed at update time from the stored reward vector (the replay keeps r);
- target  y = r_λ + γ(1 − terminated)·[min_k Q̄_k(s', a') − α·log π(a' | s')], a' ~ π(·|s');
- critic  (1/K)·Σ_k MSE(Q_k(s, a), y);
- actor   mean[α·log π(a | s) − min_k Q_k(s, a)], a ~ π(·|s) reparameterised;
- α       log α descends −log α·(log π(a | s) + H̄) with H̄ = −m (``autotune``; ``false`` keeps α fixed);
- Polyak τ = 0.005 on the critics after every update.

The weight is a config value (``--set weight=0.3,0.7`` or ``[0.3, 0.7]``): non-negative, summing to 1,
with one entry per objective of the env (checked before any compute, exit code 2). ``act`` **ignores
the evaluation preference**: an expert is one fixed policy, so every λ of the evaluation set gets the
same action; the normalisation script scalarises its stored return vectors with every λ.

Defaults are the SAC paper's (Adam 3e-4, γ 0.99, two hidden layers of 256, batch 256, buffer 1e6,
τ 0.005, target entropy −dim(A)). Deviations, and why:

- ``learning_starts = 1000`` uniform-random steps, the value of the project's other SAC-family
  baselines (CAPQL, Q-Pensieve, MOSAC as morl-baselines runs them), so experts and the multi-objective
  methods they normalise see the same warm-up.
- An empty ``weight`` (the default) means equal weights 1/d, so the algorithm runs on any env without
  a ``--set``; expert sweeps always set it.
- log π uses the stable tanh correction of ``core/sac.py::squashed_log_prob``.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import torch

from morlbench.core.buffers import ReplayBuffer
from morlbench.core.nets import load_module_states, module_states, soft_update_
from morlbench.core.protocol import EnvHandle
from morlbench.core.sac import (
    TanhGaussianActor,
    VectorCritic,
    actor_loss,
    critic_loss,
    frozen,
    soft_target,
    twin_reduce,
)
from morlbench.core.seeding import SeedBundle, generator_states, restore_generators

#: tolerance of the simplex check of ``weight`` (sum to 1).
SIMPLEX_TOL = 1e-6


@dataclass(frozen=True, slots=True, kw_only=True)
class Config:
    name: ClassVar[str] = "sac-expert"

    weight: tuple[float, ...] = ()
    """The fixed preference λ the expert maximises λᵀr for: d non-negative entries summing to 1
    (``--set weight=0.3,0.7``); empty = equal weights 1/d."""

    alpha: float = 1.0
    """Entropy temperature: its initial value with ``autotune``, else the fixed value."""

    autotune: bool = True
    """Tune α towards the target entropy −dim(A) (SAC v2); false keeps α fixed."""

    lr: float = 3e-4
    """Adam learning rate of actor, critics and log α."""

    gamma: float = 0.99
    """Discount factor."""

    tau: float = 0.005
    """Polyak coefficient of the target critics, applied after every update."""

    batch_size: int = 256
    """Minibatch size."""

    hidden: tuple[int, ...] = (256, 256)
    """Hidden widths of the actor and of each critic."""

    n_critics: int = 2
    """Number of critics; targets and actor use their minimum."""

    buffer_size: int = 1_000_000
    """Replay capacity (transitions)."""

    learning_starts: int = 1000
    """Uniform-random env steps before acting with π and updating."""

    update_every: int = 1
    """Env steps between two rounds of updates (1: every step)."""

    gradient_updates: int = 1
    """Gradient updates per round."""

    log_every: int = 500
    """Env steps between two yielded diagnostics (safe points)."""

    def __post_init__(self) -> None:
        positive = ("batch_size", "n_critics", "buffer_size", "update_every", "gradient_updates", "log_every")
        for key in positive:
            if getattr(self, key) <= 0:
                raise ValueError(f"{key} must be positive")
        if self.learning_starts < 0:
            raise ValueError("learning_starts must be >= 0")
        if self.alpha <= 0:
            raise ValueError("alpha must be positive")
        if self.lr <= 0:
            raise ValueError("lr must be positive")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError("gamma must be in [0, 1]")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError("tau must be in (0, 1]")
        if not self.hidden or any(h <= 0 for h in self.hidden):
            raise ValueError("hidden must be a non-empty list of positive widths")
        if self.weight:
            if any(not math.isfinite(w) or w < 0 for w in self.weight):
                raise ValueError(f"weight {list(self.weight)} must have non-negative entries")
            if abs(sum(self.weight) - 1.0) > SIMPLEX_TOL:
                raise ValueError(f"weight {list(self.weight)} must sum to 1 (it sums to {sum(self.weight):g})")


def resolve_weight(cfg: Config, reward_dim: int) -> np.ndarray:
    """λ as a float32 ``(d,)`` array: ``cfg.weight`` checked to have ``reward_dim`` entries, or 1/d."""
    if not cfg.weight:
        return np.full(reward_dim, 1.0 / reward_dim, dtype=np.float32)
    if len(cfg.weight) != reward_dim:
        raise ValueError(
            f"weight {list(cfg.weight)} has {len(cfg.weight)} entries; this env has {reward_dim} objectives"
        )
    return np.asarray(cfg.weight, dtype=np.float32)


class SACExpert:
    """Single-objective SAC on λᵀr for the fixed ``cfg.weight``; see the module docstring."""

    Config: ClassVar[type] = Config
    action_kinds: ClassVar[frozenset[str]] = frozenset({"continuous"})

    @staticmethod
    def check_config(cfg: Config, reward_dim: int) -> None:
        """Raise ``ValueError`` when ``cfg`` cannot run on an env with ``reward_dim`` objectives
        (the planner calls it before any compute: exit code 2)."""
        resolve_weight(cfg, reward_dim)

    def __init__(self, cfg: Config, env: EnvHandle, *, seeds: SeedBundle, device: str = "cpu") -> None:
        self.cfg = cfg
        self.info = info = env.info
        self.device = torch.device(device)
        d, m = info.reward_dim, info.action_dim
        self.weight = resolve_weight(cfg, d)
        self.env = env.make()
        self.low = np.asarray(info.action_low, dtype=np.float32)
        self.high = np.asarray(info.action_high, dtype=np.float32)
        # Network init uses the global torch RNG, seeded by the runner right before construction.
        self.actor = TanhGaussianActor(info.obs_dim, 0, m, cfg.hidden, self.low, self.high).to(self.device)
        self.critic = VectorCritic(info.obs_dim, m, 0, 1, cfg.hidden, cfg.n_critics).to(self.device)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.log_alpha = torch.tensor([math.log(cfg.alpha)], device=self.device, requires_grad=cfg.autotune)
        self.target_entropy = -float(m)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.lr)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.lr)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=cfg.lr)
        self.buffer = ReplayBuffer(cfg.buffer_size, (info.obs_dim,), (m,), d, seeds.numpy("buffer"))
        self._lam = torch.as_tensor(self.weight, device=self.device)
        self._one = torch.ones(1, 1, device=self.device)
        self.reset_rng = seeds.numpy("env")
        self.explore_rng = seeds.numpy("explore")
        self.act_gen = seeds.torch("explore-action", device=self.device)
        self.update_gen = seeds.torch("update", device=self.device)
        self.obs: np.ndarray | None = None
        self.steps = 0
        self.episodes = 0
        self.updates = 0
        self._window = np.zeros(5)  # sums of critic loss, actor loss, log π, α; count

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp().item())

    def scalarise(self, reward: torch.Tensor) -> torch.Tensor:
        """λᵀr per row: ``(n, d)`` -> ``(n, 1)``."""
        return reward @ self._lam.reshape(-1, 1)

    # -- learning ------------------------------------------------------------------------
    def update(self, batch: Any) -> dict[str, float]:
        """One critic step on λᵀr, one actor step, one α step (``autotune``), one Polyak step."""
        cfg = self.cfg
        obs, action, reward, next_obs, terminated = batch[:5]
        alpha = self.alpha
        ones = self._one.expand(obs.shape[0], 1)
        with torch.no_grad():
            next_action, next_log_prob = self.actor.sample(next_obs, None, self.update_gen)
            next_q = twin_reduce(self.critic_target(next_obs, next_action), "elementwise")
            y = soft_target(self.scalarise(reward), terminated, next_q, next_log_prob, cfg.gamma, alpha)
        loss_q = critic_loss(self.critic(obs, action), y)
        self.critic_opt.zero_grad(set_to_none=True)
        loss_q.backward()
        self.critic_opt.step()

        with frozen(self.critic):
            pi_action, log_prob = self.actor.sample(obs, None, self.update_gen)
            q_pi = twin_reduce(self.critic(obs, pi_action), "elementwise")
            loss_pi = actor_loss(q_pi, log_prob, ones, alpha)
        self.actor_opt.zero_grad(set_to_none=True)
        loss_pi.backward()
        self.actor_opt.step()

        if cfg.autotune:
            loss_alpha = -(self.log_alpha * (log_prob.detach() + self.target_entropy)).mean()
            self.alpha_opt.zero_grad(set_to_none=True)
            loss_alpha.backward()
            self.alpha_opt.step()

        soft_update_(self.critic_target, self.critic, cfg.tau)
        self.updates += 1
        return {
            "train/critic_loss": float(loss_q.item()),
            "train/actor_loss": float(loss_pi.item()),
            "train/log_prob": float(log_prob.detach().mean().item()),
            "train/alpha": alpha,
        }

    @torch.no_grad()
    def _behaviour_action(self, obs: np.ndarray) -> np.ndarray:
        if self.steps < self.cfg.learning_starts:
            return self.explore_rng.uniform(self.low, self.high).astype(np.float32)
        o = torch.as_tensor(obs, device=self.device).unsqueeze(0)
        action, _ = self.actor.sample(o, None, self.act_gen)
        return action[0].cpu().numpy()

    def _diagnostics(self) -> dict[str, float]:
        out = {
            "train/episodes": float(self.episodes),
            "train/updates": float(self.updates),
            "train/buffer_size": float(len(self.buffer)),
        }
        count = self._window[4]
        if count > 0:
            crit, act, logp, alpha = (float(v) for v in self._window[:4] / count)
            out.update({"train/critic_loss": crit, "train/actor_loss": act, "train/entropy": -logp,
                        "train/alpha": alpha})
        self._window[:] = 0.0
        return out

    @property
    def warmup_steps(self) -> int:
        """Uniform-random env steps before the first update (the harness labels them warm-up)."""
        return int(self.cfg.learning_starts)

    def train(self, until_env_step: int) -> Iterator[dict[str, float]]:
        cfg = self.cfg
        while self.steps < until_env_step:
            if self.obs is None:
                obs, _ = self.env.reset(seed=int(self.reset_rng.integers(2**31)))
                self.obs = np.asarray(obs, dtype=np.float32).reshape(-1)
            action = self._behaviour_action(self.obs)
            next_obs, reward, terminated, truncated, _ = self.env.step(action)
            next_obs = np.asarray(next_obs, dtype=np.float32).reshape(-1)
            self.buffer.add(self.obs, action, reward, next_obs, terminated)
            self.steps += 1
            self.obs = None if (terminated or truncated) else next_obs
            self.episodes += int(terminated or truncated)
            if self.steps >= cfg.learning_starts and self.steps % cfg.update_every == 0:
                for _ in range(cfg.gradient_updates):
                    batch = self.buffer.sample(cfg.batch_size).to_torch(self.device)
                    diag = self.update(batch)
                    self._window += (diag["train/critic_loss"], diag["train/actor_loss"],
                                     diag["train/log_prob"], diag["train/alpha"], 1.0)
            if self.steps % cfg.log_every == 0 or self.steps == until_env_step:
                yield self._diagnostics()
            else:
                yield {}  # a safe point: the harness may stop here within one update

    # -- protocol --------------------------------------------------------------------------
    @torch.no_grad()
    def act(self, obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        """Deterministic tanh(mean)·scale + bias; ``prefs`` is **ignored** (one fixed policy for its own
        λ, ``cfg.weight``); touches no random stream."""
        del prefs  # a fixed-λ expert: the evaluation preference does not change the action
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(len(obs), -1), device=self.device)
        return self.actor.deterministic(o).cpu().numpy()

    _RNGS = ("reset_rng", "explore_rng", "act_gen", "update_gen")

    def _modules(self) -> dict[str, Any]:
        return {"actor": self.actor, "critic": self.critic, "critic_target": self.critic_target,
                "actor_opt": self.actor_opt, "critic_opt": self.critic_opt, "alpha_opt": self.alpha_opt}

    def state_dict(self) -> dict[str, Any]:
        """A snapshot (copies, not views) of everything training depends on."""
        state = {"steps": self.steps, "episodes": self.episodes, "updates": self.updates, "obs": self.obs,
                 "window": self._window, "log_alpha": self.log_alpha.detach().clone(),
                 **module_states(self._modules()), "env": self.env.get_state(),
                 **generator_states(self, self._RNGS)}
        return copy.deepcopy(state) | {"buffer": self.buffer.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.steps = int(state["steps"])
        self.episodes = int(state["episodes"])
        self.updates = int(state["updates"])
        self.obs = None if state["obs"] is None else np.asarray(state["obs"], dtype=np.float32)
        self._window = np.asarray(state["window"], dtype=np.float64).copy()
        with torch.no_grad():
            self.log_alpha.copy_(torch.as_tensor(state["log_alpha"], device=self.device))
        load_module_states(self._modules(), state)
        self.buffer.load_state_dict(state["buffer"])
        self.env.set_state(state["env"])
        restore_generators(self, {k: state[k] for k in self._RNGS})
