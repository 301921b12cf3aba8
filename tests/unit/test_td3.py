"""The vector-critic TD3 core, checked by hand on tiny tensors: twin selection by the scalarised
value, target-policy smoothing, the vector target, the losses, the actor's bounds, soft updates."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from torch import nn

from morlbench.core import td3


class FixedCritic(nn.Module):
    """Returns a fixed ``(K, n, d)`` tensor whatever the input (records the actions it saw)."""

    def __init__(self, q: torch.Tensor) -> None:
        super().__init__()
        self.q = q
        self.seen: list[torch.Tensor] = []

    def forward(self, obs, action, pref=None):
        self.seen.append(action)
        return self.q


class FixedActor(nn.Module):
    """An actor stub with the attributes :func:`td3.smoothed_target_actions` reads."""

    def __init__(self, action: torch.Tensor, low: float, high: float) -> None:
        super().__init__()
        self.action = action
        m = action.shape[-1]
        self.low, self.high = torch.full((m,), low), torch.full((m,), high)
        self.scale, self.bias = (self.high - self.low) / 2, (self.high + self.low) / 2

    def forward(self, obs, pref=None):
        return self.action


def test_select_twin_keeps_the_whole_vector_of_the_smaller_scalarised_twin():
    # twin 0 and twin 1 for three rows, d = 2
    q = torch.tensor([
        [[1.0, 5.0], [4.0, 0.0], [2.0, 2.0]],
        [[2.0, 2.0], [0.0, 3.0], [3.0, 1.0]],
    ])
    w = torch.tensor([[0.5, 0.5], [1.0, 0.0], [0.5, 0.5]])
    # row 0: wᵀq = 3.0 vs 2.0 -> twin 1, (2, 2) (the element-wise min would be (1, 2));
    # row 1: 4.0 vs 0.0 -> twin 1, (0, 3); row 2: 2.0 vs 2.0, a tie -> the first twin, (2, 2).
    expected = torch.tensor([[2.0, 2.0], [0.0, 3.0], [2.0, 2.0]])
    torch.testing.assert_close(td3.select_twin(q, w), expected, rtol=0, atol=0)
    assert not torch.equal(td3.select_twin(q, w), q.min(dim=0).values)


def test_select_twin_depends_on_the_preference():
    q = torch.tensor([[[1.0, 5.0]], [[3.0, 2.0]]])
    # w = (1, 0): 1 < 3 -> twin 0; w = (0, 1): 5 > 2 -> twin 1
    torch.testing.assert_close(td3.select_twin(q, torch.tensor([[1.0, 0.0]])), torch.tensor([[1.0, 5.0]]))
    torch.testing.assert_close(td3.select_twin(q, torch.tensor([[0.0, 1.0]])), torch.tensor([[3.0, 2.0]]))


def test_smoothed_target_actions_clip_the_noise_then_the_action():
    action = torch.tensor([[0.9, -0.2], [0.0, 0.0]])
    actor = FixedActor(action, low=-1.0, high=1.0)
    g = torch.Generator().manual_seed(3)
    out = td3.smoothed_target_actions(actor, torch.zeros(2, 1), None, noise_std=0.2, noise_clip=0.5, generator=g)
    eps = torch.randn((2, 2), generator=torch.Generator().manual_seed(3))
    expected = (action + (eps * 0.2).clamp(-0.5, 0.5)).clamp(-1.0, 1.0)
    torch.testing.assert_close(out, expected, rtol=0, atol=0)
    # huge σ: the noise is exactly ±clip·scale, then the action is clipped to the bounds
    wide = FixedActor(torch.tensor([[0.0, 0.0]]), low=-2.0, high=2.0)  # scale 2
    out = td3.smoothed_target_actions(wide, torch.zeros(1, 1), None, 1e6, 0.5, torch.Generator().manual_seed(0))
    assert torch.all(out.abs() == 1.0)  # 0 ± 0.5·2
    edge = FixedActor(torch.tensor([[1.9, -1.9]]), low=-2.0, high=2.0)
    out = td3.smoothed_target_actions(edge, torch.zeros(1, 1), None, 1e6, 0.5, torch.Generator().manual_seed(0))
    assert torch.all(out.abs() <= 2.0)


def test_td3_target_by_hand():
    q_next = torch.tensor([
        [[1.0, 5.0], [4.0, 0.0]],
        [[2.0, 2.0], [0.0, 3.0]],
    ])
    critic = FixedCritic(q_next)
    actor = FixedActor(torch.tensor([[0.3], [0.4]]), -1.0, 1.0)
    reward = torch.tensor([[1.0, -1.0], [0.5, 0.5]])
    terminated = torch.tensor([0.0, 1.0])
    w = torch.tensor([[0.5, 0.5], [1.0, 0.0]])
    y = td3.td3_target(actor, critic, reward, torch.zeros(2, 3), terminated, w, gamma=0.9, noise_std=0.0,
                       noise_clip=0.5, generator=torch.Generator().manual_seed(0))
    # row 0 keeps twin 1's (2, 2): y = (1, -1) + 0.9·(2, 2); row 1 is terminal: y = r
    torch.testing.assert_close(y, torch.tensor([[2.8, 0.8], [0.5, 0.5]]))
    torch.testing.assert_close(critic.seen[0], torch.tensor([[0.3], [0.4]]))  # σ = 0: no noise


def test_vector_td_target_masks_terminal_rows():
    y = td3.vector_td_target(torch.ones(2, 2), torch.tensor([1.0, 0.0]), torch.full((2, 2), 10.0), 0.5)
    torch.testing.assert_close(y, torch.tensor([[1.0, 1.0], [6.0, 6.0]]))


def test_critic_loss_sums_the_twins():
    q = torch.tensor([[[1.0, 0.0]], [[3.0, 0.0]]])
    y = torch.zeros(1, 2)
    # mse: mean(1, 0) = 0.5 and mean(9, 0) = 4.5; smooth L1: mean(0.5, 0) = 0.25 and mean(2.5, 0) = 1.25
    assert td3.critic_loss(q, y, "mse").item() == pytest.approx(5.0)
    assert td3.critic_loss(q, y, "smooth_l1").item() == pytest.approx(1.5)
    with pytest.raises(ValueError):
        td3.critic_loss(q, y, "l3")  # type: ignore[arg-type]


def test_actor_loss_is_minus_the_mean_scalarised_value():
    q = torch.tensor([[2.0, 4.0], [1.0, -1.0]])
    w = torch.tensor([[0.5, 0.5], [1.0, 0.0]])
    assert td3.actor_loss(q, w).item() == pytest.approx(-(3.0 + 1.0) / 2)


def test_deterministic_actor_bounds_and_init():
    torch.manual_seed(0)
    low, high = np.array([0.0, -0.4], dtype=np.float32), np.array([2.0, 0.4], dtype=np.float32)
    for init in ("orthogonal", "xavier"):
        actor = td3.DeterministicActor(3, 2, 2, (8,), low, high, init=init)
        assert all(torch.all(m.bias == 0) for m in actor.modules() if isinstance(m, nn.Linear))
        out = actor(torch.randn(64, 3) * 100, torch.rand(64, 2))
        assert out.shape == (64, 2)
        assert torch.all(out >= torch.as_tensor(low)) and torch.all(out <= torch.as_tensor(high))
    # tanh(±∞)·scale + bias hits the bounds exactly
    nn.init.zeros_(actor.net[-1].weight)
    nn.init.constant_(actor.net[-1].bias, 1e3)
    torch.testing.assert_close(actor(torch.zeros(1, 3), torch.zeros(1, 2)), torch.tensor([[2.0, 0.4]]))
    unconditioned = td3.DeterministicActor(3, 0, 2, (8,), low, high)
    assert unconditioned(torch.zeros(5, 3)).shape == (5, 2)
    with pytest.raises(ValueError):
        td3.init_(nn.Linear(2, 2), "kaiming")  # type: ignore[arg-type]


def test_soft_update_all_moves_every_target():
    a, b = nn.Linear(2, 2), nn.Linear(2, 2)
    ta, tb = nn.Linear(2, 2), nn.Linear(2, 2)
    for m in (ta, tb):
        nn.init.zeros_(m.weight)
        nn.init.zeros_(m.bias)
    td3.soft_update_all(0.25, (ta, a), (tb, b))
    torch.testing.assert_close(ta.weight, 0.25 * a.weight)
    torch.testing.assert_close(tb.bias, 0.25 * b.bias)
