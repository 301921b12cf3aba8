"""Stopping a run: every stop signal within seconds, at any configuration; a second Ctrl-C at once;
evaluations stopped whole and redone on resume; the algorithms' safe points (one per update).

The runs are ``random`` on DST as child processes (the ``morlbench run`` command a sweep
starts), long enough (10⁷ steps, no checkpoint or evaluation until the end) that only a stop
flag read at every step can stop them within seconds.
"""

from __future__ import annotations

import signal
import sys
import time
from pathlib import Path

import pandas as pd
import pytest

from _runs import TINY, ckpt_steps, invoke, manifest, request, returns, run_args, spawn, wait_for
from morlbench import results, runner

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="POSIX signals")

#: A run that only a per-step stop flag stops quickly: 10⁷ steps, nothing due before the end.
LONG = 10_000_000


def _long_args(root: Path, seed: int = 0) -> list[str]:
    return [f"--results={root}", "run", "--algo=random", "--env=dst", f"--seed={seed}", f"--budget={LONG}",
            "--eval-every=0", f"--checkpoint-every={LONG}", f"--set=log_every={LONG}", "--eval-prefs=4",
            "--eval-episodes=1"]


def _long_dir(root: Path, seed: int = 0) -> Path:
    return runner.plan(request(root, seed=seed, budget=LONG, eval_every=0, checkpoint_every=LONG,
                               overrides={"log_every": LONG})).run_dir


def _training(run_dir: Path) -> bool:
    """The child has taken training steps (its manifest's progress says so)."""
    try:
        progress = results.read_manifest(run_dir).get("progress") or {}
    except results.StoreError:
        return False
    return progress.get("step", 0) > 0


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    root = tmp_path_factory.mktemp("reference")
    out = runner.run_one(request(root))
    assert out.status == "complete", out
    return out.run_dir


@linux_only
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGUSR2],
                         ids=lambda s: s.name)
def test_a_stop_signal_in_training_checkpoints_and_exits_within_seconds(tmp_path, sig):
    root = tmp_path / "runs"
    run_dir = _long_dir(root)
    proc = spawn(_long_args(root), env={"MORLBENCH_HEARTBEAT_S": "0.2"})
    try:
        wait_for(lambda: _training(run_dir), 120, "the run to train")
        t0 = time.monotonic()
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 128 + sig, err.decode()
    assert took < 10, f"{sig.name} took {took:.1f} s to stop the run"
    m = manifest(run_dir)
    assert m["status"] == "interrupted" and m["signal"] == sig.name and m["exit_code"] == 128 + sig
    assert 0 < m["interrupted_at"] < LONG and ckpt_steps(run_dir) == [m["interrupted_at"]]
    assert "stopping at the next safe point" in err.decode()  # stderr is a pipe here, even after SIGHUP


@linux_only
def test_a_second_ctrl_c_exits_at_once_without_writing_a_checkpoint(tmp_path):
    """The first Ctrl-C arrives in a long update (the ``stall`` fault: 60 s without a safe point);
    the second exits at once, code 130, the manifest saying where the run resumes from."""
    root = tmp_path / "runs"
    ready = tmp_path / "stalled"
    args = run_args(root)
    proc = spawn(args, env={"MORLBENCH_FAULT": "stall@200", "MORLBENCH_FAULT_READY": str(ready)})
    run_dir = runner.plan(request(root)).run_dir
    try:
        wait_for(lambda: ready.is_dir() and any(ready.iterdir()), 120, "the run to stall at step 200")
        proc.send_signal(signal.SIGINT)
        time.sleep(1.0)
        assert proc.poll() is None, "one Ctrl-C waits for the update to end"
        t0 = time.monotonic()
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=30)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    text = err.decode()
    assert proc.returncode == 130, text
    assert took < 5
    assert "stopping at the next safe point" in text and "Ctrl-C again" in text
    m = manifest(run_dir)
    assert m["status"] == "interrupted" and m["signal"] == "SIGINT" and m["exit_code"] == 130
    assert ckpt_steps(run_dir) == [120, 160] and m["interrupted_at"] == 160  # nothing new written
    assert not list(run_dir.rglob(".*.tmp"))
    res = invoke(args)  # resumes from the newest checkpoint
    assert res.exit_code == 0, res.output
    assert "resuming from step 160" in res.stderr


