"""The ``slurm`` backend: submitit job arrays whose jobs checkpoint and requeue on USR2.

Slurm stops a job in two ways. Before its time limit (and on preemption where the cluster is set up
so) it sends USR2 (``--signal=USR2@signal_delay_s``): submitit's handler calls
:meth:`SweepJob.checkpoint` and requeues the job. ``scontrol requeue``, ``scancel`` and a hard time
limit send SIGTERM to every process of the job instead: the ``morlbench run`` child checkpoints on
its own SIGTERM, and :class:`SweepJob` writes no result for the stopped attempt, so the sweep keeps
waiting for the requeued one (or, for a cancelled job, reports the job's end). On a cluster without
an accounting database (``AccountingStorageType=accounting_storage/none``), where ``sacct`` fails,
job states come from ``squeue`` (:class:`_QueueWatcher`).
"""

from __future__ import annotations

import contextlib
import math
import os
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import submitit
from submitit.core.utils import DelayedSubmission
from submitit.slurm.slurm import SlurmInfoWatcher

from morlbench.executors.base import Handle, RunResult, RunSpec
from morlbench.executors.command import child_env
from morlbench.executors.debug import run_in_process
from morlbench.executors.process import classify, start_child


class SweepJob(submitit.helpers.Checkpointable):
    """The submitit callable: run one :class:`RunSpec`; checkpoint and requeue on USR2.

    The run executes in a ``morlbench run`` child (or in-process with ``in_process=True``,
    only for ``cluster="debug"``, where no signal arrives). submitit's handler calls
    :meth:`checkpoint` in the job process when Slurm (or ``LocalExecutor``) signals a timeout
    or preemption: it forwards SIGUSR2 to the child, whose runner checkpoints and exits
    ``interrupted``, waits up to ``grace_s``, and returns the same call for requeueing.

    A SIGTERM to the job process (``scontrol requeue``, ``scancel``, the hard time limit; Slurm
    signals the child too) is noted: if the child then stops ``interrupted``, the attempt ends
    without a result (a result would tell the sweep the run is over while Slurm requeues it).

    Args:
        threads: thread cap of the child.
        grace_s: seconds to wait for the child's checkpoint (keep it below ``signal_delay_s``).
        in_process: run ``runner.execute`` in the job process instead of a child.
        env: extra environment for the child.
    """

    def __init__(self, threads: int = 1, grace_s: float = 60.0, in_process: bool = False,
                 env: Mapping[str, str] | None = None) -> None:
        self.threads = threads
        self.grace_s = grace_s
        self.in_process = in_process
        self.env = dict(env or {})
        self._proc: subprocess.Popen | None = None
        self._done = threading.Event()
        self._terminated = False

    def __getstate__(self) -> dict[str, Any]:
        state = dict(self.__dict__)
        state["_proc"] = None
        state["_done"] = None
        state["_terminated"] = False
        return state

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.__dict__.update(state)
        self._done = threading.Event()

    def __call__(self, spec: RunSpec) -> RunResult:
        if self.in_process:
            return run_in_process(spec)
        t0 = time.monotonic()
        proc, logs = start_child(spec, child_env(self.threads, self.env))
        self._done = done = threading.Event()
        self._proc = proc

        def reap() -> None:
            proc.wait()
            done.set()

        # Only the reaper thread waits on the child; the main thread stays free for submitit's
        # signal handler, which calls checkpoint() and must not wait on the Popen itself.
        threading.Thread(target=reap, name="morlbench-reap", daemon=True).start()
        with self._noting_sigterm():
            try:
                while not done.wait(0.5):
                    pass
            finally:
                logs.close()
                self._proc = None
        print(f"morlbench: {spec.key} exited with {proc.returncode}", flush=True)
        result = classify(spec, proc.returncode, time.monotonic() - t0, stdout=logs.stdout_path,
                          stderr=logs.stderr_path, offset=logs.offset)
        if self._terminated and result.status == "interrupted":
            # No result pickle: a requeued job runs again and reports; a cancelled one ends
            # without output, and this line closes the job's log the sweep quotes.
            print(f"morlbench: SIGTERM from Slurm (requeue, cancel or time limit): {spec.key} checkpointed "
                  "and stopped; the requeued job resumes it (or `morlbench sweep` again does)",
                  file=sys.stderr, flush=True)
            raise SystemExit(128 + int(signal.SIGTERM))
        return result

    @contextlib.contextmanager
    def _noting_sigterm(self) -> Any:
        """Replace submitit's SIGTERM handler (it only logs) by one that also notes the signal."""
        if threading.current_thread() is not threading.main_thread():
            yield
            return
        previous = signal.getsignal(signal.SIGTERM)

        def note(signum: int, frame: Any) -> None:
            self._terminated = True
            print("morlbench: SIGTERM received; waiting for the run to checkpoint", flush=True)

        self._terminated = False
        signal.signal(signal.SIGTERM, note)
        try:
            yield
        finally:
            signal.signal(signal.SIGTERM, previous)

    def checkpoint(self, spec: RunSpec) -> DelayedSubmission:
        """Stop the child at a checkpoint (SIGUSR2), then requeue this same call."""
        proc = self._proc
        if proc is not None and not self._done.is_set():
            print(f"morlbench: forwarding SIGUSR2 to {spec.key} (pid {proc.pid})", flush=True)
            with contextlib.suppress(OSError):
                os.kill(proc.pid, signal.SIGUSR2)
            if not self._done.wait(self.grace_s):
                print(f"morlbench: {spec.key} did not stop within {self.grace_s:.0f} s", flush=True)
        return super().checkpoint(spec)


