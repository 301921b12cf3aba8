"""Zero-shot cross-objective transfer: reward relabelling, z inference on relabelled rewards, ``morlbench eval
RUN --env TARGET``, ``run --transfer-to`` and the report's transfer section."""

from __future__ import annotations

import hashlib
import json
import math
import zlib
from pathlib import Path

import numpy as np
import pytest
import torch

from morlbench import envs
from morlbench.envs import relabel

SMALL = {"budget": 600, "preset": "smoke", "eval_prefs": 4, "eval_episodes": 1, "eval_protocol": "smoke",
         "eval_every": 0, "checkpoint_every": 600}


def _rollout(source: str, target: str, steps: int = 160, seed: int = 3):
    """Step ``source`` and ``target`` from the same states with the same actions; the source's transitions
    (obs, action, reward, next_obs as the buffer stores them: float32) and the target's rewards."""
    s_env, t_env = envs.make(envs.resolve(source)), envs.make(envs.resolve(target))
    rng = np.random.default_rng(0)
    rows: dict[str, list[np.ndarray]] = {k: [] for k in ("obs", "action", "reward", "next_obs", "target")}
    episode = 0
    obs, _ = s_env.reset(seed=seed)
    t_obs, _ = t_env.reset(seed=seed)
    for _ in range(steps):
        np.testing.assert_array_equal(obs, t_obs)  # the same state in both envs
        a = rng.uniform(-1.0, 1.0, size=3).astype(np.float32)
        nxt, r, term, trunc, _ = s_env.step(a)
        t_nxt, t_r, t_term, _, _ = t_env.step(a)
        assert term == t_term
        for key, value in (("obs", obs), ("action", a), ("reward", r), ("next_obs", nxt), ("target", t_r)):
            rows[key].append(np.asarray(value, dtype=np.float32))
        obs, t_obs = nxt, t_nxt
        if term or trunc:
            episode += 1
            obs, _ = s_env.reset(seed=seed + episode)
            t_obs, _ = t_env.reset(seed=seed + episode)
    s_env.close()
    t_env.close()
    assert episode >= 1  # the recording crosses a termination
    return {k: np.stack(v) for k, v in rows.items()}


@pytest.mark.parametrize("source,target", [("hopper2d", "hopper3d"), ("hopper2d", "hopper4d"),
                                           ("hopper3d", "hopper4d"), ("hopper4d", "hopper3d"),
                                           ("hopper3d", "hopper2d")])
def test_relabelling_equals_the_target_envs_reward(source, target):
    data = _rollout(source, target)
    rel = relabel.relabelling(source, target)
    got = rel(data["obs"], data["action"], data["reward"], data["next_obs"])
    assert got.shape == data["target"].shape and got.dtype == np.float32
    # float32 storage of next_obs: |10·Δ(z)| ≤ 10·2⁻²³·|z| ≈ 2e-6
    np.testing.assert_allclose(got, data["target"], rtol=0, atol=2e-5)
    # every objective moves, so a wrong coefficient or offset anywhere would show
    assert (data["target"].std(axis=0) > 1e-2).all()


def test_relabelling_by_hand_on_one_transition():
    next_obs = np.zeros((1, 11), dtype=np.float32)
    next_obs[0, 0], next_obs[0, 6] = 1.30, -0.5
    reward = np.array([[2.0, -0.25]], dtype=np.float32)  # [x_vel + h, −Σa² + h]
    r4 = relabel.relabelling("hopper2d", "hopper4d")(np.zeros((1, 11)), np.zeros((1, 3)), reward, next_obs)
    np.testing.assert_allclose(r4, [[2.0, 10 * (1.30 - 1.25) + 1.0, -0.25, -0.5 + 1.0]], atol=1e-5)


