"""Fault injection for the reliability tests (``MORLBENCH_FAULT``)."""

from __future__ import annotations

import os
import signal
import time
from dataclasses import dataclass
from pathlib import Path
from collections.abc import Callable
from typing import TYPE_CHECKING

from morlbench.runner.plan import EXIT_FAILED
from morlbench.runner.signals import StopFlag

if TYPE_CHECKING:
    from morlbench.runner.plan import RunPlan

_FAULT_KINDS = ("nan", "crash", "kill", "raise", "hang", "stall")
_FAULT_KEYS = ("seed", "algo", "env", "phase")
#: Where a fault fires: in training (at a yield of ``train``) or in an evaluation of that phase.
_FAULT_PHASES = ("train", "curve", "final", "grid")


@dataclass(frozen=True)
class _Fault:
    kind: str
    step: int
    phase: str = "train"


def _fault(p: RunPlan | None = None) -> _Fault | None:
    """Fault injection for the reliability tests, from ``MORLBENCH_FAULT``.

    ``KIND@STEP[:KEY=VALUE[|VALUE…][,KEY=VALUE…]]``: KIND is ``nan`` (a NaN diagnostic),
    ``crash`` (``os._exit(1)``), ``kill`` (SIGKILL itself), ``raise`` (an exception), ``hang``
    (wait, at most 10 min, for a stop signal) or ``stall`` (60 s that do not look at the stop
    flag: an update that takes long); KEY is ``seed``, ``algo`` or ``env`` and limits
    the fault to matching runs (``crash@500:seed=1``, ``hang@100:seed=2|3``). The fault fires
    once, at the first yield of ``train`` at or past STEP, in a run that started below STEP (a
    run resumed at or past STEP does not fire it again). ``phase=curve|final|grid`` fires it
    instead at the first time step of the first evaluation of that phase at or past STEP
    (``hang@400:phase=final``: a run waiting inside its final evaluation).
    """
    value = os.environ.get("MORLBENCH_FAULT")
    if not value:
        return None
    head, _, scope = value.partition(":")
    kind, _, step = head.partition("@")
    if kind not in _FAULT_KINDS:
        raise ValueError(f"MORLBENCH_FAULT: unknown kind {kind!r} (valid: {', '.join(_FAULT_KINDS)})")
    phase = "train"
    for cond in scope.split(",") if scope else ():
        key, _, allowed = cond.partition("=")
        if key not in _FAULT_KEYS:
            valid = ", ".join(_FAULT_KEYS)
            raise ValueError(f"MORLBENCH_FAULT: unknown scope key {key!r} (valid: {valid})")
        if key == "phase":
            if allowed not in _FAULT_PHASES:
                raise ValueError(f"MORLBENCH_FAULT: unknown phase {allowed!r} (valid: {', '.join(_FAULT_PHASES)})")
            phase = allowed
            continue
        if p is not None:
            actual = {"seed": str(p.request.seed), "algo": p.request.algo, "env": p.spec.name}
            if actual[key] not in allowed.split("|"):
                return None
    return _Fault(kind, int(step or 0), phase)


def _hang(flag: StopFlag, limit_s: float = 600.0) -> None:
    """The ``hang`` fault: block until a stop signal sets ``flag``.

    If ``MORLBENCH_FAULT_READY`` names a directory, a file named after this process id is created
    in it when the hang begins, so a test can send its signal while the run waits at the fault step
    (a signal that came earlier would stop the run at an earlier step).
    """
    ready = os.environ.get("MORLBENCH_FAULT_READY")
    if ready:
        Path(ready).mkdir(parents=True, exist_ok=True)
        (Path(ready) / str(os.getpid())).touch()
    deadline = time.monotonic() + limit_s
    while flag.signum is None and time.monotonic() < deadline:
        time.sleep(0.01)


def _stall(limit_s: float = 60.0) -> None:
    """The ``stall`` fault: 60 s in which no stop flag is read (``MORLBENCH_FAULT_READY`` as for hang)."""
    ready = os.environ.get("MORLBENCH_FAULT_READY")
    if ready:
        Path(ready).mkdir(parents=True, exist_ok=True)
        (Path(ready) / str(os.getpid())).touch()
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        time.sleep(0.05)


def _fire(fault: _Fault, diag: dict[str, float], flag: StopFlag) -> dict[str, float]:
    if fault.kind == "hang":
        _hang(flag)
        return diag
    if fault.kind == "stall":
        _stall()
        return diag
    return _inject(fault.kind, diag)


def _fire_in_evaluation(fault: _Fault, flag: StopFlag, stop: Callable[[], bool] | None) -> Callable[[], bool]:
    """``stop`` for an evaluation in which ``fault`` fires, at its first time step."""
    fired = False

    def stop_with_fault() -> bool:
        nonlocal fired
        if not fired:
            fired = True
            if fault.kind == "hang":
                _hang(flag)
            elif fault.kind == "stall":
                _stall()
            else:
                _inject(fault.kind, {})
        return stop is not None and stop()

    return stop_with_fault


def _inject(kind: str, diag: dict[str, float]) -> dict[str, float]:
    if kind == "nan":
        return {**diag, "train/fault": float("nan")}
    if kind == "crash":
        os._exit(EXIT_FAILED)
    if kind == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
    if kind == "raise":
        raise RuntimeError("injected fault")
    return diag
