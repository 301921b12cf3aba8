"""The results store: run folders, manifests, tidy return tables, atomic writes.

The store is the contract between training and reporting (reports read nothing else)::

    <root>/<env>/<algo>/<config-hash>/seed-<k>/
      manifest.json       status, config, budget, seeds, versions, timings (the last write)
      returns.parquet     step, phase (curve|final|grid), pref_id, lambda_1..d, episode, G_1..d,
                          Gdisc_1..d, length
      train_log.parquet   step, wall_s, train/* diagnostics
      checkpoints/        ckpt_<step:012d>.pt (written by morlbench.checkpoint)

Every write goes to a same-directory temporary file whose name starts with a dot (so no
reader's glob ever matches it), is flushed and fsync-ed, then ``os.replace``-d into place.
This module imports no torch.
"""

from __future__ import annotations

import io
import json
import os
import re
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

SCHEMA_VERSION = 1
STATUSES = ("running", "complete", "failed", "diverged", "interrupted")
MANIFEST = "manifest.json"
RETURNS = "returns.parquet"
TRAIN_LOG = "train_log.parquet"
CHECKPOINTS = "checkpoints"
_UMASK = os.umask(0)
os.umask(_UMASK)
_SAFE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._+-]*$")


class StoreError(RuntimeError):
    """A results file is missing, unreadable or does not match the schema."""


# ---------------------------------------------------------------------------- atomic writes


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that readers see the old or the new file, never a part."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o666 & ~_UMASK)  # mkstemp creates 0600; give results the usual mode
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise
    _fsync_dir(path.parent)


def atomic_write_text(path: str | Path, text: str) -> None:
    atomic_write_bytes(path, text.encode("utf-8"))


def atomic_write_json(path: str | Path, obj: Any) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=True, default=_json_default) + "\n")


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def atomic_write_parquet(path: str | Path, frame: pd.DataFrame) -> None:
    buf = io.BytesIO()
    frame.to_parquet(buf, index=False, engine="pyarrow")
    atomic_write_bytes(path, buf.getvalue())


def clean_temp_files(directory: str | Path) -> None:
    """Remove temporaries left by an interrupted write (they are never read)."""
    for tmp in Path(directory).glob(".*.tmp"):
        try:
            tmp.unlink()
        except OSError:
            pass


# ---------------------------------------------------------------------------- run folders


def check_name(name: str, what: str) -> str:
    """A path component that cannot escape the results root."""
    if not _SAFE.match(name) or ".." in name:
        raise ValueError(f"invalid {what} {name!r}: use letters, digits and . _ + - only")
    return name


def run_dir(root: str | Path, env: str, algo: str, config_hash: str, seed: int) -> Path:
    """The deterministic folder of one (env, algo, config, seed) run."""
    root = Path(root)
    path = root / check_name(env, "env name") / check_name(algo, "algorithm name")
    path = path / check_name(config_hash, "config hash") / f"seed-{int(seed)}"
    resolved_root = root.resolve()
    if resolved_root not in path.resolve().parents:
        raise ValueError(f"run folder {path} escapes the results root {root}")
    return path


def read_manifest(run: str | Path) -> dict[str, Any]:
    """The manifest of a run folder; :class:`StoreError` if missing or corrupt."""
    path = Path(run) / MANIFEST
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError as err:
        raise StoreError(f"{path}: no manifest") from err
    except (OSError, ValueError) as err:
        raise StoreError(f"{path}: unreadable manifest ({err})") from err
    if not isinstance(data, dict) or "status" not in data or "schema_version" not in data:
        raise StoreError(f"{path}: not a morlbench manifest")
    if data["schema_version"] > SCHEMA_VERSION:
        raise StoreError(f"{path}: schema version {data['schema_version']} is newer than this morlbench")
    if data["status"] not in STATUSES:
        raise StoreError(f"{path}: unknown status {data['status']!r}")
    return data


def write_manifest(run: str | Path, manifest: dict[str, Any]) -> None:
    manifest = {**manifest, "schema_version": SCHEMA_VERSION}
    atomic_write_json(Path(run) / MANIFEST, manifest)


@dataclass(frozen=True, slots=True)
class RunRecord:
    """One run folder found in the store."""

    path: Path
    env: str
    algo: str
    config_hash: str
    seed: int
    manifest: dict[str, Any] | None
    error: str | None = None

    @property
    def status(self) -> str:
        if self.manifest is None:
            return "corrupt"
        return str(self.manifest["status"])


def iter_runs(root: str | Path) -> Iterator[RunRecord]:
    """Every run folder under ``root`` in sorted order; corrupt manifests come with an error."""
    root = Path(root)
    if not root.exists():
        return
    if not root.is_dir():
        raise StoreError(f"{root}: not a directory")
    for path in sorted(root.glob(f"*/*/*/seed-*/{MANIFEST}")):
        folder = path.parent
        env, algo, chash = folder.parts[-4], folder.parts[-3], folder.parts[-2]
        if env.startswith(("_", ".")):
            continue
        try:
            seed = int(folder.name.removeprefix("seed-"))
        except ValueError:
            continue
        try:
            manifest: dict[str, Any] | None = read_manifest(folder)
            error = None
        except StoreError as err:
            manifest, error = None, str(err)
        yield RunRecord(folder, env, algo, chash, seed, manifest, error)


