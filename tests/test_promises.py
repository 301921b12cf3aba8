"""The reliability promises P1–P12 (docs/reliability.md), one or a few tests each.

Everything runs the ``random`` algorithm on DST with tiny budgets (``_runs.TINY``: 400 steps,
checkpoints and curve evaluations every 40 steps), in-process where it can and as a child
process where a signal or ``kill -9`` is the point. Faults come from ``MORLBENCH_FAULT``
(``morlbench.runner.faults``).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from importlib import util
from pathlib import Path

import pandas as pd
import pytest

from _runs import (
    ckpt_steps,
    invoke,
    manifest,
    request,
    returns,
    run_args,
    spawn,
    sweep_file,
    wait_for,
)
from morlbench import results, runner

HAVE_REPORTS = util.find_spec("morlbench.reports.build") is not None
linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG / signals")


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted TINY run on DST, seed 0 (what every resumed run must reproduce)."""
    root = tmp_path_factory.mktemp("reference")
    out = runner.run_one(request(root))
    assert out.status == "complete", out
    return out.run_dir


def _run_dir(root: Path, seed: int = 0) -> Path:
    return runner.plan(request(root, seed=seed)).run_dir


# ---------------------------------------------------------------------------- P1 atomic writes


def test_p1_failed_replace_or_write_keeps_the_old_file(tmp_path, monkeypatch):
    results.write_manifest(tmp_path, {"status": "complete", "version": 1})

    def boom(*args, **kwargs):
        raise OSError("disk full")

    with monkeypatch.context() as m:
        m.setattr(os, "replace", boom)
        with pytest.raises(OSError, match="disk full"):
            results.write_manifest(tmp_path, {"status": "running", "version": 2})
    assert results.read_manifest(tmp_path)["version"] == 1
    assert not list(tmp_path.glob(".*.tmp")), "a failed write leaves no temporary behind"

    real_fdopen = os.fdopen

    class HalfWriter:
        """Writes half of the data, then fails (a full disk in the middle of a write)."""

        def __init__(self, fh):
            self.fh = fh

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.fh.close()

        def write(self, data):
            self.fh.write(data[: len(data) // 2])
            self.fh.flush()
            raise OSError("no space left on device")

    with monkeypatch.context() as m:
        m.setattr(os, "fdopen", lambda fd, mode: HalfWriter(real_fdopen(fd, mode)))
        with pytest.raises(OSError, match="no space"):
            results.write_manifest(tmp_path, {"status": "running", "version": 3, "pad": "x" * 10_000})
        frame = pd.DataFrame({"step": [1, 2]})
        with pytest.raises(OSError, match="no space"):
            results.atomic_write_parquet(tmp_path / results.RETURNS, frame)
    assert results.read_manifest(tmp_path)["version"] == 1
    assert not (tmp_path / results.RETURNS).exists()
    assert not list(tmp_path.glob(".*.tmp"))


_WRITER = textwrap.dedent("""
    import itertools, sys
    from pathlib import Path
    import numpy as np
    from morlbench import results
    run = Path(sys.argv[1])
    for i in itertools.count():
        n = 1 + i % 50
        frame = results.returns_frame(i, "final", np.full((n, 2), 0.5), np.arange(n),
                                      np.full((n, 1, 2), float(i)), np.zeros((n, 1, 2)), np.ones((n, 1)))
        results.atomic_write_parquet(run / results.RETURNS, frame)
        results.write_manifest(run, {"status": "running", "i": i, "pad": "x" * (1000 * n)})
        if i == 3:
            (run / "ready").touch()
""")


def test_p1_sigkill_in_a_tight_write_loop_never_leaves_a_partial_file(tmp_path):
    run = tmp_path / "dst" / "random" / "abc" / "seed-0"
    run.mkdir(parents=True)
    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(run)])
    try:
        wait_for(lambda: (run / "ready").exists(), 60, "the writer to start")
        reads = 0
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:  # readers always see a complete old or new file
            m = results.read_manifest(run)
            frame = results.load_returns(run)
            assert len(m["pad"]) % 1000 == 0 and int(frame["step"].iloc[0]) >= 0
            reads += 1
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert reads > 5
    assert results.read_manifest(run)["status"] == "running"
    assert len(results.load_returns(run)) >= 1
    assert [r.seed for r in results.iter_runs(tmp_path)] == [0]
    # Temporaries (if the kill hit one) never match a reader's name or glob, and are cleaned.
    for pattern in ("*.parquet", "*.json", "ckpt_*"):
        assert all(not p.name.endswith(".tmp") for p in run.glob(pattern))
    (run / results.CHECKPOINTS).mkdir()
    (run / results.CHECKPOINTS / ".ckpt_000000000999.pt.x1.tmp").write_bytes(b"partial")
    assert ckpt_steps(run) == []
    results.clean_temp_files(run)
    results.clean_temp_files(run / results.CHECKPOINTS)
    assert not list(run.rglob(".*.tmp"))


