"""Vector-critic DQN core: a preference-conditioned Q(s, w) ∈ ℝ^{|A|×d} and its helpers.

Shared by Envelope, GPI-LS/PD (discrete), PD-MORL (discrete) and SFOLS-DQN. Greedy actions
maximise the scalarised value wᵀQ(s, a, w). The target rules live here as pure functions on
tensors so tests can check them on hand-made Q tables: :func:`envelope_target` (the envelope over
actions and sampled preferences) and :func:`scalarised_greedy_target` (plain double-DQN style, greedy by wᵀQ).

Shapes: ``n`` batch rows, ``A`` actions, ``d`` objectives, ``K`` candidate preferences.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

from morlbench.core.nets import mlp, orthogonal_init_


class VectorQNetwork(nn.Module):
    """``[obs ‖ w] → MLP → |A|·d``, reshaped to ``(n, A, d)``; orthogonal init (gain 1, bias 0).

    Args:
        obs_dim: flat observation size.
        n_actions: number of discrete actions ``A``.
        reward_dim: number of objectives ``d`` (the preference has the same length).
        hidden: hidden widths, e.g. ``(256, 256, 256, 256)``.
    """

    def __init__(self, obs_dim: int, n_actions: int, reward_dim: int, hidden: Sequence[int]) -> None:
        super().__init__()
        self.n_actions = int(n_actions)
        self.reward_dim = int(reward_dim)
        self.net = orthogonal_init_(mlp(obs_dim + reward_dim, hidden, self.n_actions * self.reward_dim))

    def forward(self, obs: torch.Tensor, pref: torch.Tensor) -> torch.Tensor:
        """``obs (..., obs_dim)``, ``pref (..., d)`` → ``Q (..., A, d)``."""
        out = self.net(torch.cat((obs, pref), dim=-1))
        return out.unflatten(-1, (self.n_actions, self.reward_dim))


def scalarise(q: torch.Tensor, pref: torch.Tensor) -> torch.Tensor:
    """wᵀQ over the last axis: ``q (..., A, d)``, ``pref (..., d)`` → ``(..., A)``."""
    return torch.einsum("...ad,...d->...a", q, pref)


def greedy_actions(q: torch.Tensor, pref: torch.Tensor) -> torch.Tensor:
    """``argmax_a wᵀQ(s, a, w)``: ``q (n, A, d)``, ``pref (n, d)`` → ``(n,)`` int64 (first max on ties)."""
    return scalarise(q, pref).argmax(dim=-1)


def epsilon_greedy(
    greedy: np.ndarray, n_actions: int, epsilon: float, rng: np.random.Generator
) -> np.ndarray:
    """Replace each greedy action by a uniform one with probability ``epsilon``.

    Two draws per row from ``rng`` (the coin, then the random action), whatever the outcome,
    so the stream advances the same way for any ``epsilon``.
    """
    greedy = np.asarray(greedy, dtype=np.int64).reshape(-1)
    coin = rng.random(greedy.shape)
    random = rng.integers(0, n_actions, size=greedy.shape)
    return np.where(coin < epsilon, random, greedy)


def linear_schedule(start: float, end: float, duration: int | None, t: int) -> float:
    """``start`` moving linearly to ``end`` over ``duration`` steps (``t`` clipped to
    [0, duration]), then ``end``; always ``start`` when ``duration`` is None."""
    if duration is None:
        return float(start)
    if duration <= 0:
        return float(end)
    frac = min(max(t / duration, 0.0), 1.0)
    return float(start + frac * (end - start))


def gather_actions(q: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
    """``Q(s, a)`` of the taken actions: ``q (n, A, d)``, ``action (n,)`` → ``(n, d)``."""
    idx = action.long().reshape(-1, 1, 1).expand(-1, 1, q.shape[-1])
    return q.gather(1, idx).squeeze(1)


def envelope_target(
    q_online: torch.Tensor, q_target: torch.Tensor, pref: torch.Tensor, candidates: torch.Tensor
) -> torch.Tensor:
    """The envelope bootstrap vector Q_target(s', a*, w*) (Yang, Sun & Narasimhan, NeurIPS 2019).

    (a*, w*) = argmax over actions a and candidate preferences w' ∈ W' of
    wᵀQ_online(s', a, w'), scalarised by the row's own preference w; the returned vector is the
    target network's Q at that pair (double-DQN style).

    Args:
        q_online: ``(n, K, A, d)`` online-network Q(s'_i, ·, w'_k).
        q_target: ``(n, K, A, d)`` target-network Q(s'_i, ·, w'_k).
        pref: ``(n, d)`` each row's own preference w.
        candidates: ``(K, d)`` the sampled preferences W' (only their count is used here; the
            Q tensors are already evaluated at them).

    Returns:
        ``(n, d)`` bootstrap vectors (no reward, discount or termination applied).
    """
    n, k, a, d = q_online.shape
    if candidates.shape[0] != k:
        raise ValueError(f"{candidates.shape[0]} candidate preferences for Q evaluated at {k}")
    scores = torch.einsum("nkad,nd->nka", q_online, pref).reshape(n, k * a)
    best = scores.argmax(dim=1)
    return q_target.reshape(n, k * a, d)[torch.arange(n, device=q_target.device), best]


def scalarised_greedy_target(
    q_online: torch.Tensor, q_target: torch.Tensor, pref: torch.Tensor
) -> torch.Tensor:
    """Double-DQN style vector bootstrap: a* = argmax_a wᵀQ_online(s', a, w), return Q_target(s', a*, w).

    Args:
        q_online: ``(n, A, d)``; q_target: ``(n, A, d)``; pref: ``(n, d)``.

    Returns:
        ``(n, d)``.
    """
    return gather_actions(q_target, greedy_actions(q_online, pref))


def td_target(
    reward: torch.Tensor, terminated: torch.Tensor, bootstrap: torch.Tensor, gamma: float
) -> torch.Tensor:
    """``y = r + γ(1 − terminated)·bootstrap``; reward, bootstrap ``(n, d)``, terminated ``(n,)``."""
    return reward + gamma * (1.0 - terminated.reshape(-1, 1)) * bootstrap


def homotopy_loss(q: torch.Tensor, y: torch.Tensor, pref: torch.Tensor, lam: float) -> torch.Tensor:
    """Envelope's loss ``(1 − λ)·MSE(Q, y) + λ·MSE(wᵀQ, wᵀy)`` (Yang et al. 2019, L_A and L_B).

    ``q``, ``y``: ``(n, d)``; ``pref``: ``(n, d)``; ``lam`` in [0, 1]. With ``lam = 0`` only the
    vector loss L_A is computed.
    """
    vector = torch.mean((q - y) ** 2)
    if lam <= 0:
        return vector
    scalar = torch.mean(((q - y) * pref).sum(dim=-1) ** 2)
    return (1.0 - lam) * vector + lam * scalar
