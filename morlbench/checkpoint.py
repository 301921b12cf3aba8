"""Checkpoints: atomic, rotated, and loaded without arbitrary code execution.

A checkpoint is a tree of dicts, lists, tuples, python scalars, strings, numpy arrays and
torch tensors. Numpy arrays are stored as tensors with a tag, so the file loads with
``torch.load(weights_only=True)``: no pickle of arbitrary classes, no code execution.
Files are ``ckpt_<step:012d>.pt``; the newest ``keep`` loadable ones are kept. Loading falls
back to the previous file when the newest is corrupt, and moves the corrupt one aside as
``ckpt_<step>.pt.corrupt`` (kept for inspection, never loaded, never counted); it never
silently starts from scratch: when no file loads, nothing is moved and loading fails.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import torch

from morlbench.results import atomic_write_bytes

_NAME = re.compile(r"^ckpt_(\d{12})\.pt$")
_ND = "__ndarray__"
#: Suffix of a checkpoint moved aside because it does not load.
CORRUPT = ".corrupt"


class CheckpointError(RuntimeError):
    """No loadable checkpoint where one was required."""


def _encode(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind in "biuf" and obj.dtype != np.uint64:
            return {_ND: torch.from_numpy(np.ascontiguousarray(obj)).clone(), "dtype": obj.dtype.str}
        return {_ND: obj.tolist(), "dtype": obj.dtype.str, "shape": list(obj.shape)}
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, dict):
        return {k: _encode(v) for k, v in obj.items()}
    if isinstance(obj, tuple):
        return tuple(_encode(v) for v in obj)
    if isinstance(obj, list):
        return [_encode(v) for v in obj]
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu()
    return obj


def _decode(obj: Any) -> Any:
    if isinstance(obj, dict):
        if _ND in obj:
            value, dtype = obj[_ND], np.dtype(obj["dtype"])
            if isinstance(value, torch.Tensor):
                return value.numpy().astype(dtype, copy=False)
            return np.asarray(value, dtype=dtype).reshape(obj["shape"])
        return {k: _decode(v) for k, v in obj.items()}
    if isinstance(obj, tuple):
        return tuple(_decode(v) for v in obj)
    if isinstance(obj, list):
        return [_decode(v) for v in obj]
    return obj


def dumps(tree: Any) -> bytes:
    buf = io.BytesIO()
    torch.save(_encode(tree), buf)
    return buf.getvalue()


def loads(data: bytes) -> Any:
    return _decode(torch.load(io.BytesIO(data), map_location="cpu", weights_only=True))


def save_file(path: str | Path, tree: Any) -> None:
    atomic_write_bytes(path, dumps(tree))


def load_file(path: str | Path) -> Any:
    return loads(Path(path).read_bytes())


class CheckpointDir:
    """The rotated checkpoints of one run."""

    def __init__(self, path: str | Path, keep: int = 2) -> None:
        self.path = Path(path)
        self.keep = max(2, int(keep))

    def steps(self) -> list[int]:
        """Steps of the checkpoint files present, ascending."""
        if not self.path.exists():
            return []
        found = []
        for f in self.path.iterdir():
            m = _NAME.match(f.name)
            if m:
                found.append(int(m.group(1)))
        return sorted(found)

    def file(self, step: int) -> Path:
        return self.path / f"ckpt_{step:012d}.pt"

    def save(self, step: int, tree: Any) -> Path:
        """Write the checkpoint of ``step`` atomically, then keep the newest ``keep`` sound ones.

        A file that is not even a whole checkpoint archive (truncated, overwritten) is moved
        aside as ``.corrupt`` and does not count: rotation never deletes a good checkpoint
        while it keeps a broken one. (The quick check reads the archive's directory, not the
        whole file; :meth:`load_latest` moves aside what fails to load in full.)
        """
        target = self.file(step)
        save_file(target, tree)
        kept = 0
        for old in reversed(self.steps()):
            if old != step and not _sound(self.file(old)):
                self.quarantine(old)
                continue
            kept += 1
            if kept > self.keep:
                with contextlib.suppress(OSError):
                    self.file(old).unlink()
        return target

    def quarantine(self, step: int) -> Path | None:
        """Move the checkpoint of ``step`` aside as ``ckpt_<step>.pt.corrupt``; its new path."""
        src = self.file(step)
        dst = src.with_name(src.name + CORRUPT)
        try:
            os.replace(src, dst)
        except OSError:
            return None
        return dst

    def load_latest(self, *, quarantine: bool = True) -> tuple[int, Any, list[str]] | None:
        """``(step, tree, problems)`` of the newest loadable checkpoint, or ``None`` if none exist.

        ``problems`` lists the newer files that could not be loaded and were skipped; with
        ``quarantine`` they are moved aside as ``.corrupt`` (only when an older file loads:
        with no loadable file at all nothing moves, so the error stays until someone looks).

        Raises:
            CheckpointError: files exist but none loads.
        """
        steps = self.steps()
        if not steps:
            return None
        problems = []
        bad: list[int] = []
        for step in reversed(steps):
            try:
                tree = load_file(self.file(step))
            except Exception as err:  # a truncated zip raises several types
                problems.append(f"{self.file(step).name}: {type(err).__name__}: {str(err)[:100]}")
                bad.append(step)
                continue
            if quarantine:
                for i, old in enumerate(bad):
                    moved = self.quarantine(old)
                    if moved is not None:
                        problems[i] += f" (moved aside as {moved.name})"
            return step, tree, problems
        raise CheckpointError("no loadable checkpoint: " + "; ".join(problems))


def _sound(path: Path) -> bool:
    """A whole checkpoint archive: ``torch.save``'s zip with its directory and data record."""
    try:
        with zipfile.ZipFile(path) as zf:
            return any(name.endswith("/data.pkl") for name in zf.namelist())
    except (OSError, zipfile.BadZipFile, ValueError):
        return False
