"""``morlbench sweep NAME|FILE``: run a grid of runs on a local pool, Slurm, or in-process."""

from __future__ import annotations

import json
import os
import sys
from enum import Enum
from pathlib import Path
from typing import Any, Optional

import typer

from morlbench.cli import common

app = typer.Typer()

_POOL = "Local pool"
_SLURM = "Slurm (submitit)"
_OUT = "Output"
_GRID = "Grid overrides"


class Backend(str, Enum):
    local = "local"
    slurm = "slurm"
    debug = "debug"


class Cluster(str, Enum):
    slurm = "slurm"
    local = "local"
    debug = "debug"


def _default_jobs(threads: int) -> int:
    try:
        cores = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not Linux
        cores = os.cpu_count() or 1
    return max(1, cores // max(1, threads))


@app.command("sweep")
def sweep(
    ctx: typer.Context,
    spec: str = typer.Argument(..., metavar="NAME|FILE",
                               help="A named sweep (`morlbench list sweeps`) or a sweep .toml file."),
    backend: Backend = typer.Option(
        Backend.local, "--backend", help="local | slurm | debug (in-process)."
    ),
    jobs: Optional[int] = typer.Option(  # noqa: UP045
        None, "--jobs", "-j", min=1,
        help="Runs at once (default: cores / threads per run; Slurm: array parallelism).",
        rich_help_panel=_POOL,
    ),
    threads: int = typer.Option(1, "--threads-per-run", min=1, help="Thread cap per run.",
                                rich_help_panel=_POOL),
    timeout: Optional[float] = typer.Option(  # noqa: UP045
        None, "--timeout", min=1, help="Wall-clock limit per run in seconds (SIGTERM: the run checkpoints).",
        rich_help_panel=_POOL,
    ),
    gpus: Optional[str] = typer.Option(  # noqa: UP045
        None, "--gpus", help="GPU ids for runs on cuda, round-robin over pool slots (default: all visible).",
        rich_help_panel=_POOL,
    ),
    dry_run: bool = typer.Option(False, "--dry-run", help="List the runs: what would run, resume or skip."),
    budget: Optional[str] = typer.Option(  # noqa: UP045
        None, "--budget", "-b", help="Run every run of the sweep at this budget: smoke | cpu | paper, or a "
        "number of env steps (default: the sweep's).", rich_help_panel=_GRID,
    ),
    envs: Optional[str] = typer.Option(  # noqa: UP045
        None, "--envs", help="Comma-separated envs replacing the sweep's (every variant's too); pairs of "
        "another action kind are skipped with a note.", rich_help_panel=_GRID,
    ),
    seeds: Optional[str] = typer.Option(  # noqa: UP045
        None, "--seeds", help="Seeds replacing the sweep's: a count N (seeds 0..N-1), a list 0,3,4 or a "
        "range 2-4.", rich_help_panel=_GRID,
    ),
    slurm_partition: Optional[str] = typer.Option(None, help="Slurm partition.",  # noqa: UP045
                                                  rich_help_panel=_SLURM),
    slurm_time: int = typer.Option(240, min=1, help="Slurm time limit per job, minutes.",
                                   rich_help_panel=_SLURM),
    slurm_mem_gb: Optional[float] = typer.Option(None, help="Memory per job (GB).",  # noqa: UP045
                                                 rich_help_panel=_SLURM),
    slurm_gpus: int = typer.Option(0, min=0, help="GPUs per job.", rich_help_panel=_SLURM),
    slurm_timeouts: int = typer.Option(3, min=0, help="Requeues after a timeout (max_num_timeout).",
                                       rich_help_panel=_SLURM),
    slurm_folder: Optional[Path] = typer.Option(  # noqa: UP045
        None, help="submitit folder (default <results>/_slurm/<sweep>); must be shared with the nodes.",
        rich_help_panel=_SLURM,
    ),
    slurm_cluster: Cluster = typer.Option(
        Cluster.slurm, hidden=True, help="submitit cluster (tests: local or debug)."
    ),
    wait: bool = typer.Option(True, "--wait/--no-wait", help="Slurm: wait for the jobs (default) or exit.",
                              rich_help_panel=_SLURM),
    as_json: bool = typer.Option(False, "--json", help="Machine-readable summary on stdout.",
                                 rich_help_panel=_OUT),
) -> None:
    """Run a grid of runs; skip complete ones, resume the rest.

    Example: morlbench sweep smoke --jobs 2
    """
    from morlbench import sweep as sweeps

    try:
        spec_obj = sweeps.load_sweep(spec)
        spec_obj = spec_obj.with_overrides(
            budget=None if budget is None else _budget_option(budget),
            envs=None if envs is None else _envs_option(envs),
            seeds=None if seeds is None else _seeds_option(seeds),
        )
        plan = sweeps.plan_sweep(spec_obj, ctx.obj.results)
    except sweeps.SweepError as err:
        common.fail_usage(str(err))
    if not plan.runs and not plan.errors:
        common.fail_usage(f"{spec_obj.source}: no runs left{_overrides_text(spec_obj)}"
                          + (f" ({'; '.join(plan.notes)})" if plan.notes else ""))
    if plan.errors:
        lines = "\n  ".join(plan.errors[:20])
        more = f"\n  … and {len(plan.errors) - 20} more" if len(plan.errors) > 20 else ""
        common.fail_usage(f"{spec_obj.source}: {len(plan.errors)} run(s) cannot be planned; nothing was run:"
                          f"\n  {lines}{more}")
    for note in plan.notes:
        common.info(ctx, f"note: {note}")
    if dry_run:
        _print_plan(ctx, plan, as_json)
        raise typer.Exit(0)
    todo = plan.to_execute()
    counts = plan.counts()
    summary = ", ".join(f"{n} {a}" for a, n in sorted(counts.items()))
    common.info(ctx, f"sweep {spec_obj.name}{_overrides_text(spec_obj)}: {len(plan.runs)} runs ({summary}) "
                     f"-> {plan.root}")
    slurm = {
        "folder": slurm_folder or plan.root / "_slurm" / spec_obj.name, "cluster": slurm_cluster.value,
        "partition": slurm_partition, "time_min": slurm_time, "mem_gb": slurm_mem_gb,
        "gpus_per_node": slurm_gpus, "max_num_timeout": slurm_timeouts,
    }
    pool = {"jobs": jobs or _default_jobs(threads), "threads": threads, "timeout_s": timeout,
            "gpus": _gpu_ids(gpus, todo), "slurm": slurm}
    raise typer.Exit(_execute(ctx, plan, todo, backend.value, pool, wait, as_json))


def _budget_option(text: str) -> str | int:
    """``--budget``: a budget name, or a number of env steps (``200k``, ``3M``)."""
    from morlbench import sweep as sweeps
    from morlbench.envs.specs import BUDGET_NAMES
    from morlbench.runner.plan import UsageError, parse_steps

    value = text.strip()
    if value in BUDGET_NAMES:
        return value
    if value[:1].isalpha() and value[-1:].lower() not in ("k", "m"):
        names = ", ".join(BUDGET_NAMES)
        raise sweeps.SweepError(f"--budget: unknown budget {text!r}{sweeps._closest(value, BUDGET_NAMES)} "
                                f"(budgets: {names}, or a number of env steps)")
    try:
        return parse_steps(value)
    except UsageError as err:
        raise sweeps.SweepError(f"--budget: {err}") from None


def _envs_option(text: str) -> list[str]:
    """``--envs``: comma-separated env names, each one the suite knows (short name, alias or MO-Gymnasium id)."""
    from morlbench import envs as envmod
    from morlbench import sweep as sweeps

    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise sweeps.SweepError("--envs: give at least one env, e.g. --envs dst,hopper3d")
    if len(set(names)) != len(names):
        raise sweeps.SweepError(f"--envs: repeated env in {text!r}")
    for name in names:
        try:
            envmod.resolve(name)
        except envmod.UnknownEnvError as err:
            raise sweeps.SweepError(f"--envs: {err}") from None
    return names


def _seeds_option(text: str) -> list[int]:
    """``--seeds``: ``N`` (seeds 0..N-1, as in a sweep file), ``0,3,4`` or ``2-4`` (inclusive)."""
    from morlbench import sweep as sweeps

    value = text.strip()
    bad = sweeps.SweepError(f"--seeds: expected a count N, a list 0,3,4 or a range 2-4, got {text!r}")
    parts = value.split(",") if "," in value else value.split("-", 1) if "-" in value[1:] else [value]
    try:
        numbers = [int(p) for p in parts if p.strip()]
    except ValueError:
        raise bad from None
    if not numbers:
        raise bad
    if "," in value:
        out = numbers
    elif len(parts) == 2:
        if len(numbers) != 2:
            raise bad
        if numbers[1] < numbers[0]:
            raise sweeps.SweepError(f"--seeds: empty range {text!r} (write low-high, e.g. 0-4)")
        out = list(range(numbers[0], numbers[1] + 1))
    else:
        if numbers[0] <= 0:
            raise sweeps.SweepError(f"--seeds: the number of seeds must be positive, got {numbers[0]}")
        out = list(range(numbers[0]))
    if any(s < 0 for s in out):
        raise sweeps.SweepError(f"--seeds: seeds are non-negative integers, got {text!r}")
    if len(set(out)) != len(out):
        raise sweeps.SweepError(f"--seeds: repeated seeds in {text!r}")
    return out


def _overrides_text(sweep: Any) -> str:
    """`` (overridden: budget cpu; envs dst; seeds 0)`` or ``''``."""
    if not sweep.overrides:
        return ""
    parts = []
    for key in ("budget", "envs", "seeds"):
        if key in sweep.overrides:
            value = sweep.overrides[key]
            shown = ",".join(str(v) for v in value) if isinstance(value, list) else str(value)
            parts.append(f"{key} {shown}")
    return " (overridden: " + "; ".join(parts) + ")"


def _gpu_ids(text: str | None, todo: list) -> list[str]:
    if text is not None:
        return [g.strip() for g in text.split(",") if g.strip()]
    if not any(str(spec.request.device).startswith("cuda") for spec in todo):
        return []
    import torch

    return [str(i) for i in range(torch.cuda.device_count())]


def _execute(ctx: typer.Context, plan: Any, todo: list, backend: str, pool: dict[str, Any], wait: bool,
             as_json: bool) -> int:
    import signal
    from datetime import datetime, timezone

    from morlbench import executors
    from morlbench import sweep as sweeps

    def now() -> str:
        return datetime.now(timezone.utc).isoformat(timespec="seconds")

    started = now()
    executor = executors.make_backend(backend, **pool)
    if backend == "slurm" and not wait:
        handles = executor.submit_all(todo)
        ids = [getattr(h, "job_id", "?") for h in handles]
        shown = ", ".join(ids[:3]) + ("…" if len(ids) > 3 else "")
        common.info(ctx, f"submitted {len(handles)} jobs ({shown}); `morlbench list runs` shows progress, "
                         "`morlbench sweep` again resumes what is left")
        if as_json:
            typer.echo(json.dumps({"sweep": plan.sweep.name, "submitted": ids}))
        return 0
    view = executors.StatusView(len(todo), executor.parallelism, enabled=not ctx.obj.quiet and bool(todo))
    outcome, signum = executors.run_all(executor, todo, view, poll_s=0.2 if backend != "slurm" else 5.0)
    sig_name = signal.Signals(signum).name if signum else None
    record = sweeps.write_record(plan, outcome, backend=backend, command=sys.argv, started_at=started,
                                 finished_at=now(), signal_name=sig_name)
    by_key = {r.key: r for r in outcome}
    incomplete = []
    for run in plan.runs:
        res = by_key.get(run.spec.key)
        status = res.status if res is not None else ("complete" if run.note == "complete" else run.note)
        if status != "complete":
            incomplete.append((run, res))
    if not ctx.obj.quiet:
        _print_summary(plan, outcome, incomplete, record)
    if as_json:
        typer.echo(json.dumps({
            "sweep": plan.sweep.name, "runs": len(plan.runs), "executed": len(outcome),
            "skipped": len(plan.runs) - len(outcome), "complete": len(plan.runs) - len(incomplete),
            "results": [r.to_json() for r in outcome], "record": str(record), "signal": sig_name,
        }, indent=1))
    if signum:
        return 128 + signum
    return 1 if incomplete else 0


def _print_plan(ctx: typer.Context, plan: Any, as_json: bool) -> None:
    if as_json:
        typer.echo(json.dumps([
            {"key": r.spec.key, "label": r.spec.label, "budget": r.spec.request.budget, "action": r.action,
             "note": r.note,
             "run_dir": str(r.spec.run_dir)} for r in plan.runs
        ], indent=1))
        return
    from rich.table import Table

    table = Table(title=f"sweep {plan.sweep.name}{_overrides_text(plan.sweep)}: {len(plan.runs)} runs in "
                        f"{plan.root}")
    for col in ("#", "label", "env", "algo", "config", "seed", "budget", "action", "note"):
        table.add_column(col, overflow="fold")
    for i, r in enumerate(plan.runs, 1):
        env, algo, chash, seed = r.spec.key.split("/")
        table.add_row(str(i), r.spec.label, env, algo, chash, seed.removeprefix("seed-"), str(r.spec.request.budget),
                      r.action, r.note)
    console = common.console()
    console.print(table)
    counts = ", ".join(f"{n} {a}" for a, n in sorted(plan.counts().items()))
    console.print(f"{len(plan.runs)} runs: {counts}")


def _print_summary(plan: Any, outcome: list, incomplete: list, record: Path) -> None:
    from rich.table import Table

    console = common.console()
    if outcome:
        table = Table(title=f"sweep {plan.sweep.name}: {len(outcome)} executed")
        for col in ("run", "label", "action", "status", "exit", "wall", "note"):
            table.add_column(col, overflow="fold")
        for r in outcome:
            exit_text = r.signal or ("" if r.exit_code is None else str(r.exit_code))
            table.add_row(r.key, r.label, r.action, r.status, exit_text, f"{r.wall_s:.1f}s",
                          "" if r.ok else r.message[:160])
        console.print(table)
    skipped = len(plan.runs) - len(outcome)
    console.print(f"{len(plan.runs)} runs: {len(plan.runs) - len(incomplete)} complete, "
                  f"{len(incomplete)} not complete, {skipped} skipped without running; record: {record}")
    for run, res in incomplete:
        if res is None:
            console.print(f"  not complete: {run.spec.key} ({run.note})")
        else:
            log = f" (log: {res.log})" if res.log else ""
            console.print(f"  {res.status}: {res.key}: {res.message}{log}")