# ---------------------------------------------------------------------------- P2 kill -9, resume


@linux_only
def test_p2_kill9_mid_run_then_the_same_command_resumes_to_identical_returns(tmp_path, reference):
    root = tmp_path / "runs"
    proc = spawn(run_args(root), env={"MORLBENCH_FAULT": "kill@200"})
    proc.communicate(timeout=180)
    assert proc.returncode == -signal.SIGKILL
    run_dir = _run_dir(root)
    assert manifest(run_dir)["status"] == "running"  # what kill -9 leaves
    assert max(ckpt_steps(run_dir)) == 160  # at most one checkpoint interval (40 steps) is lost
    res = invoke(run_args(root))  # the same command again
    assert res.exit_code == 0, res.output
    m = manifest(run_dir)
    assert m["status"] == "complete" and m["resumes"] == [160]  # continued, not restarted
    pd.testing.assert_frame_equal(returns(run_dir), returns(reference))


# ---------------------------------------------------------------------------- P3 corrupt checkpoints


def test_p3_truncated_newest_checkpoint_resumes_from_the_previous(tmp_path, monkeypatch, capfd, reference):
    root = tmp_path / "runs"
    monkeypatch.setenv("MORLBENCH_FAULT", "raise@200")
    assert runner.run_one(request(root)).status == "failed"
    monkeypatch.delenv("MORLBENCH_FAULT")
    run_dir = _run_dir(root)
    assert ckpt_steps(run_dir) == [120, 160]
    newest = run_dir / "checkpoints" / "ckpt_000000000160.pt"
    newest.write_bytes(newest.read_bytes()[: newest.stat().st_size // 2])
    capfd.readouterr()
    out = runner.run_one(request(root))
    assert out.status == "complete", out
    assert manifest(run_dir)["resumes"] == [120]
    assert "skipped unreadable checkpoint ckpt_000000000160.pt" in capfd.readouterr().err
    pd.testing.assert_frame_equal(returns(run_dir), returns(reference))


def test_p3_no_loadable_checkpoint_is_an_error_never_a_silent_restart(tmp_path, monkeypatch):
    root = tmp_path / "runs"
    res = invoke(run_args(root, extra=["--resume"]))  # nothing to resume
    assert res.exit_code == 1
    assert "--resume given but" in res.stderr
    monkeypatch.setenv("MORLBENCH_FAULT", "raise@200")
    runner.run_one(request(root))
    monkeypatch.delenv("MORLBENCH_FAULT")
    run_dir = _run_dir(root)
    for step in ckpt_steps(run_dir):  # every checkpoint corrupt
        (run_dir / "checkpoints" / f"ckpt_{step:012d}.pt").write_bytes(b"not a checkpoint")
    before = returns(run_dir)
    out = runner.run_one(request(root))
    assert out.status == "failed" and "no loadable checkpoint" in out.message
    assert manifest(run_dir)["status"] == "failed"
    assert ckpt_steps(run_dir) == [120, 160]  # nothing deleted, nothing restarted
    pd.testing.assert_frame_equal(returns(run_dir), before)
    for step in ckpt_steps(run_dir):
        (run_dir / "checkpoints" / f"ckpt_{step:012d}.pt").unlink()
    res = invoke(run_args(root, extra=["--resume"]))
    assert res.exit_code == 1 and "holds no checkpoint" in res.stderr


# ---------------------------------------------------------------------------- P4 idempotent sweeps

_GRID = """
algos = ["random"]
envs = ["dst", "hopper3d"]
seeds = [0, 1]
budget = 200
[run]
eval_prefs = 4
eval_episodes = 1
[[variant]]
algo = "random"
label = "random-log50"
set = { log_every = 50 }
"""


def test_p4_rerunning_a_sweep_executes_exactly_the_corrupt_run(tmp_path, monkeypatch):
    from morlbench import executors

    calls = []
    real = executors.debug.run_in_process
    monkeypatch.setattr(executors.debug, "run_in_process", lambda spec: calls.append(spec.key) or real(spec))
    path = sweep_file(tmp_path, _GRID)
    root = tmp_path / "runs"
    args = [f"--results={root}", "sweep", str(path), "--backend=debug", "--json"]
    first = invoke(args)
    assert first.exit_code == 0, first.output
    assert len(calls) == 8 and len(set(calls)) == 8  # 2 envs × 2 configs × 2 seeds
    victim = root / sorted(calls)[5]
    before = returns(victim)
    (victim / results.RETURNS).write_bytes(b"PAR1 truncated")
    plan = json.loads(invoke([f"--results={root}", "sweep", str(path), "--dry-run", "--json"]).stdout)
    assert sorted(r["action"] for r in plan) == ["rerun"] + ["skip"] * 7
    calls.clear()
    second = invoke(args)
    assert second.exit_code == 0, second.output
    assert calls == ["/".join(victim.parts[-4:])]
    assert json.loads(second.stdout)["executed"] == 1
    pd.testing.assert_frame_equal(returns(victim), before)
    calls.clear()
    assert invoke(args).exit_code == 0 and calls == []


# ---------------------------------------------------------------------------- P5 crash isolation

_PAIR = """
algos = ["random"]
envs = ["dst"]
seeds = [0, 1]
budget = 400
[run]
eval_prefs = 4
eval_episodes = 1
checkpoint_every = 40
"""


def test_p5_a_crashing_run_never_stops_the_others_and_is_never_silent(tmp_path):
    """The local pool (2 jobs): one child ``os._exit(1)``-s mid-run, the other completes."""
    path = sweep_file(tmp_path, _PAIR)
    root = tmp_path / "runs"
    res = invoke([f"--results={root}", "sweep", str(path), "--jobs=2", "--json"],
                 env={"MORLBENCH_FAULT": "crash@200:seed=1"})
    assert res.exit_code == 1, res.output
    summary = json.loads(res.stdout)
    by_seed = {r["key"].rsplit("-", 1)[1]: r for r in summary["results"]}
    assert by_seed["0"]["status"] == "complete" and by_seed["0"]["exit_code"] == 0
    assert by_seed["1"]["status"] == "failed" and by_seed["1"]["exit_code"] == 1
    assert "failed: " in res.stderr and "stderr.log" in res.stderr  # the summary names it and its log
    ok, crashed = _run_dir(root, 0), _run_dir(root, 1)
    assert manifest(ok)["status"] == "complete"
    m = manifest(crashed)
    assert m["status"] == "failed" and m["exit_code"] == 1  # recorded by the parent
    for run_dir in (ok, crashed):
        assert (run_dir / "stdout.log").exists() and (run_dir / "stderr.log").exists()
    outcome = json.loads((ok / "stdout.log").read_text().strip().splitlines()[-1])
    assert Path(outcome["run_dir"]) == ok  # the child planned the folder the parent planned
    assert max(ckpt_steps(crashed)) == 160
    rows = json.loads(invoke([f"--results={root}", "list", "runs", "--json"]).stdout)
    assert {r["seed"]: r["status"] for r in rows} == {0: "complete", 1: "failed"}
    record = json.loads((root / "_sweeps" / "mini.json").read_text())
    assert sorted((r["status"], r["exit_code"]) for r in record["runs"]) == [("complete", 0), ("failed", 1)]


# ---------------------------------------------------------------------------- P6 determinism


def _registered_others() -> list:
    from morlbench import registry

    return [pytest.param(n, marks=pytest.mark.slow) for n in registry.names() if n != "random"]


@pytest.mark.parametrize("algo", ["random", *_registered_others()])
def test_p6_same_seed_same_numbers_different_seed_different(tmp_path, algo):
    from morlbench import registry

    kind = "discrete" if "discrete" in registry.load(algo).action_kinds else "continuous"
    env = "dst" if kind == "discrete" else "mo-mountaincarcontinuous-v0"
    extra = {} if algo == "random" else {"preset": "smoke", "budget": 3000, "checkpoint_every": None}
    outs = [runner.run_one(request(tmp_path / name, seed=seed, env=env, algo=algo, **extra))
            for name, seed in (("a", 0), ("b", 0), ("c", 1))]
    assert all(o.status == "complete" for o in outs), outs
    a, b, c = (returns(o.run_dir) for o in outs)
    pd.testing.assert_frame_equal(a, b)
    g = [col for col in a.columns if col.startswith("G_")]
    assert not a[g].equals(c[g])
    assert manifest(outs[0].run_dir)["seeds"] == manifest(outs[1].run_dir)["seeds"]


# ---------------------------------------------------------------------------- P7 validation first


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--set", "log_evry=5"], "did you mean 'log_every'"),
        (["--set", "log_every=-3"], "log_every must be positive"),
        (["--set", "log_every"], "malformed --set"),
        (["--budget=-100"], "must be positive"),
        (["--env=dts"], "did you mean 'dst'"),
        (["--algo=randm"], "did you mean 'random'"),
    ],
)
def test_p7_typos_and_bad_values_fail_before_any_compute(tmp_path, args, needle):
    root = tmp_path / "runs"
    res = invoke([f"--results={root}", "run", "--algo=random", "--env=dst", "--budget=400", *args])
    assert res.exit_code == 2, res.output
    assert needle in res.stderr
    assert not root.exists() or not any(root.iterdir())  # nothing computed, nothing written


