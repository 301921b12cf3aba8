"""Prioritized replay: a sum tree over the seeded ring buffer of ``core/buffers.py``.

As in morl-baselines' ``PrioritizedReplayBuffer``: transitions are drawn with probability proportional to their stored
priority; a new transition gets the running maximum priority; there are **no
importance-sampling weights** (no β) in any of the baselines that use it (Envelope, GPI-LS/PD,
SFOLS-reacher). The algorithm computes the priority itself, with its own rule and exponent α:
:func:`offset_priority` is Envelope's ``(|wᵀδ| + c)^α``, :func:`clipped_priority` is GPI-LS/PD's
``max(|wᵀδ|, min_p)^α``.

Every internal node of the tree is recomputed as the sum of its two children (never adjusted
by differences), so the tree is a pure function of its leaves: a checkpoint stores the leaves
and rebuilding gives the same tree bit for bit.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from morlbench.core.buffers import ReplayBuffer


class SumTree:
    """Binary sum tree over ``capacity`` non-negative leaves, with batched updates and search.

    Node 1 is the root, node ``i`` has children ``2i`` and ``2i + 1``; leaf ``j`` is node
    ``offset + j`` with ``offset`` the smallest power of two ≥ ``capacity``.
    """

    def __init__(self, capacity: int) -> None:
        if capacity <= 0:
            raise ValueError("capacity must be positive")
        self.capacity = int(capacity)
        self.offset = 1 << max(0, (self.capacity - 1).bit_length())
        self.nodes = np.zeros(2 * self.offset, dtype=np.float64)

    @property
    def total(self) -> float:
        """Sum of all leaves."""
        return float(self.nodes[1])

    @property
    def leaves(self) -> np.ndarray:
        """View of the ``capacity`` leaf values."""
        return self.nodes[self.offset : self.offset + self.capacity]

    def update(self, idx: np.ndarray, values: np.ndarray) -> None:
        """Set leaves ``idx`` to ``values`` (for a repeated index the last value wins)."""
        idx = np.asarray(idx, dtype=np.int64).reshape(-1)
        values = np.broadcast_to(np.asarray(values, dtype=np.float64), idx.shape)
        if idx.size == 0:
            return
        if (idx < 0).any() or (idx >= self.capacity).any():
            raise IndexError("sum-tree index out of range")
        if (values < 0).any() or not np.isfinite(values).all():
            raise ValueError("priorities must be finite and non-negative")
        nodes = self.nodes
        if idx.size == 1:  # the per-step insert: a scalar walk to the root
            i = int(idx[0]) + self.offset
            nodes[i] = values[0]
            while i > 1:
                i >>= 1
                nodes[i] = nodes[2 * i] + nodes[2 * i + 1]
            return
        if np.unique(idx).size < idx.size:  # keep the last value of a repeated index
            rev_first = np.unique(idx[::-1], return_index=True)[1]
            keep = idx.size - 1 - rev_first
            idx, values = idx[keep], values[keep]
        node = idx + self.offset
        nodes[node] = values
        while node[0] > 1:
            # Repeated parents are written twice with the same value: their children are final.
            node = node >> 1
            nodes[node] = nodes[2 * node] + nodes[2 * node + 1]

    def rebuild(self) -> None:
        """Recompute every internal node from the leaves."""
        level = self.offset
        while level > 1:
            parents = np.arange(level // 2, level)
            self.nodes[parents] = self.nodes[2 * parents] + self.nodes[2 * parents + 1]
            level //= 2

    def find(self, mass: np.ndarray) -> np.ndarray:
        """Leaf index ``j`` with ``cumsum[j-1] ≤ mass < cumsum[j]``, for each ``mass`` in ``[0, total)``."""
        mass = np.array(mass, dtype=np.float64, copy=True).reshape(-1)
        node = np.ones(mass.shape, dtype=np.int64)
        for _ in range(self.offset.bit_length() - 1):
            left = self.nodes[2 * node]
            right = mass >= left
            mass -= left * right
            node = 2 * node + right
        leaf = node - self.offset
        # Rounding can push a search past the last positive leaf: step back onto one.
        bad = (leaf >= self.capacity) | (self.nodes[node] <= 0)
        if bad.any():
            positive = np.flatnonzero(self.leaves > 0)
            if positive.size == 0:
                raise ValueError("cannot sample from a sum tree whose leaves are all zero")
            pos = np.searchsorted(positive, leaf[bad], side="right") - 1
            leaf[bad] = positive[np.maximum(pos, 0)]
        return leaf


def offset_priority(td: np.ndarray, offset: float, alpha: float) -> np.ndarray:
    """Envelope's priority ``(|td| + offset)^α`` (morl-baselines ``envelope.py``)."""
    return (np.abs(np.asarray(td, dtype=np.float64)) + offset) ** alpha


