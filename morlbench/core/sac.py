"""Vector-critic SAC core: tanh-Gaussian actor, twin vector critic, and the losses as pure functions.

Shared by CAPQL, Q-Pensieve and MORL/D's MOSAC. The actor and the
critics take the preference as an input (``pref_dim = d``), or none (``pref_dim = 0``, MOSAC's
single-weight policies). The critic returns one value vector in ℝ^d per twin; the entropy term
is subtracted from **every** objective component of the target (CAPQL, Q-Pensieve). The two
twin reductions of the baselines are :func:`twin_reduce` modes: ``"elementwise"`` (CAPQL: the
minimum per objective) and ``"scalarised"`` (Q-Pensieve: the whole vector of the twin whose
wᵀQ is smaller).

Shapes: ``n`` batch rows, ``K`` twins, ``d`` objectives, ``m`` action dimensions. Actions are in
the env's bounds everywhere (the actor scales ``tanh`` to them, the critic takes them as
stored in the buffer).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator, Sequence
from typing import Literal

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from morlbench.core.nets import mlp, orthogonal_init_

#: log-std clamp of the Gaussian before the tanh (SAC; CAPQL, Q-Pensieve).
LOG_STD_MIN, LOG_STD_MAX = -20.0, 2.0

_HALF_LOG_2PI = 0.5 * math.log(2.0 * math.pi)

TwinMode = Literal["elementwise", "scalarised"]


def _cat(*parts: torch.Tensor | None) -> torch.Tensor:
    return torch.cat([p for p in parts if p is not None], dim=-1)


class TanhGaussianActor(nn.Module):
    """π(a | s, w): ``[obs ‖ w] → MLP → (mean, log_std)``, a = tanh(u)·scale + bias, u ~ N(mean, std²).

    Args:
        obs_dim: flat observation size.
        pref_dim: preference size (``0``: not preference-conditioned).
        action_dim: action size ``m``.
        hidden: hidden widths of the shared body, e.g. ``(256, 256)``.
        action_low, action_high: the env's action bounds, ``(m,)``.
    """

    def __init__(
        self,
        obs_dim: int,
        pref_dim: int,
        action_dim: int,
        hidden: Sequence[int],
        action_low: np.ndarray,
        action_high: np.ndarray,
    ) -> None:
        super().__init__()
        if not hidden:
            raise ValueError("the actor needs at least one hidden layer")
        self.body = mlp(obs_dim + pref_dim, hidden, None)
        self.mean = nn.Linear(hidden[-1], action_dim)
        self.log_std = nn.Linear(hidden[-1], action_dim)
        orthogonal_init_(self)
        low = torch.as_tensor(np.asarray(action_low, dtype=np.float32))
        high = torch.as_tensor(np.asarray(action_high, dtype=np.float32))
        self.register_buffer("scale", (high - low) / 2.0)
        self.register_buffer("bias", (high + low) / 2.0)

    def forward(
        self, obs: torch.Tensor, pref: torch.Tensor | None = None
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(mean, log_std)`` of the pre-tanh Gaussian, each ``(n, m)``; log_std clamped to [−20, 2]."""
        h = self.body(_cat(obs, pref))
        return self.mean(h), self.log_std(h).clamp(LOG_STD_MIN, LOG_STD_MAX)

    def sample(
        self, obs: torch.Tensor, pref: torch.Tensor | None, generator: torch.Generator
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised sample: ``(action (n, m), log π(action | s, w) (n,))``.

        The noise comes from ``generator`` only; gradients flow through mean and std.
        """
        mean, log_std = self(obs, pref)
        noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device=mean.device)
        u = mean + log_std.exp() * noise
        action = torch.tanh(u) * self.scale + self.bias
        return action, squashed_log_prob(noise, log_std, u, self.scale)

    def deterministic(self, obs: torch.Tensor, pref: torch.Tensor | None = None) -> torch.Tensor:
        """The evaluation action tanh(mean)·scale + bias, ``(n, m)``."""
        mean, _ = self(obs, pref)
        return torch.tanh(mean) * self.scale + self.bias


def squashed_log_prob(
    noise: torch.Tensor, log_std: torch.Tensor, u: torch.Tensor, scale: torch.Tensor
) -> torch.Tensor:
    """log-density of a = tanh(u)·scale + bias with u = mean + std·noise, summed over action dims.

    log N(u; mean, std²) − Σ log(scale·(1 − tanh²u)), with the change-of-variables term in the
    stable form log(1 − tanh²u) = 2(log 2 − u − softplus(−2u)) (no ε inside a log).

    Args:
        noise, log_std, u: ``(n, m)``; scale: ``(m,)``.

    Returns:
        ``(n,)``.
    """
    gaussian = (-0.5 * noise.pow(2) - log_std - _HALF_LOG_2PI).sum(dim=-1)
    log_det = (torch.log(scale) + 2.0 * (math.log(2.0) - u - F.softplus(-2.0 * u))).sum(dim=-1)
    return gaussian - log_det


class VectorCritic(nn.Module):
    """``K`` independent critics Q_k(s, a, w) ∈ ℝ^d, each ``[obs ‖ a ‖ w] → MLP → d``; orthogonal init.

    Args:
        obs_dim, action_dim, pref_dim: input sizes (``pref_dim = 0``: unconditioned).
        reward_dim: output size ``d``.
        hidden: hidden widths of each critic.
        n_critics: number of twins ``K``.
        layernorm: LayerNorm in every hidden layer (GPI-LS/PD's critics).
        dropout: dropout probability in every hidden layer (``morlbench.core.nets.SeededDropout``).
    """

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        pref_dim: int,
        reward_dim: int,
        hidden: Sequence[int],
        n_critics: int = 2,
        *,
        layernorm: bool = False,
        dropout: float = 0.0,
    ) -> None:
        super().__init__()
        if n_critics < 1:
            raise ValueError("n_critics must be at least 1")
        in_dim = obs_dim + action_dim + pref_dim
        self.nets = nn.ModuleList(
            orthogonal_init_(mlp(in_dim, hidden, reward_dim, layernorm=layernorm, dropout=dropout))
            for _ in range(n_critics)
        )

    def forward(
        self, obs: torch.Tensor, action: torch.Tensor, pref: torch.Tensor | None = None
    ) -> torch.Tensor:
        """``(K, n, d)``."""
        x = _cat(obs, action, pref)
        return torch.stack([net(x) for net in self.nets])


def twin_reduce(
    q: torch.Tensor, mode: TwinMode = "elementwise", pref: torch.Tensor | None = None
) -> torch.Tensor:
    """Reduce ``K`` twins ``q (K, n, d)`` to one vector per row, ``(n, d)``.

    ``"elementwise"``: min_k Q_k per objective (CAPQL). ``"scalarised"``: the vector of the twin
    k* = argmin_k wᵀQ_k (Q-Pensieve, TD3 cores); needs ``pref (n, d)``; the first twin on ties.
    """
    if mode == "elementwise":
        return q.min(dim=0).values
    if mode == "scalarised":
        if pref is None:
            raise ValueError("scalarised twin reduction needs the preference")
        k = torch.einsum("knd,nd->kn", q, pref).argmin(dim=0)
        return q[k, torch.arange(q.shape[1], device=q.device)]
    raise ValueError(f"unknown twin reduction {mode!r}")


def soft_target(
    reward: torch.Tensor,
    terminated: torch.Tensor,
    next_q: torch.Tensor,
    next_log_prob: torch.Tensor,
    gamma: float,
    alpha: float,
) -> torch.Tensor:
    """Soft vector target y = r + γ(1 − terminated)·(Q'(s', a') − α·log π(a' | s')·1).

    The entropy term is subtracted from every objective component.

    Args:
        reward: ``(n, d)``; terminated: ``(n,)``; next_q: ``(n, d)`` (already twin-reduced);
        next_log_prob: ``(n,)``.

    Returns:
        ``(n, d)``.
    """
    soft = next_q - alpha * next_log_prob.reshape(-1, 1)
    return reward + gamma * (1.0 - terminated.reshape(-1, 1)) * soft


def critic_loss(q: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
    """(1/K)·Σ_k MSE(Q_k, y), the MSE averaged over rows and objectives: ``q (K, n, d)``, ``y (n, d)``."""
    return torch.mean((q - y.unsqueeze(0)) ** 2)


def actor_loss(q_pi: torch.Tensor, log_prob: torch.Tensor, pref: torch.Tensor, alpha: float) -> torch.Tensor:
    """mean[α·log π(a | s, w) − wᵀQ(s, a, w)] with a ~ π.

    Args:
        q_pi: ``(n, d)`` twin-reduced Q at the sampled actions; log_prob: ``(n,)``; pref: ``(n, d)``.
    """
    return torch.mean(alpha * log_prob - (q_pi * pref).sum(dim=-1))


@contextlib.contextmanager
def frozen(module: nn.Module) -> Iterator[nn.Module]:
    """Turn off ``requires_grad`` on ``module``'s parameters inside the block (gradients still
    flow through it to its inputs, e.g. to the actor's action)."""
    params = [p for p in module.parameters() if p.requires_grad]
    for p in params:
        p.requires_grad_(False)
    try:
        yield module
    finally:
        for p in params:
            p.requires_grad_(True)
