"""Driving a sweep: submit every run to a backend, wait, and pass stop signals on."""

from __future__ import annotations

import contextlib
import signal
import sys
import threading
import time
from collections.abc import Callable, Mapping, Sequence
from typing import Any

from morlbench.executors.base import Executor, RunResult, RunSpec
from morlbench.executors.debug import DebugBackend
from morlbench.executors.local import LocalBackend
from morlbench.executors.status import StatusView


def run_all(executor: Executor, specs: Sequence[RunSpec], view: StatusView | None = None,
            *, poll_s: float = 0.2, on_result: Callable[[RunResult], None] | None = None,
            ) -> tuple[list[RunResult], int | None]:
    """Submit ``specs`` to ``executor`` and wait for every result.

    Returns:
        ``(results, signum)``: one result per spec, in order, and the stop signal the sweep
        received (``None`` if none). SIGINT / SIGTERM (when called from the main thread) stop
        launching and are passed on to running children, which checkpoint; runs that never
        started come back ``cancelled``.
    """
    view = view or StatusView(len(specs), executor.parallelism, enabled=False)
    handles = executor.submit_all(specs)
    done: dict[int, RunResult] = {}
    stopped = _StopState()
    with stopped.installed(executor):
        try:
            while len(done) < len(handles):
                finished = []
                for i, handle in enumerate(handles):
                    if i in done:
                        continue
                    res = handle.wait(timeout=0)
                    if res is not None:
                        done[i] = res
                        finished.append(res)
                        if on_result is not None:
                            on_result(res)
                live = [h.spec.run_dir for i, h in enumerate(handles) if i not in done and h.running()]
                view.update(len(live), finished, live)
                if stopped.signum is not None and getattr(executor, "detach_on_stop", False):
                    for i, h in enumerate(handles):
                        if i not in done:
                            job = getattr(h, "job_id", "?")
                            done[i] = RunResult(h.spec.key, h.spec.run_dir, "detached", None, label=h.spec.label,
                                                action=h.spec.action, message=f"job {job} keeps running")
                    break
                if not finished and len(done) < len(handles):
                    time.sleep(poll_s)
        finally:
            view.close()
            executor.shutdown()
    return [done[i] for i in range(len(handles))], stopped.signum


class _StopState:
    """SIGINT/SIGTERM/SIGHUP handling of the sweep process while it waits on runs.

    The signal is passed on to the running runs, which checkpoint and stop. SIGHUP (the
    terminal or ssh session closed) also points the sweep's terminal output at ``/dev/null``.
    """

    def __init__(self) -> None:
        self.signum: int | None = None

    @contextlib.contextmanager
    def installed(self, executor: Executor) -> Any:
        if threading.current_thread() is not threading.main_thread():
            yield
            return

        def handler(signum: int, frame: Any) -> None:
            if signum == getattr(signal, "SIGHUP", None):
                from morlbench.runner.signals import detach_terminal

                detach_terminal()
            self.signum = signum
            with contextlib.suppress(OSError, RuntimeError):
                print(f"morlbench: {signal.Signals(signum).name}: stopping the sweep; running runs checkpoint",
                      file=sys.stderr, flush=True)
            executor.stop(signum)

        stops = [signal.SIGINT, signal.SIGTERM, *([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])]
        old = {s: signal.signal(s, handler) for s in stops}
        try:
            yield
        finally:
            for s, h in old.items():
                signal.signal(s, h)


def make_backend(name: str, *, jobs: int, threads: int = 1, timeout_s: float | None = None,
                 gpus: Sequence[str] = (), slurm: Mapping[str, Any] | None = None) -> Executor:
    """The backend called ``name`` (``local`` | ``slurm`` | ``debug``)."""
    if name == "local":
        return LocalBackend(jobs, threads=threads, timeout_s=timeout_s, gpus=gpus)
    if name == "debug":
        return DebugBackend()
    if name == "slurm":
        from morlbench.executors.slurm import SlurmBackend

        opts = dict(slurm or {})
        opts.setdefault("in_process", opts.get("cluster") == "debug")  # submitit's debug cluster: pdb works
        return SlurmBackend(array_parallelism=jobs, threads=threads, cpus_per_task=max(threads, 1), **opts)
    raise ValueError(f"unknown backend {name!r} (valid: local, slurm, debug)")