def test_identity_and_unsupported_pairs():
    r = np.arange(6, dtype=np.float32).reshape(3, 2)
    same = relabel.relabelling("dst", "dst")
    assert same.identity
    np.testing.assert_array_equal(same(None, None, r, None), r)
    assert relabel.relabelling("hopper2d", "hopper").target == "hopper3d"  # aliases resolve
    with pytest.raises(relabel.UnsupportedTransferError, match="supported: hopper2d->hopper3d, hopper2d->hopper4d"):
        relabel.relabelling("hopper2d", "walker2d")
    assert {"hopper2d->hopper3d", "hopper2d->hopper4d"} <= set(relabel.supported())


class _LinearB(torch.nn.Module):
    """A stub backward map with known outputs: B(x) = x·W."""

    def __init__(self, in_dim: int, z_dim: int) -> None:
        super().__init__()
        self.w = torch.as_tensor(np.random.default_rng(5).normal(size=(in_dim, z_dim)), dtype=torch.float32)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x @ self.w


def _algo(name: str):
    from morlbench import configs, registry
    from morlbench.core.seeding import SeedBundle
    from morlbench.envs.handle import Handle, StepCounter

    spec = envs.resolve("hopper2d")
    cls = registry.load(name)
    cfg = configs.resolve(cls, name, "hopper2d", "smoke", {"buffer_size": 1000})
    return cls(cfg, Handle(envs.env_info(spec), lambda: envs.make(spec), StepCounter()), seeds=SeedBundle(7))


@pytest.mark.parametrize("name", ["morl-fb", "fb"])
def test_test_time_z_uses_relabelled_rewards(name):
    algo = _algo(name)
    buf = algo.z_memory if name == "morl-fb" else algo.memory
    rng = np.random.default_rng(1)
    n = 40
    obs = rng.normal(size=(n, 11)).astype(np.float32)
    nxt = rng.normal(size=(n, 11)).astype(np.float32)
    nxt[:, 0] += 1.25
    reward = rng.normal(size=(n, 2)).astype(np.float32)
    for i in range(n):
        extra = (np.array([0.5, 0.5], dtype=np.float32),) if name == "morl-fb" else ()
        buf.add(obs[i], np.zeros(3, np.float32), reward[i], nxt[i], False, *extra)
    stub = _LinearB(11, algo.cfg.z_dim)
    algo.backward_net = stub
    algo.set_reward_relabel(relabel.relabelling("hopper2d", "hopper3d"), 3)
    algo.begin_evaluation(11)
    lam = np.array([0.2, 0.5, 0.3], dtype=np.float32)
    z = algo._test_z.rows(lam[None], algo._eval_z)[0].numpy()
    # by hand: the uniform sample of the λ's own stream, r3 = [r0, 10(s'0 − 1.25) + 1, r1]
    idx = algo.seeds.numpy("eval-z", 11, zlib.crc32(lam.tobytes())).integers(0, n, size=algo.cfg.inference_size)
    r3 = np.stack([reward[idx, 0], 10.0 * (nxt[idx, 0] - 1.25) + 1.0, reward[idx, 1]], axis=1)
    b = nxt[idx] @ stub.w.numpy()
    m = ((r3 @ lam)[:, None] * b).mean(0)
    expected = math.sqrt(algo.cfg.z_dim) * m / np.linalg.norm(m)
    np.testing.assert_allclose(z, expected, rtol=2e-4, atol=2e-4)
    algo.set_reward_relabel(None, 2)  # back to the stored rewards: a 2-D λ infers again
    assert algo._test_z.rows(np.array([[0.5, 0.5]], np.float32), algo._eval_z).shape == (1, algo.cfg.z_dim)


def test_run_refuses_bad_transfer_targets_before_any_compute(tmp_path):
    from morlbench.runner import UsageError, plan
    from tests._runs import request

    with pytest.raises(UsageError, match="random cannot transfer"):
        plan(request(tmp_path, env="hopper2d", transfer_to=("hopper3d",)))
    with pytest.raises(UsageError, match="no reward relabelling from hopper2d to walker2d"):
        plan(request(tmp_path, env="hopper2d", algo="fb", transfer_to="hopper3d,walker2d"))
    with pytest.raises(UsageError, match="unknown env 'nope'"):
        plan(request(tmp_path, env="hopper2d", algo="fb", transfer_to=("nope",)))
    p = plan(request(tmp_path, env="hopper2d", algo="fb", transfer_to="hopper3d, hopper,hopper4d"))
    assert p.transfer_to == ("hopper3d", "hopper4d")
    assert not tmp_path.joinpath("hopper2d").exists()


