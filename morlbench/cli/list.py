"""``morlbench list algos|envs|sweeps|runs``."""

from __future__ import annotations

import json
from enum import Enum

import typer

from morlbench.cli import common

app = typer.Typer()


class What(str, Enum):
    algos = "algos"
    envs = "envs"
    sweeps = "sweeps"
    runs = "runs"


@app.command("list")
def list_(
    ctx: typer.Context,
    what: What = typer.Argument(..., help="algos | envs | sweeps | runs"),
    as_json: bool = typer.Option(False, "--json", help="Machine-readable output on stdout."),
) -> None:
    """List algorithms, environments, sweeps or stored runs.

    Example: morlbench list envs
    """
    rows, columns, title = _rows(ctx, what)
    if as_json:
        typer.echo(json.dumps([dict(zip(columns, r, strict=True)) for r in rows], indent=1))
        return
    from rich.table import Table

    table = Table(title=title)
    for c in columns:
        table.add_column(c, overflow="fold")
    for r in rows:
        table.add_row(*[str(x) for x in r])
    common.console().print(table)


def _rows(ctx: typer.Context, what: What) -> tuple[list[list], list[str], str]:
    if what is What.algos:
        return _algos()
    if what is What.envs:
        return _envs()
    if what is What.sweeps:
        from morlbench import sweep

        rows = [[s.name, len(s.expand()), s.budget, s.description] for s in sweep.named_sweeps()]
        return rows, ["sweep", "runs", "budget", "description"], "Named sweeps (morlbench sweep NAME)"
    from morlbench import sweep

    grid = sweep.store_grid(ctx.obj.results)
    return grid, ["env", "algo", "config", "seed", "status", "steps", "note"], f"Runs in {ctx.obj.results}"


def _algos() -> tuple[list[list], list[str], str]:
    from morlbench import registry

    rows = []
    for name in registry.names():
        cls = registry.load(name)
        doc = ((cls.__module__ and __import__(cls.__module__, fromlist=["_"]).__doc__) or "").strip()
        first = " ".join(doc.split("\n\n", 1)[0].split())  # the docstring's first paragraph, one line
        rows.append([name, "/".join(sorted(cls.action_kinds)), first.replace("``", "")])
    return rows, ["algo", "actions", "description"], "Algorithms (morlbench run --algo NAME)"


def _envs() -> tuple[list[list], list[str], str]:
    from morlbench.envs.specs import SPECS

    rows = []
    for s in SPECS:
        kwargs = ", ".join(f"{k}={v}" for k, v in s.kwargs.items())
        budgets = "/".join(f"{s.budgets[b].steps:,}" for b in ("smoke", "cpu", "paper"))
        rows.append([
            s.name, ", ".join(s.aliases), f"{s.gym_id}" + (f" ({kwargs})" if kwargs else ""),
            f"{s.obs_dim}/{s.action_dim}{'d' if s.action_kind == 'discrete' else ''}/{s.reward_dim}",
            ", ".join(s.objectives), "—" if s.ref_point is None else str(tuple(s.ref_point)), budgets,
        ])
    cols = ["env", "aliases", "build", "obs/act/d", "objectives", "HV ref", "smoke/cpu/paper steps"]
    return rows, cols, "Environments (any MO-Gymnasium id also works as --env ID)"
