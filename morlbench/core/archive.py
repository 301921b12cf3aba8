"""The Pareto archive of population and command methods, and their per-λ selection.

Methods that are not preference-conditioned (MORL/D, PGMORL, PCN, SFOLS) keep a set of
candidates, each an id (a policy snapshot, a command) with an estimated value vector v̂ ∈ ℝ^d
from their own evaluation rollouts. :class:`ParetoArchive` keeps the non-dominated ones, as
morl-baselines' ``common/pareto.py::ParetoArchive`` does: a new candidate is appended, then every
entry dominated by another is dropped, and among entries with equal v̂ the oldest stays. At
evaluation time a method maps a preference λ to the archived entry maximising λᵀv̂
(:meth:`ParetoArchive.select`), and reports its id with the returns.

Maximisation throughout: ``q`` dominates ``p`` when ``q >= p`` in every objective and ``q > p``
in at least one. Shapes: ``n`` entries, ``d`` objectives, ``m`` query preferences.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import ArrayLike


def non_dominated_mask(points: ArrayLike) -> np.ndarray:
    """Which rows of ``points (n, d)`` to keep: not dominated by any row, and the first of equal rows.

    Returns:
        ``(n,)`` bool, in input order (the same rows the archive keeps when the points are added
        one by one in that order).
    """
    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2:
        raise ValueError(f"points must be 2-D (n, d), got shape {pts.shape}")
    n = len(pts)
    keep = np.ones(n, dtype=bool)
    for i in range(n):
        weakly = np.all(pts >= pts[i], axis=1)
        strictly = np.any(pts > pts[i], axis=1)
        equal_before = np.all(pts == pts[i], axis=1) & (np.arange(n) < i)
        keep[i] = not np.any(weakly & strictly) and not np.any(equal_before)
    return keep


class ParetoArchive:
    """Non-dominated, distinct (id, v̂, payload) entries, in the order they were added.

    Args:
        reward_dim: ``d``, the length of every value vector.

    The payload is whatever the owner needs to act with an entry (a policy's parameters, a
    command); the archive only stores it and hands it back. :meth:`state_dict` returns the
    payloads as given, so they must be checkpointable (tensors, arrays, dicts, scalars).
    """

    def __init__(self, reward_dim: int) -> None:
        if reward_dim < 1:
            raise ValueError("reward_dim must be at least 1")
        self.reward_dim = int(reward_dim)
        self._ids: list[int] = []
        self._values = np.zeros((0, self.reward_dim), dtype=np.float64)
        self._payloads: list[Any] = []

    def __len__(self) -> int:
        return len(self._ids)

    @property
    def ids(self) -> np.ndarray:
        """``(n,)`` int64 ids, oldest first."""
        return np.asarray(self._ids, dtype=np.int64)

    @property
    def values(self) -> np.ndarray:
        """``(n, d)`` float64 value vectors v̂ (a copy), row-aligned with :attr:`ids`."""
        return self._values.copy()

    def payload(self, entry_id: int) -> Any:
        """The payload stored with ``entry_id``; ``KeyError`` if it is not archived."""
        try:
            return self._payloads[self._ids.index(int(entry_id))]
        except ValueError:
            raise KeyError(f"no archived entry with id {entry_id}") from None

    def add(self, entry_id: int, value: ArrayLike, payload: Any = None) -> bool:
        """Offer a candidate; return whether it is kept.

        It is rejected when an archived entry weakly dominates it (dominates it, or has the same
        v̂). Otherwise it is appended and every entry it dominates is dropped.

        Raises:
            ValueError: ``value`` is not a finite vector of length ``d``, or ``entry_id`` is
                already archived.
        """
        v = np.asarray(value, dtype=np.float64).reshape(-1)
        if v.shape != (self.reward_dim,):
            raise ValueError(f"value must have length {self.reward_dim}, got shape {np.shape(value)}")
        if not np.isfinite(v).all():
            raise ValueError(f"value must be finite, got {v.tolist()}")
        if int(entry_id) in self._ids:
            raise ValueError(f"entry id {entry_id} is already archived")
        if len(self._ids) and np.any(np.all(self._values >= v, axis=1)):
            return False
        survivors = ~np.all(v >= self._values, axis=1)  # v >= row everywhere and v != row: dominated
        self._ids = [i for i, s in zip(self._ids, survivors, strict=True) if s] + [int(entry_id)]
        self._payloads = [p for p, s in zip(self._payloads, survivors, strict=True) if s] + [payload]
        self._values = np.vstack([self._values[survivors], v[None]])
        return True

    def select(self, prefs: ArrayLike) -> np.ndarray:
        """Row index (into :attr:`ids`) of the entry maximising λᵀv̂ for each preference.

        Args:
            prefs: ``(m, d)`` preferences (or one ``(d,)`` preference).

        Returns:
            ``(m,)`` int64 indices; ties go to the oldest entry.

        Raises:
            ValueError: the archive is empty, or the preferences have the wrong length.
        """
        if not self._ids:
            raise ValueError("cannot select from an empty archive")
        lam = np.asarray(prefs, dtype=np.float64)
        lam = lam.reshape(1, -1) if lam.ndim == 1 else lam
        if lam.ndim != 2 or lam.shape[1] != self.reward_dim:
            raise ValueError(f"prefs must have shape (m, {self.reward_dim}), got {np.shape(prefs)}")
        return np.argmax(lam @ self._values.T, axis=1).astype(np.int64)

    def select_ids(self, prefs: ArrayLike) -> np.ndarray:
        """``(m,)`` ids of the entries :meth:`select` picks."""
        return self.ids[self.select(prefs)]

    def state_dict(self) -> dict[str, Any]:
        """Ids, values and payloads (the payload objects themselves, not copies)."""
        return {"reward_dim": self.reward_dim, "ids": self.ids, "values": self.values,
                "payloads": list(self._payloads)}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if int(state["reward_dim"]) != self.reward_dim:
            raise ValueError(f"checkpointed archive has d = {state['reward_dim']}, this one {self.reward_dim}")
        ids = [int(i) for i in np.asarray(state["ids"]).reshape(-1)]
        values = np.asarray(state["values"], dtype=np.float64).reshape(len(ids), self.reward_dim)
        payloads = list(state["payloads"])
        if len(payloads) != len(ids):
            raise ValueError(f"checkpointed archive has {len(ids)} ids but {len(payloads)} payloads")
        self._ids, self._values, self._payloads = ids, values.copy(), payloads