#: squeue states of a job that is not over (submitit's list for sacct, plus the other live states).
_LIVE_STATES = frozenset({
    "READY", "PENDING", "RUNNING", "UNKNOWN", "REQUEUED", "COMPLETING", "PREEMPTED", "CONFIGURING",
    "SUSPENDED", "STOPPED", "RESIZING", "SIGNALING", "STAGE_OUT", "REQUEUE_FED", "REQUEUE_HOLD",
    "RESV_DEL_HOLD", "SPECIAL_EXIT",
})


class _QueueWatcher(SlurmInfoWatcher):
    """Job states from ``squeue``, for a cluster that keeps no accounting.

    submitit's watcher asks ``sacct``, which fails on such a cluster: every poll then logs
    "Bypassing sacct error" (and sacct prints "Slurm accounting storage is disabled") and every
    job stays ``UNKNOWN``, so a job that ended without a result would be waited for forever.
    ``squeue`` lists pending, running and recently finished jobs (for ``MinJobAge`` seconds); a
    job it no longer lists has left the queue and is over (``LEFT_QUEUE``).
    """

    def __init__(self, delay_s: int = 60) -> None:
        super().__init__(delay_s=delay_s)
        self._failed = False

    def _make_command(self) -> list[str] | None:
        ids = sorted({x.split("_")[0] for x in self._registered - self._finished})
        if not ids:
            return None
        return ["squeue", "--noheader", "--array", "--states=all", "--format=%i|%T|%N", "--jobs=" + ",".join(ids)]

    def is_done(self, job_id: str, mode: str = "standard") -> bool:
        return self.get_state(job_id, mode=mode).upper() not in _LIVE_STATES

    def update(self) -> None:
        command = self._make_command()
        if command is None:
            return
        self._num_calls += 1
        self._last_status_check = time.time()
        try:
            proc = subprocess.run(command, capture_output=True, text=True, timeout=60, check=False)
        except (OSError, subprocess.TimeoutExpired) as err:
            proc = subprocess.CompletedProcess(command, 1, "", str(err))
        # squeue refuses a single job id it no longer knows ("Invalid job id specified").
        if proc.returncode != 0 and "invalid job id" not in proc.stderr.lower():
            if not self._failed:  # one line, not one per poll; the states are kept as they were
                self._failed = True
                print(f"morlbench: squeue failed ({proc.stderr.strip()[:200]}); job states may lag",
                      file=sys.stderr, flush=True)
            return
        self._failed = False
        listed = self.read_info("JobID|State|NodeList\n" + (proc.stdout if proc.returncode == 0 else ""))
        for job_id in self._registered - self._finished:
            state = listed.get(job_id)
            self._info_dict[job_id] = state if state is not None else {"JobID": job_id, "State": "LEFT_QUEUE"}
            if self.is_done(job_id, mode="cache"):
                self._finished.add(job_id)


def _job_error(err: Exception) -> str:
    """One line for a job that ended without a result: the exception it raised (the last
    ``…Error: …`` line of submitit's trace), else submitit's first words (job, state)."""
    lines = [ln.strip() for ln in str(err).splitlines() if ln.strip()]
    raised = [ln for ln in lines if re.match(r"[\w.]*(Error|Exception)\b[^:\s]*: ", ln)]
    if raised:
        return raised[-1]
    return " ".join(lines[:2]) if lines else type(err).__name__


def _keeps_accounting() -> bool:
    """False where ``scontrol show config`` says the cluster stores no accounting (sacct fails)."""
    try:
        out = subprocess.run(["scontrol", "show", "config"], capture_output=True, text=True, timeout=30,
                             check=False).stdout
    except (OSError, subprocess.TimeoutExpired):
        return True
    return "accounting_storage/none" not in out


