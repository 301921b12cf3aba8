"""MO-PPO: PPO with a vector value head and an advantage scalarised by the agent's weight.

The learner of PGMORL (Xu et al., ICML 2020), as morl-baselines' ``single_policy/ser/mo_ppo.py``
runs it (itself CleanRL's continuous PPO with a d-dimensional critic):

- a Gaussian actor π(a | s) = N(μ(s), diag(exp(log σ)²)) with a state-independent log σ, and a
  separate critic V(s) ∈ ℝ^d; both 64-64 tanh MLPs, orthogonal init (hidden gain √2, actor head
  0.01, critic head 1), biases 0;
- GAE per objective (:func:`gae`): δ_t = r_t + γ(1 − done_t)·V(s_{t+1}) − V(s_t),
  A_t = δ_t + γλ(1 − done_t)·A_{t+1}, returns = A + V; ``done`` = terminated or truncated (no
  bootstrap through a time-limit cut, as CleanRL and morl-baselines);
- the advantage scalarised by the weight, wᵀA_vec (:func:`scalarised_advantage`), normalised per
  minibatch;
- the clipped surrogate, the clipped vector value loss 0.5·mean(max((V − R)², (V_clip − R)²))
  over samples and objectives, an entropy bonus (coef 0 by default) (:func:`ppo_loss`); Adam
  ε 1e-5, gradient norm clipped at 0.5;
- observation normalisation with running statistics (:class:`RunningMeanStd`, Gymnasium's
  ``NormalizeObservation``: (o − μ)/√(σ² + 1e-8), then clipped at ±10) that are frozen for
  evaluation, and per-objective reward normalisation by the running std of the discounted return
  (:class:`RewardNormaliser`, MO-Gymnasium's ``MONormalizeReward``, then clipped at ±10).

Shapes: ``T`` steps per env, ``E`` envs, ``d`` objectives, ``B`` samples.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import nn

from morlbench.core.nets import mlp


class RunningMeanStd:
    """Running mean and variance over batches (Chan et al.'s parallel update, Gymnasium's form).

    Starts at mean 0, var 1, count 1e-4, as Gymnasium's ``RunningMeanStd``. ``frozen`` stops
    :meth:`update` (evaluation uses the statistics without changing them).
    """

    def __init__(self, shape: tuple[int, ...], epsilon: float = 1e-4) -> None:
        self.mean = np.zeros(shape, dtype=np.float64)
        self.var = np.ones(shape, dtype=np.float64)
        self.count = float(epsilon)
        self.frozen = False

    def update(self, x: np.ndarray) -> None:
        """Fold the rows of ``x (B, *shape)`` into the statistics (no-op when frozen)."""
        if self.frozen:
            return
        x = np.asarray(x, dtype=np.float64).reshape(-1, *self.mean.shape)
        b_mean, b_var, b_count = x.mean(axis=0), x.var(axis=0), x.shape[0]
        delta = b_mean - self.mean
        total = self.count + b_count
        m2 = self.var * self.count + b_var * b_count + delta**2 * self.count * b_count / total
        self.mean = self.mean + delta * b_count / total
        self.var = m2 / total
        self.count = total

    def state_dict(self) -> dict[str, Any]:
        return {"mean": self.mean.copy(), "var": self.var.copy(), "count": self.count}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.mean = np.asarray(state["mean"], dtype=np.float64).copy()
        self.var = np.asarray(state["var"], dtype=np.float64).copy()
        self.count = float(state["count"])


def normalise_obs(obs: np.ndarray, rms: RunningMeanStd, clip: float = 10.0) -> np.ndarray:
    """(o − μ)/√(σ² + 1e-8) clipped at ±clip, float32."""
    out = (np.asarray(obs, dtype=np.float64) - rms.mean) / np.sqrt(rms.var + 1e-8)
    return np.clip(out, -clip, clip).astype(np.float32)


class RewardNormaliser:
    """Per-objective reward scaling by the running std of each env copy's discounted return.

    G ← γ·G + r (G reset to 0 after a terminal step), the statistics updated with G, and the
    reward divided by √(var + 1e-8), then clipped at ±clip (MONormalizeReward per objective).
    """

    def __init__(self, num_envs: int, d: int, gamma: float, clip: float = 10.0) -> None:
        self.gamma, self.clip = float(gamma), float(clip)
        self.returns = np.zeros((num_envs, d), dtype=np.float64)
        self.rms = RunningMeanStd((d,))

    def __call__(self, copy: int, reward: np.ndarray, terminated: bool) -> np.ndarray:
        self.returns[copy] = self.returns[copy] * self.gamma * (1.0 - float(terminated)) + reward
        self.rms.update(self.returns[copy][None])
        out = np.asarray(reward, dtype=np.float64) / np.sqrt(self.rms.var + 1e-8)
        return np.clip(out, -self.clip, self.clip).astype(np.float32)

    def state_dict(self) -> dict[str, Any]:
        return {"returns": self.returns.copy(), "rms": self.rms.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.returns = np.asarray(state["returns"], dtype=np.float64).copy()
        self.rms.load_state_dict(state["rms"])


def gae(rewards: torch.Tensor, values: torch.Tensor, dones: torch.Tensor, next_value: torch.Tensor,
        gamma: float, lam: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimation for every objective.

    Args:
        rewards: ``(T, E, d)``; values: ``(T, E, d)`` V(s_t); dones: ``(T, E)`` 1 where the
            episode ended after step t; next_value: ``(E, d)`` V of the observation after the last step.

    Returns:
        ``(advantages (T, E, d), returns (T, E, d))``.
    """
    T = rewards.shape[0]
    adv = torch.zeros_like(rewards)
    last = torch.zeros_like(next_value)
    for t in reversed(range(T)):
        nxt = next_value if t == T - 1 else values[t + 1]
        live = (1.0 - dones[t]).unsqueeze(-1)
        delta = rewards[t] + gamma * live * nxt - values[t]
        last = delta + gamma * lam * live * last
        adv[t] = last
    return adv, adv + values