def clipped_priority(td: np.ndarray, min_priority: float, alpha: float) -> np.ndarray:
    """GPI-LS/PD's priority ``max(|td|, min_p)^α`` (morl-baselines ``gpi_pd.py``)."""
    return np.maximum(np.abs(np.asarray(td, dtype=np.float64)), min_priority) ** alpha


class PrioritizedReplayBuffer(ReplayBuffer):
    """:class:`~morlbench.core.buffers.ReplayBuffer` with proportional, seeded sampling.

    ``indices(n)`` draws ``n`` indices i.i.d. with probability ``p_i / Σ p`` (masses uniform in
    ``[0, Σ p)`` from the buffer's own generator, then a tree search); ``get(idx)`` returns the
    transitions, and the learner reports new priorities with :meth:`update_priorities`. A new
    transition gets :attr:`max_priority`, the largest priority stored so far (initially
    ``initial_priority``). Overwritten slots of the ring take the new transition's priority.

    Args:
        initial_priority: :attr:`max_priority` before the first update (positive).
        Other arguments: as :class:`~morlbench.core.buffers.ReplayBuffer`.
    """

    def __init__(
        self,
        capacity: int,
        obs_shape: tuple[int, ...],
        action_shape: tuple[int, ...],
        reward_dim: int,
        rng: np.random.Generator,
        *,
        pref_dim: int | None = None,
        action_dtype: Any = np.float32,
        initial_priority: float = 1.0,
    ) -> None:
        super().__init__(
            capacity, obs_shape, action_shape, reward_dim, rng, pref_dim=pref_dim, action_dtype=action_dtype
        )
        if not initial_priority > 0:
            raise ValueError("initial_priority must be positive")
        self.tree = SumTree(self.capacity)
        self.max_priority = float(initial_priority)

    def add(
        self,
        obs: np.ndarray,
        action: Any,
        reward: np.ndarray,
        next_obs: np.ndarray,
        terminated: bool | np.ndarray,
        pref: np.ndarray | None = None,
    ) -> None:
        """Add one transition (or a batch when ``reward`` is 2-D) with the running max priority."""
        n = 1 if np.ndim(reward) == 1 else len(reward)
        idx = (self.ptr + np.arange(n)) % self.capacity
        super().add(obs, action, reward, next_obs, terminated, pref)
        self.tree.update(idx, np.full(n, self.max_priority))

    def indices(self, n: int) -> np.ndarray:
        """``n`` indices drawn with replacement, proportionally to their priorities."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty buffer")
        mass = self.rng.uniform(0.0, self.tree.total, size=n)
        return self.tree.find(mass)

    def update_priorities(self, idx: np.ndarray, priorities: np.ndarray) -> None:
        """Store new (already exponentiated) priorities for ``idx``; raises the running max."""
        priorities = np.asarray(priorities, dtype=np.float64).reshape(-1)
        idx = np.asarray(idx, dtype=np.int64).reshape(-1)
        if idx.shape != priorities.shape:
            raise ValueError(f"{idx.size} indices but {priorities.size} priorities")
        if idx.size and ((idx >= self.size).any() or (idx < 0).any()):
            raise IndexError("priority update for a slot that holds no transition")
        self.tree.update(idx, priorities)
        if priorities.size:
            self.max_priority = max(self.max_priority, float(priorities.max()))

    def priorities(self) -> np.ndarray:
        """Copy of the stored priorities of the filled slots, ``(size,)``."""
        return self.tree.leaves[: self.size].copy()

    def state_dict(self) -> dict[str, Any]:
        """The base buffer's state plus the leaf priorities and the running max."""
        state = super().state_dict()
        state["priorities"] = self.priorities()
        state["max_priority"] = self.max_priority
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        super().load_state_dict(state)
        self.tree.nodes[:] = 0.0
        self.tree.leaves[: self.size] = np.asarray(state["priorities"], dtype=np.float64)
        self.tree.rebuild()
        self.max_priority = float(state["max_priority"])
