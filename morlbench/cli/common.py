"""Shared CLI plumbing: the context object, the stderr console, error exits, results-root checks,
and the global options that may follow the command."""

from __future__ import annotations

import errno
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import NoReturn

import typer

#: Global options that take a value and may also be written after the command
#: (``morlbench list runs --results DIR``); no command defines an option of these names.
GLOBAL_VALUE_OPTIONS = ("--results",)
#: Global flags that may also be written after the command.
GLOBAL_FLAGS = ("-v", "--verbose", "-q", "--quiet")


@dataclass(frozen=True, slots=True)
class Context:
    """Global options, stored in ``ctx.obj``."""

    results: Path
    verbose: bool = False
    quiet: bool = False


def console():
    from rich.console import Console

    return Console(stderr=True, highlight=False, soft_wrap=True)


def fail_usage(message: str) -> NoReturn:
    """Print ``morlbench: error: …`` on stderr and exit with code 2."""
    typer.echo(f"morlbench: error: {message}", err=True)
    raise typer.Exit(2)


def fail(message: str, code: int = 1) -> NoReturn:
    typer.echo(f"morlbench: {message}", err=True)
    raise typer.Exit(code)


def info(ctx: typer.Context, message: str) -> None:
    if not ctx.obj.quiet:
        typer.echo(message, err=True)


def hoist_global_options(args: Sequence[str]) -> list[str]:
    """Move global options written after the command to just before it.

    ``["list", "runs", "--results", "r"]`` -> ``["--results", "r", "list", "runs"]``. Tokens after
    ``--`` stay where they are; an option given both before and after the command keeps the later
    value (Click's last-wins rule), so the order of the moved tokens is preserved.
    """
    args = list(args)
    i = 0
    while i < len(args):
        token = args[i]
        if token == "--":
            return args
        if token in GLOBAL_VALUE_OPTIONS:
            i += 2
        elif token.startswith("-"):
            i += 1
        else:
            break
    if i >= len(args):
        return args
    moved: list[str] = []
    rest: list[str] = []
    tail = args[i + 1:]
    j = 0
    while j < len(tail):
        token = tail[j]
        if token == "--":
            rest.extend(tail[j:])
            break
        if token in GLOBAL_VALUE_OPTIONS:
            moved.extend(tail[j:j + 2])
            j += 2
            continue
        if token in GLOBAL_FLAGS or any(token.startswith(f"{o}=") for o in GLOBAL_VALUE_OPTIONS):
            moved.append(token)
        else:
            rest.append(token)
        j += 1
    return [*args[:i], *moved, args[i], *rest]


def store_root(ctx: typer.Context) -> Path:
    """The results root of a command that only reads the store: it must exist and be a readable folder.

    Nothing is created; a missing, non-folder or unreadable root is a usage error (exit 2).
    """
    root = Path(ctx.obj.results)
    if not root.exists():
        fail_usage(f"results root {root} does not exist (nothing stored there yet; choose another with "
                   "--results DIR or MORLBENCH_RESULTS)")
    if not root.is_dir():
        fail_usage(f"results root {root} is not a directory")
    if not os.access(root, os.R_OK | os.X_OK):
        fail_usage(f"results root {root} is not readable")
    return root


def check_writable_folder(folder: Path, what: str) -> None:
    """``folder`` exists as a writable directory or can be created as one; otherwise exit 2.

    Checks the nearest existing ancestor and creates nothing, so a refused command writes nothing.
    """
    probe = Path(folder)
    while not probe.exists() and probe.parent != probe:
        probe = probe.parent
    if not probe.is_dir():
        fail_usage(f"{what} {folder}: {probe} is not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        fail_usage(f"{what} {folder}: {probe} is not writable")


def os_error_code(err: OSError) -> int:
    """Exit code of a failed write: 2 when the location refuses writes (permissions, read-only), else 1."""
    return 2 if err.errno in (errno.EACCES, errno.EPERM, errno.EROFS) else 1
