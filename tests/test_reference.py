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
    assert set(registry.REFERENCE) == {"ref-capql", "ref-envelope", "ref-pcn", "ref-pgmorl", "ref-gpi-ls",
                                       "ref-gpi-pd", "ref-morld"}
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


# -- ref-pcn / ref-pgmorl ------------------------------------------------------------------


def _build_smoke(name: str, env: str, overrides: dict | None = None, seed: int = 0, allowance: int = 10**9):
    from morlbench.core.seeding import SeedBundle

    cls = registry.load(name)
    cfg = configs.resolve(cls, name, env, "smoke", dict(overrides or {}))
    handle = make_handle(env, allowance)
    return cls(cfg, handle, seeds=SeedBundle(seed), device="cpu"), handle


def test_new_ref_presets_mirror_ours():
    for preset in configs.PRESETS:
        ours = configs.resolve(registry.load("pcn"), "pcn", "dst", preset, {})
        ref = configs.resolve(registry.load("ref-pcn", need_extra=False), "ref-pcn", "dst", preset, {})
        assert (ref.learning_rate, ref.batch_size, ref.hidden_dim) == (ours.lr, ours.batch_size, ours.hidden)
        assert (ref.num_er_episodes, ref.num_step_episodes, ref.num_model_updates) == (
            ours.er_episodes, ours.step_episodes, ours.model_updates)
        assert (ref.max_buffer_size, ref.num_points_pf, ref.gamma) == (ours.buffer_episodes, ours.eval_commands,
                                                                      ours.gamma)
        for env in ("halfcheetah2d", "hopper3d"):
            ours = configs.resolve(registry.load("pgmorl"), "pgmorl", env, preset, {})
            ref = configs.resolve(registry.load("ref-pgmorl", need_extra=False), "ref-pgmorl", env, preset, {})
            assert (ref.num_envs, ref.steps_per_iteration, ref.num_minibatches, ref.update_epochs) == (
                ours.num_envs, ours.steps_per_iteration, ours.num_minibatches, ours.update_epochs)
            assert tuple(ref.net_arch) == tuple(ours.hidden) and ref.learning_rate == ours.lr
            assert ref.eval_episodes == ours.eval_episodes and ref.gamma == ours.gamma
            if ours.warmup_iterations is not None:
                assert ref.warmup_iterations == ours.warmup_iterations
                assert ref.evolutionary_iterations == ours.evolution_iterations
            if preset != "smoke" and ours.weight_divisions is not None:  # smoke: see ref_pgmorl.toml
                assert ref.delta_weight == pytest.approx(1 / ours.weight_divisions)


@without_extra
def test_pgmorl_refusal_needs_no_extra_to_be_declared():
    cls = registry.load("ref-pgmorl", need_extra=False)
    with pytest.raises(ValueError, match="2 or 3 objectives"):
        cls.check_config(cls.Config(), 5)


@needs_extra
def test_ref_pcn_budget_act_and_its_evaluation():
    import torch

    from morlbench.core.protocol import BudgetExceeded

    algo, handle = _build_smoke("ref-pcn", "dst", allowance=STEPS)
    diags = [dict(d) for d in algo.train(STEPS)]
    assert handle.counter.steps == STEPS and algo.agent.global_step == STEPS
    assert algo.updates > 0 and len(diags) == STEPS + algo.updates, "one yield per env step and per update"
    handle.counter.allowance = STEPS + 3
    list(algo.train(STEPS + 3))
    assert handle.counter.steps == STEPS + 3
    with pytest.raises(BudgetExceeded):
        list(algo.train(STEPS + 4))
    # the reference's evaluation: internal steps only, the heap (entries and their order) untouched
    heap = [(e[0], e[1], id(e[2])) for e in algo.agent.experience_replay]
    algo.begin_evaluation(0)
    assert handle.counter.steps == STEPS + 3 and handle.counter.internal_steps > 0
    assert [(e[0], e[1], id(e[2])) for e in algo.agent.experience_replay] == heap
    assert len(algo.archive) > 0
    internal = handle.counter.internal_steps
    algo.begin_evaluation(1)
    assert handle.counter.internal_steps == internal, "nothing changed: no new evaluation"
    # act: the archived command maximising λᵀv̂, the reference network's argmax under it
    obs = np.stack([handle.make().reset(seed=i)[0] for i in range(4)]).astype(np.float32)
    prefs = np.array([[1, 0], [0, 1], [0.5, 0.5], [0.9, 0.1]], dtype=np.float32)
    actions = algo.act(obs, prefs)
    assert actions.shape == (4,) and np.issubdtype(actions.dtype, np.integer)
    ids = algo.policy_ids(prefs)
    values = algo.archive.values
    for i in range(4):
        k = int(np.argmax(values @ prefs[i]))
        assert ids[i] == algo.archive.ids[k]
        cmd = algo.archive.payload(int(ids[i]))
        with torch.no_grad():
            logp = algo.agent.model(torch.as_tensor(obs[i:i + 1]), torch.as_tensor(cmd["return"][None]),
                                    torch.as_tensor([[cmd["horizon"]]]))[0]
        assert actions[i] == int(torch.argmax(logp))
    # observe: the command of a running episode is R̂ − r, ĥ − 1 (clipped as the reference clips)
    algo.observe(np.array([[1.0, -1.0]] * 4, dtype=np.float32), np.zeros(4, dtype=bool), np.ones(4, dtype=bool))
    rows = algo._rows
    cmd = algo.archive.payload(int(ids[0]))
    expected = np.minimum(cmd["return"] - np.array([1.0, -1.0], dtype=np.float32), algo.max_return)
    np.testing.assert_allclose(rows["return"][0], expected)
    assert rows["horizon"][0] == max(cmd["horizon"] - 1, 1)