@linux_only
def test_a_signal_in_the_final_evaluation_stores_none_of_it_and_resume_redoes_it(tmp_path, reference):
    root = tmp_path / "runs"
    ready = tmp_path / "hanging"
    proc = spawn(run_args(root), env={"MORLBENCH_FAULT": f"hang@{TINY['budget']}:phase=final",
                                      "MORLBENCH_FAULT_READY": str(ready)})
    run_dir = runner.plan(request(root)).run_dir
    try:
        wait_for(lambda: ready.is_dir() and any(ready.iterdir()), 120, "the run to wait in its final evaluation")
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=60)
        took = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 143 and took < 10
    m = manifest(run_dir)
    assert m["status"] == "interrupted" and m["interrupted_at"] == TINY["budget"]
    assert TINY["budget"] in ckpt_steps(run_dir)  # the trained state, kept before the evaluation
    assert set(results.load_returns(run_dir)["phase"]) == {"curve"}  # nothing of the final evaluation
    res = invoke(run_args(root))
    assert res.exit_code == 0, res.output
    assert f"resuming from step {TINY['budget']}" in res.stderr
    assert manifest(run_dir)["status"] == "complete"
    pd.testing.assert_frame_equal(returns(run_dir), returns(reference))


def test_a_stop_in_the_grid_evaluation_keeps_the_final_one_and_redoes_only_the_grid(tmp_path, monkeypatch,
                                                                                       reference):
    root = tmp_path / "runs"
    monkeypatch.setenv("MORLBENCH_FAULT", f"hang@{TINY['budget']}:phase=grid")
    monkeypatch.setattr(runner.faults, "_hang", lambda flag, limit_s=600.0: flag(signal.SIGTERM, None))
    out = runner.run_one(request(root))
    assert out.status == "interrupted" and out.exit_code == 143
    assert set(results.load_returns(out.run_dir)["phase"]) == {"curve", "final"}
    monkeypatch.delenv("MORLBENCH_FAULT")
    phases = []
    real = runner._Run.evaluate
    monkeypatch.setattr(runner._Run, "evaluate",
                        lambda self, step, phase, **kw: phases.append(phase) or real(self, step, phase, **kw))
    assert runner.run_one(request(root)).status == "complete"
    assert phases == ["grid"]
    pd.testing.assert_frame_equal(returns(out.run_dir), returns(reference))


def test_a_stop_in_the_step_0_evaluation_leaves_no_checkpoint_and_starts_over(tmp_path, monkeypatch, reference):
    root = tmp_path / "runs"
    monkeypatch.setenv("MORLBENCH_FAULT", "hang@0:phase=curve")
    monkeypatch.setattr(runner.faults, "_hang", lambda flag, limit_s=600.0: flag(signal.SIGINT, None))
    out = runner.run_one(request(root))
    assert out.status == "interrupted" and out.exit_code == 130
    assert manifest(out.run_dir)["interrupted_at"] == 0 and ckpt_steps(out.run_dir) == []
    assert not (out.run_dir / results.RETURNS).exists()
    monkeypatch.delenv("MORLBENCH_FAULT")
    assert runner.run_one(request(root)).status == "complete"
    pd.testing.assert_frame_equal(returns(out.run_dir), returns(reference))


# ---------------------------------------------------------------------------- the algorithms' safe points

#: (algorithm, env) pairs small enough to train a few steps past the warm-up in well under a second.
_OWN = [("random", "dst"), ("capql", "mo-mountaincarcontinuous-v0"), ("envelope", "dst"), ("fb", "dst"),
        ("morl-fb", "dst")]


@pytest.mark.parametrize(("algo", "env"), _OWN, ids=[a for a, _ in _OWN])
def test_train_yields_at_every_env_step_and_logs_only_its_diagnostics(handle_factory, algo, env):
    """One yield per env step, in warm-up and after (``{}`` between two diagnostics): the stop flag
    is read at least once per update. The train log keeps only the non-empty ones."""
    from morlbench import configs, registry
    from morlbench.core.seeding import SeedBundle

    cls = registry.load(algo)
    short = {"capql": {"learning_starts": 20}, "envelope": {"learning_starts": 20}, "fb": {"start_steps": 20},
             "morl-fb": {"start_steps": 20}}.get(algo, {})  # a short warm-up
    cfg = configs.resolve(cls, algo, env, "smoke", {"log_every": 1000, **short})
    handle = handle_factory(env)
    agent = cls(cfg, handle, seeds=SeedBundle(0), device="cpu")
    warmup = int(agent.warmup_steps)
    until = warmup + 40
    handle.counter.allowance = until
    yields, steps = [], []
    for diag in agent.train(until):
        yields.append(dict(diag))
        steps.append(handle.counter.steps)
    assert steps == list(range(1, until + 1))
    logged = [i + 1 for i, d in enumerate(yields) if d]
    assert logged == sorted({s for s in (1000, until) if s <= until})
    if algo != "random":
        assert agent.updates > 0, "the steps after the warm-up include updates"
