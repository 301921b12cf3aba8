"""Per-run statistics over a preference set (definitions: docs/metrics.md).

Data contract, for one run at one evaluation step:

- ``returns: ndarray[n_prefs, n_episodes, d]``: vector returns ``G[λ, i]`` of the policy selected for
  preference ``λ`` in episode ``i`` (episode index = reset seed). The reported metrics use undiscounted
  returns; the same functions give the discounted variants from the ``Gdisc`` columns.
- ``prefs: ndarray[n_prefs, d]``: the preferences ``λ``, rows on the probability simplex, row ``λ``
  belonging to ``returns[λ]``.

Rule (as the official MORL-FB code): each statistic is computed per episode index ``i`` over the point set
``X_i = {G[λ, i] : λ}``, then averaged over ``i``. Maximisation convention throughout; all scalarisations are
linear (``λᵀG``) and computed by one fixed-order routine, so the same values enter UT, EUM, ED, CVaR and MUL.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from morlbench.metrics._checks import (
    FloatArray,
    as_points,
    as_prefs,
    as_returns,
    as_vector,
    dot_last,
)
from morlbench.metrics.pareto import front_igd, front_sparsity, hv, non_dominated

# Upper bound on the elements of one (λ block × points × episodes) scalarisation block.
_BLOCK_ELEMENTS = 1 << 22


def _returns_prefs(returns: ArrayLike, prefs: ArrayLike) -> tuple[FloatArray, FloatArray]:
    g = as_returns(returns)
    lam = as_prefs(prefs, g.shape[0], g.shape[2])
    return g, lam


def _mean_over_prefs_then_episodes(values: FloatArray) -> float:
    """``mean_i mean_λ values[λ, i]`` for ``values: ndarray[n_prefs, n_episodes]``.

    UT, EUM, ED and normalised UT all reduce through here, on arrays of the same shape and layout, so the
    summation order is the same and elementwise ``a >= b`` implies ``reduce(a) >= reduce(b)`` exactly
    (EUM >= UT in floats).
    """
    return float(np.mean(np.mean(np.ascontiguousarray(values), axis=0)))


def _best_scalarised(points: FloatArray, prefs: FloatArray) -> FloatArray:
    """``max_j λᵀ points[j, i]`` for every ``λ`` and episode ``i``.

    The max runs over each episode's non-dominated points only. That is exact, not an approximation: for
    ``λ >= 0`` and ``q >= p`` componentwise, every product ``λ_k·q_k >= λ_k·p_k`` and every partial sum of
    :func:`dot_last`'s fixed order is at least as large (IEEE rounding is monotone), so a dominated point
    never holds a strictly larger value than a point that dominates it.

    Args:
        points: ``ndarray[n_points, n_episodes, d]``.
        prefs: ``ndarray[n_prefs, d]``, rows on the simplex (non-negative).

    Returns:
        ``ndarray[n_prefs, n_episodes]``.
    """
    n_episodes = points.shape[1]
    out = np.empty((prefs.shape[0], n_episodes))
    for i in range(n_episodes):
        candidates = non_dominated(points[:, i, :])
        block = max(1, _BLOCK_ELEMENTS // len(candidates))
        for start in range(0, prefs.shape[0], block):
            lam = prefs[start : start + block, None, :]
            out[start : start + block, i] = dot_last(lam, candidates[None, :, :]).max(axis=1)
    return out


def scalarise(returns: ArrayLike, prefs: ArrayLike) -> FloatArray:
    """Linear scalarisation of each return by its own preference: ``u[λ, i] = λᵀG[λ, i]``.

    Args:
        returns: ``ndarray[n_prefs, n_episodes, d]``.
        prefs: ``ndarray[n_prefs, d]``.

    Returns:
        ``ndarray[n_prefs, n_episodes]``.

    Raises:
        ValueError: On a shape mismatch, non-finite values or preferences off the simplex.
    """
    g, lam = _returns_prefs(returns, prefs)
    return dot_last(g, lam[:, None, :])


def utility(returns: ArrayLike, prefs: ArrayLike) -> float:
    """UT, the paper's "selected" utility: ``mean_i mean_λ λᵀG[λ, i]``.

    Each ``λ`` is scored with the return of the policy selected for that ``λ`` (for conditioned methods
    ``π(·|s, λ)``); compare :func:`eum`, which takes the best point of the whole set.

    Args:
        returns: ``ndarray[n_prefs, n_episodes, d]``.
        prefs: ``ndarray[n_prefs, d]``.

    Returns:
        The utility.

    Raises:
        ValueError: On a shape mismatch, non-finite values or preferences off the simplex.
    """
    return _mean_over_prefs_then_episodes(scalarise(returns, prefs))


def front_eum(points: ArrayLike, prefs: ArrayLike) -> float:
    """Expected utility of a point set (Zintgraf 2015): ``mean_λ max_{v ∈ points} λᵀv``.

    Args:
        points: ``ndarray[n, d]``, ``n >= 1``.
        prefs: ``ndarray[n_prefs, d]``, any number of rows (need not match ``n``).

    Returns:
        The expected utility.

    Raises:
        ValueError: On a shape mismatch, an empty set, non-finite values or preferences off the simplex.
    """
    pts = as_points(points, allow_empty=False)
    lam = as_prefs(prefs, None, pts.shape[1])
    return _mean_over_prefs_then_episodes(_best_scalarised(pts[:, None, :], lam))


def eum(returns: ArrayLike, prefs: ArrayLike) -> float:
    """EUM, the "oracle" expected utility: ``mean_i mean_λ max_{v ∈ X_i} λᵀv``.

    morl-baselines' ``expected_utility``: each ``λ`` is scored with the best point of the episode's whole
    set, not the policy selected for it, so ``eum >= utility`` always (exactly, also in floating point).

    Args:
        returns: ``ndarray[n_prefs, n_episodes, d]``.
        prefs: ``ndarray[n_prefs, d]``.

    Returns:
        The expected utility.

    Raises:
        ValueError: On a shape mismatch, non-finite values or preferences off the simplex.
    """
    g, lam = _returns_prefs(returns, prefs)
    return _mean_over_prefs_then_episodes(_best_scalarised(g, lam))


def hypervolume(returns: ArrayLike, ref: ArrayLike) -> float:
    """HV per episode, averaged: ``mean_i hv(X_i, ref)``.

    Args:
        returns: ``ndarray[n_prefs, n_episodes, d]``.
        ref: ``ndarray[d]`` reference point; only points strictly dominating it count (see :func:`hv`).

    Returns:
        The mean hypervolume.

    Raises:
        ValueError: On a shape mismatch or non-finite values.
    """
    g = as_returns(returns)
    r = as_vector(ref, g.shape[2], "ref")
    return float(np.mean([hv(g[:, i, :], r) for i in range(g.shape[1])]))


def expected_dominance(returns_a: ArrayLike, returns_b: ArrayLike, prefs: ArrayLike) -> float:
    """ED(A, B): ``mean_i mean_λ 1{λᵀG^A[λ, i] >= λᵀG^B[λ, i]}``.

    Ties count for A, so ``ED(A, A) = 1`` and ``ED(A, B) + ED(B, A) = 1 + P(tie) >= 1``. Both sides must
    come from the same preference set and reset seeds (and, across runs, matched training seeds). The
    comparison is exact on float64 values that are scalarised identically for both sides.

    Args:
        returns_a: ``ndarray[n_prefs, n_episodes, d]``, algorithm A.
        returns_b: ``ndarray[n_prefs, n_episodes, d]``, algorithm B, same shape.
        prefs: ``ndarray[n_prefs, d]``.

    Returns:
        The fraction of (λ, episode) pairs where A scores at least as well as B.

    Raises:
        ValueError: On a shape mismatch, non-finite values or preferences off the simplex.
    """
    ga = as_returns(returns_a, "returns_a")
    gb = as_returns(returns_b, "returns_b")
    if ga.shape != gb.shape:
        raise ValueError(f"returns_a and returns_b must have the same shape; got {ga.shape} and {gb.shape}")
    return dominance_fraction(scalarise(ga, prefs), scalarise(gb, prefs))


def dominance_fraction(utilities_a: ArrayLike, utilities_b: ArrayLike) -> float:
    """ED(A, B) from scalarised returns: ``mean_i mean_λ 1{u_A[λ, i] >= u_B[λ, i]}``.

    For callers comparing one run with many (the report's pairwise ED matrix): each side is scalarised
    once by :func:`scalarise` with the shared preferences, and :func:`expected_dominance` is this function
    of the two.

    Args:
        utilities_a: ``ndarray[n_prefs, n_episodes]``, ``scalarise(returns_a, prefs)``.
        utilities_b: Same shape, ``scalarise(returns_b, prefs)``.

    Raises:
        ValueError: On a shape mismatch.
    """
    ua = np.asarray(utilities_a, dtype=np.float64)
    ub = np.asarray(utilities_b, dtype=np.float64)
    if ua.shape != ub.shape or ua.ndim != 2:
        raise ValueError(f"utilities must be two arrays of one (n_prefs, n_episodes) shape; got {ua.shape}, {ub.shape}")
    return _mean_over_prefs_then_episodes((ua >= ub).astype(np.float64))


def cvar(returns: ArrayLike, prefs: ArrayLike, alpha: float = 0.1) -> float:
    """CVaR@alpha over preferences: per episode, the mean of the ``⌈alpha·n_prefs⌉`` smallest ``λᵀG[λ, i]``.

    With 500 preferences and ``alpha = 0.1``, ``k = 50`` (the paper's "average the worst 10%").
    ``cvar <= utility``.

    Args:
        returns: ``ndarray[n_prefs, n_episodes, d]``.
        prefs: ``ndarray[n_prefs, d]``.
        alpha: Tail fraction in ``(0, 1]``.

    Returns:
        The CVaR, averaged over episodes.

    Raises:
        ValueError: On a shape mismatch, non-finite values, preferences off the simplex, or ``alpha`` outside
            ``(0, 1]``.
    """
    if not 0.0 < alpha <= 1.0:
        raise ValueError(f"alpha must be in (0, 1]; got {alpha}")
    u = scalarise(returns, prefs)
    n_prefs = u.shape[0]
    # Rounding guard: 0.1 * 30 is 3.0000000000000004 in floats, whose ceiling would be 4.
    k = min(n_prefs, max(1, math.ceil(round(alpha * n_prefs, 9))))
    worst = np.sort(u, axis=0)[:k]
    return float(np.mean(worst.mean(axis=0)))


def cardinality(returns: ArrayLike) -> float:
    """Mean number of distinct non-dominated points per episode: ``mean_i |ND(X_i)|``.

    Args:
        returns: ``ndarray[n_prefs, n_episodes, d]``.

    Returns:
        The mean cardinality.

    Raises:
        ValueError: On a wrong shape or non-finite values.
    """
    g = as_returns(returns)
    return float(np.mean([non_dominated(g[:, i, :]).shape[0] for i in range(g.shape[1])]))


def sparsity(returns: ArrayLike, ref: ArrayLike) -> float:
    """PGMORL's sparsity per episode, averaged: ``mean_i front_sparsity(X_i, ref)``.

    Secondary metric, never used to rank (a one-point front scores the best possible 0); see
    :func:`front_sparsity`.

    Args:
        returns: ``ndarray[n_prefs, n_episodes, d]``.
        ref: ``ndarray[d]`` reference point.

    Returns:
        The mean sparsity.

    Raises:
        ValueError: On a shape mismatch or non-finite values.
    """
    g = as_returns(returns)
    r = as_vector(ref, g.shape[2], "ref")
    return float(np.mean([front_sparsity(g[:, i, :], r) for i in range(g.shape[1])]))


def igd(returns: ArrayLike, front: ArrayLike) -> float:
    """IGD per episode to a known front, averaged: ``mean_i IGD(F*)(X_i)`` (lower is better).

    Args:
        returns: ``ndarray[n_prefs, n_episodes, d]``.
        front: ``ndarray[m, d]``, the known undiscounted Pareto front ``F*``.

    Returns:
        The mean IGD.

    Raises:
        ValueError: On a shape mismatch, an empty front or non-finite values.
    """
    g = as_returns(returns)
    return float(np.mean([front_igd(g[:, i, :], front) for i in range(g.shape[1])]))


def _front_optimum(front: ArrayLike, prefs: FloatArray) -> FloatArray:
    f = as_points(front, "front", allow_empty=False)
    if f.shape[1] != prefs.shape[1]:
        raise ValueError(f"front must have {prefs.shape[1]} objectives; got shape {f.shape}")
    return _best_scalarised(f[:, None, :], prefs)[:, 0]


def front_mul(points: ArrayLike, prefs: ArrayLike, front: ArrayLike) -> float:
    """Maximum utility loss of a point set: ``max_λ [max_{f ∈ F*} λᵀf − max_{x ∈ points} λᵀx]``.

    Args:
        points: ``ndarray[n, d]``, ``n >= 1``.
        prefs: ``ndarray[n_prefs, d]``, any number of rows.
        front: ``ndarray[m, d]``, the known Pareto front ``F*``.

    Returns:
        The maximum utility loss (``<= 0`` only if the set matches or beats the front for every ``λ``).

    Raises:
        ValueError: On a shape mismatch, an empty set, non-finite values or preferences off the simplex.
    """
    pts = as_points(points, allow_empty=False)
    lam = as_prefs(prefs, None, pts.shape[1])
    best = _best_scalarised(pts[:, None, :], lam)[:, 0]
    return float(np.max(_front_optimum(front, lam) - best))


def mul(returns: ArrayLike, prefs: ArrayLike, front: ArrayLike) -> float:
    """MUL per episode, averaged: ``mean_i max_λ [max_{f ∈ F*} λᵀf − max_{x ∈ X_i} λᵀx]`` (lower is better).

    morl-baselines' ``maximum_utility_loss``, with the evaluation preference set instead of Riesz-energy
    weights.

    Args:
        returns: ``ndarray[n_prefs, n_episodes, d]``.
        prefs: ``ndarray[n_prefs, d]``.
        front: ``ndarray[m, d]``, the known undiscounted Pareto front ``F*``.

    Returns:
        The mean maximum utility loss.

    Raises:
        ValueError: On a shape mismatch, an empty front, non-finite values or preferences off the simplex.
    """
    g, lam = _returns_prefs(returns, prefs)
    loss = _front_optimum(front, lam)[:, None] - _best_scalarised(g, lam)
    return float(np.mean(loss.max(axis=0)))


def normalised_utility(returns: ArrayLike, prefs: ArrayLike, low: ArrayLike, high: ArrayLike) -> float:
    """Normalised UT (D4RL-style, per preference): ``mean_i mean_λ 100·(λᵀG[λ, i] − R(λ)) / (E(λ) − R(λ))``.

    ``R(λ)`` (score 0) is the mean scalarised return of the uniform-random-action policy and ``E(λ)``
    (score 100) that of the single-objective expert for ``λ``; both are fixed per-env data, never derived
    from the loaded algorithms.

    Args:
        returns: ``ndarray[n_prefs, n_episodes, d]``.
        prefs: ``ndarray[n_prefs, d]``.
        low: ``ndarray[n_prefs]``, ``R(λ)`` for each row of ``prefs``.
        high: ``ndarray[n_prefs]``, ``E(λ)`` for each row of ``prefs``.

    Returns:
        The normalised utility on the 0–100 scale.

    Raises:
        ValueError: On a shape mismatch, non-finite values, preferences off the simplex, or any
            ``high[λ] <= low[λ]`` (a data error).
    """
    u = scalarise(returns, prefs)
    lo = as_vector(low, u.shape[0], "low")
    hi = as_vector(high, u.shape[0], "high")
    bad = np.flatnonzero(hi <= lo)
    if bad.size:
        raise ValueError(
            f"high must exceed low for every preference; high <= low at {bad.size} rows, first index {bad[0]}"
        )
    return _mean_over_prefs_then_episodes(100.0 * (u - lo[:, None]) / (hi - lo)[:, None])
