"""Entry module of a sweep's child process: ``python -P -m morlbench.executors.child ARGS``.

It runs the ``morlbench`` CLI with ``ARGS`` (the command :func:`~morlbench.executors.command.run_argv`
builds). Nothing else imports this module: the CLI is imported here, at the process's start,
so ``morlbench.executors`` never imports the CLI that imports it.
"""

from __future__ import annotations

import os
import signal
import sys


def die_with_parent() -> None:
    """Linux: get SIGTERM when the parent dies (so an orphan checkpoints and stops)."""
    parent = os.environ.get("MORLBENCH_PARENT_PID")
    if not parent or not sys.platform.startswith("linux"):
        return
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        pr_set_pdeathsig = 1
        libc.prctl(pr_set_pdeathsig, int(signal.SIGTERM), 0, 0, 0)
    except (OSError, AttributeError):  # pragma: no cover - no prctl
        return
    if os.getppid() != int(parent):  # the parent died before prctl took effect
        sys.exit(128 + int(signal.SIGTERM))


def main(argv: list[str] | None = None) -> None:
    """Run ``morlbench ARGV`` (default: this process's arguments) in-process; raises ``SystemExit``."""
    die_with_parent()
    from morlbench.cli import app

    args = sys.argv[1:] if argv is None else list(argv)
    sys.argv = ["morlbench", *args]
    app(args=args, prog_name="morlbench")


def _exit_code(code: object) -> int:
    if code is None:
        return 0
    if isinstance(code, int):
        return code
    print(code, file=sys.stderr)
    return 1


def _run_and_exit() -> None:
    """:func:`main`, then leave at once: every file of the run is written and closed by then,
    and the interpreter's teardown (seconds with torch on a loaded machine) would only delay
    the parent, or a cluster's grace period after a preemption signal."""
    try:
        main()
        code = 0
    except SystemExit as exit_:
        code = _exit_code(exit_.code)
    for stream in (sys.stdout, sys.stderr):
        try:
            stream.flush()
        except (OSError, ValueError):
            pass
    os._exit(code)


if __name__ == "__main__":
    _run_and_exit()