def test_p7_a_sweep_with_one_bad_run_launches_nothing(tmp_path):
    path = sweep_file(tmp_path, _PAIR + "[set.random]\nlog_evry = 5\n")
    root = tmp_path / "runs"
    res = invoke([f"--results={root}", "sweep", str(path), "--backend=debug"])
    assert res.exit_code == 2 and "did you mean 'log_every'" in res.stderr and "nothing was run" in res.stderr
    assert not root.exists() or not any(root.iterdir())


# ---------------------------------------------------------------------------- P8 divergence


def test_p8_nan_is_recorded_as_diverged_and_kept_out_of_reports(tmp_path, monkeypatch):
    root = tmp_path / "runs"
    assert runner.run_one(request(root, seed=1)).status == "complete"
    monkeypatch.setenv("MORLBENCH_FAULT", "nan@200:seed=0")
    out = runner.run_one(request(root, seed=0))
    monkeypatch.delenv("MORLBENCH_FAULT")
    assert out.status == "diverged" and out.exit_code == 1
    m = manifest(out.run_dir)
    assert m["status"] == "diverged" and m["diverged_at"] == 200 and "train/fault" in m["error"]
    assert ckpt_steps(out.run_dir) == [120, 160]  # the last good checkpoint, before the NaN, kept
    from morlbench.checkpoint import CheckpointDir

    assert CheckpointDir(out.run_dir / "checkpoints").load_latest()[0] == 160
    log = pd.read_parquet(out.run_dir / results.TRAIN_LOG)
    assert log["train/fault"].isna().any()
    again = runner.run_one(request(root, seed=0))  # re-running never averages it back in
    assert again.status == "diverged" and "delete the folder" in again.message
    if not HAVE_REPORTS:
        pytest.skip("morlbench.reports.build missing: checked the manifest and checkpoints only")
    report = tmp_path / "report"
    res = invoke([f"--results={root}", "report", f"--out={report}", "--reps=50", "--no-plots"])
    assert res.exit_code == 0, res.output
    runs = pd.read_csv(report / "tables" / "runs.csv")
    status = dict(zip(runs["seed"], runs["status"], strict=True))
    assert status == {0: "diverged", 1: "complete"}
    metrics = pd.read_csv(report / "tables" / "metrics.csv")
    assert set(zip(metrics["n"], metrics["N"], strict=True)) == {(1, 2)}  # one of two seeds counted
    assert "(1/2; −s0)" in (report / "tables" / "metrics.md").read_text()  # and the excluded one named


