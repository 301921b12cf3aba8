"""The ``ref-*`` adapters (morl-baselines' agents under morlbench's protocol).

Without the ``reference`` extra: they are listed as needing it, and ``run`` refuses them with one line
and exit 2. With it: the contract checks that apply (exact budget, action shapes and bounds, the same
seed twice gives identical stored returns, a resumed run restarts from step 0 and says so).
"""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest
from typer.testing import CliRunner

from morlbench import configs, registry
from morlbench.cli import app

from conftest import TINY_CONTINUOUS, TINY_DISCRETE, make_handle

HAVE_EXTRA = registry.reference_available()
needs_extra = pytest.mark.skipif(not HAVE_EXTRA, reason="needs the reference extra (morl-baselines)")
without_extra = pytest.mark.skipif(HAVE_EXTRA, reason="the reference extra is installed")

#: each adapter on a tiny env of its action kind
CASES = [("ref-capql", TINY_CONTINUOUS), ("ref-envelope", TINY_DISCRETE)]
STEPS = 300


def test_reference_names_are_registered_apart():
    assert set(registry.REFERENCE) == {"ref-capql", "ref-envelope"}
    assert not set(registry.REFERENCE) & set(registry.names()), "sweeps over names() must not pull in ref-*"
    assert set(registry.REFERENCE) <= set(registry.names(reference=True))
    assert all(registry.known(n) for n in registry.REFERENCE)


def test_ref_presets_mirror_ours():
    """Where our preset sets a value the reference also has, the ref-* preset sets the same."""
    for preset in configs.PRESETS:
        ours = configs.resolve(registry.load("capql"), "capql", "hopper3d", preset, {})
        ref = configs.resolve(registry.load("ref-capql", need_extra=False), "ref-capql", "hopper3d", preset, {})
        assert tuple(ref.net_arch) == tuple(ours.hidden) and ref.batch_size == ours.batch_size
        assert ref.alpha == ours.alpha and ref.learning_starts == ours.learning_starts
        assert ref.buffer_size == ours.buffer_size and ref.learning_rate == ours.lr
        ours = configs.resolve(registry.load("envelope"), "envelope", "dst", preset, {})
        ref = configs.resolve(registry.load("ref-envelope", need_extra=False), "ref-envelope", "dst", preset, {})
        assert tuple(ref.net_arch) == tuple(ours.hidden) and ref.batch_size == ours.batch_size
        assert ref.learning_starts == ours.learning_starts and ref.homotopy_decay_steps == ours.homotopy_decay_steps
        assert ref.target_net_update_freq == ours.target_update_every and ref.buffer_size == ours.buffer_size


@without_extra
@pytest.mark.parametrize(("name", "env"), [("ref-capql", "hopper3d"), ("ref-envelope", "dst")])
def test_run_refuses_without_the_extra(name, env, tmp_path):
    res = CliRunner().invoke(app, ["--results", str(tmp_path / "runs"), "run", "--algo", name, "--env", env,
                                   "--budget", "smoke"])
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and 'pip install -e ".[reference]"' in lines[0] and name in lines[0], res.stderr
    assert "Traceback" not in res.output
    assert not (tmp_path / "runs").exists(), "a refused run writes nothing"


@without_extra
def test_list_marks_reference_algorithms():
    res = CliRunner().invoke(app, ["list", "algos", "--json"])
    assert res.exit_code == 0, res.output
    text = res.stdout
    for name in registry.REFERENCE:
        assert name in text
    assert text.count("needs the reference extra") == len(registry.REFERENCE)


# -- with the extra ------------------------------------------------------------------------


def _build(name: str, env: str, seed: int = 0, allowance: int = 10**9):
    from morlbench.core.seeding import SeedBundle

    cls = registry.load(name)
    cfg = configs.resolve(cls, name, env, "smoke", {"learning_starts": 50})
    handle = make_handle(env, allowance)
    return cls(cfg, handle, seeds=SeedBundle(seed), device="cpu"), handle