# ---------------------------------------------------------------------------- return tables

_BASE_COLUMNS = ("step", "phase", "pref_id", "episode", "length")


def returns_frame(
    step: int,
    phase: str,
    prefs: np.ndarray,
    pref_ids: np.ndarray,
    returns: np.ndarray,
    disc_returns: np.ndarray,
    lengths: np.ndarray,
    policy_ids: np.ndarray | None = None,
) -> pd.DataFrame:
    """Tidy rows, one per (λ, episode), of one evaluation.

    Args:
        step: training env step at which the evaluation ran.
        phase: ``"curve"`` (learning-curve set), ``"final"`` (the 500-λ protocol) or ``"grid"``
            (the 21-point grid of a 2-objective env, pref_id = grid index, for front plots).
        prefs: ``(n, d)`` the evaluated preferences.
        pref_ids: ``(n,)`` their row indices in the env's Λ.
        returns, disc_returns: ``(n, E, d)``.
        lengths: ``(n, E)``.
        policy_ids: ``(n,)`` selected policy per λ, or ``None``.
    """
    n, episodes, d = returns.shape
    cols: dict[str, Any] = {
        "step": np.full(n * episodes, step, dtype=np.int64),
        "phase": np.full(n * episodes, phase),
        "pref_id": np.repeat(np.asarray(pref_ids, dtype=np.int32), episodes),
        "episode": np.tile(np.arange(episodes, dtype=np.int32), n),
        "length": lengths.reshape(-1).astype(np.int32),
    }
    for k in range(d):
        cols[f"lambda_{k + 1}"] = np.repeat(prefs[:, k].astype(np.float64), episodes)
    for k in range(d):
        cols[f"G_{k + 1}"] = returns[:, :, k].reshape(-1).astype(np.float64)
    for k in range(d):
        cols[f"Gdisc_{k + 1}"] = disc_returns[:, :, k].reshape(-1).astype(np.float64)
    if policy_ids is not None:
        cols["policy_id"] = np.repeat(np.asarray(policy_ids, dtype=np.int32), episodes)
    return pd.DataFrame(cols)


def reward_dim_of(frame: pd.DataFrame) -> int:
    return sum(1 for c in frame.columns if c.startswith("G_"))


def load_returns(run: str | Path) -> pd.DataFrame:
    """The return table of a run; :class:`StoreError` with one line if unreadable or malformed."""
    path = Path(run) / RETURNS
    try:
        frame = pd.read_parquet(path, engine="pyarrow")
    except FileNotFoundError as err:
        raise StoreError(f"{path}: missing") from err
    except Exception as err:  # pyarrow raises several types for truncated/corrupt files
        raise StoreError(f"{path}: corrupt or truncated ({type(err).__name__}: {str(err)[:120]})") from err
    missing = [c for c in _BASE_COLUMNS if c not in frame.columns]
    d = reward_dim_of(frame)
    if d == 0:
        missing.append("G_1")
    for k in range(1, d + 1):
        for prefix in ("lambda_", "Gdisc_"):
            if f"{prefix}{k}" not in frame.columns:
                missing.append(f"{prefix}{k}")
    if missing:
        raise StoreError(f"{path}: missing columns {', '.join(missing)}")
    return frame


def final_arrays(frame: pd.DataFrame, *, discounted: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(prefs[n, d], returns[n, E, d], pref_ids[n])`` of the final evaluation in ``frame``."""
    return phase_arrays(frame, "final", discounted=discounted)


def phase_arrays(
    frame: pd.DataFrame, phase: str, step: int | None = None, *, discounted: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Arrays of one evaluation (``phase`` at ``step``; the last such step when ``None``)."""
    rows = frame[frame["phase"] == phase]
    if rows.empty:
        raise StoreError(f"no {phase} evaluation rows")
    if step is None:
        step = int(rows["step"].max())
    rows = rows[rows["step"] == step].sort_values(["pref_id", "episode"], kind="stable")
    d = reward_dim_of(frame)
    pref_ids = np.unique(rows["pref_id"].to_numpy())
    episodes = int(rows["episode"].nunique())
    if len(rows) != len(pref_ids) * episodes:
        raise StoreError(f"{phase} evaluation at step {step} is not a full (λ × episode) grid")
    prefix = "Gdisc_" if discounted else "G_"
    g = rows[[f"{prefix}{k + 1}" for k in range(d)]].to_numpy().reshape(len(pref_ids), episodes, d)
    first = rows[rows["episode"] == rows["episode"].min()]
    prefs = first[[f"lambda_{k + 1}" for k in range(d)]].to_numpy()
    return prefs, g, pref_ids