def scalarised_advantage(adv_vec: torch.Tensor, weight: torch.Tensor, normalise: bool = True) -> torch.Tensor:
    """wᵀA over the last axis, ``(B, d) → (B,)``, then (optionally) standardised: (x − mean)/(std + 1e-8)."""
    adv = adv_vec @ weight
    if normalise and adv.numel() > 1:
        adv = (adv - adv.mean()) / (adv.std() + 1e-8)
    return adv


def ppo_loss(new_logp: torch.Tensor, old_logp: torch.Tensor, adv: torch.Tensor, new_v: torch.Tensor,
             old_v: torch.Tensor, returns: torch.Tensor, entropy: torch.Tensor, *, clip: float,
             vf_coef: float, ent_coef: float, clip_vloss: bool = True) -> tuple[torch.Tensor, dict[str, float]]:
    """The PPO loss: clipped surrogate − ent_coef·entropy + vf_coef·(clipped) vector value loss.

    Args:
        new_logp, old_logp, adv, entropy: ``(B,)``; new_v, old_v, returns: ``(B, d)``.

    Returns:
        ``(loss, diagnostics)``.
    """
    ratio = torch.exp(new_logp - old_logp)
    pg = torch.max(-adv * ratio, -adv * torch.clamp(ratio, 1.0 - clip, 1.0 + clip)).mean()
    unclipped = (new_v - returns) ** 2
    if clip_vloss:
        v_clip = old_v + torch.clamp(new_v - old_v, -clip, clip)
        v_loss = 0.5 * torch.max(unclipped, (v_clip - returns) ** 2).mean()
    else:
        v_loss = 0.5 * unclipped.mean()
    ent = entropy.mean()
    loss = pg - ent_coef * ent + vf_coef * v_loss
    return loss, {"train/pg_loss": pg.item(), "train/v_loss": v_loss.item(), "train/entropy": ent.item()}


