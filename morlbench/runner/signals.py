"""Stop signals: how Ctrl-C, SIGTERM, SIGHUP and Slurm's SIGUSR2 reach a running run.

The first stop signal sets a flag and says so at once; the run loop reads the flag at every
safe point of ``train`` (at least once per update) and between two time steps of an
evaluation, checkpoints and exits ``interrupted`` with code 128 + signal. A second Ctrl-C
exits at once, without a checkpoint: the manifest says ``interrupted`` and the run resumes
from its newest checkpoint (every file is written atomically, so nothing is left half
written). SIGHUP (a closed terminal or ssh session) stops the run like SIGTERM; output that
went to the lost terminal goes to ``/dev/null`` from then on, so no write fails.
"""

from __future__ import annotations

import contextlib
import os
import signal
import stat
import threading
import time
from collections.abc import Callable, Iterator
from typing import Any

#: Signals that stop a run at a checkpoint: SIGINT, SIGTERM, SIGHUP, and SIGUSR2 (submitit's and
#: Slurm's timeout/preemption signal, which Slurm may deliver to every process of the job step).
STOP_SIGNALS: tuple[signal.Signals, ...] = tuple(
    getattr(signal, name) for name in ("SIGINT", "SIGTERM", "SIGHUP", "SIGUSR2") if hasattr(signal, name)
)

#: A second SIGINT counts only this many seconds after the first: one Ctrl-C in a sweep reaches
#: a child twice (from the terminal, and forwarded by the sweep) within milliseconds.
REPEAT_S = 0.5


def detach_terminal() -> None:
    """Point stdin/stdout/stderr at ``/dev/null`` where they are a terminal (after SIGHUP).

    A hung-up terminal fails every write with EIO, and no longer reports itself as a tty, so
    any character device other than ``/dev/null`` counts.
    """
    try:
        null = os.open(os.devnull, os.O_RDWR)
        null_dev = os.fstat(null).st_rdev
    except OSError:  # pragma: no cover
        return
    try:
        for fd in (0, 1, 2):
            with contextlib.suppress(OSError):
                st = os.fstat(fd)
                if stat.S_ISCHR(st.st_mode) and st.st_rdev != null_dev:
                    os.dup2(null, fd)
    finally:
        os.close(null)


def _write_stderr(text: str) -> None:
    with contextlib.suppress(OSError):
        os.write(2, text.encode("utf-8", "replace"))


class StopFlag:
    """The signal handler of a run: remembers the first stop signal; a second Ctrl-C exits.

    Attributes:
        signum: the first stop signal received (``None`` until one arrives).
        notify: prints a one-line message (set by the run to go through its progress bar).
        on_second: called on a second Ctrl-C; it must not return (it exits the process).
    """

    def __init__(self) -> None:
        self.signum: int | None = None
        self.first_at = 0.0
        self.notify: Callable[[str], None] = lambda text: _write_stderr(text + "\n")
        self.on_second: Callable[[int], None] | None = None

    def is_set(self) -> bool:
        return self.signum is not None

    def __call__(self, signum: int, frame: Any) -> None:
        hup = getattr(signal, "SIGHUP", None)
        if signum == hup:
            detach_terminal()
        if self.signum is None:
            self.signum = signum
            self.first_at = time.monotonic()
            again = " (Ctrl-C again to exit at once, without a checkpoint)" if signum == signal.SIGINT else ""
            self._say(f"morlbench: {signal.Signals(signum).name}: stopping at the next safe point…{again}")
            return
        if signum == signal.SIGINT and time.monotonic() - self.first_at >= REPEAT_S and self.on_second is not None:
            self._say("morlbench: SIGINT again: exiting now; the run resumes from its newest checkpoint")
            self.on_second(signum)

    def _say(self, text: str) -> None:
        try:
            self.notify(text)
        except Exception:  # a message must never break the run
            _write_stderr(text + "\n")


@contextlib.contextmanager
def signal_handlers(flag: StopFlag) -> Iterator[None]:
    """Install ``flag`` for :data:`STOP_SIGNALS` (main thread only), restoring the old handlers."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, flag) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)
