"""The Slurm backend against Slurm's own tools: fakes of ``sbatch`` / ``squeue`` / ``scontrol`` /
``sacct`` (fast, on any machine), a SIGTERM from Slurm to a running job, and, where ``sinfo``
answers, CI's check on the real cluster (``.ci/slurm_check.py``, slow)."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from _runs import manifest, request, wait_for
from morlbench import runner
from morlbench.executors import RunSpec
from morlbench.executors import slurm as slurm_backend

ROOT = Path(__file__).resolve().parent.parent


def _tool(bindir: Path, calls: Path, name: str, body: str) -> None:
    path = bindir / name
    path.write_text(f'#!/bin/sh\necho "{name} $*" >> "{calls}"\n{body}')
    path.chmod(0o755)


@pytest.fixture
def fake_slurm(tmp_path, monkeypatch):
    """Fake Slurm tools on PATH. ``squeue`` prints ``squeue.out``, ``squeue.err`` on stderr, exits
    ``squeue.rc``; ``scontrol show config`` reports the accounting type in ``accounting``."""
    bindir, state = tmp_path / "bin", tmp_path / "state"
    bindir.mkdir()
    state.mkdir()
    calls = state / "calls"
    calls.touch()
    (state / "accounting").write_text("accounting_storage/none")
    (state / "squeue.out").write_text("")
    (state / "squeue.err").write_text("")
    (state / "squeue.rc").write_text("0")
    _tool(bindir, calls, "srun", "exit 0\n")
    _tool(bindir, calls, "sbatch", "echo 'Submitted batch job 4242'\n")
    _tool(bindir, calls, "scontrol", f'echo "AccountingStorageType   = $(cat "{state}/accounting")"\n')
    _tool(bindir, calls, "sacct", "echo 'Slurm accounting storage is disabled' >&2\nexit 1\n")
    _tool(bindir, calls, "squeue", f'cat "{state}/squeue.out"\ncat "{state}/squeue.err" >&2\n'
                                   f'exit "$(cat "{state}/squeue.rc")"\n')
    monkeypatch.setenv("PATH", f"{bindir}{os.pathsep}{os.environ['PATH']}")
    return state


def _submit(tmp_path, n: int = 3, **opts):
    specs = []
    for seed in range(n):
        req = request(tmp_path / "runs", seed=seed)
        specs.append(RunSpec(req, runner.plan(req).run_dir, "random"))
    backend = slurm_backend.SlurmBackend(folder=tmp_path / "submitit", cluster="slurm", time_min=10, **opts)
    handles = backend.submit_all(specs)
    for h in handles:
        h.job._results_timeout_s = 0  # submitit waits 15 s for a result file a slow shared filesystem may hide
    return handles


def test_without_accounting_job_states_come_from_squeue_and_sacct_is_never_called(tmp_path, fake_slurm, capfd):
    (fake_slurm / "squeue.out").write_text("4242_0|RUNNING|vm\n4242_1|PENDING|\n")  # 4242_2 left the queue
    handles = _submit(tmp_path)
    assert [h.job_id for h in handles] == ["4242_0", "4242_1", "4242_2"]
    assert handles[0].running() and not handles[1].running()
    assert handles[0].wait(timeout=0) is None and handles[1].wait(timeout=0) is None
    gone = handles[2].wait(timeout=0)  # no result file and no longer queued: over, reported failed
    assert gone is not None and gone.status == "failed" and gone.message.startswith("job 4242_2:")
    assert "has not produced any output (state: LEFT_QUEUE)" in gone.message
    calls = (fake_slurm / "calls").read_text()
    assert "squeue" in calls and "sacct" not in calls
    err = capfd.readouterr().err.lower()
    assert "sacct" not in err and "bypassing" not in err and "accounting" not in err


def test_squeue_forgetting_a_finished_job_ends_it_and_a_broken_squeue_warns_once(tmp_path, fake_slurm, capfd):
    (fake_slurm / "squeue.rc").write_text("1")
    (fake_slurm / "squeue.err").write_text("slurm_load_jobs error: Invalid job id specified\n")
    (gone,) = _submit(tmp_path, n=1)
    res = gone.wait(timeout=0)
    assert res is not None and res.status == "failed"

    (fake_slurm / "squeue.err").write_text("slurm_load_jobs error: Unable to contact slurm controller\n")
    (live,) = _submit(tmp_path / "second", n=1)
    capfd.readouterr()
    watcher = live.job.watcher
    for _ in range(3):
        watcher._last_status_check = float("-inf")  # force a poll
        assert live.wait(timeout=0) is None  # state unknown: keep waiting
    err = capfd.readouterr().err
    assert err.count("squeue failed") == 1 and "Unable to contact" in err


def test_with_accounting_jobs_keep_submitits_sacct_watcher(tmp_path, fake_slurm):
    (fake_slurm / "accounting").write_text("accounting_storage/slurmdbd")
    handles = _submit(tmp_path, n=2)
    assert not any(isinstance(h.job.watcher, slurm_backend._QueueWatcher) for h in handles)


@pytest.mark.parametrize(("time_min", "delay", "expected"), [(240, 90, 90), (2, 90, 60), (1, 90, 30)])
def test_the_usr2_comes_at_most_half_the_time_limit_before_the_end(tmp_path, fake_slurm, time_min, delay,
                                                                    expected):
    backend = slurm_backend.SlurmBackend(folder=tmp_path / "sub", time_min=time_min, signal_delay_s=delay)
    ex = backend.make_executor()
    ex._executor.parameters["map_count"] = 2
    assert f"#SBATCH --signal=USR2@{expected}\n" in ex._executor._make_submission_file_text("CMD", "uid")


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="PR_SET_PDEATHSIG, /proc")
def test_a_sigterm_from_slurm_leaves_no_result_so_the_requeued_job_reports(tmp_path):
    """``scontrol requeue`` / ``scancel``: Slurm sends SIGTERM to the job process and its child. The
    child checkpoints and stops ``interrupted``; the job then ends without a result (SystemExit), as
    a result would tell the sweep the run is over while Slurm starts it again."""
    req = request(tmp_path / "runs")
    spec = RunSpec(req, runner.plan(req).run_dir, "random")
    ready = tmp_path / "hanging"
    job = slurm_backend.SweepJob(env={"MORLBENCH_FAULT": "hang@200", "MORLBENCH_FAULT_READY": str(ready)})

    def slurm_terminates_the_job() -> None:
        wait_for(lambda: ready.is_dir() and any(ready.iterdir()), 120, "the run to wait at step 200")
        child = int(next(ready.iterdir()).name)
        os.kill(os.getpid(), signal.SIGTERM)  # the submitit job process (here: this test process)
        os.kill(child, signal.SIGTERM)

    killer = threading.Thread(target=slurm_terminates_the_job, daemon=True)
    killer.start()
    before = signal.getsignal(signal.SIGTERM)
    with pytest.raises(SystemExit) as stopped:
        job(spec)
    killer.join(10)
    assert stopped.value.code == 128 + signal.SIGTERM
    assert signal.getsignal(signal.SIGTERM) is before  # submitit's own handler is back
    m = manifest(spec.run_dir)
    assert m["status"] == "interrupted"
    assert list((spec.run_dir / "checkpoints").glob("ckpt_*.pt")), "the child checkpointed before stopping"


def _cluster_up() -> bool:
    if shutil.which("sinfo") is None:
        return False
    out = subprocess.run(["sinfo", "-h", "-o", "%T"], capture_output=True, text=True)
    return out.returncode == 0 and "idle" in out.stdout


@pytest.mark.slow
@pytest.mark.skipif(not _cluster_up(), reason="no idle Slurm node here (.ci/slurm_up.sh starts one)")
def test_real_cluster_preemption_and_time_limit_resume_to_identical_returns(tmp_path):
    """CI's Slurm job (a few minutes): ``.ci/slurm_check.py`` on the cluster ``sinfo`` answers for."""
    proc = subprocess.run([sys.executable, str(ROOT / ".ci" / "slurm_check.py"), "--root", str(tmp_path)],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "identical to the uninterrupted local run" in proc.stdout
