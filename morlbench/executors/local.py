"""The ``local`` backend: a bounded pool of ``morlbench run`` subprocesses."""

from __future__ import annotations

import contextlib
import signal
import subprocess
import threading
import time
from collections.abc import Mapping, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from concurrent.futures import TimeoutError as FutureTimeout

from morlbench.executors.base import Handle, RunResult, RunSpec
from morlbench.executors.command import child_env
from morlbench.executors.process import classify, start_child


class _LocalHandle:
    def __init__(self, spec: RunSpec, future: Future, started: threading.Event) -> None:
        self.spec = spec
        self.future = future
        self.started = started

    def running(self) -> bool:
        return self.started.is_set() and not self.future.done()

    def wait(self, timeout: float | None = None) -> RunResult | None:
        try:
            return self.future.result(timeout=timeout)
        except FutureTimeout:
            return None


class LocalBackend:
    """A bounded pool of ``morlbench run`` subprocesses.

    Args:
        jobs: runs executing at once.
        threads: thread cap per child.
        timeout_s: wall-clock limit per run (SIGTERM, then SIGKILL after ``grace_s``); the run
            checkpoints on SIGTERM and resumes on the next sweep.
        grace_s: seconds between SIGTERM and SIGKILL.
        gpus: device ids handed out round-robin over pool slots as ``CUDA_VISIBLE_DEVICES``
            to runs whose device is ``cuda*``.
        env: extra environment for every child.
    """

    name = "local"

    def __init__(self, jobs: int = 1, *, threads: int = 1, timeout_s: float | None = None,
                 grace_s: float = 60.0, gpus: Sequence[str] = (),
                 env: Mapping[str, str] | None = None) -> None:
        if jobs < 1:
            raise ValueError("jobs must be >= 1")
        self.parallelism = jobs
        self.threads = threads
        self.timeout_s = timeout_s
        self.grace_s = grace_s
        self.gpus = list(gpus)
        self.env = dict(env or {})
        self._pool = ThreadPoolExecutor(max_workers=jobs, thread_name_prefix="morlbench-run")
        self._slots: list[int] = list(range(jobs))
        self._lock = threading.Lock()
        self._procs: dict[int, subprocess.Popen] = {}
        self._stopping: int | None = None

    def submit_all(self, specs: Sequence[RunSpec]) -> list[Handle]:
        handles: list[Handle] = []
        for spec in specs:
            started = threading.Event()
            handles.append(_LocalHandle(spec, self._pool.submit(self._run, spec, started), started))
        return handles

    def _env(self, spec: RunSpec, slot: int) -> dict[str, str]:
        extra = dict(self.env)
        if self.gpus and str(spec.request.device).startswith("cuda"):
            extra["CUDA_VISIBLE_DEVICES"] = self.gpus[slot % len(self.gpus)]
        return child_env(self.threads, extra)

    def _run(self, spec: RunSpec, started: threading.Event) -> RunResult:
        with self._lock:
            if self._stopping is not None:
                return RunResult(spec.key, spec.run_dir, "cancelled", None,
                                 message="sweep stopped before it ran", label=spec.label, action=spec.action)
            slot = self._slots.pop(0)
        t0 = time.monotonic()
        try:
            return self._run_child(spec, slot, started, t0)
        except BaseException as err:  # never lose a run's failure inside a thread (CleanRL's bug)
            return RunResult(spec.key, spec.run_dir, "failed", None, wall_s=time.monotonic() - t0,
                             message=f"could not run: {type(err).__name__}: {err}", label=spec.label,
                             action=spec.action)
        finally:
            with self._lock:
                self._slots.append(slot)

    def _run_child(self, spec: RunSpec, slot: int, started: threading.Event, t0: float) -> RunResult:
        proc, logs = start_child(spec, self._env(spec, slot))
        with self._lock:
            self._procs[proc.pid] = proc
            stopping = self._stopping
        if stopping is not None:  # a stop signal raced with the launch
            proc.send_signal(stopping)
        started.set()
        timed_out = False
        try:
            try:
                proc.wait(timeout=self.timeout_s)
            except subprocess.TimeoutExpired:
                timed_out = True
                proc.send_signal(signal.SIGTERM)
                try:
                    proc.wait(timeout=self.grace_s)
                except subprocess.TimeoutExpired:
                    proc.kill()
                    proc.wait()
        finally:
            with self._lock:
                self._procs.pop(proc.pid, None)
            logs.close()
        return classify(spec, proc.returncode, time.monotonic() - t0, stdout=logs.stdout_path,
                        stderr=logs.stderr_path, offset=logs.offset, timed_out=timed_out)

    def stop(self, signum: int) -> None:
        with self._lock:
            self._stopping = signum
            procs = list(self._procs.values())
        for proc in procs:
            with contextlib.suppress(OSError):
                proc.send_signal(signum)

    def shutdown(self) -> None:
        self._pool.shutdown(wait=True, cancel_futures=self._stopping is not None)
