"""Vector-critic TD3 core: a deterministic preference-conditioned actor, twin vector critics, and
the TD3 pieces as pure functions on tensors.

Shared by PD-MORL (continuous) and meant for SFOLS-TD3 and GPI-LS/PD on continuous tasks. TD3
(Fujimoto, van Hoof & Meger, "Addressing Function Approximation Error in Actor-Critic Methods",
ICML 2018) with a critic Q_k(s, a, w) ∈ ℝ^d per twin:

- target-policy smoothing: ã' = clip(π̄(s', w) + clip(N(0, σ²), ±c)·scale, low, high)
  (:func:`smoothed_target_actions`);
- twin selection by the **scalarised** value: the whole vector of the twin k* = argmin_k
  wᵀQ̄_k(s', ã', w), never an element-wise minimum (:func:`select_twin`);
- y = r + γ(1 − terminated)·Q̄_{k*}(s', ã', w) (:func:`td3_target` does all three);
- critic loss Σ_k ℓ(Q_k(s, a, w), y) (:func:`critic_loss`), actor loss −mean wᵀQ_1(s, π(s, w), w)
  (:func:`actor_loss`), the actor step and the Polyak update of both targets every
  ``policy_delay`` critic steps (the caller's loop; :func:`soft_update_all`).

The twin critics are :class:`morlbench.core.sac.VectorCritic` (K independent ``[obs ‖ a ‖ w] →
MLP → d`` nets, output ``(K, n, d)``); it is re-exported here so a TD3 user imports one module.
Pass ``pref_dim = 0`` for critics and actors that are not preference-conditioned (the
preference then only scalarises the twin selection and the actor loss).

Shapes: ``n`` batch rows, ``K`` twins, ``d`` objectives, ``m`` action dimensions. Actions are in
the env's bounds everywhere; noise scales are fractions of the half-range ``(high − low)/2``
(the TD3 authors' ``main.py``, sfujim/TD3, multiplies its 0.2 / 0.5 by ``max_action``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Literal

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from morlbench.core.nets import mlp, orthogonal_init_, soft_update_, xavier_normal_init_
from morlbench.core.sac import VectorCritic, twin_reduce

__all__ = [
    "DeterministicActor",
    "VectorCritic",
    "actor_loss",
    "critic_loss",
    "select_twin",
    "smoothed_target_actions",
    "soft_update_all",
    "td3_target",
    "vector_td_target",
]

Init = Literal["orthogonal", "xavier"]


def init_(module: nn.Module, init: Init) -> nn.Module:
    """Re-initialise every Linear of ``module``: ``"orthogonal"`` (morl-baselines) or ``"xavier"``
    (xavier-normal, PD-MORL); zero biases either way."""
    if init == "orthogonal":
        return orthogonal_init_(module)
    if init == "xavier":
        return xavier_normal_init_(module)
    raise ValueError(f"unknown init {init!r}")


class DeterministicActor(nn.Module):
    """π(s, w) = tanh(MLP([obs ‖ w]))·scale + bias, inside the env's action bounds.

    Args:
        obs_dim: flat observation size.
        pref_dim: preference size (``0``: not preference-conditioned).
        action_dim: action size ``m``.
        hidden: hidden widths, e.g. ``(400, 400)``.
        action_low, action_high: the env's action bounds, ``(m,)``.
        init: ``"orthogonal"`` or ``"xavier"`` weights, zero biases.
    """

    def __init__(
        self,
        obs_dim: int,
        pref_dim: int,
        action_dim: int,
        hidden: Sequence[int],
        action_low: np.ndarray,
        action_high: np.ndarray,
        init: Init = "orthogonal",
    ) -> None:
        super().__init__()
        self.net = init_(mlp(obs_dim + pref_dim, hidden, action_dim), init)
        low = torch.as_tensor(np.asarray(action_low, dtype=np.float32))
        high = torch.as_tensor(np.asarray(action_high, dtype=np.float32))
        self.register_buffer("scale", (high - low) / 2.0)
        self.register_buffer("bias", (high + low) / 2.0)
        self.register_buffer("low", low)
        self.register_buffer("high", high)

    def forward(self, obs: torch.Tensor, pref: torch.Tensor | None = None) -> torch.Tensor:
        """``(n, m)`` actions for ``obs (n, obs_dim)`` and ``pref (n, d)`` (or None)."""
        x = obs if pref is None else torch.cat((obs, pref), dim=-1)
        return torch.tanh(self.net(x)) * self.scale + self.bias


def smoothed_target_actions(
    actor_target: DeterministicActor,
    next_obs: torch.Tensor,
    pref: torch.Tensor | None,
    noise_std: float,
    noise_clip: float,
    generator: torch.Generator,
) -> torch.Tensor:
    """ã' = clip(π̄(s', w) + clip(ε, −c, c)·scale, low, high), ε ~ N(0, σ²) from ``generator``.

    ``noise_std`` σ and ``noise_clip`` c are fractions of the action half-range. Returns ``(n, m)``.
    """
    action = actor_target(next_obs, pref)
    eps = torch.randn(action.shape, generator=generator, dtype=action.dtype, device=action.device)
    noise = (eps * noise_std).clamp(-noise_clip, noise_clip) * actor_target.scale
    return torch.maximum(torch.minimum(action + noise, actor_target.high), actor_target.low)


def select_twin(q: torch.Tensor, pref: torch.Tensor) -> torch.Tensor:
    """The whole vector of the twin with the smaller scalarised value, per row.

    ``q (K, n, d)``, ``pref (n, d)`` → ``(n, d)`` with row i = q[k*_i, i], k*_i = argmin_k wᵢᵀq[k, i]
    (the first twin on ties, as ``torch.min`` in PD-MORL's code).
    """
    return twin_reduce(q, "scalarised", pref)


def vector_td_target(
    reward: torch.Tensor, terminated: torch.Tensor, next_q: torch.Tensor, gamma: float
) -> torch.Tensor:
    """y = r + γ(1 − terminated)·next_q; ``reward``, ``next_q`` ``(n, d)``, ``terminated`` ``(n,)``."""
    return reward + gamma * (1.0 - terminated.reshape(-1, 1)) * next_q


@torch.no_grad()
def td3_target(
    actor_target: DeterministicActor,
    critic_target: VectorCritic,
    reward: torch.Tensor,
    next_obs: torch.Tensor,
    terminated: torch.Tensor,
    pref: torch.Tensor,
    *,
    gamma: float,
    noise_std: float,
    noise_clip: float,
    generator: torch.Generator,
    conditioned: bool = True,
) -> torch.Tensor:
    """The vector TD3 target y = r + γ(1 − terminated)·Q̄_{k*}(s', ã', w), ``(n, d)``.

    Smoothed target actions (:func:`smoothed_target_actions`), the target critics at them, the
    twin chosen by the scalarised value (:func:`select_twin`). ``conditioned = False`` feeds no
    preference to the networks (``pref`` still selects the twin).
    """
    net_pref = pref if conditioned else None
    next_action = smoothed_target_actions(actor_target, next_obs, net_pref, noise_std, noise_clip, generator)
    next_q = select_twin(critic_target(next_obs, next_action, net_pref), pref)
    return vector_td_target(reward, terminated, next_q, gamma)


def critic_loss(
    q: torch.Tensor, y: torch.Tensor, kind: Literal["mse", "smooth_l1"] = "mse"
) -> torch.Tensor:
    """Σ_k ℓ(Q_k, y), each ℓ the mean over rows and objectives: ``q (K, n, d)``, ``y (n, d)``.

    ``"mse"`` is TD3's; ``"smooth_l1"`` (Huber, β = 1) is PD-MORL's. Twins are **summed**, as both
    reference codes do (the SAC core averages them).
    """
    if kind == "mse":
        per_twin = ((q - y.unsqueeze(0)) ** 2).mean(dim=(1, 2))
    elif kind == "smooth_l1":
        per_twin = F.smooth_l1_loss(q, y.unsqueeze(0).expand_as(q), reduction="none").mean(dim=(1, 2))
    else:
        raise ValueError(f"unknown critic loss {kind!r}")
    return per_twin.sum()


def actor_loss(q_pi: torch.Tensor, pref: torch.Tensor) -> torch.Tensor:
    """−mean_i wᵢᵀQ_1(sᵢ, π(sᵢ, wᵢ), wᵢ): ``q_pi (n, d)`` (the first twin), ``pref (n, d)``."""
    return -(q_pi * pref).sum(dim=-1).mean()


def soft_update_all(tau: float, *pairs: tuple[nn.Module, nn.Module]) -> None:
    """Polyak θ̄ ← (1 − τ)·θ̄ + τ·θ for each ``(target, source)`` pair (TD3: actor and critic)."""
    for target, source in pairs:
        soft_update_(target, source, tau)
