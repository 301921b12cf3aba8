"""What a manifest records about the code and the machine: git state, package versions, time."""

from __future__ import annotations

import platform
import subprocess
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from morlbench import __version__


def _git_info() -> dict[str, Any]:
    src = Path(__file__).resolve().parents[2]  # the checkout holding morlbench/runner/
    try:
        sha = subprocess.run(
            ["git", "-C", str(src), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()
        dirty = bool(
            subprocess.run(
                ["git", "-C", str(src), "status", "--porcelain", "--untracked-files=no"],
                capture_output=True, text=True, timeout=5, check=True,
            ).stdout.strip()
        )
        return {"sha": sha, "dirty": dirty}
    except (OSError, subprocess.SubprocessError):
        return {"sha": None, "dirty": None}


def _versions() -> dict[str, str | None]:
    from importlib import metadata

    out: dict[str, str | None] = {"python": platform.python_version(), "morlbench": __version__}
    for pkg in ("torch", "numpy", "gymnasium", "mo-gymnasium", "mujoco", "pandas", "pyarrow"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    try:  # the reference extra (ref-* algorithms), only where installed
        out["morl-baselines"] = metadata.version("morl-baselines")
    except metadata.PackageNotFoundError:
        pass
    return out


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")
