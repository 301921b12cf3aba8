"""Progress that tells the truth: the bar names its phase and keeps moving, the ETA comes from the
post-warm-up rate with the evaluations still due, the sweep line re-estimates from the running runs,
and ``list runs`` shows a live run's progress and budget."""

from __future__ import annotations

import json
import os
import re
import select
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from _runs import invoke, request, run_args, spawn, wait_for
from morlbench import executors, results, runner
from morlbench.executors import child_command, child_env
from morlbench.runner.progress import Estimator

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="pty and signals")


# ---------------------------------------------------------------------------- the estimate


def _estimator(**kw):
    opts = {"total": 1000, "start": 0, "warmup": 100, "curve_left": lambda s: 0, "checkpoints_left": lambda s: 0,
            "final_pairs": 0, "horizon": 50}
    return Estimator(**{**opts, **kw})


def test_the_estimate_ignores_the_fast_warm_up():
    est = _estimator()
    for step in range(0, 101, 10):  # warm-up: 100 steps in 0.1 s
        est.training(step, step / 1000)
    assert est.eta_s() is None  # nothing measured after the warm-up yet: no guess
    for i, step in enumerate(range(110, 301, 10), 1):  # then 0.1 s per step
        est.training(step, 0.1 + i)
    assert est.eta_s() == pytest.approx(700 * 0.1)


def test_the_estimate_counts_the_evaluations_and_checkpoints_still_due():
    est = _estimator(warmup=0, curve_left=lambda s: (1000 - s) // 250, checkpoints_left=lambda s: (1000 - s) // 500,
                     final_pairs=100, horizon=1000)
    for step in range(0, 101, 10):  # 0.05 s per step
        est.training(step, step * 0.05)
    est.pause()
    est.evaluated("curve", wall_s=8.0, env_steps=4000, pairs=40)  # 100-step episodes, 2 ms per env step
    est.checkpointed(1.5)
    # 900 steps × 0.05 + 3 curve evaluations × 8 s + 1 checkpoint × 1.5 s + 100 episodes × 100 steps × 2 ms
    assert est.eta_s() == pytest.approx(45 + 24 + 1.5 + 20)
    est.pause()  # the time of an evaluation is never taken for training
    est.training(100, 1000.0)
    est.training(110, 1000.5)
    assert est.train_s == pytest.approx(5.5) and est.train_steps == 110


# ---------------------------------------------------------------------------- the bar on a terminal


@linux_only
def test_the_bar_names_its_phase_and_redraws_while_one_update_takes_long(tmp_path):
    import fcntl
    import pty
    import struct
    import termios

    master, slave = pty.openpty()
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 40, 160, 0, 0))
    ready = tmp_path / "stalled"
    root = tmp_path / "runs"
    env = {"MORLBENCH_FAULT": "stall@200", "MORLBENCH_FAULT_READY": str(ready), "COLUMNS": "160", "TERM": "xterm"}
    proc = subprocess.Popen(child_command(run_args(root)), env=child_env(1, env), stdin=subprocess.DEVNULL,
                            stdout=subprocess.DEVNULL, stderr=slave)
    os.close(slave)
    chunks: list[tuple[float, bytes]] = []

    def read_for(seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            ready_fds, _, _ = select.select([master], [], [], 0.05)
            if ready_fds:
                try:
                    chunks.append((time.monotonic(), os.read(master, 65536)))
                except OSError:
                    return

    try:
        deadline = time.monotonic() + 180
        while not (ready.is_dir() and any(ready.iterdir())):
            assert time.monotonic() < deadline, "the run never reached its stall"
            read_for(0.2)
        t0 = time.monotonic()
        read_for(1.5)  # 1.5 s inside one long "update": no safe point, yet the bar redraws
        redraws = [t for t, _ in chunks if t >= t0]
        proc.send_signal(signal.SIGINT)
        time.sleep(0.6)
        proc.send_signal(signal.SIGINT)  # a second Ctrl-C: exit at once
        proc.wait(timeout=30)
        read_for(0.3)
    finally:
        if proc.poll() is None:
            proc.kill()
        os.close(master)
    text = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", b"".join(c for _, c in chunks).decode("utf-8", "replace"))
    assert len(redraws) >= 3, f"{len(redraws)} redraws in 1.5 s"
    assert "evaluation" in text and "training" in text  # the step-0 evaluation, then training
    assert "random on dst seed 0" in text and "ETA" in text
    assert "stopping at the next safe point" in text


# ---------------------------------------------------------------------------- the sweep line


def test_the_sweep_line_estimates_from_the_running_runs_before_any_finished(tmp_path):
    live = []
    for i, (eta, step) in enumerate(((100.0, 500), (300.0, 250))):
        run_dir = tmp_path / f"run{i}"
        run_dir.mkdir()
        at = time.strftime("%Y-%m-%dT%H:%M:%S+00:00", time.gmtime())
        results.write_manifest(run_dir, {"status": "running", "progress": {
            "phase": "training", "step": step, "total": 1000, "eta_s": eta, "at": at}})
        live.append(run_dir)
    view = executors.StatusView(4, 2, enabled=False)
    view.update(2, [], live)
    eta = view.eta_s()
    # Two slots: 100 s and 300 s left; a run lasts about (0 + 100 + 0 + 300) / 2 = 200 s, so
    # the two queued runs end at 100 + 200 = 300 s and 300 + 200 = 500 s.
    assert eta == pytest.approx(500, abs=5)
    results.write_manifest(live[1], {"status": "running", "progress": {
        "phase": "training", "step": 900, "total": 1000, "eta_s": 30.0,
        "at": time.strftime("%Y-%m-%dT%H:%M:%S+00:00", time.gmtime())}})
    view._read = 0.0  # the next update reads the manifests again
    view.update(2, [], live)
    assert view.eta_s() < eta  # re-estimated from the runs' own progress


# ---------------------------------------------------------------------------- list runs


def _long(root: Path) -> list[str]:
    return [f"--results={root}", "run", "--algo=random", "--env=dst", "--budget=10M", "--eval-every=0",
            "--checkpoint-every=10000000", "--set=log_every=10000000", "--eval-prefs=4", "--eval-episodes=1"]


@linux_only
def test_list_runs_shows_a_live_runs_progress_and_budget(tmp_path):
    root = tmp_path / "runs"
    run_dir = runner.plan(request(root, budget="10M", eval_every=0, checkpoint_every=10_000_000,
                                  overrides={"log_every": 10_000_000})).run_dir
    proc = spawn(_long(root), env={"MORLBENCH_HEARTBEAT_S": "0.2"})

    def stepped() -> bool:
        try:
            return results.read_manifest(run_dir)["env_steps"] > 0
        except (results.StoreError, KeyError):
            return False

    try:
        wait_for(stepped, 120, "the run's manifest to record progress")
        rows = json.loads(invoke([f"--results={root}", "list", "runs", "--json"]).stdout)
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=60)
    (row,) = rows
    assert row["status"] == "running"
    done, total = (int(x) for x in row["steps"].split("/"))
    assert 0 < done < total == 10_000_000
    assert row["note"].startswith("live: training") and "budget 10000000" in row["note"]
