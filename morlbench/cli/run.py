"""``morlbench run``: one (algorithm, env, seed) run."""

from __future__ import annotations

import json
from typing import Optional

import typer

from morlbench.cli import common

app = typer.Typer()

_BUDGET = "Budget"
_EVAL = "Evaluation"
_OUT = "Output"
_OVR = "Overrides"


def _algo_help() -> str:
    from morlbench import registry

    return "Algorithm: " + ", ".join(registry.names()) + "."


def parse_ref_point(text: str | None) -> tuple[float, ...] | None:
    if text is None:
        return None
    try:
        return tuple(float(x) for x in text.replace(" ", "").split(","))
    except ValueError:
        common.fail_usage(f"invalid --ref-point {text!r}: expected comma-separated numbers, e.g. 0,-50")


def print_config_help(algo: str) -> None:
    """The algorithm's config keys on stdout (a table on a terminal, tab-separated in a pipe)."""
    from morlbench import registry
    from morlbench.cli.tables import Col, emit
    from morlbench.core.config import describe

    cols = (Col("key", ident=True), Col("type", drop=2), Col("default", drop=1), Col("description", fold=True))
    emit(cols, [list(row) for row in describe(registry.load(algo).Config)],
         title=f"{algo} config (--set key=value)")


@app.command("run")
def run(
    ctx: typer.Context,
    algo: str = typer.Option(..., "--algo", "-a", help="Registered algorithm (see `morlbench list algos`)."),
    env: str = typer.Option(..., "--env", "-e", help="Env short name or MO-Gymnasium id (see `morlbench list envs`)."),
    seed: int = typer.Option(0, "--seed", "-s", help="Run seed."),
    budget: str = typer.Option(
        "paper", "--budget", "-b", help="smoke | cpu | paper, or a number of env steps.", rich_help_panel=_BUDGET
    ),
    preset: Optional[str] = typer.Option(  # noqa: UP045
        None, "--preset", help="Config preset smoke | cpu | paper (default: the budget's name).",
        rich_help_panel=_BUDGET,
    ),
    set_: list[str] = typer.Option(
        [], "--set", help="Config override key=value (TOML literal); `--set help` lists the keys.",
        rich_help_panel=_OVR,
    ),
    ref_point: Optional[str] = typer.Option(  # noqa: UP045
        None, "--ref-point", help="HV reference point, e.g. 0,-50 (for envs without one).", rich_help_panel=_EVAL
    ),
    eval_protocol: Optional[str] = typer.Option(  # noqa: UP045
        None, help="Evaluation protocol: full (500 λ × 5 episodes) or smoke (reduced, seconds); "
        "default: smoke for the smoke budget, full otherwise.", rich_help_panel=_EVAL,
    ),
    eval_prefs: Optional[int] = typer.Option(  # noqa: UP045
        None, help="Preferences of the final evaluation (default: the protocol's).", rich_help_panel=_EVAL
    ),
    eval_episodes: Optional[int] = typer.Option(  # noqa: UP045
        None, help="Episodes per preference, reset seeds 0..E-1 (default: the protocol's).", rich_help_panel=_EVAL
    ),
    eval_every: Optional[int] = typer.Option(  # noqa: UP045
        None, help="Env steps between learning-curve evaluations (0: none).", rich_help_panel=_EVAL
    ),
    curve_prefs: Optional[int] = typer.Option(None, help="Preferences per learning-curve evaluation.",  # noqa: UP045
                                              rich_help_panel=_EVAL),
    curve_episodes: Optional[int] = typer.Option(None, help="Episodes per learning-curve preference.",  # noqa: UP045
                                                 rich_help_panel=_EVAL),
    eval_width: int = typer.Option(500, help="Environments stepping together in an evaluation.",
                                   rich_help_panel=_EVAL),
    transfer_to: Optional[str] = typer.Option(  # noqa: UP045
        None, "--transfer-to", help="After the final evaluation, evaluate zero-shot on these envs (comma-"
        "separated, e.g. hopper3d,hopper4d for a hopper2d run), as `morlbench eval RUN --env` does.",
        rich_help_panel=_EVAL,
    ),
    track_prefs: list[str] = typer.Option(
        [], "--track-prefs", help="A preference, e.g. 0.7,0.3, also evaluated at every learning-curve "
        "evaluation and at the end (10 × curve-episodes episodes; repeatable).", rich_help_panel=_EVAL,
    ),
    checkpoint_every: Optional[int] = typer.Option(None, help="Env steps between checkpoints.",  # noqa: UP045
                                                   rich_help_panel=_OUT),
    device: str = typer.Option("cpu", help="Torch device (cpu, cuda, cuda:1)."),
    threads: Optional[int] = typer.Option(None, help="Torch threads (default: MORLBENCH_THREADS or torch's).",  # noqa: UP045
                                          rich_help_panel=_OUT),
    resume: bool = typer.Option(False, "--resume", help="Fail unless a checkpoint can be resumed.",
                                rich_help_panel=_OUT),
    as_json: bool = typer.Option(False, "--json", help="Print the outcome as JSON on stdout.", rich_help_panel=_OUT),
    label: Optional[str] = typer.Option(  # noqa: UP045
        None, "--label", help="Row label in reports (not part of the config hash).", rich_help_panel=_OUT
    ),
) -> None:
    """Train one algorithm on one env and store its returns.

    Example: morlbench run --algo random --env dst --budget smoke
    """
    import sys

    from morlbench import registry
    from morlbench.core.config import ConfigError, parse_assignments
    from morlbench.runner import RunRequest, UsageError, execute, plan

    if not registry.known(algo):
        common.fail_usage(str(registry.UnknownAlgorithmError(_unknown_algo(algo))))
    if "help" in set_:
        print_config_help(algo)
        raise typer.Exit(0)
    try:
        overrides = parse_assignments(set_)
    except ConfigError as err:
        common.fail_usage(str(err))
    request = RunRequest(
        algo=algo,
        env=env,
        seed=seed,
        budget=budget,
        preset=preset,
        overrides=overrides,
        results=ctx.obj.results,
        device=device,
        ref_point=parse_ref_point(ref_point),
        eval_prefs=eval_prefs,
        eval_episodes=eval_episodes,
        eval_protocol=eval_protocol,
        eval_every=eval_every,
        curve_prefs=curve_prefs,
        curve_episodes=curve_episodes,
        checkpoint_every=checkpoint_every,
        eval_width=eval_width,
        threads=threads,
        require_resume=resume,
        progress=not ctx.obj.quiet,
        command=tuple(sys.argv),
        label=label,
        transfer_to=tuple(x.strip() for x in (transfer_to or "").split(",") if x.strip()),
        track_prefs=tuple(_pref(text) for text in track_prefs),
    )
    try:
        planned = plan(request)
    except UsageError as err:
        common.fail_usage(str(err))
    if len(planned.track_prefs) != len(track_prefs):
        common.fail_usage(f"--track-prefs: {planned.spec.name} has {planned.spec.reward_dim} objectives; "
                          f"give {planned.spec.reward_dim} numbers per preference")
    common.info(
        ctx, f"{algo} on {planned.spec.name}, seed {seed}, {planned.total_steps} env steps -> {planned.run_dir}"
    )
    outcome = execute(planned)
    if as_json:
        typer.echo(json.dumps({"status": outcome.status, "run_dir": str(outcome.run_dir),
                               "exit_code": outcome.exit_code, "message": outcome.message}))
    else:
        typer.echo(str(outcome.run_dir))
    if outcome.message:
        common.info(ctx, f"{outcome.status}: {outcome.message}")
    raise typer.Exit(outcome.exit_code)


def _pref(text: str) -> tuple[float, ...]:
    try:
        return tuple(float(x) for x in text.replace(" ", "").split(","))
    except ValueError:
        common.fail_usage(f"invalid --track-prefs {text!r}: expected comma-separated numbers, e.g. 0.7,0.3")


def _unknown_algo(name: str) -> str:
    from morlbench import registry

    hint = registry.suggest(name)
    extra = f"; did you mean {hint!r}?" if hint else ""
    return f"unknown algorithm {name!r}{extra} (valid: {', '.join(registry.names())})"