# ---------------------------------------------------------------------------- P9 traceability


def test_p9_manifest_schema(reference):
    m = manifest(reference)
    assert m["schema_version"] == results.SCHEMA_VERSION
    assert set(m["git"]) == {"sha", "dirty"} and isinstance(m["git"]["dirty"], (bool, type(None)))
    for pkg in ("python", "morlbench", "torch", "numpy", "gymnasium", "mo-gymnasium", "pandas", "pyarrow"):
        assert pkg in m["versions"]
    assert isinstance(m["command"], list) and m["command"]
    assert m["seed"] == 0 and set(m["seeds"]) >= {"env", "torch-init", "eval"}
    assert m["config"] == {"log_every": 1000} and len(m["config_hash"]) == 10
    assert m["config_hash"] == reference.parts[-2]
    assert m["budget"] == "400" and m["total_steps"] == 400 and m["env_steps"] == 400
    assert m["schedule"]["checkpoint_every"] == 40
    assert m["eval"]["prefs"] == 4 and m["eval"]["episodes"] == 1 and m["eval"]["prefs_hash"]
    for key in ("host", "platform", "device", "started_at", "updated_at", "finished_at", "timings", "gym_id",
                "env_kwargs", "preset", "exit_code", "resets", "internal_eval_steps"):
        assert key in m, key
    assert m["status"] == "complete" and m["exit_code"] == 0


