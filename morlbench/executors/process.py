"""Launching a child with its logs, and turning its exit into a :class:`RunResult`."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
from collections.abc import Mapping, Sequence
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from morlbench import results
from morlbench.executors.base import STOP_EXITS, RunResult, RunSpec
from morlbench.executors.command import child_command


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


def _outcome_line(stdout: Path | None, offset: int) -> dict[str, Any] | None:
    """The ``--json`` outcome the child printed in this attempt (after ``offset``), if any."""
    if stdout is None or not stdout.exists():
        return None
    with open(stdout, "rb") as fh:
        fh.seek(offset)
        lines = fh.read().decode("utf-8", "replace").splitlines()
    for line in reversed(lines):
        line = line.strip()
        if line.startswith("{"):
            with contextlib.suppress(ValueError):
                data = json.loads(line)
                if isinstance(data, dict) and "status" in data:
                    return data
    return None


def _lock_held(run_dir: Path) -> bool:
    from morlbench import runner

    return runner.run_lock_held(run_dir)


def record_death(run_dir: Path, exit_code: int | None, sig: str | None, status: str, why: str) -> None:
    """Write ``status`` into a manifest its dead process left as ``running``.

    A child that ``os._exit``-s, segfaults or is SIGKILL-ed leaves ``running`` behind; the
    parent records the exit code / signal so ``morlbench list runs`` shows what happened.
    """
    try:
        manifest = results.read_manifest(run_dir)
    except results.StoreError:
        return
    if manifest.get("status") != "running" or _lock_held(run_dir):
        return
    manifest.update(status=status, exit_code=exit_code, signal=sig, error=why, updated_at=_now(),
                    recorded_by="morlbench sweep (the run's process died without a final status)")
    results.write_manifest(run_dir, manifest)


def classify(spec: RunSpec, returncode: int | None, wall_s: float, *, stdout: Path | None = None,
             stderr: Path | None = None, offset: int = 0, timed_out: bool = False) -> RunResult:
    """Turn a finished child's exit code and printed outcome into a :class:`RunResult`."""
    base = {"key": spec.key, "run_dir": spec.run_dir, "wall_s": wall_s, "log": stderr,
            "label": spec.label, "action": spec.action}
    sig = None
    code = returncode
    if returncode is not None and returncode < 0:
        sig, code = signal.Signals(-returncode).name, None
    elif returncode in STOP_EXITS:
        sig = STOP_EXITS[returncode]
    outcome = _outcome_line(stdout, offset)
    if timed_out:
        why = f"timed out after {wall_s:.0f} s ({sig or f'exit {code}'}); run again to resume"
        record_death(spec.run_dir, code, sig, "interrupted", why)
        return RunResult(status="timeout", exit_code=code, signal=sig, message=why, **base)
    if outcome is not None:
        status = str(outcome["status"])
        message = str(outcome.get("message") or "")
        if status == "complete" and code != 0:  # pragma: no cover - inconsistent child
            status, message = "failed", f"exit {code} after reporting complete"
        return RunResult(status=status, exit_code=code, signal=sig, message=message, **base)
    # No outcome line: the process died (crash, kill, usage error, import failure).
    if sig is not None:
        status = "interrupted" if sig in STOP_EXITS.values() else "failed"
        why = f"killed by {sig}" if returncode is not None and returncode < 0 else f"stopped by {sig}"
    else:
        status = "failed"
        why = f"exited with code {code} without reporting an outcome"
    tail = _tail(stderr)
    record_death(spec.run_dir, code, sig, status, why)
    return RunResult(status=status, exit_code=code, signal=sig, message=why + (f": {tail}" if tail else ""),
                     **base)


def _tail(path: Path | None, limit: int = 160) -> str:
    """The exception line of a traceback at the end of a log, if there is one."""
    if path is None or not path.exists():
        return ""
    with open(path, "rb") as fh:
        fh.seek(max(0, path.stat().st_size - 8192))
        lines = [ln.strip() for ln in fh.read().decode("utf-8", "replace").splitlines() if ln.strip()]
    if not lines or not any(ln.startswith("Traceback") for ln in lines):
        return ""
    return lines[-1][:limit]


class _Logs:
    """Per-run ``stdout.log`` / ``stderr.log`` in the run folder, appended per attempt."""

    def __init__(self, run_dir: Path, command: Sequence[str]) -> None:
        run_dir.mkdir(parents=True, exist_ok=True)
        self.stdout_path = run_dir / "stdout.log"
        self.stderr_path = run_dir / "stderr.log"
        header = f"=== {_now()} pid {os.getpid()}: morlbench {' '.join(command)}\n".encode()
        self.out = open(self.stdout_path, "ab")  # closed in close()
        self.err = open(self.stderr_path, "ab")
        for fh in (self.out, self.err):
            fh.write(header)
            fh.flush()
        self.offset = self.out.tell()

    def close(self) -> None:
        self.out.close()
        self.err.close()


def start_child(spec: RunSpec, env: Mapping[str, str]) -> tuple[subprocess.Popen, _Logs]:
    argv = spec.argv()
    logs = _Logs(spec.run_dir, argv)
    try:
        proc = subprocess.Popen(child_command(argv), stdin=subprocess.DEVNULL, stdout=logs.out,
                                stderr=logs.err, env=dict(env), close_fds=True)
    except BaseException:
        logs.close()
        raise
    return proc, logs


# ---------------------------------------------------------------------------- local backend
