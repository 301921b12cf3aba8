"""Command scales of return-conditioned policies (PCN and its reference adapter).

PCN conditions its policy on a desired return and horizon, clipped to an upper bound and multiplied by
a scaling vector before they enter the network. Both come from the env spec unless a config sets them
(the reference implementation's 100 for every objective clips every MuJoCo command, which is why the
spec's per-objective bounds are used instead).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from morlbench.core.protocol import EnvInfo


def max_return(info: EnvInfo, override: Sequence[float] | None = None) -> np.ndarray:
    """``(d,)`` float32 upper bound of every objective's return-to-go: ``override``, else the spec's
    ``max_return``, else ``inf``.

    Raises:
        ValueError: ``override`` (or the spec) has another length than the number of objectives.
    """
    d = info.reward_dim
    value = override if override is not None else info.max_return
    if value is None:
        return np.full(d, np.inf, dtype=np.float32)
    if len(value) != d:
        raise ValueError(f"max_return has {len(value)} values, {info.name} has {d} objectives")
    return np.asarray(value, dtype=np.float32)


def scaling(info: EnvInfo, override: Sequence[float] | None = None) -> np.ndarray:
    """``(d + 1,)`` float32 multipliers of (desired return, desired horizon): ``override``, else 1 / the
    spec's return scale per objective (1 / the time limit where the spec has none) and 1 / the time limit.

    Raises:
        ValueError: ``override`` has another length than d + 1.
    """
    d, horizon = info.reward_dim, float(info.max_episode_steps)
    if override is not None:
        if len(override) != d + 1:
            raise ValueError(f"scaling_factor needs d + 1 = {d + 1} values (returns, then the horizon), "
                             f"got {len(override)}")
        return np.asarray(override, dtype=np.float32)
    scale = info.return_scale if info.return_scale is not None else (horizon,) * d
    return np.asarray([1.0 / s for s in scale] + [1.0 / horizon], dtype=np.float32)


def continue_rows(rows: dict[str, Any] | None, desired: np.ndarray, horizon: np.ndarray, n: int) -> dict[str, Any]:
    """The command of each of ``n`` evaluation rows for this step, and the record of them for the next.

    ``desired`` / ``horizon`` hold each row's starting command (that of its λ); rows whose episode is
    under way (``rows`` from :func:`observed_rows`, when it reported on these same ``n`` rows) continue with
    their updated commands instead — ``desired`` and ``horizon`` are changed in place.
    """
    if rows is not None and rows["observed"] and len(rows["fresh"]) == n:
        going = ~rows["fresh"]
        desired[going], horizon[going] = rows["return"][going], rows["horizon"][going]
    return {"return": desired, "horizon": horizon, "fresh": np.zeros(n, dtype=bool), "observed": False}


def observed_rows(rows: dict[str, Any] | None, rewards: np.ndarray, ended: np.ndarray, kept: np.ndarray,
                  max_return: np.ndarray) -> dict[str, Any] | None:
    """The rows' commands after a step (R̂ ← min(R̂ − r, max_return), ĥ ← max(ĥ − 1, 1)), with the rows
    whose episode ended marked fresh and the rows the evaluator dropped removed; None when ``rows`` does
    not describe these rows."""
    if rows is None or len(rows["fresh"]) != len(rewards):
        return None
    r = np.asarray(rewards, dtype=np.float32).reshape(len(rewards), -1)
    desired = np.minimum(rows["return"] - r, max_return).astype(np.float32)
    horizon = np.maximum(rows["horizon"] - 1.0, 1.0).astype(np.float32)
    kept = np.asarray(kept, dtype=bool)
    return {"return": desired[kept], "horizon": horizon[kept], "fresh": np.asarray(ended, dtype=bool)[kept],
            "observed": True}