@needs_extra
@pytest.mark.parametrize(("name", "env"), CASES)
def test_exact_budget_and_act_shapes(name, env):
    from morlbench.core.protocol import BudgetExceeded

    algo, handle = _build(name, env, allowance=STEPS)
    diags = [dict(d) for d in algo.train(STEPS)]
    assert handle.counter.steps == STEPS and len(diags) == STEPS, "one yield per env step, stop exactly"
    assert algo.agent.global_step == STEPS, "the reference's own counter advanced with ours"
    assert all(k.startswith("train/") for d in diags for k in d) and any(diags)
    handle.counter.allowance = STEPS + 5
    list(algo.train(STEPS + 5))
    assert handle.counter.steps == STEPS + 5
    with pytest.raises(BudgetExceeded):
        list(algo.train(STEPS + 6))
    assert handle.counter.steps == STEPS + 5
    rng = np.random.default_rng(0)
    info = handle.info
    obs = np.stack([handle.make().reset(seed=i)[0] for i in range(8)]).astype(np.float32)
    prefs = rng.dirichlet(np.ones(info.reward_dim), size=8).astype(np.float32)
    actions = np.asarray(algo.act(obs, prefs))
    if info.discrete:
        assert actions.shape == (8,) and np.issubdtype(actions.dtype, np.integer)
        assert actions.min() >= 0 and actions.max() < info.action_dim
        # the reference's greedy rule, by hand: argmax_a wᵀQ(s, a, w) of its own Q-net
        import torch

        with torch.no_grad():
            q = algo.agent.q_net(torch.as_tensor(obs[:1]), torch.as_tensor(prefs[:1]))[0]
        assert actions[0] == int(torch.argmax(q @ torch.as_tensor(prefs[0])))
    else:
        assert actions.shape == (8, info.action_dim)
        assert np.all(actions >= info.action_low - 1e-6) and np.all(actions <= info.action_high + 1e-6)
        np.testing.assert_allclose(actions, algo.agent.eval(obs, prefs), rtol=0, atol=0)
    assert np.array_equal(actions, np.asarray(algo.act(obs, prefs))), "act is deterministic"


@needs_extra
@pytest.mark.parametrize(("name", "env"), CASES)
def test_same_seed_same_stored_returns(name, env, tmp_path):
    from morlbench.runner import RunRequest, run_one

    def run(root, seed=0):
        req = RunRequest(algo=name, env=env, seed=seed, budget=STEPS, preset="smoke", results=root,
                         overrides={"learning_starts": 50}, eval_prefs=4, eval_episodes=1,
                         eval_every=STEPS // 2, curve_prefs=2, progress=False, checkpoint_every=STEPS)
        out = run_one(req)
        assert out.status == "complete", out.message
        return pd.read_parquet(out.run_dir / "returns.parquet")

    first, second = run(tmp_path / "a"), run(tmp_path / "b")
    pd.testing.assert_frame_equal(first, second)
    assert {"curve", "final"} <= set(first["phase"])


@needs_extra
def test_resume_restarts_from_zero_and_says_so(tmp_path, monkeypatch):
    from morlbench.runner import RunRequest, run_one

    req = RunRequest(algo="ref-envelope", env="dst", seed=0, budget=STEPS, preset="smoke", results=tmp_path,
                     overrides={"learning_starts": 50}, eval_prefs=4, eval_episodes=1, eval_every=0,
                     curve_prefs=2, progress=False, checkpoint_every=100)
    monkeypatch.setenv("MORLBENCH_FAULT", "raise@250")
    out = run_one(req)
    assert out.status != "complete"
    monkeypatch.delenv("MORLBENCH_FAULT")
    out = run_one(req)
    assert out.status == "complete", out.message
    manifest = json.loads((out.run_dir / "manifest.json").read_text())
    assert "cannot resume" in manifest.get("restarted", ""), manifest
    assert not manifest.get("resumes"), "it did not resume"