def _init(layer: nn.Module, gain: float) -> None:
    if isinstance(layer, nn.Linear):
        nn.init.orthogonal_(layer.weight, gain)
        nn.init.zeros_(layer.bias)


def _net(in_dim: int, hidden: tuple[int, ...], out_dim: int, head_gain: float) -> nn.Sequential:
    net = mlp(in_dim, hidden, out_dim, activation=nn.Tanh)
    linears = [m for m in net if isinstance(m, nn.Linear)]
    for m in linears[:-1]:
        _init(m, math.sqrt(2.0))
    _init(linears[-1], head_gain)
    return net


@dataclass(frozen=True, slots=True)
class PPOSettings:
    """Hyper-parameters of one MO-PPO learner (morl-baselines' defaults for PGMORL)."""

    hidden: tuple[int, ...] = (64, 64)
    lr: float = 3e-4
    gamma: float = 0.995
    gae_lambda: float = 0.95
    num_minibatches: int = 32
    update_epochs: int = 10
    clip_coef: float = 0.2
    ent_coef: float = 0.0
    vf_coef: float = 0.5
    clip_vloss: bool = True
    max_grad_norm: float = 0.5
    norm_adv: bool = True
    adam_eps: float = 1e-5


class MOPPO(nn.Module):
    """Actor (Gaussian, state-independent log σ) and vector critic, with their Adam optimiser."""

    def __init__(self, obs_dim: int, action_dim: int, d: int, settings: PPOSettings) -> None:
        super().__init__()
        self.settings = settings
        self.actor_mean = _net(obs_dim, settings.hidden, action_dim, 0.01)
        self.log_std = nn.Parameter(torch.zeros(action_dim))
        self.critic = _net(obs_dim, settings.hidden, d, 1.0)
        self.optimizer = torch.optim.Adam(self.parameters(), lr=settings.lr, eps=settings.adam_eps)

    def dist(self, obs: torch.Tensor) -> torch.distributions.Normal:
        mean = self.actor_mean(obs)
        return torch.distributions.Normal(mean, self.log_std.expand_as(mean).exp())

    @torch.no_grad()
    def sample(self, obs: torch.Tensor, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(action, log π(action), V(obs))`` for a batch, the noise from ``generator``."""
        mean = self.actor_mean(obs)
        std = self.log_std.expand_as(mean).exp()
        noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device=mean.device)
        action = mean + std * noise
        logp = torch.distributions.Normal(mean, std).log_prob(action).sum(-1)
        return action, logp, self.critic(obs)

    def update(self, batch: dict[str, torch.Tensor], weight: torch.Tensor,
               generator: torch.Generator) -> dict[str, float]:
        """``update_epochs`` passes of shuffled minibatches over a flat batch of ``B`` samples.

        ``batch`` holds ``obs (B, obs_dim)``, ``actions (B, A)``, ``logp (B,)``, ``values (B, d)``,
        ``advantages (B, d)``, ``returns (B, d)``. Returns the last minibatch's diagnostics.
        """
        s = self.settings
        n = batch["obs"].shape[0]
        mb = max(1, n // s.num_minibatches)
        diag: dict[str, float] = {}
        for _ in range(s.update_epochs):
            order = torch.randperm(n, generator=generator)
            for start in range(0, n - mb + 1, mb):
                idx = order[start:start + mb]
                dist = self.dist(batch["obs"][idx])
                new_logp = dist.log_prob(batch["actions"][idx]).sum(-1)
                adv = scalarised_advantage(batch["advantages"][idx], weight, s.norm_adv)
                loss, diag = ppo_loss(new_logp, batch["logp"][idx], adv, self.critic(batch["obs"][idx]),
                                      batch["values"][idx], batch["returns"][idx], dist.entropy().sum(-1),
                                      clip=s.clip_coef, vf_coef=s.vf_coef, ent_coef=s.ent_coef,
                                      clip_vloss=s.clip_vloss)
                self.optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(self.parameters(), s.max_grad_norm)
                self.optimizer.step()
        return diag
