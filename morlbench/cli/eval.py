"""``morlbench eval RUN_DIR``: re-evaluate a stored checkpoint (or transfer it zero-shot to another env)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from morlbench.cli import common

app = typer.Typer()


@app.command("eval")
def eval_(
    ctx: typer.Context,
    run_dir: Path = typer.Argument(..., help="A run folder (runs/<env>/<algo>/<hash>/seed-<k>)."),
    prefs: int = typer.Option(500, "--prefs", help="Preferences (the first ones of Λ)."),
    episodes: int = typer.Option(5, "--episodes", help="Episodes per preference."),
    checkpoint: Optional[int] = typer.Option(None, "--checkpoint", help="Checkpoint step (default: newest)."),  # noqa: UP045
    width: int = typer.Option(500, help="Environments stepping together."),
    env: Optional[str] = typer.Option(  # noqa: UP045
        None, "--env", "-e",
        help="Zero-shot transfer: evaluate on this env (same dynamics, other objectives, e.g. hopper3d for a "
        "hopper2d run); z is inferred from the run's replay data relabelled into its objectives. "
        "Stored in RUN_DIR/transfer/<env>/.",
    ),
    max_episode_steps: Optional[int] = typer.Option(  # noqa: UP045
        None, "--max-episode-steps", help="With --env: cap on every episode's length (default: the env's limit)."
    ),
) -> None:
    """Run the evaluation protocol on a stored checkpoint.

    Example: morlbench eval runs/dst/random/3f2a9c01de/seed-0 --prefs 100

    Example: morlbench eval runs/hopper2d/morl-fb/3f2a9c01de/seed-0 --env hopper3d
    """
    from morlbench.reeval import EvalError, reevaluate, transfer

    try:
        if env is not None:
            out, summary = transfer(run_dir, env, prefs=prefs, episodes=episodes, step=checkpoint, width=width,
                                    max_episode_steps=max_episode_steps)
        elif max_episode_steps is not None:
            common.fail_usage("--max-episode-steps applies to transfer evaluations only (with --env)")
        else:
            out, summary = reevaluate(run_dir, prefs=prefs, episodes=episodes, step=checkpoint, width=width)
    except EvalError as err:
        common.fail_usage(str(err))
    common.info(ctx, summary)
    typer.echo(str(out))
