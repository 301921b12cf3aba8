"""GPI action selection on hand-made two-policy cases (discrete and candidate-action continuous)."""

from __future__ import annotations

import pytest
import torch

from morlbench.core.gpi import gpi_actions, gpi_candidates, gpi_scores

# Two policies, two actions, d = 2: ψ_A(s, a0) = (1, 0), ψ_A(s, a1) = (0, 0.5);
# ψ_B(s, a0) = (0, 0), ψ_B(s, a1) = (0.2, 0.9).
PSI_A = torch.tensor([[1.0, 0.0], [0.0, 0.5]])
PSI_B = torch.tensor([[0.0, 0.0], [0.2, 0.9]])


def _psi(n: int) -> torch.Tensor:
    return torch.stack([PSI_A.expand(n, 2, 2), PSI_B.expand(n, 2, 2)])  # (P, n, A, d)


def test_two_policy_discrete_by_hand():
    prefs = torch.tensor([[1.0, 0.0], [0.0, 1.0], [0.5, 0.5], [0.7, 0.3]])
    actions, policies = gpi_actions(_psi(4), prefs)
    # w = (1, 0): A a0 = 1 beats B a1 = 0.2; w = (0, 1): B a1 = 0.9; w = (0.5, 0.5): A's best is
    # a0 = 0.5, B's a1 = 0.55, so GPI takes B's action; w = (0.7, 0.3): A a0 = 0.7 > B a1 = 0.41
    assert actions.tolist() == [0, 1, 1, 0]
    assert policies.tolist() == [0, 1, 1, 0]
    torch.testing.assert_close(gpi_scores(_psi(4), prefs)[:, 2], torch.tensor([[0.5, 0.25], [0.0, 0.55]]))


def test_ties_go_to_the_first_policy_then_the_first_action():
    psi = torch.stack([PSI_A.expand(1, 2, 2), PSI_A.expand(1, 2, 2)])
    actions, policies = gpi_actions(psi, torch.tensor([[0.0, 0.0]]))  # every score is 0
    assert actions.tolist() == [0] and policies.tolist() == [0]
    actions, policies = gpi_actions(psi, torch.tensor([[1.0, 0.0]]))
    assert actions.tolist() == [0] and policies.tolist() == [0]


def test_two_policy_continuous_candidates_by_hand():
    # psi[i, j] = critic i at candidate j (the action of actor j): (P=2, J=2, n, d)
    table = torch.tensor([
        [[1.0, 0.0], [2.0, 0.4]],   # critic 0 at candidates 0, 1
        [[0.2, 0.2], [0.3, 0.9]],   # critic 1 at candidates 0, 1
    ])
    prefs = torch.tensor([[1.0, 0.0], [0.0, 1.0], [0.8, 0.2]])
    psi = table.unsqueeze(2).expand(2, 2, 3, 2)
    cand, critic = gpi_candidates(psi, prefs)
    # w = (1, 0): candidate 1 scored by critic 0 (2.0) beats candidate 0 (1.0)
    # w = (0, 1): candidate 1 by critic 1 (0.9); w = (0.8, 0.2): candidate 1 by critic 0 (1.68)
    assert cand.tolist() == [1, 1, 1]
    assert critic.tolist() == [0, 1, 0]
    cand, critic = gpi_candidates(table[:, :1].unsqueeze(2).expand(2, 1, 1, 2), torch.tensor([[0.1, 0.9]]))
    assert cand.tolist() == [0] and critic.tolist() == [1]  # 0.2 (critic 1) > 0.1 (critic 0)


def test_shape_errors():
    with pytest.raises(ValueError, match="psi must be"):
        gpi_actions(torch.zeros(2, 3, 2), torch.zeros(3, 2))
    with pytest.raises(ValueError, match="psi must be"):
        gpi_candidates(torch.zeros(2, 2, 3, 2), torch.zeros(4, 2))
