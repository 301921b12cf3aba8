"""``--transfer-to``: zero-shot transfer evaluations of a complete run's final checkpoint.

After the final evaluation (or at once, for a run already complete), every requested target env without
a stored transfer evaluation of this protocol and checkpoint is evaluated as ``morlbench eval RUN --env
TARGET`` does (:func:`morlbench.reeval.transfer`), with the run's own evaluation protocol (its λ count,
episodes and episode cap) on the target's Λ. A stored one is skipped, so a resumed or repeated run
evaluates each target once. The run's manifest and return table are never touched: the run stays
``complete`` even when a transfer evaluation fails or is stopped (the outcome says so; run it again).
"""

from __future__ import annotations

import signal
import sys
import traceback

from morlbench.evaluation import EvaluationInterrupted
from morlbench.runner.plan import EXIT_FAILED, RunOutcome, RunPlan
from morlbench.runner.signals import StopFlag


def _stored(p: RunPlan, target: str) -> bool:
    from morlbench import reeval

    record = reeval.read_transfer(reeval.transfer_dir(p.run_dir, target))
    if record is None:
        return False
    proto = record.get("protocol") or {}
    return (record.get("checkpoint_step") == p.total_steps and proto.get("prefs") == len(p.prefs)
            and proto.get("episodes") == p.protocol.episodes
            and proto.get("max_episode_steps") == p.protocol.max_episode_steps)


def run_transfers(p: RunPlan, flag: StopFlag, outcome: RunOutcome) -> RunOutcome:
    """The transfer evaluations of ``p.transfer_to`` not stored yet; ``outcome`` when all are stored."""
    from morlbench import reeval

    done = []
    for target in p.transfer_to:
        if _stored(p, target):
            continue
        if flag.signum is not None:
            break
        if p.request.progress:
            print(f"morlbench: zero-shot transfer evaluation on {target}", file=sys.stderr, flush=True)
        try:
            _, summary = reeval.transfer(
                p.run_dir, target, prefs=len(p.prefs), episodes=p.protocol.episodes, step=p.total_steps,
                width=p.request.eval_width, max_episode_steps=p.protocol.max_episode_steps, stop=flag.is_set,
            )
        except EvaluationInterrupted:
            break
        except Exception as err:  # the run itself is complete: report, keep its files as they are
            traceback.print_exc(file=sys.stderr)
            return RunOutcome("complete", p.run_dir, EXIT_FAILED,
                              f"the run is complete, but its transfer evaluation on {target} failed: "
                              f"{type(err).__name__}: {err}")
        done.append(summary)
        if p.request.progress:
            print(f"morlbench: {summary}", file=sys.stderr, flush=True)
    if flag.signum is not None:
        name = signal.Signals(flag.signum).name
        return RunOutcome("complete", p.run_dir, 128 + flag.signum,
                          f"stopped by {name} during the transfer evaluations; run again to finish them")
    if not done:
        return outcome
    message = "; ".join(x for x in (outcome.message, *done) if x)
    return RunOutcome(outcome.status, outcome.run_dir, outcome.exit_code, message)
