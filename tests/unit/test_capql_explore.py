"""CAPQL's training action: the ``paper`` preset acts with the deterministic tanh(mean) (morl-baselines,
which the MORL-FB paper ran); the default samples a ~ π (the original CAPQL code)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from morlbench import configs
from morlbench.algorithms.capql import CAPQL
from morlbench.core.seeding import SeedBundle

ENV = "mo-mountaincarcontinuous-v0"
# learning_starts 5, no update in the first 40 steps (update_every 1000): the actor stays as built.
TINY = {"hidden": (16, 16), "batch_size": 4, "learning_starts": 5, "buffer_size": 100, "update_every": 1000,
        "log_every": 20}


def _capql(handle_factory, explore: str) -> CAPQL:
    torch.manual_seed(0)
    return CAPQL(CAPQL.Config(**TINY, explore=explore), handle_factory(ENV), seeds=SeedBundle(1))


def test_paper_preset_acts_with_the_mean_and_the_others_sample():
    for env in ("hopper3d", "walker2d", ENV):
        assert configs.resolve(CAPQL, "capql", env, "paper", {}).explore == "mean"
        for preset in ("smoke", "cpu"):
            assert configs.resolve(CAPQL, "capql", env, preset, {}).explore == "sample"
        assert configs.resolve(CAPQL, "capql", env, "paper", {"explore": "sample"}).explore == "sample"
    assert CAPQL.Config().explore == "sample"


@pytest.mark.parametrize("explore", ["mean", "sample"])
def test_training_action_after_warm_up(handle_factory, explore):
    algo = _capql(handle_factory, explore)
    with torch.no_grad():  # a known mean: tanh(0.3) on every step (MountainCar's bounds are ±1)
        algo.actor.mean.weight.zero_()
        algo.actor.mean.bias.fill_(0.3)
    list(algo.train(40))
    assert algo.updates == 0
    acted = algo.buffer.action[5:40, 0]
    expected = np.float32(np.tanh(np.float32(0.3)))
    if explore == "mean":
        assert np.allclose(acted, expected, rtol=0, atol=1e-6)
    else:
        assert len(np.unique(acted)) == len(acted) and np.abs(acted - expected).max() > 0.1
    assert len(np.unique(algo.buffer.action[:5, 0])) == 5  # warm-up: uniform random either way
