"""Where the runs of a sweep execute: a local subprocess pool, Slurm (submitit), or in-process.

One small protocol (:mod:`~morlbench.executors.base`) with three backends, one module each:

- ``local`` (:mod:`~morlbench.executors.local`) — a bounded pool of ``morlbench run``
  subprocesses: a ``ThreadPoolExecutor`` whose threads each wait on one child process (the
  pattern of CleanRL's benchmark utility, never a ``ProcessPoolExecutor`` or joblib, where one
  crashed worker breaks the pool). Each child gets thread caps (``OMP_NUM_THREADS``,
  ``MKL_NUM_THREADS``, ``MORLBENCH_THREADS``), its own ``stdout.log`` / ``stderr.log`` in the
  run folder, and dies with the parent (Linux ``PR_SET_PDEATHSIG``: it receives SIGTERM,
  checkpoints and exits ``interrupted``). Every child's exit code or signal becomes a
  :class:`RunResult`; nothing fails silently.
- ``slurm`` (:mod:`~morlbench.executors.slurm`) — ``submitit`` job arrays (``map_array``); the
  callable :class:`SweepJob` is a ``submitit.helpers.Checkpointable`` running the same
  ``morlbench run`` child. On timeout or preemption submitit calls :meth:`SweepJob.checkpoint`,
  which forwards SIGUSR2 to the child (the runner checkpoints and exits ``interrupted``), waits
  for it, and requeues; the requeued job resumes the run from its checkpoint.
  ``cluster="debug"`` and ``cluster="local"`` run the same path without a cluster (the tests
  use both).
- ``debug`` (:mod:`~morlbench.executors.debug`) — in-process and sequential
  (``runner.execute``), for tests and ``pdb``.

A child runs ``python -P -m morlbench.executors.child`` (:mod:`~morlbench.executors.child`),
which imports the installed morlbench whatever the working directory holds.
:mod:`~morlbench.executors.process` starts children and classifies their exits,
:mod:`~morlbench.executors.status` draws the sweep's status line and
:mod:`~morlbench.executors.driver` waits on the runs and passes stop signals on.

The run folders are the state: a backend never decides what to skip; the sweep does.
The Slurm backend (and submitit) is imported only when it is first used.
"""

from __future__ import annotations

from typing import Any

from morlbench.executors.base import STOP_EXITS, Executor, Handle, RunResult, RunSpec
from morlbench.executors.command import CHILD_MODULE, THREAD_VARS, child_command, child_env, run_argv, toml_literal
from morlbench.executors.debug import DebugBackend, run_in_process
from morlbench.executors.driver import make_backend, run_all
from morlbench.executors.local import LocalBackend
from morlbench.executors.process import classify, record_death
from morlbench.executors.status import StatusView

_LAZY = {"SlurmBackend": "morlbench.executors.slurm", "SweepJob": "morlbench.executors.slurm",
         "child_main": "morlbench.executors.child"}


def __getattr__(name: str) -> Any:
    """The Slurm backend (which imports submitit) and the child entry point, on first use."""
    if name in _LAZY:
        import importlib

        module = importlib.import_module(_LAZY[name])
        return getattr(module, "main" if name == "child_main" else name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


__all__ = [
    "CHILD_MODULE",
    "STOP_EXITS",
    "THREAD_VARS",
    "DebugBackend",
    "Executor",
    "Handle",
    "LocalBackend",
    "RunResult",
    "RunSpec",
    "SlurmBackend",
    "StatusView",
    "SweepJob",
    "child_command",
    "child_env",
    "classify",
    "make_backend",
    "record_death",
    "run_all",
    "run_argv",
    "run_in_process",
    "toml_literal",
]
