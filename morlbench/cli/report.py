"""``morlbench report``: tables and plots from the results store (stored artefacts only)."""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import typer

from morlbench.cli import common

app = typer.Typer()

_FORMATS = ("csv", "md", "tex")


def parse_formats(text: str) -> tuple[str, ...]:
    """``"csv,md"`` -> ``("csv", "md")``; unknown or empty lists are usage errors."""
    names = [part.strip().lower() for part in text.split(",") if part.strip()]
    unknown = [n for n in names if n not in _FORMATS]
    if unknown or not names:
        common.fail_usage(
            f"invalid --format {text!r}: expected a comma-separated subset of {','.join(_FORMATS)}"
        )
    return tuple(dict.fromkeys(names))


@app.command("report")
def report(
    ctx: typer.Context,
    out: Optional[Path] = typer.Option(  # noqa: UP045
        None, "--out", "-o", help="Output folder (default: <results>/_reports/default)."
    ),
    reps: int = typer.Option(50000, "--reps", help="Bootstrap replicates for intervals (about 1000 in CI)."),
    seed: int = typer.Option(0, "--seed", help="Bootstrap seed (recorded in report_manifest.json)."),
    budget: Optional[str] = typer.Option(  # noqa: UP045
        None, "--budget", "-b", help="Only runs whose manifest budget is NAME."
    ),
    allow_mixed: bool = typer.Option(
        False,
        "--allow-mixed",
        help="Report runs of one (env, algo) with different config hashes, budgets or preference sets as "
        "separate rows (algo@hash) instead of refusing.",
    ),
    formats: str = typer.Option("csv,md,tex", "--format", help="Table formats, comma-separated: csv,md,tex."),
    no_plots: bool = typer.Option(False, "--no-plots", help="Tables only."),
) -> None:
    """Build tables (CSV, Markdown, LaTeX) and plots from the stored runs; print the output folder.

    The results root must exist; nothing is written when it or the output folder cannot be used.

    Example: morlbench report --reps 1000 --out report/
    """
    from morlbench.reports.build import build_report
    from morlbench.reports.load import MixedRunsError
    from morlbench.results import StoreError

    fmts = parse_formats(formats)
    if reps < 1:
        common.fail_usage(f"invalid --reps {reps}: must be a positive integer")
    if seed < 0:
        common.fail_usage(f"invalid --seed {seed}: must be non-negative")
    root = common.store_root(ctx)
    out_dir = out if out is not None else root / "_reports" / "default"
    common.check_writable_folder(out_dir, "report folder")
    common.info(ctx, f"report of {root} -> {out_dir} ({reps} bootstrap replicates, seed {seed})")
    try:
        summary = build_report(
            root,
            out_dir,
            reps=reps,
            seed=seed,
            budget=budget,
            allow_mixed=allow_mixed,
            formats=fmts,
            plots=not no_plots,
        )
    except MixedRunsError as err:
        common.fail_usage(str(err))
    except StoreError as err:
        common.fail_usage(str(err))
    except OSError as err:
        where = f"{err.filename}: " if err.filename else ""
        common.fail(f"error: cannot write the report to {out_dir}: {where}{err.strerror or err}",
                    common.os_error_code(err))
    if summary.empty:
        common.info(ctx, f"no complete runs found under {root}; wrote {out_dir / 'README.md'}")
    else:
        common.info(
            ctx,
            f"{summary.runs_included} runs included, {summary.runs_excluded} excluded, "
            f"{len(summary.envs)} env(s); {len(summary.files)} files",
        )
    typer.echo(str(summary.out_dir))