# ---------------------------------------------------------------------------- P10 SIGTERM / SIGINT


@linux_only
def test_p10_sigterm_and_sigint_checkpoint_and_resume_identically(tmp_path, reference):
    root = tmp_path / "runs"
    procs = {}
    for seed, sig in ((0, signal.SIGTERM), (1, signal.SIGINT)):
        # Each run waits at step 200 (``hang``) until the signal arrives.
        ready = tmp_path / f"hanging-{seed}"
        env = {"MORLBENCH_FAULT": "hang@200", "MORLBENCH_FAULT_READY": str(ready)}
        procs[seed] = (spawn(run_args(root, seed=seed), env=env), sig)
    try:
        for seed, (proc, sig) in procs.items():
            ready = tmp_path / f"hanging-{seed}"
            wait_for(lambda r=ready: r.is_dir() and any(r.iterdir()), 120, f"seed {seed} to reach its hang at step 200")
            proc.send_signal(sig)
        for seed, (proc, sig) in procs.items():
            proc.communicate(timeout=120)
            assert proc.returncode == 128 + sig, (seed, proc.returncode)
            run_dir = _run_dir(root, seed)
            m = manifest(run_dir)
            assert m["status"] == "interrupted" and m["signal"] == sig.name and m["interrupted_at"] == 200
            assert m["exit_code"] == 128 + sig
            assert 200 in ckpt_steps(run_dir)
    finally:
        for proc, _ in procs.values():
            if proc.poll() is None:
                proc.kill()
    for seed in (0, 1):
        out = runner.run_one(request(root, seed=seed))
        assert out.status == "complete"
        assert manifest(out.run_dir)["resumes"] == [200]
    pd.testing.assert_frame_equal(returns(_run_dir(root, 0)), returns(reference))
    ref1 = runner.run_one(request(tmp_path / "ref1", seed=1))
    pd.testing.assert_frame_equal(returns(_run_dir(root, 1)), returns(ref1.run_dir))


