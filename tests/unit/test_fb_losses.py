"""Hand-computed values for the FB losses, z inference and network blocks of ``morlbench.core.fb``."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from torch import nn

from morlbench.core import fb


def t(x) -> torch.Tensor:
    return torch.as_tensor(x, dtype=torch.float32)


def test_measure_loss_hand_computed():
    # M1 - disc·T = [[.5, 1.5], [2, 3]] -> off-diagonal squares 2.25, 4 -> mean 3.125
    # M2 - disc·T = [[-.5, .5], [0, -1]] -> 0.25, 0 -> 0.125; offdiag = ½(3.125 + 0.125) = 1.625
    # diag = -(mean(1, 4) + mean(0, 0)) = -2.5
    f = t([[[1, 2], [3, 4]], [[0, 1], [1, 0]]])  # with B = I, M_k = F_k·Bᵀ = F_k
    loss, offdiag, diag = fb.measure_loss(f, torch.eye(2), t([[1, 1], [1, 1]]), t([0.5, 1.0]))
    assert offdiag.item() == pytest.approx(1.625)
    assert diag.item() == pytest.approx(-2.5)
    assert loss.item() == pytest.approx(-0.875)


def test_measure_loss_matches_official_masked_form():
    gen = torch.Generator().manual_seed(0)
    f, b = torch.randn(2, 5, 3, generator=gen), torch.randn(5, 3, generator=gen)
    target = torch.randn(5, 5, generator=gen)
    discount = 0.99 * (1 - t([0, 1, 0, 0, 1]))
    m = f @ b.T
    off = ~torch.eye(5, dtype=torch.bool)
    ref_off = 0.5 * sum((mk - discount[:, None] * target)[off].pow(2).mean() for mk in m)
    ref_diag = -sum(mk.diag().mean() for mk in m)
    loss, offdiag, _ = fb.measure_loss(f, b, target, discount)
    assert offdiag.item() == pytest.approx(ref_off.item(), rel=1e-6)
    assert loss.item() == pytest.approx((ref_off + ref_diag).item(), rel=1e-6)


def test_orthonormality_loss_hand_computed():
    # C = BBᵀ = [[1, 1], [1, 2]]: mean off-diagonal square 1, mean diagonal 1.5 -> 1 - 3 = -2
    assert fb.orthonormality_loss(t([[1, 0], [1, 1]])).item() == pytest.approx(-2.0)


def test_pseudo_reward_hand_computed():
    # cov = BᵀB/2 = diag(0.5, 2), inverse diag(2, 0.5); B·inv = [[2, 0], [0, 1]]; rows · z
    r = fb.pseudo_reward(t([[1, 0], [0, 2]]), t([[1, 1], [3, 4]]))
    assert r.tolist() == pytest.approx([2.0, 4.0])


def test_q_loss_sum_and_mean():
    q, target = t([[1, 2], [3, 4]]), t([1, 1])  # squares [[0, 1], [4, 9]]
    assert fb.q_loss(q, target, "sum").item() == pytest.approx(14.0)
    assert fb.q_loss(q, target, "mean").item() == pytest.approx(7.0)


def test_reward_q_loss_hand_computed():
    # λᵀr = [0.5, 1]; y = λᵀr + γ(1 - done)·min_k Q̄ = [0.5 + 0.9·2, 1 + 0·4] = [2.3, 1]
    reward, lam = t([[1, 0], [0, 2]]), t([[0.5, 0.5]])
    target = fb.Scalarization()(reward, lam) + t([0.9, 0.0]) * fb.twin_min(t([[2, 5], [3, 4]]))
    assert target.tolist() == pytest.approx([2.3, 1.0])
    q = t([[2.3, 0.0], [1.3, 2.0]])  # squares [[0, 1], [1, 1]]
    assert fb.q_loss(q, target, "sum").item() == pytest.approx(3.0)


def test_pseudo_q_loss_hand_computed():
    # r̃ = [2, 4] (above), y = r̃ + 0.5·[1, 1] = [2.5, 4.5]; FB's mean reduction per head, summed
    target = fb.pseudo_reward(t([[1, 0], [0, 2]]), t([[1, 1], [3, 4]])) + 0.5 * t([1, 1])
    q = t([[2.5, 4.5], [3.5, 2.5]])  # squares [[0, 0], [1, 4]] -> means 0 and 2.5
    assert fb.q_loss(q, target, "mean").item() == pytest.approx(2.5)


def test_actor_loss_on_twin_minimum():
    assert fb.actor_loss(t([[1, 5], [2, 3]])).item() == pytest.approx(-2.0)


def test_scalarizations():
    r, lam = t([4, -2]), t([0.25, 0.75])
    assert fb.Scalarization()(r, lam).item() == pytest.approx(-0.5)
    tch = fb.Scalarization("tchebycheff", mu=0.1, ref=(1.0, 0.0))
    # λ(r - ref)/μ = (10, 5) -> 0.1·log(e^10 + e^5)
    value = tch(t([3, 1]), t([0.5, 0.5])).item()
    assert value == pytest.approx(0.1 * math.log(math.exp(10) + math.exp(5)), rel=1e-6)


def test_boltzmann_target_hand_computed():
    target_f = t([[[[1, 3]]], [[[2, 2]]]])  # (2 heads, N=1, d_z=1, |A|=2)
    fbar, next_q = fb.boltzmann_target(target_f, t([[1]]), temp=1.0)
    pi = np.exp([1, 2]) / np.exp([1, 2]).sum()  # softmax of min_k Q = [1, 2]
    assert fbar[:, 0, 0].tolist() == pytest.approx([pi[0] * 1 + pi[1] * 3, 2.0], rel=1e-6)
    assert next_q.item() == pytest.approx(pi[0] * 1 + pi[1] * 2, rel=1e-6)


def test_infer_z_is_normalised_weighted_mean():
    # mean_i w_i B_i = ([6, 0] + [0, 4]) / 2 = [3, 2], rescaled to norm √2
    z = fb.infer_z(t([[3, 0], [0, 4]]), t([2, 1]))
    assert z.tolist() == pytest.approx((np.array([3, 2]) / math.sqrt(13) * math.sqrt(2)).tolist(), rel=1e-6)
    assert torch.linalg.norm(z).item() == pytest.approx(math.sqrt(2))


def test_pg_explore_linear_matches_formula():
    torch.manual_seed(0)
    backward = fb.BackwardMap((3,), 4, 8)
    gen = torch.Generator().manual_seed(1)
    x, r = torch.randn(6, 3, generator=gen), torch.randn(6, 2, generator=gen)
    lam = t([[0.3, 0.7], [1.0, 0.0]])
    z = fb.infer_z_per_pref(backward, x, r, lam, fb.Scalarization(), pref_input=False)
    b = backward(x)
    for m in range(2):
        manual = ((r @ lam[m])[:, None] * b).mean(0)
        manual = 2.0 * manual / manual.norm()  # √d_z = 2
        torch.testing.assert_close(z[m], manual)


def test_pg_explore_per_row_pairs_each_reward_with_its_own_state():
    """The official discrete batch misalignment is not reproduced: z_m uses B(x_i, λ_m) with r_i, duplicates folded
    exactly."""
    torch.manual_seed(0)
    backward = fb.BackwardMap((2, 2), 4, 8, arch="discrete")
    x = t([[0, 1], [2, 3], [0, 1], [4, 4], [2, 3]])  # repeated rows exercise the dedup
    r = t([[1, -1], [0, -1], [5, -1], [0, -1], [2, -1]])
    lam = t([[0.5, 0.5], [0.9, 0.1], [0.2, 0.8]])
    z = fb.infer_z_per_pref(backward, x, r, lam, fb.Scalarization(), pref_input=True, max_rows=4)
    for m in range(3):
        b = backward(x, lam[m].expand(5, 2))
        manual = ((r @ lam[m])[:, None] * b).mean(0)
        torch.testing.assert_close(z[m], 2.0 * manual / manual.norm(), rtol=1e-5, atol=1e-6)


def test_pg_explore_per_row_skips_zero_reward_inputs_exactly():
    """Inputs whose rewards are all zero (Fruit Tree's inner nodes) are skipped; z is unchanged."""
    torch.manual_seed(0)
    backward = fb.BackwardMap((2, 2), 4, 8, arch="discrete")
    x = t([[0, 1], [2, 3], [0, 1], [4, 4], [5, 5]])
    r = t([[0, 0], [3, 1], [0, 0], [0, 0], [1, 2]])  # [0, 1] and [4, 4] carry no reward
    lam = t([[0.5, 0.5], [0.9, 0.1]])
    z = fb.infer_z_per_pref(backward, x, r, lam, fb.Scalarization(), pref_input=True)
    calls = []
    counting = lambda xs, ps: calls.append(xs.shape[-2]) or backward(xs, ps)  # noqa: E731
    fb.infer_z_per_pref(counting, x, r, lam, fb.Scalarization(), pref_input=True)
    assert calls == [2]  # only [2, 3] and [5, 5] are evaluated
    for m in range(2):
        b = backward(x, lam[m].expand(5, 2))
        manual = ((r @ lam[m])[:, None] * b).mean(0)
        torch.testing.assert_close(z[m], 2.0 * manual / manual.norm(), rtol=1e-5, atol=1e-6)
    zero = fb.infer_z_per_pref(backward, x, torch.zeros_like(r), lam, fb.Scalarization(), pref_input=True)
    assert torch.count_nonzero(zero) == 0  # no reward anywhere: z = 0, as normalising a zero mean gives


def test_cosine_weights_hand_computed_and_sampling():
    stored = np.array([[1.0, 0.0], [0.0, 1.0], [0.6, 0.8]])
    p = fb.cosine_weights(stored, np.array([1.0, 0.0]))
    expected = np.exp([1.0, 0.0, 0.6]) / np.exp([1.0, 0.0, 0.6]).sum()
    np.testing.assert_allclose(p, expected, rtol=1e-12)
    idx = fb.cosine_weighted_indices(np.random.default_rng(0), stored, np.array([1.0, 0.0]), 200_000)
    np.testing.assert_allclose(np.bincount(idx, minlength=3) / len(idx), expected, atol=5e-3)
    again = fb.cosine_weighted_indices(np.random.default_rng(0), stored, np.array([1.0, 0.0]), 200_000)
    np.testing.assert_array_equal(idx, again)


def test_sphere_gaussian_z_norm():
    z = fb.sphere_gaussian_z(5, 9, torch.Generator().manual_seed(0))
    torch.testing.assert_close(torch.linalg.norm(z, dim=1), torch.full((5,), 3.0))


def test_backward_rows_have_norm_sqrt_zdim():
    torch.manual_seed(0)
    b = fb.BackwardMap((3,), 16, 8)(torch.randn(7, 3))
    torch.testing.assert_close(torch.linalg.norm(b, dim=1), torch.full((7,), 4.0))


def test_split_linear_equals_linear_on_concatenation():
    torch.manual_seed(0)
    layer = fb.SplitLinear((3, 2), 4)
    a, b = torch.randn(5, 3), torch.randn(1, 2)  # a shared second input broadcasts
    ref = nn.functional.linear(torch.cat([a, b.expand(5, 2)], -1), layer.weight, layer.bias)
    torch.testing.assert_close(layer(a, b), ref)


def test_twin_mlp_equals_two_separate_mlps():
    torch.manual_seed(0)
    twin = fb.TwinMLP((6, 5, 3))
    h = torch.randn(4, 6)
    out = twin(h)
    for k in range(2):
        w0, b0, w1, b1 = twin.weights[0][k], twin.biases[0][k], twin.weights[1][k], twin.biases[1][k]
        ref = nn.functional.linear(torch.relu(nn.functional.linear(h, w0, b0)), w1, b1)
        torch.testing.assert_close(out[k], ref)
        torch.testing.assert_close(w0 @ w0.T, torch.eye(5), atol=1e-5, rtol=0)  # orthogonal per head


def test_truncated_normal_sample_clamps_with_straight_through_gradient():
    actor = fb.Actor(3, 2, 2, 8, 4, np.array([-1.0, -0.4]), np.array([1.0, 0.4]), layernorm=True)
    mu = t([[0.99, 0.39], [0.0, 0.0]]).requires_grad_(True)
    a = actor.sample(mu, std=10.0, generator=torch.Generator().manual_seed(0), clip=0.3)
    assert torch.all(a <= actor.high - 1e-6 + 1e-7) and torch.all(a >= actor.low + 1e-6 - 1e-7)
    assert torch.all((a - mu).abs() <= 0.3 + 1e-6)  # the noise was clipped at ±0.3
    a.sum().backward()
    torch.testing.assert_close(mu.grad, torch.ones(2, 2))
    out = actor(torch.randn(4, 3), torch.randn(1, 2))
    assert out.shape == (4, 2) and torch.all(out.abs() <= actor.high)


def test_forward_maps_shapes_and_shared_z():
    torch.manual_seed(0)
    f = fb.ForwardMap(3, 2, 4, 8, 6, layernorm=True)
    obs, act, z = torch.randn(5, 3), torch.randn(5, 2), torch.randn(1, 4)
    out = f(obs, act, z)
    assert out.shape == (2, 5, 4)
    torch.testing.assert_close(out, f(obs, act, z.expand(5, 4)))
    for arch in ("morl-fb", "fb"):
        d = fb.DiscreteForwardMap(2, 4, 3, 8, arch=arch)
        assert d(torch.randn(5, 2), torch.randn(5, 4)).shape == (2, 5, 4, 3)
