"""Seeding streams, preference samplers and the replay buffer."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from morlbench.core import weights
from morlbench.core.buffers import ReplayBuffer
from morlbench.core.nets import load_module_states, module_states
from morlbench.core.seeding import SeedBundle, generator_states, restore_generators


def test_streams_are_named_and_independent():
    s = SeedBundle(3)
    assert s.numpy("a").random() == SeedBundle(3).numpy("a").random()
    assert s.numpy("a").random() != s.numpy("b").random()
    assert s.numpy("a").random() != SeedBundle(4).numpy("a").random()
    assert s.numpy("a", 1).random() != s.numpy("a", 2).random()
    g1, g2 = s.torch("t"), SeedBundle(3).torch("t")
    assert torch.equal(torch.rand(3, generator=g1), torch.rand(3, generator=g2))
    assert 0 <= s.int("x") < 2**63

def test_generator_and_module_states_round_trip():
    """Checkpoint helpers: numpy and torch generators resume their streams; modules reload by name."""

    class Owner:
        def __init__(self, seed: int) -> None:
            bundle = SeedBundle(seed)
            self.np_rng = bundle.numpy("a")
            self.torch_gen = bundle.torch("b")

    src, dst = Owner(1), Owner(2)
    src.np_rng.random(3)
    torch.rand(3, generator=src.torch_gen)
    saved = generator_states(src, ("np_rng", "torch_gen"))
    expected = (src.np_rng.random(4), torch.rand(4, generator=src.torch_gen))
    restore_generators(dst, saved)
    assert np.array_equal(dst.np_rng.random(4), expected[0])
    assert torch.equal(torch.rand(4, generator=dst.torch_gen), expected[1])

    torch.manual_seed(0)
    a, b = torch.nn.Linear(3, 2), torch.nn.Linear(3, 2)
    opt_a = torch.optim.Adam(a.parameters())
    a(torch.ones(1, 3)).sum().backward()
    opt_a.step()
    opt_b = torch.optim.Adam(b.parameters())
    load_module_states({"net": b, "opt": opt_b}, module_states({"net": a, "opt": opt_a}))
    assert torch.equal(a.weight, b.weight) and torch.equal(a.bias, b.bias)
    assert opt_b.state_dict()["state"][0]["step"] == opt_a.state_dict()["state"][0]["step"]
    with pytest.raises(KeyError):
        load_module_states({"net": b, "missing": opt_b}, {"net": a.state_dict()})



@pytest.mark.parametrize("sampler", [weights.dirichlet, weights.abs_normal, weights.uniform_normalised, weights.cone])
def test_samplers_are_on_the_simplex(sampler):
    x = sampler(np.random.default_rng(0), 3, 200)
    assert x.shape == (200, 3)
    assert np.all(x >= 0)
    np.testing.assert_allclose(x.sum(axis=1), 1.0)


def test_cone_stays_within_its_angle():
    x = weights.cone(np.random.default_rng(1), 2, 2000, angle_deg=22.5)
    w0 = np.ones(2) / np.sqrt(2)
    cos = (x @ w0) / np.linalg.norm(x, axis=1)
    assert np.degrees(np.arccos(np.clip(cos, -1, 1))).max() <= 22.5 + 1e-9
    assert 0.28 < x[:, 0].min() < 0.31 and 0.69 < x[:, 0].max() < 0.72  # CAPQL's 22.5° cone: w₁ ∈ [0.29, 0.71]


def test_grids_and_constrained_set():
    g = weights.grid_2d(21)
    assert g.shape == (21, 2) and g[1].tolist() == pytest.approx([0.05, 0.95])
    np.testing.assert_allclose(weights.simplex_grid(2, 20), g)
    assert len(weights.simplex_grid(3, 4)) == 15
    c = weights.constrained_set(3)
    np.testing.assert_allclose(c, [[1, 0, 0], [0, 1, 0], [0, 0, 1], [1 / 3, 1 / 3, 1 / 3]])


def test_buffer_ring_sampling_and_state():
    buf = ReplayBuffer(4, (2,), (), 2, SeedBundle(0).numpy("b"), pref_dim=2, action_dtype=np.int64)
    for i in range(6):
        buf.add(np.full(2, i), i, np.ones(2), np.full(2, i + 1), i == 5, pref=np.array([0.5, 0.5]))
    assert len(buf) == 4 and buf.ptr == 2
    assert sorted(buf.obs[:, 0].tolist()) == [2, 3, 4, 5]
    buf.add(np.zeros((2, 2)), np.array([1, 2]), np.ones((2, 2)), np.zeros((2, 2)), np.array([0, 1]),
            pref=np.ones((2, 2)) / 2)
    assert buf.ptr == 0 and len(buf) == 4
    state = buf.state_dict()
    other = ReplayBuffer(4, (2,), (), 2, SeedBundle(9).numpy("b"), pref_dim=2, action_dtype=np.int64)
    other.load_state_dict(state)
    a, b = buf.sample(16), other.sample(16)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    t = a.to_torch()
    assert isinstance(t.obs, torch.Tensor) and t.obs.shape == (16, 2)
    with pytest.raises(ValueError):
        ReplayBuffer(2, (1,), (), 1, np.random.default_rng(0)).sample(1)