def test_p10_a_stop_at_a_boundary_before_its_evaluation_still_evaluates_it(tmp_path, monkeypatch, reference):
    """Stopped right after training to a curve step: the resumed run evaluates that step."""
    root = tmp_path / "runs"
    real = runner._Run.evaluate

    def no_eval_at_200(self, step, phase, **kw):
        assert (step, phase) != (200, "curve"), "the stop should come first"
        return real(self, step, phase, **kw)

    monkeypatch.setenv("MORLBENCH_FAULT", "hang@200")  # the signal arrives at step 200 (a curve step)
    monkeypatch.setattr(runner.faults, "_hang", lambda flag, limit_s=600.0: flag(signal.SIGTERM, None))
    monkeypatch.setattr(runner._Run, "evaluate", no_eval_at_200)
    out = runner.run_one(request(root))
    assert out.status == "interrupted" and out.exit_code == 143
    assert manifest(out.run_dir)["interrupted_at"] == 200
    monkeypatch.setattr(runner._Run, "evaluate", real)
    monkeypatch.delenv("MORLBENCH_FAULT")
    out = runner.run_one(request(root))
    assert out.status == "complete"
    pd.testing.assert_frame_equal(returns(out.run_dir), returns(reference))


# ---------------------------------------------------------------------------- P11 reproducible reports


@pytest.mark.xfail(not HAVE_REPORTS, reason="morlbench.reports.build is not there yet", strict=True)
def test_p11_reports_are_byte_identical(tmp_path):
    root = tmp_path / "runs"
    for seed in (0, 1):
        assert runner.run_one(request(root, seed=seed)).status == "complete"
    outs = []
    for name in ("a", "b"):
        out = tmp_path / name
        res = invoke([f"--results={root}", "report", f"--out={out}", "--reps=200", "--seed=3", "--no-plots"])
        assert res.exit_code == 0, res.output
        outs.append(out)
    files = sorted(p.relative_to(outs[0]) for p in outs[0].rglob("*") if p.is_file())
    assert files and any(f.suffix == ".tex" for f in files)
    for rel in files:
        if rel.name == "report_manifest.json":  # holds the build time, by design
            continue
        assert (outs[0] / rel).read_bytes() == (outs[1] / rel).read_bytes(), rel


# ---------------------------------------------------------------------------- P12 learning bands

#: Tiny-budget bands: the final UT over the first 100 λ of Λ (1 episode, ``cpu`` preset, seed 0) must
#: reach ``ut``, a bar the random policy cannot meet. Random, same evaluation, seeds 0–4: DST UT −2.20 to
#: −0.96, Fruit Tree 3.18–3.49 (an untrained morl-fb already scores 3.54 there). Measured at seed 0: DST
#: envelope 3.32, morl-fb 4.63 (30k steps); Fruit Tree envelope 4.76 (30k), morl-fb 3.60 / 4.01 / 4.34
#: at 30k / 50k / 60k. Hypervolume and cardinality are no bars on these envs: every Fruit Tree leaf is
#: Pareto-optimal, so random reaches HV 1.0–1.2e4 and 46–54 points (envelope at 30k: 3.3e3, 13 points),
#: and on DST random's HV 690–750 and 4–5 points overlap morl-fb's 730 and 6 at 30k.
BANDS = {"dst": {"budget": 30_000, "ut": 2.0},
         "fruit-tree": {"budget": 60_000, "ut": 4.0}}


def _learners() -> list[str]:
    from morlbench import registry

    return [n for n in registry.names() if n != "random"]


