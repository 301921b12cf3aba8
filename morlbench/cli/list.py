"""``morlbench list algos|envs|sweeps|runs``.

The table goes to stdout: laid out for the terminal (identifiers never wrap) or, in a pipe, as
tab-separated lines with a header line (:mod:`morlbench.cli.tables`). ``--json`` gives the same
rows as a list of objects keyed by the column names.
"""

from __future__ import annotations

import json
from enum import Enum
from typing import Any

import typer

from morlbench.cli import common
from morlbench.cli.tables import Col, emit, short_counts, short_steps

app = typer.Typer()


class What(str, Enum):
    algos = "algos"
    envs = "envs"
    sweeps = "sweeps"
    runs = "runs"


#: Columns of ``list runs``, in the order of :func:`morlbench.sweep.store_grid`'s rows.
RUN_COLUMNS = (
    Col("env", ident=True), Col("algo", ident=True), Col("config", ident=True), Col("seed", justify="right"),
    Col("status", ident=True), Col("steps", terminal=short_counts), Col("note", fold=True, drop=1),
)


@app.command("list")
def list_(
    ctx: typer.Context,
    what: What = typer.Argument(..., help="algos | envs | sweeps | runs"),
    as_json: bool = typer.Option(False, "--json", help="Machine-readable output on stdout."),
) -> None:
    """List algorithms, environments, sweeps or stored runs (tab-separated when piped).

    Example: morlbench list envs | grep fruit-tree
    """
    rows, columns, title = _rows(ctx, what)
    if as_json:
        names = [c.name for c in columns]
        typer.echo(json.dumps([dict(zip(names, r, strict=True)) for r in rows], indent=1))
        return
    emit(columns, rows, title=title)


def _rows(ctx: typer.Context, what: What) -> tuple[list[list[Any]], tuple[Col, ...], str]:
    if what is What.algos:
        return _algos()
    if what is What.envs:
        return _envs()
    if what is What.sweeps:
        from morlbench import sweep

        try:
            rows = [[s.name, len(s.expand()), s.budget, s.paper or "—", s.description]
                    for s in sweep.named_sweeps()]
        except sweep.SweepError as err:
            common.fail_usage(str(err))
        cols = (Col("sweep", ident=True), Col("runs", justify="right"), Col("budget", ident=True),
                Col("paper", fold=True, drop=1), Col("description", fold=True))
        return rows, cols, "Named sweeps (morlbench sweep NAME)"
    from morlbench import sweep
    from morlbench.results import StoreError

    root = common.store_root(ctx)
    try:
        grid = sweep.store_grid(root)
    except (StoreError, OSError) as err:
        common.fail_usage(f"cannot read the results root {root}: {err}")
    return grid, RUN_COLUMNS, f"Runs in {root}"


def _algos() -> tuple[list[list[Any]], tuple[Col, ...], str]:
    from morlbench import registry

    rows = []
    for name in registry.names(reference=True):
        cls = registry.load(name, need_extra=False)
        doc = ((cls.__module__ and __import__(cls.__module__, fromlist=["_"]).__doc__) or "").strip()
        first = " ".join(doc.split("\n\n", 1)[0].split())  # the docstring's first paragraph, one line
        kinds = ", ".join(k for k in ("discrete", "continuous") if k in cls.action_kinds)
        first = first.replace("``", "")
        first = first.removeprefix(f"{name}: ")
        if name in registry.REFERENCE and not registry.reference_available():
            first = f"(needs the reference extra) {first}"
        rows.append([name, kinds, first])
    cols = (Col("algo", ident=True), Col("actions"), Col("description", fold=True))
    return rows, cols, "Algorithms (morlbench run --algo NAME)"


def _envs() -> tuple[list[list[Any]], tuple[Col, ...], str]:
    from morlbench.envs.specs import SPECS

    rows = []
    for s in SPECS:
        kwargs = ", ".join(f"{k}={v}" for k, v in s.kwargs.items())
        budgets = "/".join(short_steps(s.budgets[b].steps) for b in ("smoke", "cpu", "paper"))
        rows.append([
            s.name, ", ".join(s.aliases), f"{s.gym_id}" + (f" ({kwargs})" if kwargs else ""),
            f"{s.obs_dim}/{s.action_dim}{'d' if s.action_kind == 'discrete' else ''}/{s.reward_dim}",
            ", ".join(s.objectives), "—" if s.ref_point is None else str(tuple(s.ref_point)), budgets,
        ])
    cols = (Col("env", ident=True), Col("aliases", drop=3), Col("build", drop=5), Col("obs/act/d", ident=True),
            Col("objectives", drop=2), Col("HV ref", drop=4), Col("budgets", ident=True, drop=1))
    return rows, cols, ("Environments (budgets: smoke/cpu/paper env steps; any MO-Gymnasium id also works as "
                        "--env ID)")
