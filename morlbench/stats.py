"""Aggregate statistics across runs and tasks over rliable, seeded (definitions: docs/metrics.md).

Data contract (rliable's): ``score_dict`` maps an algorithm name to ``ndarray[n_runs, n_tasks]`` of per-run
scores (normalised UT on the 0–100 scale in the report). A missing run (failed, diverged or never run seed)
is a NaN entry; an algorithm whose array holds NaNs is *ragged* and goes through this module's own
stratified bootstrap, since rliable needs the same number of runs in every task.

Reproducibility. rliable's ``StratifiedBootstrap`` draws from the global ``np.random`` and ignores
``random_state``, so every rliable call here runs inside :func:`seeded_global_numpy`, which saves the
global state, seeds it and restores it afterwards. Each algorithm (or pair, for the probability of
improvement) gets its own seed derived from ``seed`` and its name, so an algorithm's interval does not
change when other algorithms are added, removed or reordered. The own bootstrap draws from a
``np.random.Generator`` seeded the same way.
"""

from __future__ import annotations

import contextlib
import hashlib
import itertools
from collections.abc import Callable, Iterator, Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

if TYPE_CHECKING:  # imported on first use (module __getattr__ below)
    from rliable.metrics import aggregate_iqm, aggregate_mean, aggregate_median, aggregate_optimality_gap

__all__ = [
    "METRICS",
    "aggregate_iqm",
    "aggregate_mean",
    "aggregate_median",
    "aggregate_optimality_gap",
    "interval_estimates",
    "performance_profile",
    "probability_of_improvement",
    "seeded_global_numpy",
]

_RLIABLE_AGGREGATES = ("aggregate_iqm", "aggregate_mean", "aggregate_median", "aggregate_optimality_gap")


