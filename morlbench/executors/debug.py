"""The ``debug`` backend: in-process and sequential (``runner.execute``), for tests and ``pdb``."""

from __future__ import annotations

import sys
import time
import traceback
from collections.abc import Sequence

from morlbench.executors.base import STOP_EXITS, Handle, RunResult, RunSpec


def run_in_process(spec: RunSpec) -> RunResult:
    """Execute ``spec`` in this process (``runner.execute``); exceptions become ``failed``."""
    from morlbench import runner

    t0 = time.monotonic()
    base = {"key": spec.key, "run_dir": spec.run_dir, "label": spec.label, "action": spec.action}
    try:
        outcome = runner.execute(runner.plan(spec.request))
    except Exception as err:
        traceback.print_exc(file=sys.stderr)
        return RunResult(status="failed", exit_code=runner.EXIT_FAILED, wall_s=time.monotonic() - t0,
                         message=f"{type(err).__name__}: {err}", **base)
    sig = STOP_EXITS.get(outcome.exit_code)
    return RunResult(status=outcome.status, exit_code=outcome.exit_code, signal=sig,
                     wall_s=time.monotonic() - t0, message=outcome.message, **base)


class _DebugHandle:
    def __init__(self, spec: RunSpec, backend: DebugBackend) -> None:
        self.spec = spec
        self.backend = backend
        self.result: RunResult | None = None

    def running(self) -> bool:
        return False

    def wait(self, timeout: float | None = None) -> RunResult | None:
        if self.result is None:
            if self.backend.stopped:
                self.result = RunResult(self.spec.key, self.spec.run_dir, "cancelled", None,
                                        message="sweep stopped before it ran", label=self.spec.label,
                                        action=self.spec.action)
            else:
                self.result = run_in_process(self.spec)
                if self.result.status == "interrupted":  # the signal went to the in-process runner
                    self.backend.stopped = True
        return self.result


class DebugBackend:
    """In-process, sequential: each run executes when its handle is first waited on."""

    name = "debug"
    parallelism = 1

    def __init__(self) -> None:
        self.stopped = False

    def submit_all(self, specs: Sequence[RunSpec]) -> list[Handle]:
        return [_DebugHandle(spec, self) for spec in specs]

    def stop(self, signum: int) -> None:
        self.stopped = True

    def shutdown(self) -> None:
        pass
