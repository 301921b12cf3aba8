"""Executing a planned run: train on the schedule, evaluate, checkpoint, store.

The loop reads the stop flag (:mod:`~morlbench.runner.signals`) at every yield of
``train`` (at least once per update) and, through ``stop``, between two time steps of every
evaluation. A stop in training checkpoints the step reached; a stop in an evaluation stores
nothing of it, checkpoints the trained state, and the evaluation runs again, whole, on resume.
"""

from __future__ import annotations

import os
import signal
import sys
import time
import traceback
from typing import Any

from morlbench import results
from morlbench.core.protocol import diagnostics_are_finite
from morlbench.evaluation import EvaluationInterrupted
from morlbench.runner.faults import _fault, _fire
from morlbench.runner.lock import _run_lock
from morlbench.runner.plan import EXIT_FAILED, EXIT_OK, RunOutcome, RunPlan, RunRequest, plan
from morlbench.runner.progress import Estimator, RunProgress, duration
from morlbench.runner.provenance import _now
from morlbench.runner.signals import StopFlag, signal_handlers
from morlbench.runner.state import ARTIFACTS, _has_rows, _Run, existing_status, is_complete
from morlbench.runner.transfer import run_transfers

#: Seconds between two updates of the progress bar and the manifest's progress from the loop.
_TICK_S = 0.1


def execute(p: RunPlan) -> RunOutcome:
    """Run (or resume, or skip) a planned run. Never raises for a failing algorithm.

    The run folder's lock (:data:`~morlbench.runner.lock.RUN_LOCK`) is held throughout, so two
    processes never execute one run at once: the second returns status ``busy`` (exit code 1).
    """
    p.run_dir.mkdir(parents=True, exist_ok=True)
    with _run_lock(p.run_dir) as held:
        if not held:
            return RunOutcome("busy", p.run_dir, EXIT_FAILED, "another live process is executing this run")
        flag = StopFlag()
        with signal_handlers(flag):
            outcome = _execute_locked(p, flag)
            if outcome.status == "complete" and p.transfer_to:
                outcome = run_transfers(p, flag, outcome)
            return outcome


def _failed(run: _Run, err: Exception) -> RunOutcome:
    traceback.print_exc(file=sys.stderr)
    why = f"{type(err).__name__}: {err}"
    results.write_manifest(run.p.run_dir, run.manifest("failed", error=why, exit_code=EXIT_FAILED))
    return RunOutcome("failed", run.p.run_dir, EXIT_FAILED, why)


def _execute_locked(p: RunPlan, flag: StopFlag) -> RunOutcome:
    req = p.request
    manifest = existing_status(p.run_dir)
    if manifest is not None and manifest["status"] == "complete" and is_complete(p.run_dir):
        return RunOutcome("complete", p.run_dir, EXIT_OK, "already complete; nothing to do")
    if manifest is not None and manifest["status"] == "diverged":
        return RunOutcome(
            "diverged", p.run_dir, EXIT_FAILED,
            f"diverged at step {manifest.get('diverged_at')}; delete the folder to run it again",
        )
    threads = req.threads or (int(os.environ["MORLBENCH_THREADS"]) if os.environ.get("MORLBENCH_THREADS") else None)
    if threads:
        import torch

        torch.set_num_threads(threads)
    p.run_dir.mkdir(parents=True, exist_ok=True)
    results.clean_temp_files(p.run_dir)
    results.clean_temp_files(p.run_dir / results.CHECKPOINTS)
    results.clean_temp_files(p.run_dir / ARTIFACTS)
    run = _Run(p, flag)
    try:
        run.build_algorithm()
        start_step = run.restore()
    except Exception as err:
        return _failed(run, err)
    if start_step > 0 and manifest is not None and manifest.get("started_at"):
        run.started = manifest["started_at"]
    if start_step > 0:  # every resume of this run, in order (kept in the final manifest)
        run.resumes = [*((manifest or {}).get("resumes") or []), start_step]
        if req.progress:
            print(f"morlbench: resuming from step {start_step:,} of {p.total_steps:,}", file=sys.stderr, flush=True)
    bar = RunProgress(req.progress, f"{req.algo} on {p.spec.name} seed {req.seed}", _estimator(run, start_step))
    flag.notify = bar.notify
    flag.on_second = lambda signum: (bar.abort(), run.hard_exit(signum))
    try:
        run.heartbeat(bar.text(), None, force=True)
        if flag.signum is not None:  # stopped while it was being built: nothing new to keep
            return _stopped(run, start_step, flag.signum, checkpoint=False)
        return _loop(run, start_step, flag, bar)
    except Exception as err:
        return _failed(run, err)
    finally:
        bar.close()