@needs_extra
def test_ref_pcn_continuous_actions_are_bounded():
    algo, handle = _build_smoke("ref-pcn", TINY_CONTINUOUS, {"num_er_episodes": 2, "num_step_episodes": 1},
                                allowance=400)
    list(algo.train(400))
    assert handle.counter.steps == 400
    info = handle.info
    obs = np.stack([handle.make().reset(seed=i)[0] for i in range(3)]).astype(np.float32)
    actions = algo.act(obs, np.full((3, info.reward_dim), 1 / info.reward_dim, dtype=np.float32))
    assert actions.shape == (3, info.action_dim)
    assert np.all(actions >= info.action_low) and np.all(actions <= info.action_high)


@needs_extra
def test_ref_pcn_same_seed_same_stored_returns(tmp_path):
    from morlbench.runner import RunRequest, run_one

    def run(root):
        req = RunRequest(algo="ref-pcn", env="dst", seed=0, budget=STEPS, preset="smoke", results=root,
                         eval_prefs=4, eval_episodes=1, eval_every=STEPS // 2, curve_prefs=2, progress=False,
                         checkpoint_every=STEPS)
        out = run_one(req)
        assert out.status == "complete", out.message
        manifest = json.loads((out.run_dir / "manifest.json").read_text())
        assert manifest["env_steps"] == STEPS
        return pd.read_parquet(out.run_dir / "returns.parquet")

    pd.testing.assert_frame_equal(run(tmp_path / "a"), run(tmp_path / "b"))


PGMORL_TINY = {"steps_per_iteration": 20, "warmup_iterations": 1, "evolutionary_iterations": 1, "log_every": 40}


@needs_extra
@pytest.mark.slow
def test_ref_pgmorl_exact_budget_generations_and_act():
    import torch

    from morlbench.core.protocol import BudgetExceeded

    n = 4 * 20 * 2 * 2 + 3  # warm-up, one generation, 3 steps into the next (inside a vector step)
    algo, handle = _build_smoke("ref-pgmorl", "halfcheetah2d", PGMORL_TINY, allowance=n)
    list(algo.train(n))
    assert handle.counter.steps == n and algo.steps == n
    assert algo.generation == 2 and algo.updates == 8, "warm-up, one generation of 4 agents, the next selected"
    assert handle.counter.internal_steps > 0 and algo.agent.archive.individuals
    with pytest.raises(BudgetExceeded):
        list(algo.train(n + 1))
    obs = np.stack([handle.make().reset(seed=i)[0] for i in range(3)]).astype(np.float32)
    prefs = np.array([[1, 0], [0, 1], [0.5, 0.5]], dtype=np.float32)
    actions = algo.act(obs, prefs)
    assert actions.shape == (3, 6) and np.all(np.abs(actions) <= 1)
    np.testing.assert_array_equal(actions, algo.act(obs, prefs))
    # by hand: the archived policy maximising λᵀv̂, its mean on the frozen-normalised observation
    evals = np.asarray(algo.agent.archive.evaluations)
    k = int(np.argmax(evals @ prefs[0]))
    norm = next(w for w in _wrappers(algo.agent.env.envs[0]) if type(w).__name__ == "NormalizeObservation")
    x = np.clip((obs[:1] - norm.obs_rms.mean) / np.sqrt(norm.obs_rms.var + norm.epsilon), -10, 10)
    with torch.no_grad():
        mean = algo.agent.archive.individuals[k].networks.actor_mean(torch.as_tensor(x, dtype=torch.float32))
    np.testing.assert_allclose(actions[0], np.clip(mean.numpy()[0], -1, 1), rtol=1e-5, atol=1e-6)
    assert algo.policy_ids(prefs)[0] == algo._ids[id(algo.agent.archive.individuals[k])][1]