def test_transfer_sweep_lists_its_grid():
    from morlbench import sweep

    sw = sweep.load_sweep("transfer")
    entries = sw.expand(Path("/tmp/unused"))
    assert sorted({e.request.algo for e in entries}) == ["fb", "morl-fb"]
    assert {e.request.env for e in entries} == {"hopper2d"} and len(entries) == 6
    assert all(e.request.transfer_to == "hopper3d,hopper4d" for e in entries)
    from morlbench.executors import run_argv

    assert "--transfer-to=hopper3d,hopper4d" in run_argv(entries[0].request)


# ---------------------------------------------------------------------------- CLI and runner (slow: trains)


def _files(run_dir: Path) -> dict[str, str]:
    return {p.relative_to(run_dir).as_posix(): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(run_dir.rglob("*")) if p.is_file() and "transfer" not in p.parts and p.name != ".lock"}


@pytest.fixture(scope="module")
def fb_run(tmp_path_factory):
    from morlbench.runner import run_one
    from tests._runs import request

    root = tmp_path_factory.mktemp("transfer")
    out = run_one(request(root, env="hopper2d", algo="fb", **SMALL))
    assert out.status == "complete", out.message
    return out.run_dir


@pytest.mark.slow
def test_eval_env_stores_a_transfer_and_leaves_the_run_alone(fb_run):
    from tests._runs import invoke

    before = _files(fb_run)
    res = invoke(["eval", str(fb_run), "--env", "hopper4d", "--prefs", "6", "--episodes", "2"])
    assert res.exit_code == 0, res.output
    folder = fb_run / "transfer" / "hopper4d"
    record = json.loads((folder / "transfer.json").read_text())
    assert record["source"] == "hopper2d" and record["target"] == "hopper4d" and record["checkpoint_step"] == 600
    assert record["protocol"]["prefs"] == 6 and record["protocol"]["episodes"] == 2
    assert record["timings"]["env_steps"] > 0 and record["timings"]["cpu_s"] > 0
    from morlbench import results

    prefs, g, _ = results.final_arrays(results.load_returns(folder))
    np.testing.assert_array_equal(prefs, envs.eval_prefs(envs.resolve("hopper4d"))[:6])
    assert g.shape == (6, 2, 4)
    assert _files(fb_run) == before  # the run's own files are untouched
    first = (folder / "returns.parquet").read_bytes()
    again = invoke(["eval", str(fb_run), "--env", "hopper4d", "--prefs", "6", "--episodes", "2"])
    assert again.exit_code == 0 and (folder / "returns.parquet").read_bytes() == first  # idempotent


@pytest.mark.slow
def test_eval_env_errors_exit_2_and_store_nothing(fb_run, tmp_path):
    from tests._runs import invoke

    for args, text in ((["--env", "walker2d"], "no reward relabelling from hopper2d to walker2d"),
                       (["--env", "nope"], "unknown env"),
                       (["--env", "hopper3d", "--prefs", "0"], "--prefs must be in 1..500"),
                       (["--env", "hopper3d", "--checkpoint", "7"], "no checkpoint at step 7"),
                       (["--max-episode-steps", "5"], "with --env")):
        res = invoke(["eval", str(fb_run), *args])
        assert res.exit_code == 2 and text in res.output, (args, res.output)
    assert not (fb_run / "transfer" / "hopper3d").exists()
    res = invoke(["eval", str(tmp_path), "--env", "hopper3d"])
    assert res.exit_code == 2


