"""MOSAC: a single-weight soft actor-critic with vector critics, continuous and discrete actions.

The single-policy learner of MORL/D, as morl-baselines implements it
(``single_policy/ser/mosac_continuous_action.py``, ``mosac_discrete_action.py``, both after
CleanRL's SAC). One policy per weight w; the twin critics output a value **vector** in ℝ^d but are
not conditioned on w, and every loss goes through a scalarisation s_w (weighted sum or
Tchebycheff, supplied by the caller), applied to each twin **before** their minimum:

- continuous: y = s_w(r) + γ(1 − terminated)·(min_k s_w(Q̄_k(s', a')) − α·log π(a' | s')),
  a' ~ π(·|s'); critic loss Σ_k MSE(s_w(Q_k(s, a)), y); on every ``policy_freq``-th update
  ``policy_freq`` actor steps mean[α·log π(a|s) − min_k s_w(Q_k(s, a))], each followed by an α
  step towards the target entropy −|A| on a fresh sample; Polyak τ on the targets every
  ``target_every`` updates. The log-std is squashed into [−5, 2] by tanh.
- discrete: the soft value is the expectation under π(·|s') (no sampling),
  y = s_w(r) + γ(1 − terminated)·Σ_a π(a|s')(min_k s_w(Q̄_k(s', a)) − α·log π(a|s')); critic loss
  Σ_k MSE(s_w(Q_k(s, a)), y); one actor step mean_{rows, actions}[π·(α·log π − min_k s_w(Q_k))];
  α towards ``target_entropy_scale``·log|A|; targets every ``target_every`` updates.

The delayed-actor and target schedules read the policy's own step counter ``global_step``, which
the caller advances (MORL/D sets it to the population's step count after every turn, so the other
policies' updates between turns all see the same counter, as in morl-baselines).

Shapes: ``n`` batch rows, ``d`` objectives, ``A`` discrete actions, ``m`` action dimensions.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from morlbench.core.buffers import ReplayBuffer, Transitions
from morlbench.core.nets import load_module_states, mlp, module_states, orthogonal_init_, soft_update_
from morlbench.core.protocol import EnvInfo
from morlbench.core.sac import TanhGaussianActor, VectorCritic, frozen
from morlbench.core.seeding import SeedBundle, generator_states, restore_generators

#: MOSAC's log-std range, reached through a tanh squash (SpinUp / D. Yarats).
LOG_STD_MIN, LOG_STD_MAX = -5.0, 2.0

#: ``scalarise(x (..., d), w (d,)) -> (...)``.
Scalarise = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


@dataclass(frozen=True, slots=True, kw_only=True)
class MOSACSettings:
    """The learner's hyperparameters (morl-baselines' names in brackets)."""

    gamma: float
    """Discount."""
    lr: float
    """Actor learning rate (``policy_lr``)."""
    q_lr: float
    """Critic and α learning rate (``q_lr``)."""
    hidden: tuple[int, ...]
    """Hidden widths of actor and critics (``net_arch``)."""
    batch_size: int
    """Minibatch size."""
    tau: float
    """Polyak coefficient of the target critics (1.0: copy)."""
    target_every: int
    """Target update period in policy steps (``target_net_freq``)."""
    policy_freq: int
    """Continuous: delayed actor period and number of compensating actor steps."""
    adam_eps: float
    """Adam ε of every optimiser (1e-8 continuous, 1e-4 discrete)."""
    autotune: bool
    """Tune α; otherwise ``alpha`` stays fixed."""
    alpha: float
    """Fixed α when ``autotune`` is off."""
    target_entropy_scale: float
    """Discrete: target entropy as a fraction of log|A|."""


class MOSACActor(TanhGaussianActor):
    """MOSAC's actor: the core tanh-Gaussian actor, the log-std squashed into [−5, 2] by tanh."""

    def forward(self, obs: torch.Tensor, pref: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        h = self.body(obs)
        log_std = torch.tanh(self.log_std(h))
        return self.mean(h), LOG_STD_MIN + 0.5 * (LOG_STD_MAX - LOG_STD_MIN) * (log_std + 1.0)


class DiscreteCritics(nn.Module):
    """``K`` twin critics Q_k(s) ∈ ℝ^{|A|×d}, each ``obs → MLP → |A|·d``; orthogonal init.

    ``forward(obs (n, obs_dim))`` returns ``(K, n, A, d)``.
    """

    def __init__(self, obs_dim: int, n_actions: int, reward_dim: int, hidden: Sequence[int], n_critics: int = 2):
        super().__init__()
        self.n_actions, self.reward_dim = int(n_actions), int(reward_dim)
        self.nets = nn.ModuleList(
            orthogonal_init_(mlp(obs_dim, hidden, n_actions * reward_dim)) for _ in range(n_critics)
        )

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return torch.stack([net(obs).unflatten(-1, (self.n_actions, self.reward_dim)) for net in self.nets])


class MOSAC:
    """One MOSAC policy: networks, optimisers, α, weight w, step counter and its replay buffer.

    Args:
        index: the policy's index in its population (salts its random streams).
        weight: ``(d,)`` scalarisation weight.
        info: the env's dimensions and action kind.
        settings: hyperparameters.
        buffer: the replay buffer it samples from (may be shared with other policies).
        seeds: the run's seed bundle; streams ``explore-action``, ``update`` and
            ``internal-eval-action`` salted with ``index``.
        device: torch device.

    Network init uses the global torch RNG (the runner seeds it before construction).
    """

    def __init__(self, index: int, weight: np.ndarray, info: EnvInfo, settings: MOSACSettings,
                 buffer: ReplayBuffer, seeds: SeedBundle, device: torch.device) -> None:
        self.index = int(index)
        self.settings = s = settings
        self.discrete = info.discrete
        self.device = device
        self.buffer = buffer
        self.global_step = 0
        d, eps = info.reward_dim, s.adam_eps
        if self.discrete:
            self.actor: Any = orthogonal_init_(mlp(info.obs_dim, s.hidden, info.action_dim)).to(device)
            self.critic: Any = DiscreteCritics(info.obs_dim, info.action_dim, d, s.hidden).to(device)
            self.target_entropy = s.target_entropy_scale * math.log(info.action_dim)
        else:
            self.actor = MOSACActor(info.obs_dim, 0, info.action_dim, s.hidden, np.asarray(info.action_low),
                                    np.asarray(info.action_high)).to(device)
            self.critic = VectorCritic(info.obs_dim, info.action_dim, 0, d, s.hidden, 2).to(device)
            self.target_entropy = -float(info.action_dim)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=s.lr, eps=eps, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=s.q_lr, eps=eps, fused=True)
        self.log_alpha = torch.zeros(1, device=device, requires_grad=True)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=s.q_lr, eps=eps, fused=True)
        self.set_weight(weight)
        self.act_gen = seeds.torch("explore-action", self.index, device=device)
        self.update_gen = seeds.torch("update", self.index, device=device)
        self.eval_gen = seeds.torch("internal-eval-action", self.index, device=device)

    def set_weight(self, weight: np.ndarray) -> None:
        """A new scalarisation weight (float64 copy in ``weight``, float32 tensor in ``w``)."""
        self.weight = np.asarray(weight, dtype=np.float64).copy()
        self.w = torch.as_tensor(self.weight, dtype=torch.float32, device=self.device)

    @property
    def alpha(self) -> float:
        """The current entropy temperature."""
        return float(self.log_alpha.exp().item()) if self.settings.autotune else self.settings.alpha

    # -- acting ------------------------------------------------------------------------------
    @torch.no_grad()
    def sample_actions(self, obs: torch.Tensor, generator: torch.Generator) -> torch.Tensor:
        """Actions a ~ π(·|s) for ``obs (n, obs_dim)``: ``(n,)`` int64 or ``(n, m)`` float."""
        if self.discrete:
            return torch.multinomial(F.softmax(self.actor(obs), dim=-1), 1, generator=generator).reshape(-1)
        return self.actor.sample(obs, None, generator)[0]

    @torch.no_grad()
    def greedy_actions(self, obs: torch.Tensor) -> torch.Tensor:
        """The deterministic action: argmax π (discrete) or tanh(mean)·scale + bias (continuous)."""
        return greedy(self.actor, obs, self.discrete)

    # -- learning ----------------------------------------------------------------------------
    def update(self, scalarise: Scalarise) -> dict[str, float]:
        """One update on a batch from the buffer; the step counter is left to the caller."""
        batch = self.buffer.sample(self.settings.batch_size).to_torch(self.device)
        diag = self._update_discrete(batch, scalarise) if self.discrete else self._update_continuous(batch, scalarise)
        if self.global_step % self.settings.target_every == 0:
            soft_update_(self.critic_target, self.critic, self.settings.tau)
        return diag

    def _twin_min(self, q: torch.Tensor, scalarise: Scalarise) -> torch.Tensor:
        """min_k s_w(Q_k): each twin scalarised first (in twin order), ``(K, ...)`` → ``(...)``."""
        return torch.min(scalarise(q[0], self.w), scalarise(q[1], self.w))

    def _update_continuous(self, batch: Transitions, scalarise: Scalarise) -> dict[str, float]:
        s, (obs, action, reward, next_obs, terminated, _) = self.settings, batch
        with torch.no_grad():
            next_action, next_log_prob = self.actor.sample(next_obs, None, self.update_gen)
            next_v = self._twin_min(self.critic_target(next_obs, next_action), scalarise) - self.alpha * next_log_prob
            y = scalarise(reward, self.w) + (1.0 - terminated) * s.gamma * next_v
        q = self.critic(obs, action)
        loss_q = F.mse_loss(scalarise(q[0], self.w), y) + F.mse_loss(scalarise(q[1], self.w), y)
        self.critic_opt.zero_grad(set_to_none=True)
        loss_q.backward()
        self.critic_opt.step()
        diag = {"train/critic_loss": float(loss_q.item())}
        if self.global_step % s.policy_freq == 0:
            for _ in range(s.policy_freq):  # compensates the delay, as MOSAC does
                pi_action, log_prob = self.actor.sample(obs, None, self.update_gen)
                with frozen(self.critic):
                    min_q = self._twin_min(self.critic(obs, pi_action), scalarise)
                loss_pi = (self.alpha * log_prob - min_q).mean()
                self.actor_opt.zero_grad(set_to_none=True)
                loss_pi.backward()
                self.actor_opt.step()
                if s.autotune:
                    with torch.no_grad():
                        _, fresh = self.actor.sample(obs, None, self.update_gen)
                    self._alpha_step((-self.log_alpha * (fresh + self.target_entropy)).mean())
            diag |= {"train/actor_loss": float(loss_pi.item()), "train/entropy": -float(log_prob.detach().mean())}
        return diag

    def _update_discrete(self, batch: Transitions, scalarise: Scalarise) -> dict[str, float]:
        s, (obs, action, reward, next_obs, terminated, _) = self.settings, batch
        with torch.no_grad():
            next_logits = self.actor(next_obs)
            next_probs, next_log_pi = F.softmax(next_logits, dim=-1), F.log_softmax(next_logits, dim=-1)
            next_min = self._twin_min(self.critic_target(next_obs), scalarise)  # (n, A)
            next_v = (next_probs * (next_min - self.alpha * next_log_pi)).sum(dim=1)
            y = scalarise(reward, self.w) + (1.0 - terminated) * s.gamma * next_v
        q = self.critic(obs)
        idx = action.long().reshape(-1, 1)
        q1 = scalarise(q[0], self.w).gather(1, idx).reshape(-1)
        q2 = scalarise(q[1], self.w).gather(1, idx).reshape(-1)
        loss_q = F.mse_loss(q1, y) + F.mse_loss(q2, y)
        self.critic_opt.zero_grad(set_to_none=True)
        loss_q.backward()
        self.critic_opt.step()

        logits = self.actor(obs)
        probs, log_pi = F.softmax(logits, dim=-1), F.log_softmax(logits, dim=-1)
        with torch.no_grad():
            min_q = self._twin_min(self.critic(obs), scalarise)
        loss_pi = (probs * (self.alpha * log_pi - min_q)).mean()
        self.actor_opt.zero_grad(set_to_none=True)
        loss_pi.backward()
        self.actor_opt.step()
        if s.autotune:
            gap = (log_pi + self.target_entropy).detach()
            self._alpha_step((probs.detach() * (-self.log_alpha.exp() * gap)).mean())
        entropy = -(probs * log_pi).sum(dim=1).detach().mean()
        return {"train/critic_loss": float(loss_q.item()), "train/actor_loss": float(loss_pi.item()),
                "train/entropy": float(entropy)}

    def _alpha_step(self, loss: torch.Tensor) -> None:
        self.alpha_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.alpha_opt.step()

    # -- checkpointing -----------------------------------------------------------------------
    _GENS = ("act_gen", "update_gen", "eval_gen")

    def modules(self) -> dict[str, Any]:
        return {"actor": self.actor, "critic": self.critic, "critic_target": self.critic_target,
                "actor_opt": self.actor_opt, "critic_opt": self.critic_opt, "alpha_opt": self.alpha_opt}

    def state_dict(self) -> dict[str, Any]:
        """Networks, optimisers, α, weight, step counter and generators (not the buffer)."""
        return {**module_states(self.modules()), **generator_states(self, self._GENS),
                "log_alpha": self.log_alpha.detach().clone(), "weight": self.weight.copy(),
                "global_step": self.global_step}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        load_module_states(self.modules(), state)
        restore_generators(self, {k: state[k] for k in self._GENS})
        with torch.no_grad():
            self.log_alpha.copy_(torch.as_tensor(state["log_alpha"]))
        self.set_weight(state["weight"])
        self.global_step = int(state["global_step"])


@torch.no_grad()
def greedy(actor: Any, obs: torch.Tensor, discrete: bool) -> torch.Tensor:
    """The deterministic action of a MOSAC actor (or a snapshot of one) for ``obs (n, obs_dim)``."""
    return actor(obs).argmax(dim=-1) if discrete else actor.deterministic(obs)