def _wrappers(env):
    out = []
    while hasattr(env, "env"):
        out.append(env)
        env = env.env
    return out


@needs_extra
def test_ref_pgmorl_same_seed_same_policy():
    def run():
        algo, handle = _build_smoke("ref-pgmorl", "halfcheetah2d", PGMORL_TINY, allowance=160)
        list(algo.train(160))
        obs = np.stack([handle.make().reset(seed=i)[0] for i in range(2)]).astype(np.float32)
        return algo.act(obs, np.array([[0.3, 0.7], [0.8, 0.2]], dtype=np.float32)), algo.agent.archive.evaluations

    (a1, e1), (a2, e2) = run(), run()
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(np.asarray(e1), np.asarray(e2))


@needs_extra
def test_ref_pgmorl_refuses_more_than_three_objectives(tmp_path):
    res = CliRunner().invoke(app, ["--results", str(tmp_path / "runs"), "run", "--algo", "ref-pgmorl", "--env",
                                   "humanoid5d", "--budget", "smoke"])
    assert res.exit_code == 2, res.output
    assert "2 or 3 objectives" in res.stderr and "Traceback" not in res.output
    assert not (tmp_path / "runs").exists()


# -- ref-gpi-ls / ref-gpi-pd / ref-morld ---------------------------------------------------


