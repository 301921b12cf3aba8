"""``morlbench validate [SWEEP…]``: configs, sweep files and run folders."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Optional

import typer

from morlbench.cli import common

app = typer.Typer()


@app.command("validate")
def validate(
    ctx: typer.Context,
    sweeps: Optional[list[str]] = typer.Argument(  # noqa: UP045
        None, help="Sweeps to check (names or files; default: every named sweep). Given sweeps also check "
        "that the store holds every one of their runs."
    ),
    as_json: bool = typer.Option(False, "--json", help="Problems and notes as JSON on stdout."),
) -> None:
    """Check algorithm presets, sweep files and the stored runs.

    Example: morlbench validate smoke
    """
    root = Path(ctx.obj.results)
    if root.exists() and not root.is_dir():
        common.fail_usage(f"results root {root} is not a directory")
    problems: list[list[str]] = []
    notes: list[list[str]] = []
    _check_configs(problems)
    plans = _check_sweeps(list(sweeps or []), ctx.obj.results, problems, notes)
    _check_store(Path(ctx.obj.results), plans if sweeps else [], problems, notes)
    if as_json:
        typer.echo(json.dumps({"problems": [dict(zip(("area", "item", "problem"), p, strict=True))
                                            for p in problems],
                               "notes": [dict(zip(("area", "item", "note"), n, strict=True)) for n in notes]},
                              indent=1))
    else:
        _print(problems, notes, ctx.obj.verbose)
    raise typer.Exit(1 if problems else 0)


def _check_configs(problems: list[list[str]]) -> None:
    from morlbench import configs, registry

    for name in registry.names():
        try:
            cls = registry.load(name)
        except Exception as err:
            problems.append(["config", name, f"cannot import: {type(err).__name__}: {err}"])
            continue
        try:
            found = configs.validate_all(name, cls)
        except Exception as err:
            found = [f"{type(err).__name__}: {err}"]
        for problem in found:
            problems.append(["config", f"{configs.module_name(name)}.toml", problem])


def _check_sweeps(names: list[str], root: Path, problems: list[list[str]],
                  notes: list[list[str]]) -> list[Any]:
    from morlbench import sweep

    plans = []
    for name in names or sweep.sweep_names():
        try:
            spec = sweep.load_sweep(name)
            plan = sweep.plan_sweep(spec, root)
        except sweep.SweepError as err:
            problems.append(["sweep", name, str(err)])
            continue
        plans.append(plan)
        from morlbench import registry

        for error in plan.errors:
            # a ref-* run without the optional extra is not a fault of the file: a note naming the install
            (notes if registry.REFERENCE_HINT in error else problems).append(["sweep", spec.source, error])
        for note in plan.notes:
            notes.append(["sweep", spec.source, note])
        if spec.source.startswith("sweeps/") and spec.name != Path(spec.source).stem:
            problems.append(["sweep", spec.source, f"name {spec.name!r} differs from the file name"])
    return plans


def _check_store(root: Path, plans: list[Any], problems: list[list[str]], notes: list[list[str]]) -> None:
    from morlbench import results, runner

    if not root.exists():
        notes.append(["store", str(root), "no results root yet"])
        return
    cells: dict[tuple[str, str, str], set[int]] = {}
    for rec in results.iter_runs(root):
        item = "/".join(rec.path.parts[-4:])
        if rec.manifest is None:
            problems.append(["run", item, rec.error or "unreadable manifest"])
            continue
        problem = _check_run(rec, runner)
        if problem is not None:
            (notes if problem[0] == "note" else problems).append(["run", item, problem[1]])
        if rec.status == "complete" and problem is None:
            cells.setdefault((rec.env, rec.algo, rec.config_hash), set()).add(rec.seed)
    for folder in sorted(root.glob("*/*/*/seed-*")):
        if folder.parts[-4].startswith(("_", ".")) or (folder / results.MANIFEST).exists():
            continue
        problems.append(["run", "/".join(folder.parts[-4:]),
                         "run folder without a manifest (never started?)"])
    for tmp in sorted(root.glob("*/*/*/seed-*/**/.*.tmp")):
        notes.append(["run", str(tmp.relative_to(root)), "leftover temporary file of an interrupted write "
                      "(never read; removed when the run resumes)"])
    _check_seed_counts(cells, notes)
    for plan in plans:
        for run in plan.runs:
            if run.note != "complete":
                problems.append(["sweep", f"{plan.sweep.name}: {run.spec.key}",
                                 f"not complete ({run.note or 'missing'})"])


def _check_run(rec: Any, runner: Any) -> tuple[str, str] | None:
    """``("problem" | "note", text)`` for one run folder with a readable manifest."""
    from morlbench import results

    m = rec.manifest
    if m.get("schema_version", 0) < results.SCHEMA_VERSION:
        return "problem", f"schema version {m.get('schema_version')} (current {results.SCHEMA_VERSION})"
    expect = (("env", None), ("algo", rec.algo), ("config_hash", rec.config_hash), ("seed", rec.seed))
    for key, expected in expect:
        if key not in m:
            return "problem", f"manifest lacks {key!r}"
        if expected is not None and m[key] != expected:
            return "problem", f"manifest {key} {m[key]!r} does not match its folder ({expected!r})"
    status = m["status"]
    if status == "complete":
        try:
            frame = results.load_returns(rec.path)
            results.final_arrays(frame)
        except results.StoreError as err:
            return "problem", f"complete, but {err}"
        return None
    if status == "diverged":
        return "note", f"diverged at step {m.get('diverged_at')} (excluded from reports)"
    if status == "running" and runner.run_lock_held(rec.path):
        return "note", "running (live)"
    if status == "interrupted":
        detail = m.get("error") or f"{m.get('signal')} at step {m.get('interrupted_at')}"
    else:
        detail = m.get("error") or "no live process"
    return "problem", f"incomplete: {status} ({detail})"


def _check_seed_counts(cells: dict[tuple[str, str, str], set[int]], notes: list[list[str]]) -> None:
    by_env: dict[str, set[int]] = {}
    for (env, _, _), seeds in cells.items():
        by_env.setdefault(env, set()).update(seeds)
    for (env, algo, chash), seeds in sorted(cells.items()):
        missing = sorted(by_env[env] - seeds)
        if missing:
            notes.append(["cell", f"{env}/{algo}/{chash}",
                          f"{len(seeds)}/{len(by_env[env])} complete seeds (missing {missing})"])


def _print(problems: list[list[str]], notes: list[list[str]], verbose: bool) -> None:
    from rich.table import Table
    from rich.text import Text

    console = common.console()
    if notes and (verbose or not problems):
        table = Table(title=f"{len(notes)} notes")
        for col in ("area", "item", "note"):
            table.add_column(col, overflow="fold")
        for row in notes:
            table.add_row(*(Text(c) for c in row))  # Text: "[reference]" is not rich markup
        console.print(table)
    if problems:
        table = Table(title=f"{len(problems)} problems")
        for col in ("area", "item", "problem"):
            table.add_column(col, overflow="fold")
        for row in problems:
            table.add_row(*(Text(c) for c in row))
        console.print(table)
        console.print(f"morlbench validate: {len(problems)} problems")
    else:
        console.print("morlbench validate: no problems")