@pytest.mark.slow
def test_random_run_cannot_transfer(tmp_path):
    from morlbench.runner import run_one
    from tests._runs import invoke, request

    out = run_one(request(tmp_path, env="hopper2d", algo="random", **{**SMALL, "preset": None}))
    res = invoke(["eval", str(out.run_dir), "--env", "hopper3d"])
    assert res.exit_code == 2 and "random cannot transfer" in res.output


@pytest.mark.slow
def test_run_transfer_to_then_report(tmp_path):
    from morlbench.reports.build import build_report
    from morlbench.runner import run_one
    from tests._runs import request

    req = request(tmp_path, env="hopper2d", algo="fb", transfer_to=("hopper3d",), **SMALL)
    out = run_one(req)
    assert out.status == "complete" and out.exit_code == 0, out.message
    record = tmp_path.joinpath(out.run_dir, "transfer", "hopper3d", "transfer.json")
    stamp = json.loads(record.read_text())["created_at"], record.stat().st_mtime_ns
    again = run_one(req)  # already complete, the transfer stored: nothing is evaluated again
    assert again.exit_code == 0 and (json.loads(record.read_text())["created_at"], record.stat().st_mtime_ns) == stamp
    build_report(tmp_path, tmp_path / "report", reps=200, plots=True)
    md = (tmp_path / "report" / "tables" / "transfer.md").read_text()
    assert "Zero-shot transfer hopper2d → hopper3d" in md
    row = next(line for line in md.splitlines() if line.startswith("| fb"))
    assert "0.02 ± 0.00" in row and "0.40 ± 0.00" in row  # the paper's FB cell beside ours
    assert (tmp_path / "report" / "plots" / "transfer.png").exists()
    assert "transfer" in (tmp_path / "report" / "index.html").read_text().lower()


@pytest.mark.slow
def test_transfer_sweep_at_smoke_budget_end_to_end(tmp_path):
    from morlbench.reports.build import build_report
    from tests._runs import invoke

    res = invoke([f"--results={tmp_path}", "-q", "sweep", "transfer", "--budget", "smoke", "--seeds", "1",
                  "--backend", "debug"])
    assert res.exit_code == 0, res.output
    runs = sorted(p.parent for p in tmp_path.glob("hopper2d/*/*/seed-0/manifest.json"))
    assert len(runs) == 2
    for run in runs:
        assert {p.name for p in (run / "transfer").iterdir()} == {"hopper3d", "hopper4d"}
    build_report(tmp_path, tmp_path / "report", reps=200, plots=False)
    md = (tmp_path / "report" / "tables" / "transfer.md").read_text()
    for target in ("hopper3d", "hopper4d"):
        assert f"Zero-shot transfer hopper2d → {target}" in md
    rows = [line.split(" | ")[0] for line in md.splitlines() if line.startswith("| ") and "algorithm" not in line
            and not line.startswith("|:")]
    assert rows == ["| fb [smoke]", "| morl-fb [smoke]"] * 2
    # A complete run whose transfer evaluation is missing is resumed by the sweep, for that target only.
    import shutil

    shutil.rmtree(runs[0] / "transfer" / "hopper4d")
    dry = invoke([f"--results={tmp_path}", "sweep", "transfer", "--budget", "smoke", "--seeds", "1", "--dry-run",
                  "--json"])
    actions = {r["key"].split("/")[1]: (r["action"], r["note"]) for r in json.loads(dry.output)}
    algo0 = runs[0].parent.parent.name
    assert actions[algo0][0] == "resume" and "hopper4d" in actions[algo0][1], actions
    assert all(a == "skip" for k, (a, _) in actions.items() if k != algo0), actions
    res = invoke([f"--results={tmp_path}", "-q", "sweep", "transfer", "--budget", "smoke", "--seeds", "1",
                  "--backend", "debug"])
    assert res.exit_code == 0, res.output
    assert (runs[0] / "transfer" / "hopper4d" / "transfer.json").exists()