def test_gpi_and_morld_ref_presets_mirror_ours():
    for preset in configs.PRESETS:
        for ours_name, env in (("gpi-ls", "dst"), ("gpi-ls", "hopper3d"), ("gpi-pd", "dst"), ("gpi-pd", "hopper3d")):
            ours = configs.resolve(registry.load(ours_name), ours_name, env, preset, {})
            ref = configs.resolve(registry.load(f"ref-{ours_name}", need_extra=False), f"ref-{ours_name}", env,
                                  preset, {})
            assert (ref.timesteps_per_iter, ref.num_eval_episodes_for_front) == (ours.steps_per_iteration,
                                                                                 ours.eval_episodes)
            assert tuple(ref.net_arch) == tuple(ours.hidden) and ref.learning_rate == ours.lr
            assert (ref.batch_size, ref.buffer_size, ref.learning_starts, ref.gradient_updates) == (
                ours.batch_size, ours.buffer_size, ours.learning_starts, ours.gradient_updates)
            assert ref.target_net_update_freq == ours.target_update_every and ref.per == ours.per
            if ours_name == "gpi-ls":
                assert ref.dynamics_rollout_starts == ours.single_update_until
            else:
                assert tuple(ref.dynamics_net_arch) == tuple(ours.dynamics_hidden)
                assert (ref.dynamics_train_freq, ref.dynamics_rollout_freq, ref.dynamics_rollout_starts) == (
                    ours.dynamics_train_every, ours.dynamics_rollout_every, ours.dynamics_rollout_starts)
                assert (ref.dynamics_rollout_batch_size, ref.dynamics_rollout_len, ref.real_ratio) == (
                    ours.dynamics_rollout_batch, ours.dynamics_rollout_len, ours.real_ratio)
        for env in ("hopper3d", "dst"):
            ours = configs.resolve(registry.load("morld"), "morld", env, preset, {})
            ref = configs.resolve(registry.load("ref-morld", need_extra=False), "ref-morld", env, preset, {})
            assert (ref.pop_size, ref.exchange_every, ref.update_passes, ref.shared_buffer) == (
                ours.pop_size, ours.exchange_every, ours.update_passes, ours.shared_buffer)
            assert (ref.policy_lr, ref.q_lr, ref.batch_size, tuple(ref.net_arch)) == (
                ours.lr, ours.q_lr, ours.batch_size, tuple(ours.hidden))
            assert (ref.buffer_size, ref.learning_starts, ref.gamma) == (ours.buffer_size, ours.learning_starts,
                                                                         ours.gamma)
            assert ref.weight_adaptation_method == ("PSA" if ours.weight_adaptation == "psa" else "none")
            assert ref.num_eval_episodes_for_front == max(1, ours.eval_episodes // 5)


def test_gpi_pd_refusals_are_declared_without_the_extra():
    pd = registry.load("ref-gpi-pd", need_extra=False)
    ls = registry.load("ref-gpi-ls", need_extra=False)
    for env in ("walker2d", "ant3d", "fruit-tree", "hopper2d", "hopper4d", "humanoid5d"):
        with pytest.raises(ValueError, match="termination function"):
            pd.check_env(pd.Config(), env, None)
        pd.check_env(pd.Config(dyna=False), env, None)  # model-free: runs
        ls.check_env(ls.Config(), env, None)
    pd.check_env(pd.Config(), "hopper3d", None)
    morld = registry.load("ref-morld", need_extra=False)
    with pytest.raises(ValueError, match="pop_size >= 3"):
        morld.check_config(morld.Config(pop_size=2), 3)


@needs_extra
@pytest.mark.parametrize("env", ["walker2d", "ant3d", "hopper4d"])
def test_ref_gpi_pd_refuses_envs_without_a_termination_function(env, tmp_path):
    res = CliRunner().invoke(app, ["--results", str(tmp_path / "runs"), "run", "--algo", "ref-gpi-pd", "--env", env,
                                   "--budget", "smoke"])
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "termination function" in lines[0] and "Traceback" not in res.output
    assert not (tmp_path / "runs").exists(), "a refused run writes nothing"


def _gpi_by_hand(agent, obs, w):
    """GPI over the agent's support: argmax_a max_i wᵀQ_1(s, a, w_i), Q-nets without dropout."""
    import torch

    support = torch.stack(agent.weight_support)
    net = agent.q_nets[0]
    net.eval()
    try:
        with torch.no_grad():
            q = net(torch.as_tensor(obs).float().repeat(len(support), 1), support)  # (|M|, A, d)
    finally:
        net.train()
    scalar = q @ torch.as_tensor(w).float()  # (|M|, A)
    return int(scalar.max(dim=0).values.argmax())


@needs_extra
@pytest.mark.parametrize("name", ["ref-gpi-ls", "ref-gpi-pd"])
def test_ref_gpi_budget_iterations_and_gpi_act(name):
    from morlbench.core.protocol import BudgetExceeded

    n = 2 * 100 + 37  # two whole linear-support iterations and a cut third
    algo, handle = _build_smoke(name, "dst", allowance=n)
    diags = [dict(d) for d in algo.train(n)]
    assert handle.counter.steps == n and len(diags) == n and algo.agent.global_step == n
    assert algo.iterations == 3 and algo.t == 37 and len(algo.ls.ccs) >= 1
    assert handle.counter.internal_steps > 0, "support evaluations are internal steps"
    assert algo.agent.dyna == (name == "ref-gpi-pd") and algo.agent.gpi_pd == (name == "ref-gpi-pd")
    internal = handle.counter.internal_steps
    handle.counter.allowance = n + 63
    support = {tuple(np.round(w, 6)) for w in algo.support}
    behaviour = set()
    for _ in algo.train(n + 63):  # completes the third iteration: its M is evaluated
        behaviour.add(tuple(np.round(algo.tensor_w.numpy(), 6)))
    assert handle.counter.steps == n + 63 and algo.phase == "select"
    assert behaviour <= support and len(behaviour) > 1, "a new behaviour weight from M after every episode"
    assert handle.counter.internal_steps > internal
    with pytest.raises(BudgetExceeded):
        list(algo.train(n + 64))
    obs = np.stack([handle.make().reset(seed=i)[0] for i in range(5)]).astype(np.float32)
    obs[1:] = np.array([[1, 0], [2, 1], [0, 0], [3, 2]], dtype=np.float32)
    prefs = np.array([[1, 0], [0, 1], [0.5, 0.5], [0.9, 0.1], [0.2, 0.8]], dtype=np.float32)
    actions = algo.act(obs, prefs)
    assert actions.shape == (5,) and np.issubdtype(actions.dtype, np.integer)
    assert [_gpi_by_hand(algo.agent, obs[i], prefs[i]) for i in range(5)] == actions.tolist()
    np.testing.assert_array_equal(actions, algo.act(obs, prefs))


@needs_extra
def test_ref_gpi_ls_act_before_training_and_continuous():
    algo, handle = _build_smoke("ref-gpi-ls", "dst")
    obs = np.zeros((2, 2), dtype=np.float32)
    prefs = np.array([[1, 0], [0, 1]], dtype=np.float32)
    assert algo.act(obs, prefs).shape == (2,), "no support yet: greedy at λ"
    algo, handle = _build_smoke("ref-gpi-ls", TINY_CONTINUOUS, {"timesteps_per_iter": 40, "learning_starts": 20,
                                                                "num_eval_episodes_for_front": 1}, allowance=90)
    list(algo.train(90))
    assert handle.counter.steps == 90
    info = handle.info
    obs = np.stack([handle.make().reset(seed=i)[0] for i in range(3)]).astype(np.float32)
    prefs = np.full((3, info.reward_dim), 1 / info.reward_dim, dtype=np.float32)
    actions = algo.act(obs, prefs)
    assert actions.shape == (3, info.action_dim)
    np.testing.assert_array_equal(actions, algo.agent.eval(obs, prefs)), "π(s, w), the reference's eval"
    assert np.all(actions >= info.action_low - 1e-6) and np.all(actions <= info.action_high + 1e-6)


@needs_extra
@pytest.mark.parametrize("env", ["hopper3d", "dst"])
def test_ref_morld_turns_budget_archive_and_act(env):
    import torch

    from morlbench.core.protocol import BudgetExceeded

    n = 2 * 100 + 7  # two turns of 100 steps and 7 steps into the third
    algo, handle = _build_smoke("ref-morld", env, allowance=n)
    list(algo.train(n))
    assert handle.counter.steps == n and algo.turns == 2 and algo.t == 7
    assert algo.agent.global_step == 200 and all(p.wrapped.global_step >= 200 for p in algo.agent.population)
    assert algo.evaluations == 3 and handle.counter.internal_steps > 0, "initial + one per turn, internal steps"
    assert algo.agent.population[0].wrapped.get_buffer() is algo.agent.population[1].wrapped.get_buffer()
    assert all(ind.wrapped.get_buffer() is None for ind in algo.agent.archive.individuals), "copies without buffer"
    with pytest.raises(BudgetExceeded):
        list(algo.train(n + 1))
    info = handle.info
    obs = np.stack([handle.make().reset(seed=i)[0] for i in range(3)]).astype(np.float32)
    prefs = np.array([[1, 0], [0, 1], [0.5, 0.5]], dtype=np.float32) if info.reward_dim == 2 else np.array(
        [[1, 0, 0], [0, 0, 1], [0.3, 0.3, 0.4]], dtype=np.float32)
    state = torch.get_rng_state()
    actions = algo.act(obs, prefs)
    assert torch.equal(state, torch.get_rng_state()), "act draws nothing from torch's global generator"
    np.testing.assert_array_equal(actions, algo.act(obs, prefs))
    evals = np.asarray(algo.agent.archive.evaluations)
    ids = algo.policy_ids(prefs)
    for i in range(3):
        k = int(np.argmax(evals @ prefs[i]))
        ind = algo.agent.archive.individuals[k]
        assert ids[i] == algo._ids[id(ind)][1] and 0 <= ids[i] < 3 * algo.cfg.pop_size
        with torch.no_grad():
            out = ind.wrapped.actor(torch.as_tensor(obs[i:i + 1]))
        if info.discrete:
            assert actions[i] == int(torch.argmax(out))
        else:
            actor = ind.wrapped.actor
            mean = (torch.tanh(out[0]) * actor.action_scale + actor.action_bias).numpy()[0]
            np.testing.assert_allclose(actions[i], np.clip(mean, info.action_low, info.action_high), rtol=1e-6)


@needs_extra
@pytest.mark.parametrize(("name", "env"), [("ref-gpi-ls", "dst"), ("ref-gpi-pd", "dst"), ("ref-morld", "dst")])
def test_gpi_and_morld_same_seed_same_stored_returns(name, env, tmp_path):
    from morlbench.runner import RunRequest, run_one

    def run(root):
        req = RunRequest(algo=name, env=env, seed=0, budget=STEPS, preset="smoke", results=root, eval_prefs=4,
                         eval_episodes=1, eval_every=STEPS // 2, curve_prefs=2, progress=False,
                         checkpoint_every=STEPS)
        out = run_one(req)
        assert out.status == "complete", out.message
        manifest = json.loads((out.run_dir / "manifest.json").read_text())
        assert manifest["env_steps"] == STEPS and manifest["internal_eval_steps"] > 0
        return pd.read_parquet(out.run_dir / "returns.parquet")

    pd.testing.assert_frame_equal(run(tmp_path / "a"), run(tmp_path / "b"))

