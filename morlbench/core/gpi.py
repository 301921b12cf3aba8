"""Generalised policy improvement (GPI) over a set of successor-feature policies.

Barreto et al. ("Successor features for transfer in reinforcement learning", NeurIPS 2017): given
policies π_1..π_P with successor features ψ_i(s, a) ∈ ℝ^d (so Q_i(s, a; w) = wᵀψ_i(s, a)), the GPI
policy for a weight w acts a = argmax_a max_i wᵀψ_i(s, a); it is at least as good as every π_i on
w. Used by SFOLS (acting, its SF-DQN target and its OLS evaluations) and meant for GPI-LS / GPI-PD.

- Discrete actions, :func:`gpi_actions`: the argmax over all (policy, action) pairs of a batch.
- Continuous actions, :func:`gpi_candidates`: the argmax over a is replaced by a maximum over the
  candidate actions {π_j(s)} the policies' actors propose, each scored by max_i wᵀψ_i(s, π_j(s)).

Ties go to the first policy, then to the first action (the official SFOLS ``GPI.eval`` takes the
max over actions per policy and then the first policy with the largest value, which is the same).
Pure functions on tensors; shapes: ``P`` policies (critics), ``J`` candidate actions, ``n`` rows,
``A`` discrete actions, ``d`` objectives.
"""

from __future__ import annotations

import torch


def gpi_scores(psi: torch.Tensor, pref: torch.Tensor) -> torch.Tensor:
    """Scalarised values wᵀψ_i(s, a): ``psi (P, n, A, d)``, ``pref (n, d)`` → ``(P, n, A)``."""
    if psi.dim() != 4 or pref.dim() != 2 or psi.shape[1] != pref.shape[0] or psi.shape[3] != pref.shape[1]:
        raise ValueError(f"psi must be (P, n, A, d) and pref (n, d), got {tuple(psi.shape)} and {tuple(pref.shape)}")
    return torch.einsum("pnad,nd->pna", psi, pref)


def gpi_actions(psi: torch.Tensor, pref: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The GPI action and the policy that proposes it, per row.

    Args:
        psi: ``(P, n, A, d)`` ψ_i(s_r, a) of every policy i at every row's state.
        pref: ``(n, d)`` each row's weight w.

    Returns:
        ``(actions (n,), policies (n,))`` int64: a_r = argmax_a max_i wᵣᵀψ_i(s_r, a) and the i
        attaining it (first policy, then first action, on ties).
    """
    scores = gpi_scores(psi, pref)  # (P, n, A)
    p, n, a = scores.shape
    flat = scores.permute(1, 0, 2).reshape(n, p * a)  # policy-major per row
    best = flat.argmax(dim=1)
    return best % a, best // a


def gpi_candidates(psi: torch.Tensor, pref: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The GPI choice among candidate actions, per row.

    Args:
        psi: ``(P, J, n, d)`` ψ_i(s_r, π_j(s_r)): critic i at candidate action j of row r.
        pref: ``(n, d)`` each row's weight w.

    Returns:
        ``(candidates (n,), critics (n,))`` int64: j*_r = argmax_j max_i wᵣᵀψ_i(s_r, π_j(s_r)) (the
        first candidate on ties) and the critic i attaining the maximum at j*_r (the first on ties).
    """
    if psi.dim() != 4 or pref.dim() != 2 or psi.shape[2] != pref.shape[0] or psi.shape[3] != pref.shape[1]:
        raise ValueError(f"psi must be (P, J, n, d) and pref (n, d), got {tuple(psi.shape)} and {tuple(pref.shape)}")
    scores = torch.einsum("pjnd,nd->pjn", psi, pref)  # (P, J, n)
    per_candidate, critic = scores.max(dim=0)  # (J, n) each
    best = per_candidate.argmax(dim=0)  # (n,)
    rows = torch.arange(scores.shape[2], device=psi.device)
    return best, critic[best, rows]
