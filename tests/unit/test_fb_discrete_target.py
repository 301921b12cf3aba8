"""``fb`` on discrete envs: the greedy target is the default (what controllable_agent's
``discrete_fb.py`` runs), the Boltzmann target at temperature 100 is one ``--set`` away."""

from __future__ import annotations

import pytest
import torch

from morlbench import configs
from morlbench.algorithms import fb as fbmod
from morlbench.algorithms.fb import FB
from morlbench.core import config as cfgmod
from morlbench.core.seeding import SeedBundle

TINY = {"start_steps": 40, "batch_size": 16, "z_dim": 4, "inference_size": 32, "hidden_dim": 16,
        "feature_dim": 8, "backward_hidden_dim": 16, "log_every": 20}


def _fb(handle_factory, **overrides) -> FB:
    torch.manual_seed(0)
    return FB(FB.Config(**{**TINY, **overrides}), handle_factory("dst"), seeds=SeedBundle(3))


def _target_f() -> tuple[torch.Tensor, torch.Tensor]:
    """F̄ of shape (2 heads, N=2, d_z=2, |A|=3) and z, with hand-checkable Q values.

    z = (1, 0): Q_k(a) = F̄_k[0, a]. Row 0: head 0 Q = (1, 5, 2), head 1 Q = (3, 4, 0) -> min (1, 4, 0),
    greedy a′ = 1. Row 1: head 0 Q = (0, 1, 7), head 1 Q = (2, 0, 6) -> min (0, 0, 6), greedy a′ = 2.
    """
    f = torch.zeros(2, 2, 2, 3)
    f[0, 0, 0] = torch.tensor([1.0, 5.0, 2.0])
    f[1, 0, 0] = torch.tensor([3.0, 4.0, 0.0])
    f[0, 1, 0] = torch.tensor([0.0, 1.0, 7.0])
    f[1, 1, 0] = torch.tensor([2.0, 0.0, 6.0])
    f[:, :, 1] = torch.arange(12, dtype=torch.float32).reshape(2, 2, 3)  # the second z coordinate's rows
    return f, torch.tensor([[1.0, 0.0], [1.0, 0.0]])


def test_defaults_and_every_preset_use_the_greedy_target():
    assert FB.Config().discrete_target == "greedy"
    assert FB.Config().boltzmann_temp == 100.0
    for preset in configs.PRESETS:
        for env in ("dst", "fruit-tree"):
            assert configs.resolve(FB, "fb", env, preset, {}).discrete_target == "greedy"
    boltz = cfgmod.replace(FB.Config(), {"discrete_target": "boltzmann"})
    assert (boltz.discrete_target, boltz.boltzmann_temp) == ("boltzmann", 100.0)
    with pytest.raises(cfgmod.ConfigError, match="did you mean 'greedy'"):
        cfgmod.replace(FB.Config(), {"discrete_target": "greedyy"})


def test_greedy_target_reads_both_heads_at_the_argmax_of_the_twin_minimum(handle_factory):
    algo = _fb(handle_factory)
    f, z = _target_f()
    target, next_q = algo._discrete_target(f, z)
    assert target.shape == (2, 2, 2)
    # row 0 at a′ = 1, row 1 at a′ = 2, for both heads and both z coordinates
    expected = torch.stack([torch.stack([f[k, 0, :, 1], f[k, 1, :, 2]]) for k in range(2)])
    assert torch.equal(target, expected)
    assert torch.equal(next_q, torch.tensor([4.0, 6.0]))


def test_boltzmann_target_is_one_set_away(handle_factory):
    algo = _fb(handle_factory, discrete_target="boltzmann")
    f, z = _target_f()
    target, next_q = algo._discrete_target(f, z)
    pi = torch.softmax(torch.tensor([[1.0, 4.0, 0.0], [0.0, 0.0, 6.0]]) / 100.0, dim=-1)
    assert torch.allclose(next_q, (pi * torch.tensor([[1.0, 4.0, 0.0], [0.0, 0.0, 6.0]])).sum(-1))
    assert torch.allclose(target, torch.einsum("na,knda->knd", pi, f))
    # at temperature 100 the policy is close to uniform, far from the greedy target
    assert not torch.allclose(next_q, torch.tensor([4.0, 6.0]), atol=0.5)


def test_update_uses_the_greedy_target_by_default(handle_factory, monkeypatch):
    """Through ``FB.update``: the default never calls the Boltzmann target; the switch does, at T = 100."""
    calls: list[float] = []
    real = fbmod.boltzmann_target

    def spy(target_f, z, temp):
        calls.append(temp)
        return real(target_f, z, temp)

    monkeypatch.setattr(fbmod, "boltzmann_target", spy)
    greedy_calls: list[int] = []
    real_greedy = fbmod.greedy_q

    def greedy_spy(forward, z):
        greedy_calls.append(forward.shape[1])
        return real_greedy(forward, z)

    monkeypatch.setattr(fbmod, "greedy_q", greedy_spy)
    algo = _fb(handle_factory)
    list(algo.train(60))
    assert algo.updates > 0 and calls == []
    assert TINY["batch_size"] in greedy_calls  # the target's argmax ran over the batch
    boltz = _fb(handle_factory, discrete_target="boltzmann")
    list(boltz.train(60))
    assert boltz.updates > 0 and calls == [100.0] * boltz.updates
