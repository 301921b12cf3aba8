"""One (algorithm, env, seed) run: plan, train on the schedule, evaluate, checkpoint, store.

The harness owns everything that is not learning. :func:`plan` resolves and validates the
request (nothing is computed or written if it fails), :func:`execute` runs it: build the
budget-counted env handle, construct the algorithm, resume from the newest loadable
checkpoint, then alternate ``algo.train(until_env_step=b)`` with learning-curve evaluations
and checkpoints at the schedule's boundaries, and finish with the final evaluation.
``manifest.json`` is the last write of a finished run.

Modules: :mod:`~morlbench.runner.plan` (requests and their validation),
:mod:`~morlbench.runner.run` (the loop), :mod:`~morlbench.runner.state` (what one executing
run holds and stores), :mod:`~morlbench.runner.signals` (stop signals),
:mod:`~morlbench.runner.progress` (the progress bar), :mod:`~morlbench.runner.lock` (the run
folder's lock), :mod:`~morlbench.runner.faults` (fault injection for the reliability tests)
and :mod:`~morlbench.runner.provenance` (git state and versions for the manifest).
"""

from __future__ import annotations

from morlbench.runner.faults import _fault, _hang
from morlbench.runner.lock import RUN_LOCK, _run_lock, run_lock_held
from morlbench.runner.plan import (
    EXIT_FAILED,
    EXIT_OK,
    EXIT_USAGE,
    GRID_2D,
    RunOutcome,
    RunPlan,
    RunRequest,
    UsageError,
    plan,
)
from morlbench.runner.provenance import _git_info, _versions
from morlbench.runner.run import execute, run_one
from morlbench.runner.signals import STOP_SIGNALS, StopFlag
from morlbench.runner.state import _Run, existing_status, is_complete, live_note

__all__ = [
    "EXIT_FAILED",
    "EXIT_OK",
    "EXIT_USAGE",
    "GRID_2D",
    "RUN_LOCK",
    "STOP_SIGNALS",
    "RunOutcome",
    "RunPlan",
    "RunRequest",
    "StopFlag",
    "UsageError",
    "_Run",
    "_fault",
    "_git_info",
    "_hang",
    "_run_lock",
    "_versions",
    "execute",
    "existing_status",
    "is_complete",
    "live_note",
    "plan",
    "run_lock_held",
    "run_one",
]