class _SubmititHandle:
    def __init__(self, spec: RunSpec, job: Any, poll_s: float) -> None:
        self.spec = spec
        self.job = job
        self.poll_s = poll_s

    @property
    def job_id(self) -> str:
        return str(self.job.job_id)

    def running(self) -> bool:
        try:
            return self.job.state in ("RUNNING", "COMPLETING")
        except Exception:  # pragma: no cover - sacct hiccup
            return False

    def wait(self, timeout: float | None = None) -> RunResult | None:
        deadline = None if timeout is None else time.monotonic() + timeout
        while not self.job.done():
            if deadline is not None and time.monotonic() >= deadline:
                return None
            left = self.poll_s if deadline is None else max(deadline - time.monotonic(), 0.0)
            time.sleep(min(self.poll_s, left))
        try:
            out = self.job.result()
        except Exception as err:
            return RunResult(self.spec.key, self.spec.run_dir, "failed", None,
                             message=f"job {self.job_id}: {_job_error(err)}",
                             label=self.spec.label, action=self.spec.action)
        if isinstance(out, RunResult):
            return replace(out, label=self.spec.label, action=self.spec.action)
        return RunResult(self.spec.key, self.spec.run_dir, "failed", None,  # pragma: no cover
                         message=f"job {self.job_id} returned {out!r}", label=self.spec.label)


@dataclass
class SlurmBackend:
    """Runs as a submitit job array (one array task per run).

    Args:
        folder: submitit's folder (pickles and job logs); must be on a filesystem the nodes share.
        cluster: ``slurm``; ``local`` or ``debug`` run the same path without a cluster (tests).
        partition: Slurm partition.
        time_min: job time limit in minutes (fractional only for ``local``).
        array_parallelism: array tasks running at once (``--jobs``).
        cpus_per_task, gpus_per_node, mem_gb: resources per run.
        threads: thread cap per run.
        max_num_timeout: requeues after timeouts (preemptions are always requeued).
        signal_delay_s: seconds before the limit at which USR2 arrives.
        in_process: run each job in the job process (only sensible with ``cluster="debug"``).
        extra: more ``update_parameters`` keys (``slurm_account``, ``slurm_qos``…).
        poll_s: seconds between job state polls.
    """

    folder: Path
    cluster: str = "slurm"
    partition: str | None = None
    time_min: float = 240
    array_parallelism: int = 64
    cpus_per_task: int = 1
    gpus_per_node: int = 0
    mem_gb: float | None = None
    threads: int = 1
    max_num_timeout: int = 3
    signal_delay_s: int = 90
    in_process: bool = False
    extra: dict[str, Any] = field(default_factory=dict)
    poll_s: float = 10.0
    name: str = "slurm"

    @property
    def parallelism(self) -> int:
        return self.array_parallelism

    @property
    def effective_signal_delay_s(self) -> int:
        """``signal_delay_s``, at most half the time limit (a USR2 due before the job starts would
        requeue it at once, until its timeouts are spent)."""
        return max(1, min(int(self.signal_delay_s), int(self.time_min * 60) // 2))

    def make_executor(self) -> Any:
        """The configured submitit executor."""
        folder = Path(self.folder) / "%j"
        if self.cluster == "local":
            from submitit.local.local import LocalExecutor

            ex = LocalExecutor(folder, max_num_timeout=self.max_num_timeout)
            ex.update_parameters(timeout_min=self.time_min, signal_delay_s=self.effective_signal_delay_s,
                                 gpus_per_node=self.gpus_per_node)
            return ex
        if self.cluster == "debug":
            return submitit.AutoExecutor(folder=folder, cluster="debug")
        ex = submitit.AutoExecutor(folder=folder, cluster=self.cluster,
                                   slurm_max_num_timeout=self.max_num_timeout)
        params: dict[str, Any] = {
            "name": "morlbench",
            "timeout_min": max(1, math.ceil(self.time_min)),
            "cpus_per_task": self.cpus_per_task,
            "slurm_array_parallelism": self.array_parallelism,
            "slurm_signal_delay_s": self.effective_signal_delay_s,
        }
        if self.gpus_per_node:
            params["gpus_per_node"] = self.gpus_per_node
        if self.mem_gb is not None:
            params["mem_gb"] = self.mem_gb
        if self.partition:
            params["slurm_partition"] = self.partition
        params.update(self.extra)
        ex.update_parameters(**params)
        return ex

    def submit_all(self, specs: Sequence[RunSpec]) -> list[Handle]:
        if not specs:
            return []
        job = SweepJob(threads=self.threads, grace_s=max(1.0, 0.75 * self.effective_signal_delay_s),
                       in_process=self.in_process)
        jobs = self.make_executor().map_array(job, list(specs))
        if self.cluster == "slurm" and not _keeps_accounting():
            watcher = _QueueWatcher()
            for j in jobs:  # submitit builds array jobs as plain SlurmJob (class-level sacct watcher)
                j.watcher = watcher
                watcher.register_job(str(j.job_id))
        poll = 0.2 if self.cluster in ("local", "debug") else self.poll_s
        return [_SubmititHandle(spec, j, poll) for spec, j in zip(specs, jobs, strict=True)]

    #: On SIGINT/SIGTERM the sweep stops waiting; submitted jobs keep running on the cluster.
    detach_on_stop = True

    def stop(self, signum: int) -> None:
        """Nothing to stop here: the jobs belong to the cluster now."""

    def shutdown(self) -> None:
        pass