@pytest.mark.slow
@pytest.mark.parametrize("env", sorted(BANDS))
@pytest.mark.parametrize("algo", _learners())
def test_p12_algorithms_still_learn(tmp_path, algo, env):
    from morlbench import registry
    from morlbench.metrics import utility

    if "discrete" not in registry.load(algo).action_kinds:
        pytest.skip(f"{algo} has no discrete actions")
    band = BANDS[env]
    ut = {}
    for name in ("random", algo):
        out = runner.run_one(request(tmp_path, algo=name, env=env, budget=band["budget"], eval_prefs=100,
                                     eval_episodes=1, checkpoint_every=None, preset="cpu"))
        assert out.status == "complete", out
        prefs, g, _ = results.final_arrays(results.load_returns(out.run_dir))
        ut[name] = utility(g, prefs)
    assert ut["random"] < band["ut"], f"the bar must be out of random's reach: {ut}"
    assert ut[algo] >= band["ut"], ut


# ---------------------------------------------------------------------------- input safety


class _Evil:
    def __init__(self, marker: Path) -> None:
        self.marker = marker

    def __reduce__(self):
        return (Path.touch, (self.marker,))


def test_a_malicious_pickle_checkpoint_is_refused_not_executed(tmp_path, monkeypatch, capfd, reference):
    import torch

    root = tmp_path / "runs"
    monkeypatch.setenv("MORLBENCH_FAULT", "raise@200")
    runner.run_one(request(root))
    monkeypatch.delenv("MORLBENCH_FAULT")
    run_dir = _run_dir(root)
    marker = tmp_path / "pwned"
    torch.save({"step": 180, "algo": _Evil(marker)}, run_dir / "checkpoints" / "ckpt_000000000180.pt")
    capfd.readouterr()
    out = runner.run_one(request(root))
    assert out.status == "complete"
    assert not marker.exists(), "the pickle's code ran"
    assert "skipped unreadable checkpoint ckpt_000000000180.pt" in capfd.readouterr().err
    assert manifest(run_dir)["resumes"] == [160]
    pd.testing.assert_frame_equal(returns(run_dir), returns(reference))


def test_run_folders_cannot_escape_the_results_root(tmp_path):
    for env in ("..", "../etc", "a/b", ".hidden"):
        with pytest.raises(ValueError, match="invalid"):
            results.run_dir(tmp_path, env, "random", "abc", 0)
    outside = tmp_path / "outside"
    outside.mkdir()
    root = tmp_path / "runs"
    root.mkdir()
    (root / "dst").symlink_to(outside, target_is_directory=True)
    res = invoke(run_args(root))
    assert res.exit_code == 2 and "escapes the results root" in res.stderr
    assert not any(outside.iterdir())
    path = sweep_file(tmp_path, 'algos = ["random"]\nenvs = ["../../etc"]\nbudget = 200\n', name="x")
    res = invoke([f"--results={root}", "sweep", str(path), "--dry-run"])
    assert res.exit_code == 2 and "invalid name" in res.stderr


def test_sweep_files_are_data_parsed_by_tomllib_only(tmp_path):
    marker = tmp_path / "pwned"
    code = f'__import__("pathlib").Path("{marker}").touch()\n'
    path = sweep_file(tmp_path, code, name="evil")
    res = invoke([f"--results={tmp_path / 'runs'}", "sweep", str(path), "--dry-run"])
    assert res.exit_code == 2 and "not valid TOML" in res.stderr
    path.write_text(f"algos = ['{code.strip()}']\nenvs = ['dst']\nbudget = 200\n")
    res = invoke([f"--results={tmp_path / 'runs'}", "sweep", str(path), "--dry-run"])
    assert res.exit_code == 2 and "unknown algorithm" in res.stderr
    assert not marker.exists()
    source = (Path(results.__file__).parent / "sweep.py").read_text()
    for forbidden in ("eval(", "exec(", "pickle", "yaml", "import_module"):
        assert forbidden not in source
