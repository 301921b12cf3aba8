"""Linear support: corner weights, the optimistic bound, and the OLS bookkeeping.

Shared by SFOLS (optimistic linear support, Roijers's thesis §3.3 as the official SFOLS code runs
it) and GPI-LS / GPI-PD (GPI linear support, Alegre et al., AAMAS 2023, as morl-baselines'
``multi_policy/linear_support/linear_support.py`` runs it). Everything uses scipy only:

- :func:`corner_weights`: the corner weights of a set of value vectors V₁..Vₙ ∈ ℝ^d, i.e. the
  w-parts of the vertices of the polyhedron {(w, v) : w ∈ Δ^d, wᵀVᵢ ≤ v for all i} (the points
  where the upper envelope max_i wᵀVᵢ bends, simplex corners included), by
  ``scipy.spatial.HalfspaceIntersection`` (morl-baselines enumerates the same vertices with
  pycddlib);
- :func:`optimistic_bound`: the optimistic LP of OLS, max wᵀv s.t. W_visited v ≤ V*, with V*_k the
  best scalarised value found so far at visited weight w_k, by ``scipy.optimize.linprog``
  (+∞ when unbounded; morl-baselines and the official code solve it with cvxpy);
- :class:`LinearSupport`: the queue of corner weights with priorities, the convex coverage set
  (CCS) of value vectors with the weight each was found at, and the CCS maintenance rules of the
  two references (``rule = "sfols"`` or ``"morl-baselines"``, below).

Typical OLS loop (SFOLS)::

    ls = LinearSupport(d, epsilon=0.01)
    w = ls.next_weight()                   # the extremum weights first (priority +inf)
    while w is not None:
        value = learn_and_evaluate(w)      # (d,) value vector of the policy trained for w
        result = ls.add_solution(value, w) # result.kept, result.removed: which policies to drop
        ls.refresh_ols_queue()             # every corner of the new CCS with its OLS priority
        w = ls.next_weight()

GPI-LS replaces :meth:`LinearSupport.refresh_ols_queue` by its own priorities:
``corners = ls.corner_weights()``, evaluate the GPI policy at each, then
``ls.set_queue(corners, [ls.gpi_ls_priority(c, gpi_values) for c in corners], skip_visited=False)``.

Shapes: ``n`` value vectors, ``d`` objectives, ``m`` weights. Values and weights are float64.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import linprog
from scipy.spatial import HalfspaceIntersection, QhullError

Rule = Literal["sfols", "morl-baselines"]

#: Two weights closer than this (max-norm) are the same weight.
WEIGHT_TOL = 1e-8


def extrema_weights(d: int) -> np.ndarray:
    """The ``d`` corners e_1..e_d of the simplex, ``(d, d)``."""
    return np.eye(int(d))


def _as_values(values: ArrayLike) -> np.ndarray:
    v = np.asarray(values, dtype=np.float64)
    if v.ndim != 2 or v.shape[0] == 0 or v.shape[1] == 0:
        raise ValueError(f"values must be a non-empty (n, d) array, got shape {v.shape}")
    if not np.isfinite(v).all():
        raise ValueError("values must be finite")
    return v


def upper_envelope(values: ArrayLike, weights: ArrayLike) -> np.ndarray:
    """max_i wᵀVᵢ for each weight: ``values (n, d)``, ``weights (m, d)`` → ``(m,)``."""
    v = _as_values(values)
    w = np.asarray(weights, dtype=np.float64).reshape(-1, v.shape[1])
    return (w @ v.T).max(axis=1)


def _unique_rows(x: np.ndarray, tol: float) -> np.ndarray:
    """Rows of ``x`` with near-duplicates (max-norm ≤ tol) removed, first occurrence kept, input order."""
    keep: list[np.ndarray] = []
    for row in x:
        if not any(np.max(np.abs(row - k)) <= tol for k in keep):
            keep.append(row)
    return np.asarray(keep).reshape(-1, x.shape[1])


def corner_weights(values: ArrayLike) -> np.ndarray:
    """Corner weights of the upper envelope of ``values``, ``(m, d)``, sorted lexicographically.

    The vertices of {(w, v) : w ∈ Δ^d, wᵀVᵢ ≤ v ∀i} projected on w: the simplex corners and
    every weight where at least d independent constraints (envelope facets wᵀVᵢ = v or simplex
    faces w_j = 0) meet. Duplicate and dominated value vectors are allowed (they add nothing);
    a single vector gives the simplex corners; d = 1 gives ``[[1.0]]``.

    Method: w_d is eliminated (w_d = 1 − Σ_{j<d} w_j), the values are rescaled to [0, 1] (an
    affine change that leaves the corners unchanged because Σ w = 1), the polyhedron is closed
    by the cap v ≤ 2 and ``HalfspaceIntersection`` enumerates its vertices from the interior
    point (1/d, …, 1/d, 1.5); vertices on the cap are dropped.

    Args:
        values: ``(n, d)`` value vectors, n ≥ 1.
    """
    v = _as_values(values)
    d = v.shape[1]
    if d == 1:
        return np.ones((1, 1))
    lo, hi = float(v.min()), float(v.max())
    u = (v - lo) / (hi - lo) if hi > lo else np.zeros_like(v)
    u = _unique_rows(u, 1e-12)
    k = d - 1
    # Halfspaces A x + b <= 0 over x = (w_1..w_{d-1}, v), scipy's [A | b] layout.
    envelope = np.hstack([u[:, :k] - u[:, k:], -np.ones((len(u), 1)), u[:, k:]])
    nonneg = np.hstack([-np.eye(k), np.zeros((k, 2))])
    simplex = np.hstack([np.ones((1, k)), np.zeros((1, 1)), -np.ones((1, 1))])
    cap = np.hstack([np.zeros((1, k)), np.ones((1, 1)), -2.0 * np.ones((1, 1))])
    halfspaces = np.vstack([envelope, nonneg, simplex, cap])
    interior = np.concatenate([np.full(k, 1.0 / d), [1.5]])
    try:
        points = HalfspaceIntersection(halfspaces, interior).intersections
    except QhullError:  # a precision failure on a degenerate input: retry with joggled input
        points = HalfspaceIntersection(halfspaces, interior, qhull_options="QJ").intersections
    points = points[points[:, k] < 1.75]  # drop the vertices on the cap v = 2
    w = np.hstack([points[:, :k], 1.0 - points[:, :k].sum(axis=1, keepdims=True)])
    w = np.clip(w, 0.0, 1.0)
    w /= w.sum(axis=1, keepdims=True)
    w[np.abs(w) < 1e-12] = 0.0
    w = _unique_rows(w, 1e-7)
    return w[np.lexsort(w.T[::-1])]


def optimistic_bound(weight: ArrayLike, visited: ArrayLike, best: ArrayLike) -> float:
    """The optimistic LP of OLS: max wᵀv over v ∈ ℝ^d s.t. W v ≤ b.

    Args:
        weight: ``(d,)`` the corner weight w.
        visited: ``(k, d)`` visited weights W (k ≥ 0).
        best: ``(k,)`` b_k = the best scalarised value found at visited weight k.

    Returns:
        the bound, ``+inf`` when the LP is unbounded (no visited weight constrains w's direction);
        the constraints are assumed feasible (every CCS value satisfies them).
    """
    w = np.asarray(weight, dtype=np.float64).reshape(-1)
    a = np.asarray(visited, dtype=np.float64).reshape(-1, len(w))
    b = np.asarray(best, dtype=np.float64).reshape(-1)
    if len(a) == 0:
        return float("inf")
    res = linprog(-w, A_ub=a, b_ub=b, bounds=[(None, None)] * len(w), method="highs")
    if res.status == 0:
        return float(-res.fun)
    if res.status in (2, 3):  # unbounded (HiGHS may report "infeasible or unbounded")
        return float("inf")
    raise RuntimeError(f"optimistic LP failed: {res.message}")


@dataclass(frozen=True, slots=True)
class Added:
    """What :meth:`LinearSupport.add_solution` did.

    Attributes:
        kept: the new value entered the CCS (appended last).
        removed: indices, ascending, into the CCS **as it was before the call**, of the values
            that were removed as obsolete (their policies can be dropped).
    """

    kept: bool
    removed: tuple[int, ...]


class LinearSupport:
    """The OLS / GPI-LS state: queue of (priority, corner weight), CCS, weight support, visited weights.

    The queue starts with the simplex corners at priority +∞ (in order e_1, …, e_d). Queue
    refreshes recompute **every** corner weight of the current CCS and its priority (as
    morl-baselines' ``next_weight`` does); ties in priority keep the simplex corners first, then
    the lexicographic order of :func:`corner_weights`.

    CCS maintenance, ``rule``:

    - ``"sfols"`` (LucasAlegre/sfols ``rl/successor_features/ols.py``): a new value is rejected when
      a CCS value is strictly greater in every objective, or equal to it (``np.allclose``);
      otherwise every CCS value V with wᵀvalue ≥ wᵀV at **all** visited weights (the new one
      included) is removed as obsolete, and the value is appended. The queue keeps corners whose
      priority is ``> epsilon``.
    - ``"morl-baselines"`` (``linear_support.py``): a new value is rejected when it is worse than the
      CCS's best at every visited weight; otherwise a CCS value survives only where it is optimal
      at some visited weight and strictly better than the new value there. The queue keeps
      corners whose priority is ``>= epsilon``.

    Args:
        d: number of objectives.
        epsilon: minimum priority of a queued corner weight.
        rule: the CCS maintenance rule (above).
    """

    def __init__(self, d: int, *, epsilon: float = 0.0, rule: Rule = "sfols") -> None:
        if d < 1:
            raise ValueError("d must be at least 1")
        if rule not in ("sfols", "morl-baselines"):
            raise ValueError(f"unknown linear-support rule {rule!r} (valid: sfols, morl-baselines)")
        self.d = int(d)
        self.epsilon = float(epsilon)
        self.rule: Rule = rule
        self.ccs: list[np.ndarray] = []
        """CCS value vectors, in the order they were added."""
        self.support: list[np.ndarray] = []
        """The weight each CCS value was found at (row-aligned with :attr:`ccs`)."""
        self.visited: list[np.ndarray] = []
        """Every weight a solution was added for, in order."""
        self.queue: list[tuple[float, np.ndarray]] = [(float("inf"), w) for w in extrema_weights(self.d)]
        """(priority, weight), highest priority first."""
        self.iteration = 0
        """Number of :meth:`add_solution` calls."""

    # -- queries ------------------------------------------------------------------------------
    @property
    def values(self) -> np.ndarray:
        """``(n, d)`` CCS values (a copy)."""
        return np.asarray(self.ccs, dtype=np.float64).reshape(-1, self.d)

    def ended(self) -> bool:
        """True when the queue is empty."""
        return not self.queue

    def max_scalarised(self, w: ArrayLike) -> float:
        """max_{V ∈ CCS} wᵀV (−∞ while the CCS is empty)."""
        if not self.ccs:
            return float("-inf")
        return float(upper_envelope(self.values, w)[0])

    def corner_weights(self) -> np.ndarray:
        """``(m, d)`` corner weights of the current CCS (the simplex corners while it is empty)."""
        if not self.ccs:
            return extrema_weights(self.d)
        return corner_weights(self.values)

    def ols_priority(self, w: ArrayLike) -> float:
        """OLS priority: the optimistic bound at w minus the CCS's best value at w (+∞ with an empty CCS)."""
        if not self.ccs:
            return float("inf")
        best = [self.max_scalarised(v) for v in self.visited]
        return optimistic_bound(w, np.asarray(self.visited), best) - self.max_scalarised(w)

    def gpi_ls_priority(self, w: ArrayLike, gpi_values: ArrayLike) -> float:
        """GPI-LS priority: max_{v ∈ gpi_values} wᵀv − max_{V ∈ CCS} wᵀV.

        Args:
            w: ``(d,)`` corner weight.
            gpi_values: ``(k, d)`` value vectors of the GPI policy evaluated at the corner weights.
        """
        return float(upper_envelope(gpi_values, w)[0]) - self.max_scalarised(w)

    def was_visited(self, w: ArrayLike) -> bool:
        w = np.asarray(w, dtype=np.float64)
        return any(np.allclose(w, v, rtol=0.0, atol=WEIGHT_TOL) for v in self.visited)

    # -- the queue ------------------------------------------------------------------------------
    def next_weight(self) -> np.ndarray | None:
        """Pop the highest-priority weight; ``None`` when the queue is empty."""
        if not self.queue:
            return None
        return self.queue.pop(0)[1].copy()

    def set_queue(self, weights: ArrayLike, priorities: ArrayLike, *, skip_visited: bool = True) -> None:
        """Replace the queue by the ``weights`` whose priority passes ``epsilon`` (see the rules),
        highest priority first; ``skip_visited`` drops weights a solution was added for (OLS never
        revisits a weight)."""
        w = np.asarray(weights, dtype=np.float64).reshape(-1, self.d)
        p = np.asarray(priorities, dtype=np.float64).reshape(-1)
        if len(w) != len(p):
            raise ValueError(f"{len(w)} weights but {len(p)} priorities")
        corners = extrema_weights(self.d)
        entries = []
        for i, (wi, pi) in enumerate(zip(w, p, strict=True)):
            passes = pi > self.epsilon if self.rule == "sfols" else pi >= self.epsilon
            if not passes or (skip_visited and self.was_visited(wi)):
                continue
            extremum = any(np.allclose(wi, c, rtol=0.0, atol=WEIGHT_TOL) for c in corners)
            entries.append((-pi, 0 if extremum else 1, i, float(pi), wi.copy()))
        entries.sort(key=lambda e: e[:3])
        self.queue = [(e[3], e[4]) for e in entries]

    def refresh_ols_queue(self) -> None:
        """The OLS queue of the current CCS: every unvisited corner weight with its OLS priority."""
        corners = self.corner_weights()
        self.set_queue(corners, [self.ols_priority(c) for c in corners], skip_visited=True)

    # -- the CCS ----------------------------------------------------------------------------------
    def add_solution(self, value: ArrayLike, w: ArrayLike) -> Added:
        """Record ``value`` (the value vector of a policy trained for ``w``) and maintain the CCS.

        ``w`` joins the visited weights whatever happens. The queue is left as it is: refresh it
        with :meth:`refresh_ols_queue` or :meth:`set_queue`.
        """
        v = np.asarray(value, dtype=np.float64).reshape(-1)
        w = np.asarray(w, dtype=np.float64).reshape(-1)
        if v.shape != (self.d,) or w.shape != (self.d,):
            raise ValueError(f"value and w must have length {self.d}, got {v.shape} and {w.shape}")
        if not np.isfinite(v).all():
            raise ValueError(f"value must be finite, got {v.tolist()}")
        self.iteration += 1
        self.visited.append(w.copy())
        if self._rejected(v):
            return Added(False, ())
        removed = self._obsolete(v)
        keep = [i for i in range(len(self.ccs)) if i not in removed]
        self.ccs = [self.ccs[i] for i in keep] + [v.copy()]
        self.support = [self.support[i] for i in keep] + [w.copy()]
        return Added(True, tuple(removed))

    def _rejected(self, v: np.ndarray) -> bool:
        if not self.ccs:
            return False
        if self.rule == "sfols":
            return any(bool((c > v).all()) or np.allclose(c, v) for c in self.ccs)
        return all(float(v @ w) < self.max_scalarised(w) for w in self.visited)

    def _obsolete(self, v: np.ndarray) -> list[int]:
        if self.rule == "sfols":
            return [i for i, c in enumerate(self.ccs) if all(float(v @ w) >= float(c @ w) for w in self.visited)]
        # morl-baselines walks the CCS from the last value to the first and removes as it goes, so
        # "optimal at w" is judged against the values still present at that point.
        alive = list(range(len(self.ccs)))
        for i in reversed(range(len(self.ccs))):
            c = self.ccs[i]
            optimal_somewhere = False
            for w in self.visited:
                best = max(float(self.ccs[j] @ w) for j in alive)
                if float(c @ w) == best and float(v @ w) < float(c @ w):
                    optimal_somewhere = True
                    break
            if not optimal_somewhere:
                alive.remove(i)
        return [i for i in range(len(self.ccs)) if i not in alive]

    # -- checkpoints ------------------------------------------------------------------------------
    def state_dict(self) -> dict[str, Any]:
        """Plain arrays and numbers (copies)."""
        return {
            "d": self.d, "epsilon": self.epsilon, "rule": self.rule, "iteration": self.iteration,
            "ccs": self.values, "support": np.asarray(self.support, dtype=np.float64).reshape(-1, self.d),
            "visited": np.asarray(self.visited, dtype=np.float64).reshape(-1, self.d),
            "queue_priorities": np.asarray([p for p, _ in self.queue], dtype=np.float64),
            "queue_weights": np.asarray([w for _, w in self.queue], dtype=np.float64).reshape(-1, self.d),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        if int(state["d"]) != self.d or state["rule"] != self.rule:
            raise ValueError(f"checkpointed linear support has d = {state['d']}, rule {state['rule']!r}; "
                             f"this one d = {self.d}, rule {self.rule!r}")
        self.epsilon = float(state["epsilon"])
        self.iteration = int(state["iteration"])
        self.ccs = [np.array(r, dtype=np.float64) for r in np.asarray(state["ccs"]).reshape(-1, self.d)]
        self.support = [np.array(r, dtype=np.float64) for r in np.asarray(state["support"]).reshape(-1, self.d)]
        self.visited = [np.array(r, dtype=np.float64) for r in np.asarray(state["visited"]).reshape(-1, self.d)]
        weights = np.asarray(state["queue_weights"], dtype=np.float64).reshape(-1, self.d)
        prios = np.asarray(state["queue_priorities"], dtype=np.float64).reshape(-1)
        self.queue = [(float(p), np.array(w)) for p, w in zip(prios, weights, strict=True)]
