"""The child command line: ``morlbench run`` arguments of a request, interpreter, environment."""

from __future__ import annotations

import json
import math
import os
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

#: Environment variables that cap a child's threads (thread oversubscription is the common
#: local failure of parallel runs on one machine).
THREAD_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MORLBENCH_THREADS")

#: The module a child runs (``python -P -m``): the CLI app, with nothing from the working directory.
CHILD_MODULE = "morlbench.executors.child"


def toml_literal(value: Any) -> str:
    """``value`` as a TOML literal, the syntax ``--set`` parses (``core.config.parse_literal``)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return json.dumps(value, ensure_ascii=False)  # a JSON string is a TOML basic string
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(toml_literal(v) for v in value) + "]"
    if value is None:
        return "none"
    raise TypeError(f"cannot pass {type(value).__name__} value {value!r} to --set")


def run_argv(req: Any) -> list[str]:
    """``morlbench`` arguments reproducing the :class:`~morlbench.runner.RunRequest` ``req``.

    Every option uses the ``--name=value`` form so negative numbers never read as options.
    ``--json`` makes the child print its outcome as the last line of its stdout.
    """
    args = [
        f"--results={Path(req.results).resolve()}", "run", f"--algo={req.algo}", f"--env={req.env}",
        f"--seed={int(req.seed)}", f"--budget={req.budget}",
    ]
    if req.preset:
        args.append(f"--preset={req.preset}")
    for key, value in req.overrides.items():
        args.append(f"--set={key}={toml_literal(value)}")
    if req.ref_point is not None:
        args.append("--ref-point=" + ",".join(repr(float(x)) for x in req.ref_point))
    args += [f"--eval-width={req.eval_width}", f"--device={req.device}"]
    for name in ("eval_protocol", "eval_prefs", "eval_episodes", "eval_every", "curve_prefs", "curve_episodes",
                 "checkpoint_every", "threads"):
        value = getattr(req, name)
        if value is not None:
            args.append(f"--{name.replace('_', '-')}={value}")
    if req.require_resume:
        args.append("--resume")
    if getattr(req, "label", None):
        args.append(f"--label={req.label}")
    if getattr(req, "transfer_to", ()):
        to = req.transfer_to
        args.append("--transfer-to=" + (to if isinstance(to, str) else ",".join(to)))
    args.append("--json")
    return args


def child_command(argv: Sequence[str]) -> list[str]:
    """The interpreter command line running ``morlbench ARGV`` in a child process.

    ``-P`` (Python 3.11+) keeps the working directory off ``sys.path``, so a child started
    from the folder that holds a clone (``./morlbench``) imports the installed morlbench, as
    the ``morlbench`` command itself does. Python 3.10 has no ``-P``: a bootstrap drops the
    working directory from ``sys.path`` before it imports anything of morlbench.
    """
    if sys.version_info >= (3, 11):
        return [sys.executable, "-P", "-m", CHILD_MODULE, *argv]
    return [sys.executable, "-c", _BOOT_NO_CWD, *argv]  # pragma: no cover - Python 3.10


_BOOT_NO_CWD = (
    "import sys; sys.path[:] = [p for p in sys.path if p not in ('', '.')]; import runpy; "
    f"runpy.run_module({CHILD_MODULE!r}, run_name='__main__')"
)


def child_env(threads: int = 1, extra: Mapping[str, str] | None = None) -> dict[str, str]:
    """Environment of a child: thread caps, unbuffered output, the parent's pid (for PDEATHSIG)."""
    env = dict(os.environ)
    for var in THREAD_VARS:
        env[var] = str(threads)
    env["PYTHONUNBUFFERED"] = "1"
    env["MORLBENCH_PARENT_PID"] = str(os.getpid())
    if extra:
        env.update(extra)
    return env
