"""``capql``: Concave-Augmented Pareto Q-Learning (Lu, Herman & Yu, ICLR 2023).

A preference-conditioned SAC with vector critics where the **fixed** entropy temperature α is
the concave augmentation strength, as implemented in morl-baselines
(``morl_baselines/multi_policy/capql/capql.py``, the implementation the MORL-FB paper ran):

- target  y = r + γ(1 − terminated)·[min_k Q̄_k(s', a', w) − α·log π(a' | s', w)], a' ~ π(·|s', w),
  the minimum taken **per objective** over the two target critics and the entropy term
  subtracted from every component;
- critic  (1/K)·Σ_k MSE(Q_k(s, a, w), y);
- actor   mean[α·log π(a | s, w) − wᵀ min_k Q_k(s, a, w)], a ~ π(·|s, w) reparameterised;
- Polyak τ = 0.005 on the critics after every update.

The training preference is drawn **every environment step** from the 22.5° cone around the
equal-weight direction (``core/weights.py::cone``; ``weight_sampler = "dirichlet"`` switches to
uniform Dirichlet(1)) and stored with the transition; the update uses the stored w. Evaluation
acts with tanh(mean) scaled to the action bounds.

Defaults are the paper's values (``tab:capql_shared``: Adam 3e-4, γ 0.99, 256 hidden units,
buffer 1e6, batch 256, ReLU, τ 0.005) with α per env in ``capql.toml`` (``tab:hyperparam_capql``)
and morl-baselines' defaults elsewhere (two critics, orthogonal init, one update per step).

Deviations from the reference, and why:

- ``learning_starts = 1000`` uniform-random steps, morl-baselines' value (the implementation the
  paper ran); the original CAPQL code uses 10000 (``--set learning_starts=10000``).
- Training actions after warm-up. The MORL-FB paper ran morl-baselines, whose CAPQL (``capql.py``
  at 2094d2c) acts during training with the deterministic tanh(mean) of π, not a sample; its
  exploration comes only from the per-step preference and the warm-up. The ``paper`` preset
  reproduces those runs: ``explore = "mean"``. The original CAPQL code (github.com/haoyelu/CAPQL)
  and SAC **sample** a ~ π; that is the ``Config`` default and the ``smoke`` / ``cpu`` presets'
  value, and ``--set explore=sample`` gives it under the ``paper`` preset.
- log π uses the stable form of the tanh correction (``core/sac.py::squashed_log_prob``) instead
  of log(scale·(1 − tanh²u) + 1e-6) with a ±1e3 clamp; identical away from saturation.
- The cone sampler clips negative components to 0 before the L1 normalisation; that can only
  happen for d ≥ 6 (no paper env), where morl-baselines divides by the L1 norm of a vector with
  negative entries and leaves the simplex.
- Replay is the shared ring buffer, sampled uniformly **with** replacement (morl-baselines'
  list buffer samples without replacement); time-limit truncation is not terminal (both agree).
- ``update_every`` / ``gradient_updates`` allow fewer updates per step for the ``cpu`` preset;
  the defaults (1 / 1) are the reference's one update per step.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
import torch

from morlbench.core import weights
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


@dataclass(frozen=True, slots=True, kw_only=True)
class Config:
    name: ClassVar[str] = "capql"

    alpha: float = 0.2
    """Fixed entropy temperature = concave augmentation strength (paper tab:hyperparam_capql per env)."""

    weight_sampler: Literal["cone", "dirichlet"] = "cone"
    """Training preferences, one per env step: "cone" (CAPQL's sampler, within angle_deg of the
    equal-weight direction; never reaches the simplex edges) or "dirichlet" (uniform Dirichlet(1))."""

    angle_deg: float = 22.5
    """Half-angle of the cone sampler in degrees; 0 gives |N(0, I)|/L1 weights as the original code."""

    lr: float = 3e-4
    """Adam learning rate of actor and critics."""

    gamma: float = 0.99
    """Discount factor."""

    tau: float = 0.005
    """Polyak coefficient of the target critics, applied after every update."""

    batch_size: int = 256
    """Minibatch size (the paper's 256; morl-baselines defaults to 128)."""

    hidden: tuple[int, ...] = (256, 256)
    """Hidden widths of the actor and of each critic."""

    n_critics: int = 2
    """Number of critics; targets and actor use their element-wise minimum."""

    buffer_size: int = 1_000_000
    """Replay capacity (transitions)."""

    learning_starts: int = 1000
    """Uniform-random env steps before acting with π and updating (morl-baselines 1000; the
    original code 10000)."""

    update_every: int = 1
    """Env steps between two rounds of updates (1: every step)."""

    gradient_updates: int = 1
    """Gradient updates per round."""

    explore: Literal["sample", "mean"] = "sample"
    """Training action after learning_starts: "sample" a ~ π (SAC, the original CAPQL code) or "mean"
    the deterministic tanh(mean) (morl-baselines, which the paper ran: the paper preset's value)."""

    log_every: int = 500
    """Env steps between two yielded diagnostics (safe points)."""

    def __post_init__(self) -> None:
        positive = ("batch_size", "n_critics", "buffer_size", "update_every", "gradient_updates", "log_every")
        for key in positive:
            if getattr(self, key) <= 0:
                raise ValueError(f"{key} must be positive")
        if self.learning_starts < 0:
            raise ValueError("learning_starts must be >= 0")
        if self.alpha < 0:
            raise ValueError("alpha must be >= 0")
        if not 0.0 <= self.angle_deg < 90.0:
            raise ValueError("angle_deg must be in [0, 90)")
        if self.lr <= 0:
            raise ValueError("lr must be positive")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError("gamma must be in [0, 1]")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError("tau must be in (0, 1]")
        if not self.hidden or any(h <= 0 for h in self.hidden):
            raise ValueError("hidden must be a non-empty list of positive widths")


class CAPQL:
    """Preference-conditioned vector SAC with fixed-α concave augmentation; see the module docstring."""

    Config: ClassVar[type] = Config
    action_kinds: ClassVar[frozenset[str]] = frozenset({"continuous"})

    def __init__(self, cfg: Config, env: EnvHandle, *, seeds: SeedBundle, device: str = "cpu") -> None:
        self.cfg = cfg
        self.info = info = env.info
        self.device = torch.device(device)
        self.env = env.make()
        d, m = info.reward_dim, info.action_dim
        self.low = np.asarray(info.action_low, dtype=np.float32)
        self.high = np.asarray(info.action_high, dtype=np.float32)
        # Network init uses the global torch RNG, seeded by the runner right before construction.
        self.actor = TanhGaussianActor(info.obs_dim, d, m, cfg.hidden, self.low, self.high).to(self.device)
        self.critic = VectorCritic(info.obs_dim, m, d, d, cfg.hidden, cfg.n_critics).to(self.device)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.lr, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.lr, fused=True)
        self.buffer = ReplayBuffer(
            cfg.buffer_size, (info.obs_dim,), (m,), d, seeds.numpy("buffer"), pref_dim=d
        )
        self.reset_rng = seeds.numpy("env")
        self.explore_rng = seeds.numpy("explore")
        self.pref_rng = seeds.numpy("prefs")
        self.act_gen = seeds.torch("explore-action", device=self.device)
        self.update_gen = seeds.torch("update", device=self.device)
        self.obs: np.ndarray | None = None
        self.steps = 0
        self.episodes = 0
        self.updates = 0
        self._window = np.zeros(4)  # sums of critic loss, actor loss, log π; count

    # -- learning ------------------------------------------------------------------------
    def update(self, batch: Any) -> dict[str, float]:
        """One critic step, one actor step, one Polyak step, in that order."""
        cfg = self.cfg
        obs, action, reward, next_obs, terminated, pref = batch
        with torch.no_grad():
            next_action, next_log_prob = self.actor.sample(next_obs, pref, self.update_gen)
            next_q = twin_reduce(self.critic_target(next_obs, next_action, pref), "elementwise")
            y = soft_target(reward, terminated, next_q, next_log_prob, cfg.gamma, cfg.alpha)
        loss_q = critic_loss(self.critic(obs, action, pref), y)
        self.critic_opt.zero_grad(set_to_none=True)
        loss_q.backward()
        self.critic_opt.step()

        with frozen(self.critic):
            pi_action, log_prob = self.actor.sample(obs, pref, self.update_gen)
            q_pi = twin_reduce(self.critic(obs, pi_action, pref), "elementwise")
            loss_pi = actor_loss(q_pi, log_prob, pref, cfg.alpha)
        self.actor_opt.zero_grad(set_to_none=True)
        loss_pi.backward()
        self.actor_opt.step()

        soft_update_(self.critic_target, self.critic, cfg.tau)
        self.updates += 1
        return {
            "train/critic_loss": float(loss_q.item()),
            "train/actor_loss": float(loss_pi.item()),
            "train/log_prob": float(log_prob.detach().mean().item()),
        }

    def _sample_pref(self) -> np.ndarray:
        d = self.info.reward_dim
        if self.cfg.weight_sampler == "cone":
            w = weights.cone(self.pref_rng, d, 1, self.cfg.angle_deg)
        else:
            w = weights.dirichlet(self.pref_rng, d, 1)
        return w[0].astype(np.float32)

    @torch.no_grad()
    def _behaviour_action(self, obs: np.ndarray, pref: np.ndarray) -> np.ndarray:
        if self.steps < self.cfg.learning_starts:
            return self.explore_rng.uniform(self.low, self.high).astype(np.float32)
        o = torch.as_tensor(obs, device=self.device).unsqueeze(0)
        w = torch.as_tensor(pref, device=self.device).unsqueeze(0)
        if self.cfg.explore == "sample":
            action, _ = self.actor.sample(o, w, self.act_gen)
        else:
            action = self.actor.deterministic(o, w)
        return action[0].cpu().numpy()

    def _diagnostics(self) -> dict[str, float]:
        out = {
            "train/episodes": float(self.episodes),
            "train/updates": float(self.updates),
            "train/buffer_size": float(len(self.buffer)),
        }
        count = self._window[3]
        if count > 0:
            crit, act, logp = (float(v) for v in self._window[:3] / count)
            out.update({"train/critic_loss": crit, "train/actor_loss": act, "train/entropy": -logp})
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
            pref = self._sample_pref()
            action = self._behaviour_action(self.obs, pref)
            next_obs, reward, terminated, truncated, _ = self.env.step(action)
            next_obs = np.asarray(next_obs, dtype=np.float32).reshape(-1)
            self.buffer.add(self.obs, action, reward, next_obs, terminated, pref)
            self.steps += 1
            self.obs = None if (terminated or truncated) else next_obs
            self.episodes += int(terminated or truncated)
            if self.steps >= cfg.learning_starts and self.steps % cfg.update_every == 0:
                for _ in range(cfg.gradient_updates):
                    batch = self.buffer.sample(cfg.batch_size).to_torch(self.device)
                    diag = self.update(batch)
                    self._window += (
                        diag["train/critic_loss"], diag["train/actor_loss"], diag["train/log_prob"], 1.0
                    )
            if self.steps % cfg.log_every == 0 or self.steps == until_env_step:
                yield self._diagnostics()
            else:
                yield {}  # a safe point: the harness may stop here within one update

    # -- protocol --------------------------------------------------------------------------
    @torch.no_grad()
    def act(self, obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        """Deterministic tanh(mean)·scale + bias for a batch; touches no random stream."""
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(len(obs), -1), device=self.device)
        w = torch.as_tensor(np.asarray(prefs, dtype=np.float32), device=self.device)
        return self.actor.deterministic(o, w).cpu().numpy()

    _RNGS = ("reset_rng", "explore_rng", "pref_rng", "act_gen", "update_gen")

    def _modules(self) -> dict[str, Any]:
        return {"actor": self.actor, "critic": self.critic, "critic_target": self.critic_target,
                "actor_opt": self.actor_opt, "critic_opt": self.critic_opt}

    def state_dict(self) -> dict[str, Any]:
        """A snapshot (copies, not views) of everything training depends on."""
        state = {"steps": self.steps, "episodes": self.episodes, "updates": self.updates, "obs": self.obs,
                 "window": self._window, **module_states(self._modules()), "env": self.env.get_state(),
                 **generator_states(self, self._RNGS)}
        return copy.deepcopy(state) | {"buffer": self.buffer.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.steps = int(state["steps"])
        self.episodes = int(state["episodes"])
        self.updates = int(state["updates"])
        self.obs = None if state["obs"] is None else np.asarray(state["obs"], dtype=np.float32)
        self._window = np.asarray(state["window"], dtype=np.float64).copy()
        load_module_states(self._modules(), state)
        self.buffer.load_state_dict(state["buffer"])
        self.env.set_state(state["env"])
        restore_generators(self, {k: state[k] for k in self._RNGS})
