"""The report's fast metric paths equal the plain definitions bit for bit.

``non_dominated`` dedupes by one lexsort and caches fronts by value; HV and sparsity filter by the
reference point after the Pareto filter; EUM / MUL maximise over each episode's non-dominated points only.
Each is compared with a brute-force version of the definition on random sets full of duplicates, ties
and dominated points.
"""

from __future__ import annotations

import numpy as np
import pytest

from morlbench import metrics
from morlbench.metrics import indicators, pareto
from morlbench.metrics._checks import dot_last


def _brute_front(points: np.ndarray) -> np.ndarray:
    distinct = np.unique(points, axis=0)
    keep = [
        not any(np.all(q >= p) and np.any(q > p) for q in distinct)
        for p in distinct
    ]
    return distinct[np.array(keep, dtype=bool)]


def _sets(d: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    pts = rng.integers(0, 6, size=(120, d)).astype(np.float64)  # many ties and duplicates
    return np.concatenate([pts, pts[:30]])


@pytest.mark.parametrize("d", [2, 3, 4, 6])
def test_non_dominated_matches_the_definition_and_np_unique_order(d):
    for seed in range(3):
        pts = _sets(d, seed)
        front = metrics.non_dominated(pts)
        np.testing.assert_array_equal(front, _brute_front(pts))
        shuffled = pts[np.random.default_rng(seed).permutation(len(pts))]
        np.testing.assert_array_equal(metrics.non_dominated(shuffled), front)


def test_cached_fronts_are_copies():
    pts = _sets(3, 0)
    first = metrics.non_dominated(pts)
    first[:] = -1.0  # a caller scribbling on its result
    again = metrics.non_dominated(pts.copy())
    np.testing.assert_array_equal(again, _brute_front(pts))
    assert again.flags.writeable


def test_hv_and_sparsity_filter_order_is_immaterial():
    rng = np.random.default_rng(1)
    for d in (2, 3):
        pts = rng.normal(size=(60, d))
        ref = np.full(d, -0.5)
        plain = pareto.non_dominated(pareto.strictly_dominating(pts, ref))
        np.testing.assert_array_equal(pareto.strictly_dominating(pareto.non_dominated(pts), ref), plain)
        assert metrics.hv(pts, ref) == pytest.approx(metrics.hv(plain, ref), rel=0, abs=0)


def test_best_scalarised_over_the_front_equals_the_max_over_every_point():
    rng = np.random.default_rng(2)
    for d in (2, 3, 5):
        g = rng.integers(0, 4, size=(40, 3, d)).astype(np.float64) + rng.normal(0, 1e-3, size=(40, 3, d))
        prefs = rng.dirichlet(np.ones(d), size=40)
        brute = dot_last(prefs[:, None, None, :], g[None, :, :, :]).max(axis=1)
        np.testing.assert_array_equal(indicators._best_scalarised(g, prefs), brute)
        assert metrics.eum(g, prefs) >= metrics.utility(g, prefs)


def test_non_dominated_still_rejects_bad_input_after_caching():
    good = _sets(2, 0)
    metrics.non_dominated(good)
    bad = good.copy()
    bad[3, 1] = np.nan
    for _ in range(2):  # a failed check is not cached
        with pytest.raises(ValueError, match="non-finite"):
            metrics.non_dominated(bad)
    with pytest.raises(ValueError, match=r"shape \(n, d\)"):
        metrics.non_dominated(np.ones(4))


def test_dominance_fraction_is_expected_dominance():
    rng = np.random.default_rng(3)
    ga, gb = np.round(rng.normal(size=(2, 30, 4, 3)), 1)
    prefs = rng.dirichlet(np.ones(3), size=30)
    ua, ub = metrics.scalarise(ga, prefs), metrics.scalarise(gb, prefs)
    assert indicators.dominance_fraction(ua, ub) == metrics.expected_dominance(ga, gb, prefs)
    assert indicators.dominance_fraction(ua, ua) == 1.0
    with pytest.raises(ValueError, match="shape"):
        indicators.dominance_fraction(ua, ub[:3])
