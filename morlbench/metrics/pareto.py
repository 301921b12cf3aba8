"""Point-set indicators: Pareto filter, hypervolume, sparsity, IGD.

All functions use the maximisation convention on ``points: ndarray[n, d]`` (one point per row). Definitions:
docs/metrics.md.
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import ArrayLike, NDArray
from pymoo.indicators.hv import HV
from pymoo.indicators.igd import IGD

from morlbench.metrics._checks import FloatArray, as_points, as_vector

# Upper bound on the elements of one pairwise-comparison block in ``non_dominated``.
_BLOCK_ELEMENTS = 1 << 22
# Point sets whose non-dominated subsets are kept: the per-run metrics ask for the same episode's front
# several times (EUM, MUL, cardinality, HV, sparsity), so each is computed once.
_FRONT_CACHE_SIZE = 64


def non_dominated(points: ArrayLike) -> FloatArray:
    """Distinct non-dominated points of a set (maximisation).

    ``q`` dominates ``p`` when ``q >= p`` in every objective and ``q > p`` in at least one. Duplicates are
    dropped (as morl-baselines' ``filter_pareto_dominated``), so the result has no repeated rows.

    Args:
        points: ``ndarray[n, d]``; ``n = 0`` is allowed.

    Returns:
        ``ndarray[m, d]`` float64, ``m <= n``: the distinct non-dominated points in ascending lexicographic
        order (deterministic, independent of the input order).

    Raises:
        ValueError: If ``points`` is not 2-D or holds non-finite values.
    """
    arr = np.ascontiguousarray(np.asarray(points, dtype=np.float64))
    return _front_of(arr.shape, arr.tobytes()).copy()


@functools.lru_cache(maxsize=_FRONT_CACHE_SIZE)
def _front_of(shape: tuple[int, ...], data: bytes) -> FloatArray:
    """:func:`non_dominated` of the float64 points in ``data`` (cached by value, so a set seen before is
    neither checked nor filtered again; callers get copies; a failed check raises and caches nothing)."""
    pts = _distinct_sorted(as_points(np.frombuffer(data, dtype=np.float64).reshape(shape)))
    front = _non_dominated_sorted(pts)
    front.setflags(write=False)
    return front


def _distinct_sorted(pts: FloatArray) -> FloatArray:
    """The distinct rows in ascending lexicographic order (``np.unique(pts, axis=0)``, by one lexsort)."""
    if len(pts) <= 1:
        return pts.copy()
    ordered = pts[np.lexsort(pts.T[::-1])]
    keep = np.ones(len(ordered), dtype=bool)
    keep[1:] = np.any(ordered[1:] != ordered[:-1], axis=1)
    return ordered[keep]


def _non_dominated_sorted(pts: FloatArray) -> FloatArray:
    """The non-dominated rows of distinct, lexicographically sorted points."""
    n, d = pts.shape
    if n <= 1:
        return pts
    if d == 2:
        return pts[_non_dominated_mask_2d(pts)]
    # Rows are distinct and sorted lexicographically, so a row can only be dominated by a later row, and
    # "q >= p everywhere" with q != p is dominance.
    cols = np.ascontiguousarray(pts.T)  # one objective per row: fast elementwise comparisons
    dominated = np.zeros(n, dtype=bool)
    block = max(1, _BLOCK_ELEMENTS // n)
    for start in range(0, n, block):
        stop = min(n, start + block)
        weakly = cols[0, None, start:] >= cols[0, start:stop, None]
        for k in range(1, d):
            weakly &= cols[k, None, start:] >= cols[k, start:stop, None]
        rows = np.arange(stop - start)
        weakly[rows, rows] = False
        dominated[start:stop] = weakly.any(axis=1)
    return pts[~dominated]


def _non_dominated_mask_2d(pts: FloatArray) -> NDArray[np.bool_]:
    """Non-dominated rows of distinct, lexicographically sorted 2-D points, by one sweep from the right.

    Every row after ``p`` has a larger first coordinate, or the same one and a larger second, so ``p`` is
    dominated exactly when some later row has a second coordinate ``>= p[1]``.
    """
    later_best = np.maximum.accumulate(pts[::-1, 1])[::-1]
    return np.append(pts[:-1, 1] > later_best[1:], True)


def strictly_dominating(points: ArrayLike, ref: ArrayLike) -> FloatArray:
    """The points that strictly dominate ``ref`` (every coordinate ``> ref``).

    Args:
        points: ``ndarray[n, d]``.
        ref: ``ndarray[d]`` reference point.

    Returns:
        ``ndarray[m, d]``, the rows of ``points`` with ``points[j, k] > ref[k]`` for all ``k``, in input
        order.

    Raises:
        ValueError: On a shape mismatch or non-finite values.
    """
    pts = as_points(points)
    r = as_vector(ref, pts.shape[1], "ref")
    return pts[np.all(pts > r, axis=1)]


def hv(points: ArrayLike, ref: ArrayLike) -> float:
    """Hypervolume of a point set with respect to a reference point (maximisation).

    Only points strictly dominating ``ref`` count (the official MORL-FB filter); the rest are dropped, as are
    dominated points and duplicates, before pymoo computes ``HV(ref_point=-ref)(-points)`` (pymoo
    minimises, so both arguments are negated). Fixtures: {(1, 3), (2, 2), (3, 1)} with ref (0, 0) gives
    6.0; the DST convex front with ref (0, −50) gives 994.3.

    Args:
        points: ``ndarray[n, d]``; ``n = 0`` is allowed.
        ref: ``ndarray[d]`` reference point.

    Returns:
        The hypervolume, ``0.0`` when no point strictly dominates ``ref``.

    Raises:
        ValueError: On a shape mismatch or non-finite values.
    """
    # The same set as non_dominated(strictly_dominating(points, ref)): a point above ref is dominated only
    # by points above ref. This order shares the cached front of the whole set.
    front = strictly_dominating(non_dominated(points), ref)
    if front.shape[0] == 0:
        return 0.0
    r = np.asarray(ref, dtype=np.float64)
    return float(HV(ref_point=-r)(-front))


def front_sparsity(points: ArrayLike, ref: ArrayLike) -> float:
    """PGMORL's sparsity of a point set (lower is denser; a secondary metric, never used to rank).

    Computed on the ``n`` distinct non-dominated points that strictly dominate ``ref`` (those with a positive
    hypervolume contribution): ``S = Σ_j Σ_m (P̃_j[m] − P̃_j[m+1])² / (n − 1)`` with ``P̃_j`` the sorted
    values of objective ``j``. morl-baselines marks it "[Do not use]": a one-point front scores the best
    possible 0.

    Args:
        points: ``ndarray[n, d]``.
        ref: ``ndarray[d]`` reference point.

    Returns:
        The sparsity, ``0.0`` when fewer than two points remain.

    Raises:
        ValueError: On a shape mismatch or non-finite values.
    """
    front = strictly_dominating(non_dominated(points), ref)  # as in hv
    n = front.shape[0]
    if n < 2:
        return 0.0
    gaps = np.diff(np.sort(front, axis=0), axis=0)
    return float(np.sum(gaps**2) / (n - 1))


def front_igd(points: ArrayLike, front: ArrayLike) -> float:
    """Inverted generational distance of a point set to a known front (lower is better).

    ``IGD = (1/|F*|) Σ_{f ∈ F*} min_{x ∈ X} ‖f − x‖₂``, pymoo ``IGD(F*)(X)`` without normalisation. The
    distance is symmetric in sign, so no negation is needed for the maximisation convention.

    Args:
        points: ``ndarray[n, d]``, ``n >= 1``.
        front: ``ndarray[m, d]``, the known Pareto front ``F*``, ``m >= 1``.

    Returns:
        The IGD.

    Raises:
        ValueError: On a shape mismatch, an empty set or non-finite values.
    """
    pts = as_points(points, allow_empty=False)
    ref_front = as_points(front, "front", allow_empty=False)
    if ref_front.shape[1] != pts.shape[1]:
        raise ValueError(
            f"front has {ref_front.shape[1]} objectives but points have {pts.shape[1]}; shapes "
            f"{ref_front.shape} and {pts.shape}"
        )
    return float(IGD(ref_front)(pts))