def _estimator(run: _Run, start: int) -> Estimator:
    p = run.p
    curve_steps = [b for b in p.boundaries() if p.is_curve_step(b)]
    ckpt_steps = [b for b in p.boundaries() if p.is_checkpoint_step(b)]
    final_pairs = len(p.prefs) * p.protocol.episodes
    if p.spec.reward_dim == 2:
        final_pairs += len(run.eval_size("grid")[0]) * p.protocol.episodes
    horizon = p.spec.max_episode_steps
    if p.protocol.max_episode_steps is not None:
        horizon = min(horizon, p.protocol.max_episode_steps)
    return Estimator(
        total=p.total_steps, start=start, warmup=int(getattr(run.algo, "warmup_steps", 0) or 0),
        curve_left=lambda step: sum(1 for s in curve_steps if s > step),
        checkpoints_left=lambda step: sum(1 for s in ckpt_steps if s > step),
        final_pairs=final_pairs, horizon=horizon,
    )


def _evaluate(run: _Run, bar: RunProgress, step: int, phase: str) -> Any:
    """One evaluation, shown on the bar and in the manifest; raises ``EvaluationInterrupted``."""
    label = {"curve": "evaluation", "final": "final evaluation", "grid": "final evaluation (grid)",
             "track": "tracked preferences"}[phase]
    bar.phase(label, f"at step {step:,}" if phase in ("curve", "track") else "")
    eta = bar.est.eta_s

    def progress(done: int, total: int) -> None:
        bar.eval_progress(done, total)
        run.heartbeat(bar.text(), eta())

    run.heartbeat(bar.text(), eta(), force=True)
    ok = run.evaluate(step, phase, stop=run.flag.is_set, progress=progress)
    bar.est.evaluated(phase, ok.res.wall_s, ok.res.env_steps, int(ok.res.lengths.size))
    return ok


def _checkpoint(run: _Run, bar: RunProgress, step: int) -> None:
    bar.phase("checkpoint", f"at step {step:,}")
    t0 = time.perf_counter()
    run.checkpoint(step)
    bar.est.checkpointed(time.perf_counter() - t0)
    run.heartbeat(bar.text(), bar.est.eta_s(), force=True)


def _loop(run: _Run, start_step: int, flag: StopFlag, bar: RunProgress) -> RunOutcome:
    p = run.p
    fault = _fault(p)
    if fault is not None and start_step >= fault.step and (start_step > 0 or fault.phase == "train"):
        fault = None  # a fault fires only in a run that crosses its step (or evaluates step 0)
    if fault is not None and fault.phase != "train":
        run.fault, fault = fault, None
    early = _before_training(run, start_step, bar)
    if early is not None:
        return early
    for boundary in p.boundaries():
        if boundary <= run.counter.steps:
            continue
        diverged, fault = _train(run, boundary, bar, fault)
        if diverged is not None:
            return diverged
        step = run.counter.steps
        if flag.signum is not None:
            return _stopped(run, step, flag.signum)
        if step != boundary:
            raise RuntimeError(f"{p.request.algo}.train({boundary}) returned after {step} env steps")
        if p.is_curve_step(step):
            stopped = _curve_evaluations(run, bar, step)
            if stopped is not None:
                return stopped
        if step == p.total_steps:
            return _finish(run, bar)
        if p.is_checkpoint_step(step):
            _checkpoint(run, bar, step)
        if flag.signum is not None:
            return _stopped(run, step, flag.signum)
    raise RuntimeError("schedule ended before the budget")  # pragma: no cover


def _train(run: _Run, boundary: int, bar: RunProgress, fault: Any) -> tuple[RunOutcome | None, Any]:
    """``train`` up to ``boundary`` or to the first safe point after a stop signal.

    Returns ``(diverged outcome or None, the fault still to fire)``.
    """
    flag = run.flag
    run.counter.allowance = boundary
    bar.phase("warm-up" if bar.est.warming_up() else "training")
    bar.step(run.counter.steps)
    t0: float | None = time.perf_counter()
    tick = time.monotonic() + _TICK_S
    try:
        for diag in run.algo.train(boundary):
            step = run.counter.steps
            if fault is not None and fault.step <= step:
                diag, fault = _fire(fault, dict(diag), flag), None
            if diag:  # {} is a safe point with nothing to log
                diag = dict(diag)
                bad = diagnostics_are_finite(diag)
                run.last_diag.update(diag)
                run.log_rows.append({"step": step, "wall_s": run.wall["train_s"] + time.perf_counter() - t0, **diag})
                if bad is not None:
                    run.wall["train_s"] += time.perf_counter() - t0
                    t0 = None
                    return _diverged(run, step, f"non-finite {bad}"), fault
            if flag.signum is not None:
                break
            now = time.monotonic()
            if now >= tick:
                tick = now + _TICK_S
                bar.step(step, now)
                run.heartbeat(bar.text(), bar.est.eta_s())
    finally:
        if t0 is not None:
            run.wall["train_s"] += time.perf_counter() - t0
    bar.step(run.counter.steps)
    return None, fault


