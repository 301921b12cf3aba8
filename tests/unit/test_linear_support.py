"""Linear support: corner weights and the optimistic LP against hand-computed cases and a brute-force
vertex enumeration; degenerate inputs; the OLS queue and both CCS maintenance rules by hand."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from morlbench.core.linear_support import (
    LinearSupport,
    corner_weights,
    optimistic_bound,
    upper_envelope,
)


def _same_rows(a, b, atol=1e-7):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, (a, b)
    for row in b:
        assert np.any(np.all(np.abs(a - row) <= atol, axis=1)), (row, a)


# -- corner weights by hand --------------------------------------------------------------------
def test_two_objectives_by_hand():
    np.testing.assert_allclose(corner_weights([[1, 0], [0, 1]]), [[0, 1], [0.5, 0.5], [1, 0]], atol=1e-9)
    # max(w1, 1 - w1, 0.6) bends at w1 = 0.4 and 0.6
    np.testing.assert_allclose(corner_weights([[1, 0], [0, 1], [0.6, 0.6]]),
                               [[0, 1], [0.4, 0.6], [0.6, 0.4], [1, 0]], atol=1e-9)
    # DST-like (treasure, time): max(3 w1 − (1 − w1), 0) bends at w1 = 0.25
    np.testing.assert_allclose(corner_weights([[3, -1], [0, 0]]), [[0, 1], [0.25, 0.75], [1, 0]], atol=1e-9)


def test_three_objectives_by_hand():
    # the unit vectors: simplex corners, edge midpoints and the centroid
    third = 1.0 / 3.0
    expected = [[0, 0, 1], [0, 0.5, 0.5], [0, 1, 0], [third, third, third], [0.5, 0, 0.5], [0.5, 0.5, 0], [1, 0, 0]]
    np.testing.assert_allclose(corner_weights(np.eye(3)), expected, atol=1e-9)
    # with (0.5, 0.5, 0.5) the flat middle region has corners where two coordinates are 0.5
    got = corner_weights(np.vstack([np.eye(3), [[0.5, 0.5, 0.5]]]))
    _same_rows(got, [[0, 0, 1], [0, 0.5, 0.5], [0, 1, 0], [0.5, 0.5, 0], [0.5, 0, 0.5], [1, 0, 0]])
    # two vectors in 3-d: the crossing line w1 = w2 meets the simplex edges at (0.5, 0.5, 0) and (0, 0, 1)
    got = corner_weights([[1, 0, 0], [0, 1, 0]])
    _same_rows(got, [[0, 0, 1], [0, 1, 0], [0.5, 0.5, 0], [1, 0, 0]])


def test_degenerate_inputs():
    base = corner_weights([[1, 0], [0, 1]])
    np.testing.assert_allclose(corner_weights([[1, 0], [1, 0], [0, 1], [0, 1]]), base)  # duplicates
    np.testing.assert_allclose(corner_weights([[1, 0], [0, 1], [0.2, 0.2], [-5, -5]]), base)  # dominated
    np.testing.assert_allclose(corner_weights([[2.0, 7.0]]), [[0, 1], [1, 0]])  # a single vector
    np.testing.assert_allclose(corner_weights([[4.0, 4.0], [4.0, 4.0]]), [[0, 1], [1, 0]])  # all equal
    _same_rows(corner_weights(np.eye(4)[:1]), np.eye(4))
    np.testing.assert_allclose(corner_weights([[3.0]]), [[1.0]])  # d = 1
    np.testing.assert_allclose(corner_weights([[3.0], [-1.0]]), [[1.0]])
    # three lines through one point (a degenerate vertex): one corner, not three
    np.testing.assert_allclose(corner_weights([[1, 0], [0, 1], [0.5, 0.5]]), base, atol=1e-9)
    # invariant to a positive scale and a common shift of every value
    np.testing.assert_allclose(corner_weights(1e4 * np.array([[1, 0], [0, 1], [0.6, 0.6]]) - 3e3),
                               corner_weights([[1, 0], [0, 1], [0.6, 0.6]]), atol=1e-9)
    with pytest.raises(ValueError, match="non-empty"):
        corner_weights(np.zeros((0, 2)))
    with pytest.raises(ValueError, match="finite"):
        corner_weights([[np.inf, 0.0]])


# -- property: on the simplex, a vertex of the envelope, and all of them --------------------------
def brute_force_corners(values: np.ndarray) -> np.ndarray:
    """Every (w, v) solving d + 1 independent equalities among {wᵀVᵢ = v} ∪ {w_j = 0} ∪ {Σw = 1}
    that is feasible (w ≥ 0, v = the envelope); w parts, deduplicated."""
    n, d = values.shape
    rows = [np.concatenate([values[i], [-1.0]]) for i in range(n)]
    rows += [np.concatenate([np.eye(d)[j], [0.0]]) for j in range(d)]
    out: list[np.ndarray] = []
    for subset in itertools.combinations(range(len(rows)), d):
        if not any(i < n for i in subset):
            continue
        a = np.vstack([np.array([rows[i] for i in subset]), np.concatenate([np.ones(d), [0.0]])])
        b = np.concatenate([np.zeros(d), [1.0]])
        if abs(np.linalg.det(a)) < 1e-9:
            continue
        x = np.linalg.solve(a, b)
        w, v = x[:d], x[d]
        if w.min() < -1e-9 or abs(v - upper_envelope(values, w)[0]) > 1e-7:
            continue
        w = np.clip(w, 0, None) / np.clip(w, 0, None).sum()
        if not any(np.max(np.abs(w - o)) < 1e-6 for o in out):
            out.append(w)
    return np.asarray(out)


values_strategy = st.integers(2, 4).flatmap(
    lambda d: st.lists(st.lists(st.integers(-4, 4), min_size=d, max_size=d), min_size=1, max_size=6)
)


@settings(max_examples=60, deadline=None)
@given(values_strategy)
def test_corners_are_the_envelope_vertices(raw):
    values = np.asarray(raw, dtype=float)
    d = values.shape[1]
    corners = corner_weights(values)
    assert np.all(corners >= 0) and np.allclose(corners.sum(axis=1), 1.0)
    for w in corners:
        env = upper_envelope(values, w)[0]
        attaining = np.flatnonzero(np.isclose(values @ w, env, atol=1e-7))
        assert len(attaining) >= 1  # the corner lies on the upper envelope
        # a vertex: d independent active constraints among the attaining facets and the faces w_j = 0
        active = [np.concatenate([values[i], [-1.0]]) for i in attaining]
        active += [np.concatenate([np.eye(d)[j], [0.0]]) for j in np.flatnonzero(w < 1e-9)]
        active.append(np.concatenate([np.ones(d), [0.0]]))
        assert np.linalg.matrix_rank(np.asarray(active), tol=1e-7) == d + 1
    _same_rows(corners, brute_force_corners(values), atol=1e-6)


# -- the optimistic LP ------------------------------------------------------------------------
def test_optimistic_bound_by_hand():
    assert optimistic_bound([0.5, 0.5], [[1, 0], [0, 1]], [1, 1]) == pytest.approx(1.0)
    assert optimistic_bound([0.5, 0.5], [[1, 0]], [1]) == np.inf  # nothing bounds v2
    assert optimistic_bound([0.5, 0.5], np.zeros((0, 2)), []) == np.inf
    # v1 <= 1, v2 <= 1, v1 + v2 <= 1.2: at (0.25, 0.75) the best is v = (0.2, 1) -> 0.8
    visited, best = [[1, 0], [0, 1], [0.5, 0.5]], [1, 1, 0.6]
    assert optimistic_bound([0.25, 0.75], visited, best) == pytest.approx(0.8)
    assert optimistic_bound([1.0], [[1.0]], [3.0]) == pytest.approx(3.0)  # d = 1


# -- OLS bookkeeping by hand ------------------------------------------------------------------
def test_ols_queue_and_ccs_by_hand():
    ls = LinearSupport(2, epsilon=0.01)
    assert [w.tolist() for _, w in ls.queue] == [[1, 0], [0, 1]] and ls.queue[0][0] == np.inf
    w = ls.next_weight()
    np.testing.assert_array_equal(w, [1, 0])
    added = ls.add_solution([1, 0], w)
    assert added.kept and added.removed == ()
    ls.refresh_ols_queue()
    assert len(ls.queue) == 1 and ls.queue[0][0] == np.inf  # e2: nothing bounds it yet
    w = ls.next_weight()
    np.testing.assert_array_equal(w, [0, 1])
    added = ls.add_solution([0, 1], w)
    assert added.kept and added.removed == ()
    ls.refresh_ols_queue()
    # the one unvisited corner (0.5, 0.5): LP bound 1 − best 0.5
    assert len(ls.queue) == 1
    np.testing.assert_allclose(ls.queue[0][1], [0.5, 0.5])
    assert ls.queue[0][0] == pytest.approx(0.5)
    w = ls.next_weight()
    assert ls.add_solution([0.6, 0.6], w).kept
    ls.refresh_ols_queue()
    # corners 0.4 / 0.6, both with priority 0.68 − 0.6 = 0.08; ties in lexicographic order
    assert [round(p, 9) for p, _ in ls.queue] == [0.08, 0.08]
    np.testing.assert_allclose([q for _, q in ls.queue], [[0.4, 0.6], [0.6, 0.4]])
    w = ls.next_weight()
    # strictly dominated by (0.6, 0.6): rejected, nothing removed; the weight counts as visited
    assert ls.add_solution([0.3, 0.55], w).kept is False
    assert ls.was_visited([0.4, 0.6]) and len(ls.ccs) == 3
    # equal to a CCS value: rejected too (official np.allclose check)
    assert ls.add_solution([0.6, 0.6], [0.6, 0.4]).kept is False
    # (0.7, 0.7) beats (0.6, 0.6) at every visited weight: index 2 is obsolete
    added = ls.add_solution([0.7, 0.7], [0.6, 0.4])
    assert added.kept and added.removed == (2,)
    np.testing.assert_allclose(ls.values, [[1, 0], [0, 1], [0.7, 0.7]])
    np.testing.assert_allclose(ls.support, [[1, 0], [0, 1], [0.6, 0.4]])
    ls.refresh_ols_queue()
    # corner (0.3, 0.7): LP optimum v = (0.25, 1) -> 0.775, best 0.7 -> 0.075 (and its mirror)
    assert [round(p, 9) for p, _ in ls.queue] == [0.075, 0.075]
    np.testing.assert_allclose(ls.next_weight(), [0.3, 0.7])
    # epsilon filters the queue (sfols: strictly above epsilon)
    ls.epsilon = 0.075
    ls.refresh_ols_queue()
    assert ls.ended() and ls.next_weight() is None


def test_rules_differ_on_a_non_improving_value():
    for rule, kept in (("sfols", True), ("morl-baselines", False)):
        ls = LinearSupport(2, rule=rule)
        ls.add_solution([1, 0], [1, 0])
        ls.add_solution([0, 1], [0, 1])
        # (0.4, 0.4) is not Pareto-dominated, but worse than the CCS at every visited weight
        assert ls.add_solution([0.4, 0.4], [0.5, 0.5]).kept is kept


def test_morl_baselines_obsolete_rule():
    ls = LinearSupport(2, rule="morl-baselines")
    ls.add_solution([1, 0], [1, 0])
    ls.add_solution([0, 1], [0, 1])
    added = ls.add_solution([0.6, 0.6], [0.5, 0.5])
    assert added.kept and added.removed == ()  # both old values stay optimal at their own weights
    added = ls.add_solution([2, 2], [0.3, 0.7])
    assert added.kept and added.removed == (0, 1, 2)
    np.testing.assert_allclose(ls.values, [[2, 2]])
    # a value as good as the CCS somewhere is kept (>=), and the epsilon test is inclusive
    ls.set_queue([[0.5, 0.5], [0.2, 0.8]], [0.0, -1.0], skip_visited=False)
    assert len(ls.queue) == 1


def test_gpi_ls_priority_and_set_queue():
    ls = LinearSupport(2)
    ls.add_solution([1, 0], [1, 0])
    ls.add_solution([0, 1], [0, 1])
    gpi_values = [[0.7, 0.7], [1.0, 0.0]]
    assert ls.gpi_ls_priority([0.5, 0.5], gpi_values) == pytest.approx(0.2)
    # extremum weights win priority ties; visited weights are skipped only when asked
    ls.set_queue([[0.5, 0.5], [1, 0]], [1.0, 1.0], skip_visited=False)
    np.testing.assert_allclose([w for _, w in ls.queue], [[1, 0], [0.5, 0.5]])
    ls.set_queue([[0.5, 0.5], [1, 0]], [1.0, 1.0], skip_visited=True)
    np.testing.assert_allclose([w for _, w in ls.queue], [[0.5, 0.5]])
    with pytest.raises(ValueError, match="priorities"):
        ls.set_queue([[0.5, 0.5]], [1.0, 2.0])


def test_single_objective_and_errors():
    ls = LinearSupport(1)
    w = ls.next_weight()
    np.testing.assert_array_equal(w, [1.0])
    assert ls.add_solution([5.0], w).kept
    ls.refresh_ols_queue()
    assert ls.ended()
    assert ls.add_solution([7.0], [1.0]).removed == (0,)
    with pytest.raises(ValueError, match="length"):
        ls.add_solution([1.0, 2.0], [1.0])
    with pytest.raises(ValueError, match="rule"):
        LinearSupport(2, rule="cdd")


def test_state_dict_round_trip():
    ls = LinearSupport(3, epsilon=0.01)
    for w in (ls.next_weight(), ls.next_weight()):
        ls.add_solution(w * 2.0 + 0.1, w)
    ls.refresh_ols_queue()
    other = LinearSupport(3, epsilon=0.01)
    other.load_state_dict(ls.state_dict())
    assert other.iteration == ls.iteration == 2
    np.testing.assert_array_equal(other.values, ls.values)
    assert [(p, w.tolist()) for p, w in other.queue] == [(p, w.tolist()) for p, w in ls.queue]
    with pytest.raises(ValueError, match="rule"):
        LinearSupport(3, rule="morl-baselines").load_state_dict(ls.state_dict())
