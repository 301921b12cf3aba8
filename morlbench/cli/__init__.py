"""The ``morlbench`` command line (Typer). One file per command; heavy imports stay inside
command bodies so ``morlbench --help`` is instant."""

from __future__ import annotations

from pathlib import Path

import typer
from typer.core import TyperGroup

from morlbench import __version__
from morlbench.cli import common


class _Group(TyperGroup):
    """The top-level group: global options may also follow the command (``list runs --results DIR``)."""

    def parse_args(self, ctx, args):  # type: ignore[no-untyped-def]
        return super().parse_args(ctx, common.hoist_global_options(args))


app = typer.Typer(
    cls=_Group,
    help="Benchmark multi-objective RL algorithms under one protocol.\n\n"
    "Example: morlbench run --algo morl-fb --env walker2d --budget cpu",
    no_args_is_help=True,
    rich_markup_mode="rich",
    pretty_exceptions_show_locals=False,
    add_completion=False,
)


def _version(value: bool) -> None:
    if value:
        typer.echo(f"morlbench {__version__}")
        raise typer.Exit()


@app.callback()
def main(
    ctx: typer.Context,
    results: Path = typer.Option(
        Path("runs"), "--results", envvar="MORLBENCH_RESULTS", show_default=True,
        help="Results root (the store); also accepted after the command.",
    ),
    verbose: bool = typer.Option(False, "-v", "--verbose", help="More output on stderr."),
    quiet: bool = typer.Option(False, "-q", "--quiet", help="No progress bars, errors only."),
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version and exit."
    ),
) -> None:
    """Benchmark multi-objective RL algorithms under one protocol."""
    ctx.obj = common.Context(results=results, verbose=verbose, quiet=quiet)


from morlbench.cli import eval as _eval  # noqa: E402
from morlbench.cli import list as _list  # noqa: E402
from morlbench.cli import report as _report  # noqa: E402
from morlbench.cli import run as _run  # noqa: E402
from morlbench.cli import sweep as _sweep  # noqa: E402
from morlbench.cli import validate as _validate  # noqa: E402

for _module in (_run, _sweep, _report, _eval, _list, _validate):
    app.add_typer(_module.app)

__all__ = ["app"]