def __getattr__(name: str) -> object:
    """rliable's aggregates, re-exported; rliable (and scipy.stats under it, a second of CPU time at import)
    loads only when they or the ``rliable`` backend are used: the report's own paths never need it."""
    if name in _RLIABLE_AGGREGATES:
        from rliable import metrics as rliable_metrics

        return getattr(rliable_metrics, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


FloatArray = NDArray[np.float64]
Interval = tuple[float, float, float]

#: Aggregate names accepted by :func:`interval_estimates`.
METRICS = ("iqm", "median", "mean", "optimality_gap")

# Upper bound on the elements of one block of bootstrap resamples in the own (ragged) path.
_BLOCK_ELEMENTS = 1 << 22
# Elements of one block of replicates where the block size leaves the draws unchanged: small enough for the
# temporaries to stay in cache (4-5x faster than one large block at 50,000 replicates).
_CACHE_ELEMENTS = 1 << 16


@contextlib.contextmanager
def seeded_global_numpy(seed: int) -> Iterator[None]:
    """Seeds the global numpy RNG for the duration of a block, then restores its previous state.

    rliable draws its bootstrap indices with ``np.random.choice`` whatever ``random_state`` says, so this
    is the only way to make its intervals reproducible without disturbing the caller's global stream.

    Args:
        seed: Seed for ``np.random.seed``, in ``[0, 2**32)``.

    Yields:
        None. On exit (normal or exceptional) the global state is exactly what it was on entry.
    """
    state = np.random.get_state()
    np.random.seed(seed)
    try:
        yield
    finally:
        np.random.set_state(state)


def _derive_seed(seed: int, *names: str) -> int:
    """A seed in ``[0, 2**32)`` from the user seed and names, stable across processes (no ``hash()``)."""
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ValueError(f"seed must be a non-negative integer; got {seed!r}")
    words = [int.from_bytes(hashlib.sha256(name.encode()).digest()[:8], "little") for name in names]
    return int(np.random.SeedSequence([int(seed), *words]).generate_state(1, dtype=np.uint32)[0])


def _check_reps_confidence(reps: int, confidence: float) -> None:
    if isinstance(reps, bool) or not isinstance(reps, int | np.integer) or reps < 1:
        raise ValueError(f"reps must be a positive integer; got {reps!r}")
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must be strictly between 0 and 1; got {confidence!r}")


def _check_score_dict(
    score_dict: Mapping[str, ArrayLike], *, same_tasks: bool = False
) -> dict[str, FloatArray]:
    """Validates a score dict: 2-D float arrays, NaN for missing runs, at least one run per task, no inf."""
    if not score_dict:
        raise ValueError("score_dict is empty")
    out: dict[str, FloatArray] = {}
    for name, scores in score_dict.items():
        arr = np.asarray(scores, dtype=np.float64)
        if arr.ndim != 2 or 0 in arr.shape:
            raise ValueError(f"scores of {name!r} must be 2-D (n_runs, n_tasks), non-empty; got {arr.shape}")
        if np.any(np.isinf(arr)):
            raise ValueError(f"scores of {name!r} contain inf; mark a missing run with NaN")
        empty = np.flatnonzero(np.all(np.isnan(arr), axis=0))
        if empty.size:
            raise ValueError(f"scores of {name!r} have no finite run in task column(s) {empty.tolist()}")
        out[name] = arr
    if same_tasks and len({a.shape[1] for a in out.values()}) > 1:
        shapes = {name: a.shape for name, a in out.items()}
        raise ValueError(f"all algorithms must have the same number of tasks; got shapes {shapes}")
    return out


def _task_columns(scores: FloatArray) -> list[FloatArray]:
    """The available (non-NaN) runs of each task: a list of ``n_tasks`` arrays ``ndarray[n_runs_m]``."""
    return [col[~np.isnan(col)] for col in scores.T]


# ---- aggregates on bootstrap batches: per task a ``ndarray[reps, n_runs_m]`` -> ``ndarray[reps]`` ----


def _batched_iqm(tasks: Sequence[FloatArray], gamma: float) -> FloatArray:
    return _trim_mean_quarter(np.concatenate(tasks, axis=1))


def _trim_mean_quarter(x: FloatArray) -> FloatArray:
    """``scipy.stats.trim_mean(x, 0.25, axis=1)``, by the same partition and mean (bit-identical)."""
    n = x.shape[1]
    low = int(0.25 * n)
    high = n - low
    part = np.partition(x, (low, high - 1), axis=1)
    return np.mean(part[:, low:high], axis=1)


def _batched_median(tasks: Sequence[FloatArray], gamma: float) -> FloatArray:
    return np.median(np.stack([t.mean(axis=1) for t in tasks], axis=1), axis=1)


def _batched_mean(tasks: Sequence[FloatArray], gamma: float) -> FloatArray:
    return np.stack([t.mean(axis=1) for t in tasks], axis=1).mean(axis=1)


def _batched_optimality_gap(tasks: Sequence[FloatArray], gamma: float) -> FloatArray:
    return gamma - np.minimum(np.concatenate(tasks, axis=1), gamma).mean(axis=1)


_BATCHED: dict[str, Callable[[Sequence[FloatArray], float], FloatArray]] = {
    "iqm": _batched_iqm,
    "median": _batched_median,
    "mean": _batched_mean,
    "optimality_gap": _batched_optimality_gap,
}


def _rliable_aggregate(name: str, gamma: float) -> Callable[[FloatArray], float]:
    from rliable.metrics import aggregate_iqm, aggregate_mean, aggregate_median, aggregate_optimality_gap

    if name == "iqm":
        return aggregate_iqm
    if name == "median":
        return aggregate_median
    if name == "mean":
        return aggregate_mean
    return lambda scores: aggregate_optimality_gap(scores, gamma=gamma)


def _percentile_interval(
    results: FloatArray, confidence: float, axis: int = 0
) -> tuple[FloatArray, FloatArray]:
    """Percentile bootstrap interval per column of ``results: ndarray[reps, k]`` (as arch's 'percentile');
    ``axis=1`` for replicates along the rows (``ndarray[k, reps]``, contiguous per column: faster)."""
    alpha = (1.0 - confidence) / 2.0
    low, high = np.percentile(results, [100.0 * alpha, 100.0 * (1.0 - alpha)], axis=axis)
    return low, high


def _stratified_bootstrap(
    scores: FloatArray,
    statistic: Callable[[Sequence[FloatArray]], FloatArray],
    *,
    reps: int,
    confidence: float,
    rng: np.random.Generator,
    width: int = 1,
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Stratified percentile bootstrap on possibly ragged scores (NaN = missing run).

    Each replicate resamples, with replacement, the available runs of every task separately (as many as the
    task has), then applies ``statistic`` to the resampled tasks (pooling them as the statistic defines).

    Args:
        scores: ``ndarray[n_runs, n_tasks]``, NaN for missing runs; every task has at least one run.
        statistic: Maps a list of ``n_tasks`` arrays ``ndarray[b, n_runs_m]`` (``b`` replicates) to
            ``ndarray[b, k]``, each row from the same rows of its inputs only.
        reps: Number of bootstrap replicates.
        confidence: Interval coverage in ``(0, 1)``.
        rng: Source of the resampling draws.
        width: Temporary elements ``statistic`` creates per resampled score (sizes the replicate blocks).

    Returns:
        ``(point, low, high)``, each ``ndarray[k]``; ``point`` is the statistic on the observed runs.
    """
    tasks = _task_columns(scores)
    point = statistic([t[None, :] for t in tasks])[0]
    per_replicate = width * sum(t.size for t in tasks)
    block = max(1, _BLOCK_ELEMENTS // per_replicate)
    # The statistic works row by row, so it runs on cache-sized slices of each block's draws; the draws
    # themselves keep the block size (it fixes the order in which the generator is used).
    rows = max(1, _CACHE_ELEMENTS // per_replicate)
    results = []
    for start in range(0, reps, block):
        b = min(block, reps - start)
        draws = [t[rng.integers(0, t.size, size=(b, t.size))] for t in tasks]
        results += [statistic([d[r : r + rows] for d in draws]) for r in range(0, b, rows)]
    low, high = _percentile_interval(np.concatenate(results, axis=0), confidence)
    return point, low, high


def interval_estimates(
    score_dict: Mapping[str, ArrayLike],
    *,
    seed: int,
    reps: int = 50000,
    metrics: Sequence[str] = ("iqm", "median", "mean"),
    confidence: float = 0.95,
    gamma: float = 100.0,
    backend: str = "vectorised",
) -> dict[str, dict[str, Interval]]:
    """Point estimates and stratified-bootstrap percentile intervals of aggregate scores.

    ``backend="vectorised"`` (default) runs the stratified percentile bootstrap implemented here,
    batched over replicates; ``backend="rliable"`` sends rectangular arrays through rliable
    ``library.get_interval_estimates``. Both are the same estimator (identical point estimates,
    intervals within Monte-Carlo tolerance; tested); the vectorised one is the default because
    rliable's per-replicate Python loop takes about 20 s per algorithm at the 50,000 replicates
    reported intervals use, i.e. minutes for a full report.

    Aggregates (rliable's): ``iqm`` = 25%-trimmed mean of all scores pooled; ``median`` / ``mean`` = median
    / mean over tasks of the per-task mean over runs; ``optimality_gap`` = ``gamma − mean(min(score, gamma))``
    pooled. With ``backend="rliable"`` a rectangular array goes through rliable
    ``library.get_interval_estimates`` (stratified bootstrap over runs, ``method='percentile'``,
    ``task_bootstrap=False``) inside :func:`seeded_global_numpy`; otherwise, and always for an array with NaN
    entries (missing runs), through the same bootstrap implemented here on a seeded ``np.random.Generator``,
    resampling each task's available runs. All requested metrics share one set of replicates per algorithm.

    Args:
        score_dict: Algorithm name -> ``ndarray[n_runs, n_tasks]``, NaN for a missing run.
        seed: Bootstrap seed (recorded in the report manifest); non-negative.
        backend: ``"vectorised"`` or ``"rliable"`` (see above); NaN entries always use the former.
        reps: Bootstrap replicates; 50,000 for reported intervals, about 1,000 in CI.
        metrics: Names from :data:`METRICS`.
        confidence: Interval coverage in ``(0, 1)``.
        gamma: Threshold of the optimality gap (100 on the normalised 0–100 scale).

    Returns:
        ``{metric: {algorithm: (point, low, high)}}``, in the order of ``metrics`` and ``score_dict``.

    Raises:
        ValueError: On an empty dict, a wrong shape, inf, a task with no run, an unknown metric, or a bad
            ``seed`` / ``reps`` / ``confidence``.
    """
    arrays = _check_score_dict(score_dict)
    _check_reps_confidence(reps, confidence)
    if backend not in ("vectorised", "rliable"):
        raise ValueError(f"backend must be 'vectorised' or 'rliable', got {backend!r}")
    names = list(metrics)
    unknown = [m for m in names if m not in METRICS]
    if unknown or not names:
        raise ValueError(f"metrics must be a non-empty subset of {METRICS}; got {tuple(names)}")

    def func(scores: FloatArray) -> FloatArray:
        return np.array([_rliable_aggregate(m, gamma)(scores) for m in names])

    def statistic(tasks: Sequence[FloatArray]) -> FloatArray:
        return np.stack([_BATCHED[m](tasks, gamma) for m in names], axis=1)

    out: dict[str, dict[str, Interval]] = {m: {} for m in names}
    for algo, scores in arrays.items():
        algo_seed = _derive_seed(seed, "interval", algo)
        if backend == "vectorised" or np.isnan(scores).any():
            point, low, high = _stratified_bootstrap(
                scores, statistic, reps=reps, confidence=confidence, rng=np.random.default_rng(algo_seed)
            )
        else:
            from rliable import library

            with seeded_global_numpy(algo_seed):
                points, cis = library.get_interval_estimates(
                    {algo: scores},
                    func,
                    method="percentile",
                    task_bootstrap=False,
                    reps=int(reps),
                    confidence_interval_size=confidence,
                )
            point, low, high = points[algo], cis[algo][0], cis[algo][1]
        for j, m in enumerate(names):
            out[m][algo] = (float(point[j]), float(low[j]), float(high[j]))
    return out


def _poi_matrix(x: FloatArray, y: FloatArray) -> FloatArray:
    """``C[a, b] = 1{x_a > y_b} + ½·1{x_a = y_b}``, ``ndarray[n_x, n_y]`` (Mann–Whitney U kernel)."""
    return (x[:, None] > y[None, :]) + 0.5 * (x[:, None] == y[None, :])


def _resample_counts(
    tasks: Sequence[FloatArray], reps: int, rng: np.random.Generator
) -> list[NDArray[np.float32]]:
    """Per task, how often each run appears in ``reps`` resamples with replacement of the task's runs.

    Returns:
        One ``ndarray[reps, n_runs_m]`` per task. float32 holds these small integers (and the kernel's
        multiples of ½ summed over them) exactly.
    """
    out = []
    for t in tasks:
        n = t.size
        flat = rng.integers(0, n, size=(reps, n)) + n * np.arange(reps)[:, None]
        out.append(np.bincount(flat.ravel(), minlength=reps * n).reshape(reps, n).astype(np.float32))
    return out


def _poi_replicates(
    columns: Mapping[str, Sequence[FloatArray]], counts: Mapping[str, Sequence[NDArray[np.float32]]], reps: int
) -> dict[tuple[str, str], FloatArray]:
    """``Σ_m c_a,mᵀ C_ab,m c_b,m / (n_a,m·n_b,m)`` per replicate for every pair ``(a, b)``, ``a`` before ``b``.

    Per task, one kernel over all algorithms' runs pooled and one matrix of all resample counts; each
    algorithm's counts times its kernel rows give every later algorithm's bilinear forms at once. The kernel
    is doubled to integers, so every sum is an exact integer in float64 and the result equals the pairwise
    computation bit for bit (the per-task terms are added in task order).

    Returns:
        ``{(a, b): ndarray[reps]}`` (not yet divided by the number of tasks).
    """
    names = list(columns)
    boots = {pair: np.zeros(reps) for pair in itertools.combinations(names, 2)}
    for m in range(len(columns[names[0]])):
        runs = [columns[name][m] for name in names]
        sizes = np.array([x.size for x in runs])
        offsets = np.concatenate([[0], np.cumsum(sizes)])
        pooled = np.concatenate(runs)
        twice = 2.0 * _poi_matrix(pooled, pooled)
        block = max(1, _CACHE_ELEMENTS // pooled.size)
        for start in range(0, reps, block):
            stop = min(reps, start + block)
            c = np.concatenate([counts[name][m][start:stop] for name in names], axis=1).astype(np.float64)
            for ia, a in enumerate(names[:-1]):
                mine, later = slice(offsets[ia], offsets[ia + 1]), slice(offsets[ia + 1], offsets[-1])
                forms = (c[:, mine] @ twice[mine, later]) * c[:, later]
                sums = np.add.reduceat(forms, offsets[ia + 1 : -1] - offsets[ia + 1], axis=1)
                for k, b in enumerate(names[ia + 1 :]):
                    boots[(a, b)][start:stop] += (sums[:, k] / 2.0) / (sizes[ia] * sizes[ia + 1 + k])
    return boots


def probability_of_improvement(
    score_dict: Mapping[str, ArrayLike],
    *,
    seed: int,
    reps: int = 2000,
    confidence: float = 0.95,
) -> dict[tuple[str, str], Interval]:
    """Average probability of improvement ``P(X > Y)`` for every ordered pair, with bootstrap intervals.

    rliable's ``metrics.probability_of_improvement`` semantics: per task ``P(X_m > Y_m) + ½·P(X_m = Y_m)``
    over all run pairs (the Mann–Whitney ``U / (n_x·n_y)``), averaged over tasks; missing runs (NaN) are
    left out per task. The interval is the percentile bootstrap of rliable's
    ``StratifiedIndependentBootstrap``: X's and Y's runs are resampled independently within each task.
    Vectorised: a replicate is the bilinear form ``c_xᵀ C c_y`` of the resampled run counts with the pairwise
    kernel ``C``, so high reps stay cheap. Each algorithm's resamples are seeded from ``seed`` and its name
    (an interval does not change when other algorithms are added); ``(X, Y)`` and ``(Y, X)`` share them, so
    their point values and replicates sum to 1.

    Args:
        score_dict: Algorithm name -> ``ndarray[n_runs, n_tasks]``, NaN for a missing run; all with the same
            ``n_tasks`` (run counts may differ).
        seed: Bootstrap seed; non-negative.
        reps: Bootstrap replicates.
        confidence: Interval coverage in ``(0, 1)``.

    Returns:
        ``{(X, Y): (point, low, high)}`` for all ordered pairs with ``X != Y``.

    Raises:
        ValueError: On fewer than two algorithms, differing task counts, a task with no run, inf, or a bad
            ``seed`` / ``reps`` / ``confidence``.
    """
    arrays = _check_score_dict(score_dict, same_tasks=True)
    _check_reps_confidence(reps, confidence)
    if len(arrays) < 2:
        raise ValueError(f"probability_of_improvement needs at least two algorithms; got {list(arrays)}")
    columns = {name: _task_columns(scores) for name, scores in arrays.items()}
    counts = {
        name: _resample_counts(cols, reps, np.random.default_rng(_derive_seed(seed, "poi", name)))
        for name, cols in columns.items()
    }
    boots = _poi_replicates(columns, counts, reps)
    out: dict[tuple[str, str], Interval] = {}
    for a, b in itertools.combinations(arrays, 2):
        point_ab, point_ba, boot_ab = 0.0, 0.0, boots[(a, b)]
        for xa, xb in zip(columns[a], columns[b], strict=True):
            point_ab += float(_poi_matrix(xa, xb).mean())
            point_ba += float(_poi_matrix(xb, xa).mean())
        n_tasks = len(columns[a])
        boot_ab /= n_tasks
        # C_ba = 1 − C_abᵀ and the counts sum to the run numbers, so each (b, a) replicate is 1 − (a, b)'s.
        for pair, point, boot in (((a, b), point_ab, boot_ab), ((b, a), point_ba, 1.0 - boot_ab)):
            low, high = _percentile_interval(boot[:, None], confidence)
            out[pair] = (point / n_tasks, float(low[0]), float(high[0]))
    return {(x, y): out[(x, y)] for x in arrays for y in arrays if x != y}


def _profile_counts_bootstrap(
    tasks: Sequence[FloatArray],
    taus: FloatArray,
    draw: Callable[[int], list[NDArray[np.int64]]],
    *,
    reps: int,
    block: int,
    confidence: float,
) -> tuple[FloatArray, FloatArray]:
    """Percentile band of the pooled score-distribution profile over ``reps`` stratified resamples.

    A replicate's profile at ``τ`` is ``#{resampled scores > τ} / N``: with ``c`` the resample counts of every
    task's runs (``N`` in all) in ascending score order, the count above ``τ`` is ``N`` minus the prefix sum
    of ``c`` up to the first score above ``τ``. Integer counts make it exact, so a replicate equals the
    fraction computed from the resampled scores themselves, bit for bit, at ``O(N + n_taus)`` per replicate.

    Args:
        tasks: The available runs of each task, ``ndarray[n_runs_m]`` each.
        taus: ``ndarray[n_taus]``.
        draw: ``draw(b)`` -> one ``ndarray[b, n_runs_m]`` of run indices per task (the resamples of ``b``
            replicates, in the order the caller's RNG produces them).
        reps: Replicates.
        block: Replicates per block.
        confidence: Band coverage.

    Returns:
        ``(low, high)``, each ``ndarray[n_taus]``.
    """
    pooled = np.concatenate(tasks)
    n = pooled.size
    order = np.argsort(pooled, kind="stable")
    first_above = np.searchsorted(pooled[order], taus, side="right")
    offsets = np.cumsum([0, *(t.size for t in tasks)])[:-1]
    results = []
    for start in range(0, reps, block):
        b = min(block, reps - start)
        flat = np.concatenate([idx + off for idx, off in zip(draw(b), offsets, strict=True)], axis=1)
        rows = (flat + n * np.arange(b)[:, None]).ravel()
        counts = np.bincount(rows, minlength=b * n).reshape(b, n)
        prefix = np.zeros((b, n + 1), dtype=np.int64)
        np.cumsum(counts[:, order], axis=1, out=prefix[:, 1:])
        results.append(((n - prefix[:, first_above]) / n).T)
    return _percentile_interval(np.concatenate(results, axis=1), confidence, axis=1)


def performance_profile(
    score_dict: Mapping[str, ArrayLike],
    taus: ArrayLike,
    *,
    seed: int,
    reps: int = 2000,
    confidence: float = 0.95,
) -> dict[str, tuple[FloatArray, FloatArray, FloatArray]]:
    """Score-distribution performance profiles with stratified-bootstrap bands.

    The profile at ``τ`` is the fraction of all (run, task) scores ``> τ``, pooled (rliable
    ``create_performance_profile`` with ``use_score_distribution=True``). Every input takes one vectorised
    path: a replicate is the prefix sums of the resample counts of all runs in score order (exact, see
    :func:`_profile_counts_bootstrap`), computed for blocks of replicates at once. The
    resamples are the ones the per-replicate loops draw: for a rectangular array rliable's
    ``StratifiedBootstrap`` indices (``np.random.choice(n_runs, (n_runs, n_tasks))`` per replicate, here
    from a ``RandomState`` seeded as :func:`seeded_global_numpy` would seed the global one), so profile
    and band equal ``create_performance_profile``'s bit for bit; for an array with NaNs the own stratified
    bootstrap's draws (:func:`_stratified_bootstrap`, pooling the available runs), so the band equals
    that loop's.

    Args:
        score_dict: Algorithm name -> ``ndarray[n_runs, n_tasks]``, NaN for a missing run.
        taus: ``ndarray[n_taus]`` thresholds.
        seed: Bootstrap seed; non-negative.
        reps: Bootstrap replicates (>= 2,000 for reported profiles).
        confidence: Band coverage in ``(0, 1)``.

    Returns:
        ``{algorithm: (profile, low, high)}``, each ``ndarray[n_taus]``.

    Raises:
        ValueError: On an empty dict, a wrong shape, inf, a task with no run, bad ``taus``, or a bad
            ``seed`` / ``reps`` / ``confidence``.
    """
    arrays = _check_score_dict(score_dict)
    _check_reps_confidence(reps, confidence)
    tau = np.asarray(taus, dtype=np.float64)
    if tau.ndim != 1 or tau.size == 0 or not np.all(np.isfinite(tau)):
        raise ValueError(f"taus must be a non-empty finite 1-D array; got shape {tau.shape}")

    out: dict[str, tuple[FloatArray, FloatArray, FloatArray]] = {}
    for algo, scores in arrays.items():
        algo_seed = _derive_seed(seed, "profile", algo)
        tasks = _task_columns(scores)
        pooled = np.concatenate(tasks)
        point = np.mean(pooled[:, None] > tau[None, :], axis=0)
        if np.isnan(scores).any():
            rng = np.random.default_rng(algo_seed)
            # The block size of the loop this replaces, so the Generator's draws come in the same order.
            block = max(1, _BLOCK_ELEMENTS // (tau.size * pooled.size))

            def draw(b: int, tasks: Sequence[FloatArray] = tasks, rng: np.random.Generator = rng) -> list:
                return [rng.integers(0, t.size, size=(b, t.size)) for t in tasks]

        else:
            legacy = np.random.RandomState(algo_seed)
            block = max(1, _CACHE_ELEMENTS // scores.size)

            def draw(b: int, shape: tuple[int, int] = scores.shape, legacy: np.random.RandomState = legacy) -> list:
                # rliable: indices[r, i, m] = run drawn for slot i of task m in replicate r.
                idx = legacy.randint(0, shape[0], size=(b, *shape))
                return [idx[:, :, m] for m in range(shape[1])]

        low, high = _profile_counts_bootstrap(
            tasks, tau, draw, reps=reps, block=block, confidence=confidence
        )
        out[algo] = (np.asarray(point, dtype=np.float64), np.asarray(low), np.asarray(high))
    return out
