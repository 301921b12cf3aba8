"""Contract tests, parametrised over the algorithm registry: every algorithm, present and
future, runs them on a tiny discrete and a tiny continuous env (where it supports the kind)."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest
import torch

from morlbench import checkpoint, configs, registry
from morlbench.core.protocol import BudgetExceeded
from morlbench.core.seeding import SeedBundle
from morlbench.runner import RunRequest, run_one

from conftest import TINY_CONTINUOUS, TINY_DISCRETE, make_handle

STEPS = 300


def cases():
    out = []
    for name in registry.names():
        kinds = registry.load(name).action_kinds
        if "discrete" in kinds:
            out.append((name, TINY_DISCRETE))
        if "continuous" in kinds:
            out.append((name, TINY_CONTINUOUS))
    return out


CASES = cases()
IDS = [f"{a}-{e}" for a, e in CASES]


def build(name: str, env: str, seed: int = 0, allowance: int = 10**9):
    cls = registry.load(name)
    cfg = configs.resolve(cls, name, env, "smoke", {})
    handle = make_handle(env, allowance)
    torch.manual_seed(SeedBundle(seed).int("torch-init"))
    return cls(cfg, handle, seeds=SeedBundle(seed), device="cpu"), handle


def drain(algo, until: int) -> list[dict]:
    return [dict(d) for d in algo.train(until)]


def probe(handle, n: int = 16, seed: int = 0):
    rng = np.random.default_rng(seed)
    info = handle.info
    obs = np.stack([handle.make().reset(seed=i)[0] for i in range(n)]).astype(np.float32)
    prefs = rng.dirichlet(np.ones(info.reward_dim), size=n).astype(np.float32)
    return obs, prefs


def test_names_line_up():
    for name, target in registry.ALGORITHMS.items():
        module, _, _ = target.partition(":")
        assert module == f"morlbench.algorithms.{name.replace('-', '_')}"
        cls = registry.load(name)
        assert cls.Config.name == name
        assert cls.action_kinds and cls.action_kinds <= {"discrete", "continuous"}
        assert configs.validate_all(name, cls) == []
    for name, target in registry.REFERENCE.items():  # ref-* adapters: their classes load without the extra
        module, _, _ = target.partition(":")
        assert name.startswith("ref-") and name not in registry.ALGORITHMS
        assert module == f"morlbench.algorithms.reference.{name.removeprefix('ref-').replace('-', '_')}"
        cls = registry.load(name, need_extra=False)
        assert cls.Config.name == name
        assert cls.action_kinds and cls.action_kinds <= {"discrete", "continuous"}
        assert configs.validate_all(name, cls) == []


@pytest.mark.parametrize(("name", "env"), CASES, ids=IDS)
def test_train_act_and_budget(name, env):
    algo, handle = build(name, env, allowance=STEPS)
    diags = drain(algo, STEPS)
    assert handle.counter.steps == STEPS, "train() must stop exactly at until_env_step"
    assert diags, "train() yields diagnostics"
    assert all(k.startswith("train/") for d in diags for k in d)
    handle.counter.allowance = STEPS + 5  # exactly 5 more steps allowed: all of them taken, not one more
    drain(algo, STEPS + 5)
    assert handle.counter.steps == STEPS + 5
    with pytest.raises(BudgetExceeded):
        drain(algo, STEPS + 6)
    assert handle.counter.steps == STEPS + 5, "the refused step is not counted"
    obs, prefs = probe(handle)
    actions = np.asarray(algo.act(obs, prefs))
    info = handle.info
    if info.discrete:
        assert actions.shape == (len(obs),)
        assert np.issubdtype(actions.dtype, np.integer)
        assert actions.min() >= 0 and actions.max() < info.action_dim
    else:
        assert actions.shape == (len(obs), info.action_dim)
        assert np.all(actions >= info.action_low - 1e-6) and np.all(actions <= info.action_high + 1e-6)


@pytest.mark.parametrize(("name", "env"), CASES, ids=IDS)
def test_state_dict_round_trip_continues_identically(name, env):
    a, _ = build(name, env)
    drain(a, STEPS // 2)
    state = checkpoint.loads(checkpoint.dumps(a.state_dict()))  # the safe on-disk format
    b, hb = build(name, env)
    b.load_state_dict(state)
    hb.counter.steps = STEPS // 2
    da, db = drain(a, STEPS), drain(b, STEPS)
    assert da == db
    obs, prefs = probe(hb, seed=1)
    for algo in (a, b):
        if hasattr(algo, "begin_evaluation"):
            algo.begin_evaluation(7)
    np.testing.assert_array_equal(np.asarray(a.act(obs, prefs)), np.asarray(b.act(obs, prefs)))


@pytest.mark.parametrize(("name", "env"), CASES, ids=IDS)
def test_same_seed_same_stored_returns(name, env, tmp_path):
    def run(root, seed=0):
        req = RunRequest(algo=name, env=env, seed=seed, budget=STEPS, preset="smoke", results=root,
                         eval_prefs=6, eval_episodes=2, eval_every=STEPS // 2, curve_prefs=3,
                         progress=False, checkpoint_every=STEPS)
        out = run_one(req)
        assert out.status == "complete", out.message
        return pd.read_parquet(out.run_dir / "returns.parquet")

    first, second = run(tmp_path / "a"), run(tmp_path / "b")
    pd.testing.assert_frame_equal(first, second)
    assert {"curve", "final"} <= set(first["phase"])
