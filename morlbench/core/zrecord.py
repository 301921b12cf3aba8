"""A uniform subsample of the latent vectors z an FB-family algorithm uses in training.

The MORL-FB paper visualises "the z vectors used throughout training" with t-SNE (its z-distribution
figures). :class:`ZReservoir` keeps a uniform sample of at most ``capacity`` of them by reservoir
sampling (Vitter's Algorithm R: the t-th vector offered, counting from 0, replaces a random slot with
probability capacity / (t + 1) once the reservoir is full), each with the env step it was drawn at and
its kind. Its draws come from a stream of its own, so recording never changes what the algorithm
trains; its state is part of the algorithm's checkpoint, so a resumed run keeps the sample an
uninterrupted run keeps.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
import torch

from morlbench.core.seeding import SeedBundle
from morlbench.core.weights import constrained_set, simplex_grid

#: Kinds of recorded z: a rollout z drawn during warm-up (before the first update), a rollout z drawn
#: after it, a z of a gradient step (one per batch, or one per batch row).
WARMUP, ROLLOUT, UPDATE = 0, 1, 2
KIND_NAMES = {WARMUP: "warm-up rollout", ROLLOUT: "rollout", UPDATE: "update"}


class ZReservoir:
    """Reservoir sample of the z offered to :meth:`add`; ``capacity`` 0 records nothing."""

    def __init__(self, capacity: int, z_dim: int, rng: np.random.Generator) -> None:
        if capacity < 0:
            raise ValueError(f"record_z must be >= 0, got {capacity}")
        self.capacity, self.z_dim, self.rng = int(capacity), int(z_dim), rng
        self.z = np.zeros((self.capacity, self.z_dim), dtype=np.float32)
        self.step = np.zeros(self.capacity, dtype=np.int64)
        self.kind = np.zeros(self.capacity, dtype=np.int8)
        self.seen = 0

    @property
    def on(self) -> bool:
        return self.capacity > 0

    def __len__(self) -> int:
        return min(self.seen, self.capacity)

    def add(self, z: torch.Tensor | np.ndarray, step: int, kind: int) -> None:
        """Offer ``z`` (``(m, d_z)`` or ``(d_z,)``), drawn at env step ``step``, in row order."""
        if not self.on:
            return
        rows = z.detach().float().cpu().numpy() if isinstance(z, torch.Tensor) else np.asarray(z, np.float32)
        rows = rows.reshape(-1, self.z_dim)
        t = self.seen + np.arange(len(rows), dtype=np.int64)  # the 0-based index of each offered row
        slots = t.copy()
        full = t >= self.capacity
        if full.any():
            slots[full] = self.rng.integers(0, t[full] + 1)
        keep = np.flatnonzero(slots < self.capacity)
        if len(keep):
            # Rows offered later overwrite earlier ones in the same slot (Algorithm R run row by row):
            # keep the last row per slot.
            rev = keep[::-1]
            _, first = np.unique(slots[rev], return_index=True)
            keep = rev[first]
            self.z[slots[keep]] = rows[keep]
            self.step[slots[keep]] = step
            self.kind[slots[keep]] = kind
        self.seen += len(rows)

    def arrays(self) -> dict[str, np.ndarray]:
        """The sample for the run's ``artifacts/z.npz``: ``z (n, d_z)``, ``step (n,)``, ``kind (n,)``
        in slot order, ``seen`` (how many z were offered) and ``capacity``."""
        n = len(self)
        return {"z": self.z[:n].copy(), "step": self.step[:n].copy(), "kind": self.kind[:n].copy(),
                "seen": np.asarray(self.seen, dtype=np.int64), "capacity": np.asarray(self.capacity, dtype=np.int64)}

    def state_dict(self) -> dict[str, Any]:
        n = len(self)
        return {"z": self.z[:n].copy(), "step": self.step[:n].copy(), "kind": self.kind[:n].copy(),
                "seen": self.seen, "rng": self.rng.bit_generator.state}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        n = len(state["step"])
        if n > self.capacity:
            raise ValueError(f"checkpoint holds {n} recorded z, record_z is {self.capacity}")
        self.z[:n], self.step[:n], self.kind[:n] = state["z"], state["step"], state["kind"]
        self.seen = int(state["seen"])
        self.rng.bit_generator.state = state["rng"]


def probe_prefs(d: int) -> np.ndarray:
    """The λ whose test-time z the artifact also holds (the paper's t-SNE with preference points):
    the simplex grid in steps of 1/4 for d ≤ 3 (5 or 15 points), else the vertices and the centre."""
    return simplex_grid(d, 4).astype(np.float32) if d <= 3 else constrained_set(d).astype(np.float32)


@torch.no_grad()
def z_artifact(rec: ZReservoir, infer: Callable[[np.random.Generator, np.ndarray], torch.Tensor | None],
               reward_dim: int, seeds: SeedBundle, step: int) -> dict[str, dict[str, np.ndarray]]:
    """``{"z": arrays}`` for ``Algorithm.artifacts()`` (``{}`` when recording is off): the reservoir
    (:meth:`ZReservoir.arrays`) plus ``probe_prefs`` (``(k, d)``), ``probe_z`` (``(k, d_z)``, the
    test-time z of each, inferred by ``infer(rng, λ)`` from the current networks and buffer, each λ
    from its own stream ``("z-record-probe", k)``) and ``probe_step``; no probes while ``infer`` has
    nothing to infer from. Reads the networks only: training is unchanged."""
    if not rec.on:
        return {}
    out = rec.arrays()
    prefs = probe_prefs(reward_dim)
    zs = [infer(seeds.numpy("z-record-probe", k), p) for k, p in enumerate(prefs)]
    if all(z is not None for z in zs):
        out["probe_prefs"] = prefs
        out["probe_z"] = torch.stack([z.detach().float().cpu() for z in zs if z is not None]).numpy()
        out["probe_step"] = np.asarray(step, dtype=np.int64)
    return {"z": out}