def _curve_evaluations(run: _Run, bar: RunProgress, step: int) -> RunOutcome | None:
    """The evaluations of a learning-curve step not stored yet: ``curve``, then ``track`` (tracked λ);
    the outcome when one diverges or is stopped."""
    phases = ["curve"] + (["track"] if len(run.p.track_prefs) else [])
    try:
        for phase in phases:
            if not _has_rows(run.returns, step, phase) and not _evaluate(run, bar, step, phase):
                return _diverged(run, step, "non-finite evaluation return")
    except EvaluationInterrupted:
        return _stopped(run, step, run.flag.signum or signal.SIGTERM)
    return None


def _before_training(run: _Run, start_step: int, bar: RunProgress) -> RunOutcome | None:
    """Evaluations due at the start step (step 0, or a resume point stopped before its
    evaluation); the end of the run if it resumed from the final checkpoint."""
    p = run.p
    due = ((start_step == 0 and p.schedule.eval_every > 0)
           or (start_step > 0 and p.is_curve_step(start_step)))
    if due:
        stopped = _curve_evaluations(run, bar, start_step)
        if stopped is not None:
            return stopped
    if start_step >= p.total_steps:
        return _finish(run, bar)
    return None


def _finish(run: _Run, bar: RunProgress) -> RunOutcome:
    """The end of the budget: the final (and grid) evaluations not stored yet, then complete.

    The trained state is checkpointed first, so a stop during the final evaluation resumes
    straight into a new final evaluation, never into training.
    """
    p = run.p
    step = p.total_steps
    phases = ["final"] + (["grid"] if p.spec.reward_dim == 2 else []) + (["track"] if len(p.track_prefs) else [])
    todo = [ph for ph in phases if not _has_rows(run.returns, step, ph)]
    if todo:
        _checkpoint(run, bar, step)
        try:
            for phase in todo:
                if run.flag.signum is not None:
                    return _stopped(run, step, run.flag.signum)
                if not _evaluate(run, bar, step, phase):
                    return _diverged(run, step, "non-finite evaluation return")
        except EvaluationInterrupted:
            return _stopped(run, step, run.flag.signum or signal.SIGTERM)
        run.write_train_log()
    run.write_artifacts()
    run.finished = True
    results.write_manifest(p.run_dir, run.manifest("complete", exit_code=EXIT_OK, finished_at=_now()))
    return RunOutcome("complete", p.run_dir, EXIT_OK)


def _diverged(run: _Run, step: int, why: str) -> RunOutcome:
    run.write_train_log()
    results.write_manifest(
        run.p.run_dir,
        run.manifest("diverged", diverged_at=step, error=why, exit_code=EXIT_FAILED, finished_at=_now()),
    )
    return RunOutcome("diverged", run.p.run_dir, EXIT_FAILED, f"diverged at step {step}: {why}")


def _stopped(run: _Run, step: int, signum: int, *, checkpoint: bool = True) -> RunOutcome:
    """A stop signal: checkpoint ``step`` (nothing to keep at step 0), record ``interrupted``."""
    t0 = time.perf_counter()
    if checkpoint and step > 0:
        run.checkpoint(step)
    else:
        run.write_train_log()
    steps = run.ckpts.steps()
    at = steps[-1] if steps else 0
    code = 128 + signum
    name = signal.Signals(signum).name
    results.write_manifest(
        run.p.run_dir,
        run.manifest("interrupted", interrupted_at=at, env_steps=max(at, 0), signal=name, exit_code=code),
    )
    took = time.perf_counter() - t0
    return RunOutcome("interrupted", run.p.run_dir, code,
                      f"stopped by {name} at step {at} ({duration(took)} to checkpoint); run again to resume")


def run_one(req: RunRequest) -> RunOutcome:
    """Plan and execute one run (raises :class:`UsageError` for a bad request)."""
    return execute(plan(req))
