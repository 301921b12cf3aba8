"""The backend protocol: a planned run (:class:`RunSpec`), its outcome (:class:`RunResult`), and
what every backend provides (:class:`Executor`, :class:`Handle`)."""

from __future__ import annotations

import signal
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from morlbench.executors.command import run_argv

#: Exit codes of a child stopped by a signal after checkpointing (the runner's stop signals).
STOP_EXITS = {
    128 + int(getattr(signal, name)): name for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGUSR2")
    if hasattr(signal, name)
}


@dataclass(frozen=True)
class RunSpec:
    """One planned run of a sweep.

    Attributes:
        request: the :class:`morlbench.runner.RunRequest` (its ``results`` root absolute).
        run_dir: the run folder the request plans to.
        label: human label (algorithm or variant name).
        action: ``run`` | ``resume`` | ``rerun`` (what the sweep expects the runner to do).
    """

    request: Any
    run_dir: Path
    label: str = ""
    action: str = "run"

    @property
    def key(self) -> str:
        """``env/algo/config-hash/seed-k``: the run's identity inside the results root."""
        return "/".join(self.run_dir.parts[-4:])

    def argv(self) -> list[str]:
        """Arguments of the ``morlbench`` command that executes this run."""
        return run_argv(self.request)


@dataclass(frozen=True)
class RunResult:
    """What happened to one executed run.

    Attributes:
        key: :attr:`RunSpec.key`.
        run_dir: the run folder.
        status: ``complete`` | ``failed`` | ``diverged`` | ``interrupted`` | ``busy`` (another live
            process holds the run) | ``timeout`` | ``cancelled`` (never started) | ``detached``
            (a cluster job the sweep stopped waiting for).
        exit_code: the child's exit code (``None`` if it never ran or died by a signal).
        signal: the signal that ended the child, if any.
        wall_s: wall-clock seconds of the attempt.
        message: one line for the summary.
        log: the stderr log of the attempt, if any.
        label: :attr:`RunSpec.label`.
        action: :attr:`RunSpec.action`.
    """

    key: str
    run_dir: Path
    status: str
    exit_code: int | None
    signal: str | None = None
    wall_s: float = 0.0
    message: str = ""
    log: Path | None = None
    label: str = ""
    action: str = "run"

    @property
    def ok(self) -> bool:
        return self.status == "complete"

    def to_json(self) -> dict[str, Any]:
        return {
            "key": self.key, "run_dir": str(self.run_dir), "status": self.status, "exit_code": self.exit_code,
            "signal": self.signal, "wall_s": round(self.wall_s, 3), "message": self.message,
            "log": None if self.log is None else str(self.log), "label": self.label, "action": self.action,
        }


class Handle(Protocol):
    """A submitted run."""

    spec: RunSpec

    def running(self) -> bool:
        """True while the run executes."""
        ...

    def wait(self, timeout: float | None = None) -> RunResult | None:
        """The result, waiting up to ``timeout`` seconds (``None``: until done); ``None`` if not done."""
        ...


class Executor(Protocol):
    """A backend: submits runs and hands back handles."""

    name: str
    parallelism: int

    def submit_all(self, specs: Sequence[RunSpec]) -> list[Handle]:
        ...

    def stop(self, signum: int) -> None:
        """Stop launching; pass ``signum`` on to what runs (SIGINT/SIGTERM of the sweep)."""
        ...

    def shutdown(self) -> None:
        ...
