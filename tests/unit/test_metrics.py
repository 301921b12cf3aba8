"""Tests of morlbench.metrics: hand-computed fixtures (docs/metrics.md) and Hypothesis properties."""

from __future__ import annotations

import ast
import itertools
import math
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from morlbench import metrics as M

DST_FRONT = np.array(
    [
        (0.7, -1),
        (8.2, -3),
        (11.5, -5),
        (14, -7),
        (15.1, -8),
        (16.1, -9),
        (19.6, -13),
        (20.3, -14),
        (22.4, -17),
        (23.7, -19),
    ]
)
DST_REF = np.array([0.0, -50.0])

PROPERTY = settings(max_examples=50, deadline=None, database=None, derandomize=True)


# ---- Hand-computed fixtures ----


def test_hv_pymoo_fixture() -> None:
    assert M.hv([[1, 3], [2, 2], [3, 1]], [0, 0]) == pytest.approx(6.0, abs=1e-12)


def test_hv_dst_front() -> None:
    assert M.hv(DST_FRONT, DST_REF) == pytest.approx(994.3, abs=1e-6)
    # Input order does not matter.
    assert M.hv(DST_FRONT[::-1], DST_REF) == M.hv(DST_FRONT, DST_REF)


def test_hv_strict_filter_and_empty() -> None:
    assert M.hv(np.empty((0, 2)), [0, 0]) == 0.0
    # Every point touches or misses the reference: nothing strictly dominates it.
    assert M.hv([[0, 5], [5, 0], [-1, 3]], [0, 0]) == 0.0
    assert M.hv([[0, 5], [2, 2]], [0, 0]) == pytest.approx(4.0)


def test_hv_three_objectives_unit_cube() -> None:
    # Two boxes [0,1]^2x[0,2] and [0,2]x[0,1]^2 overlap in [0,1]^3: 2 + 2 - 1.
    assert M.hv([[1, 1, 2], [2, 1, 1]], [0, 0, 0]) == pytest.approx(3.0)


def test_non_dominated_drops_duplicates_and_sorts() -> None:
    pts = np.array([[3, 1], [1, 3], [2, 2], [2, 2], [1, 1], [3, 0], [1, 3]], dtype=float)
    nd = M.non_dominated(pts)
    np.testing.assert_array_equal(nd, [[1, 3], [2, 2], [3, 1]])
    assert M.non_dominated(np.empty((0, 3))).shape == (0, 3)
    np.testing.assert_array_equal(M.non_dominated([[1.0, 2.0]]), [[1.0, 2.0]])


def _upper_envelope_integral(front: np.ndarray) -> float:
    """Exact ∫_0^1 max_v [w·v_1 + (1 − w)·v_2] dw: trapezoid over all pairwise breakpoints of the envelope."""
    slopes, intercepts = front[:, 0] - front[:, 1], front[:, 1]
    breaks = {0.0, 1.0}
    for j, k in itertools.combinations(range(len(front)), 2):
        if slopes[j] != slopes[k]:
            w = (intercepts[k] - intercepts[j]) / (slopes[j] - slopes[k])
            if 0.0 < w < 1.0:
                breaks.add(float(w))
    w = np.array(sorted(breaks))
    env = np.max(intercepts[None, :] + w[:, None] * slopes[None, :], axis=1)
    return float(np.sum((env[1:] + env[:-1]) / 2 * np.diff(w)))


def test_dst_expected_utility_exact_and_grid() -> None:
    exact = _upper_envelope_integral(DST_FRONT)
    assert exact == pytest.approx(6.7196, abs=1e-4)
    w = np.linspace(0.0, 1.0, 20001)
    grid = np.stack([w, 1.0 - w], axis=1)
    assert M.front_eum(DST_FRONT, grid) == pytest.approx(exact, abs=1e-3)


def test_dst_eum_per_run_matches_point_set() -> None:
    # Ten λ on a grid, each "selecting" one DST treasure: EUM over the episode's set equals the front's EUM.
    w = np.linspace(0.0, 1.0, 10)
    prefs = np.stack([w, 1.0 - w], axis=1)
    returns = np.stack([DST_FRONT, DST_FRONT[::-1]], axis=1)  # [10, 2, 2]: two episodes, same set
    assert M.eum(returns, prefs) == pytest.approx(M.front_eum(DST_FRONT, prefs), rel=1e-15)
    assert M.eum(returns, prefs) >= M.utility(returns, prefs)
    assert M.hypervolume(returns, DST_REF) == pytest.approx(994.3, abs=1e-6)
    assert M.cardinality(returns) == 10.0


# Two preferences, two episodes, two objectives, small enough to do by hand.
PREFS_2 = np.array([[1.0, 0.0], [0.5, 0.5]])
RETURNS_2 = np.array(
    [
        [[1.0, 2.0], [3.0, 0.0]],  # λ = (1, 0): scalarised 1, 3
        [[2.0, 2.0], [0.0, 4.0]],  # λ = (½, ½): scalarised 2, 2
    ]
)


def test_scalarise_and_utility_by_hand() -> None:
    np.testing.assert_array_equal(M.scalarise(RETURNS_2, PREFS_2), [[1.0, 3.0], [2.0, 2.0]])
    # episode 0: (1 + 2)/2 = 1.5; episode 1: (3 + 2)/2 = 2.5.
    assert M.utility(RETURNS_2, PREFS_2) == pytest.approx(2.0)


def test_eum_by_hand() -> None:
    # Episode 0, X = {(1,2), (2,2)}: λ=(1,0) → 2, λ=(½,½) → 2. Episode 1, X = {(3,0), (0,4)}: 3 and 2.
    assert M.eum(RETURNS_2, PREFS_2) == pytest.approx((2.0 + 2.5) / 2)


def test_cvar_by_hand() -> None:
    prefs = np.array([[1.0, 0.0]] * 4)
    returns = np.array([[[4.0, 0.0]], [[1.0, 0.0]], [[3.0, 0.0]], [[2.0, 0.0]]])  # scalarised 4, 1, 3, 2
    assert M.cvar(returns, prefs, alpha=0.5) == pytest.approx(1.5)  # k = 2: mean(1, 2)
    assert M.cvar(returns, prefs, alpha=0.25) == pytest.approx(1.0)  # k = 1
    assert M.cvar(returns, prefs, alpha=0.3) == pytest.approx(1.5)  # k = ceil(1.2) = 2
    assert M.cvar(returns, prefs, alpha=1.0) == pytest.approx(M.utility(returns, prefs))


def test_cvar_k_has_no_rounding_error() -> None:
    # 0.1 * 30 = 3.0000000000000004 in floats; k must be 3, not 4.
    prefs = np.array([[1.0, 0.0]] * 30)
    returns = np.arange(30.0)[:, None, None] * np.array([1.0, 0.0])
    assert M.cvar(returns, prefs, alpha=0.1) == pytest.approx(1.0)  # mean(0, 1, 2)


def test_cardinality_by_hand() -> None:
    # Episode 0: {(1,3), (2,2), (2,2), (1,1)} → 2 distinct ND; episode 1: all four equal → 1.
    returns = np.array([[[1, 3], [5, 5]], [[2, 2], [5, 5]], [[2, 2], [5, 5]], [[1, 1], [5, 5]]], dtype=float)
    assert M.cardinality(returns) == pytest.approx(1.5)


def test_sparsity_by_hand() -> None:
    pts = np.array([[1, 3], [2, 2], [3, 1]], dtype=float)
    # Each objective sorted: 1, 2, 3 → squared gaps 1 + 1; both objectives: 4; n − 1 = 2.
    assert M.front_sparsity(pts, [0, 0]) == pytest.approx(2.0)
    # A dominated point, a duplicate and a point not strictly dominating ref change nothing.
    noisy = np.vstack([pts, [[1, 1], [2, 2], [5, 0]]])
    assert M.front_sparsity(noisy, [0, 0]) == pytest.approx(2.0)
    assert M.front_sparsity([[1.0, 1.0]], [0, 0]) == 0.0
    returns = np.stack([pts, np.array([[1, 1], [1, 1], [1, 1]], dtype=float)], axis=1)
    assert M.sparsity(returns, [0, 0]) == pytest.approx(1.0)  # (2 + 0) / 2


def test_igd_by_hand() -> None:
    front = np.array([[0.0, 1.0], [1.0, 0.0]])
    # Distances from the front to X = {(0,1)}: 0 and √2.
    assert M.front_igd([[0.0, 1.0]], front) == pytest.approx(math.sqrt(2) / 2)
    returns = np.array([[[0.0, 1.0], [0.0, 1.0]], [[0.0, 1.0], [1.0, 0.0]]])  # ep 0: {(0,1)}; ep 1: front
    assert M.igd(returns, front) == pytest.approx(math.sqrt(2) / 4)


def test_mul_by_hand() -> None:
    front = np.array([[1.0, 0.0], [0.0, 1.0]])
    prefs = np.array([[1.0, 0.0], [0.0, 1.0]])
    returns = np.array([[[0.5, 0.5], [1.0, 0.0]], [[0.5, 0.5], [0.0, 0.0]]])
    # Episode 0: X = {(½,½)}: losses ½, ½ → ½. Episode 1: X = {(1,0), (0,0)}: losses 0, 1 → 1.
    assert M.mul(returns, prefs, front) == pytest.approx(0.75)
    assert M.front_mul(front, prefs, front) == 0.0


def test_expected_dominance_by_hand() -> None:
    prefs = np.array([[1.0, 0.0], [0.0, 1.0]])
    a = np.array([[[2.0, 0.0]], [[0.0, 1.0]]])
    b = np.array([[[1.0, 9.0]], [[0.0, 1.0]]])  # λ0: 2 > 1; λ1: tie
    assert M.expected_dominance(a, b, prefs) == 1.0
    assert M.expected_dominance(b, a, prefs) == 0.5
    assert M.expected_dominance(a, a, prefs) == 1.0


def test_expected_dominance_self_is_one_whatever_the_layout() -> None:
    rng = np.random.default_rng(3)
    returns = rng.normal(size=(50, 5, 3)) * 1e3
    prefs = rng.dirichlet(np.ones(3), size=50)
    assert M.expected_dominance(returns, np.asfortranarray(returns.copy()), prefs) == 1.0


def test_normalised_utility_by_hand() -> None:
    low, high = np.array([0.0, 1.0]), np.array([2.0, 3.0])
    # Scalarised [[1, 3], [2, 2]] → 100·[[½, 3/2], [½, ½]]: episode means 50 and 100.
    assert M.normalised_utility(RETURNS_2, PREFS_2, low, high) == pytest.approx(75.0)
    with pytest.raises(ValueError, match="high must exceed low"):
        M.normalised_utility(RETURNS_2, PREFS_2, low, np.array([2.0, 1.0]))


# ---- Validation ----


@pytest.mark.parametrize(
    ("call", "match"),
    [
        (lambda: M.hv([1.0, 2.0], [0, 0]), r"shape \(n, d\)"),
        (lambda: M.hv([[1.0, 2.0]], [0, 0, 0]), "ref must have shape"),
        (lambda: M.hv([[1.0, np.nan]], [0, 0]), "non-finite"),
        (lambda: M.utility(RETURNS_2[0], PREFS_2), r"n_prefs, n_episodes, d"),
        (lambda: M.utility(RETURNS_2, PREFS_2[:1]), "prefs must have shape"),
        (lambda: M.utility(RETURNS_2, PREFS_2 * 2), "sum to 1"),
        (lambda: M.utility(RETURNS_2, [[1.5, -0.5], [0.5, 0.5]]), "non-negative"),
        (lambda: M.expected_dominance(RETURNS_2, RETURNS_2[:, :1], PREFS_2), "same shape"),
        (lambda: M.cvar(RETURNS_2, PREFS_2, alpha=0.0), "alpha"),
        (lambda: M.igd(RETURNS_2, np.empty((0, 2))), "at least one point"),
        (lambda: M.mul(RETURNS_2, PREFS_2, [[1.0, 0.0, 0.0]]), "front must have 2 objectives"),
        (lambda: M.normalised_utility(RETURNS_2, PREFS_2, [0.0], [1.0]), "low must have shape"),
        (lambda: M.hypervolume(np.empty((0, 5, 2)), [0, 0]), ">= 1"),
        (lambda: M.front_eum([[1.0, 2.0]], [[1.0, 0.0, 0.0]]), "prefs must have shape"),
    ],
)
def test_validation_errors(call, match) -> None:
    with pytest.raises(ValueError, match=match):
        call()


def test_metrics_import_only_allowed_modules() -> None:
    allowed = {"numpy", "scipy", "pymoo", "pandas", "rliable", "__future__"}
    package = Path(M.__file__).parent
    for path in package.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            for name in names:
                top = name.split(".")[0]
                ok = top in allowed or top in sys.stdlib_module_names or name.startswith("morlbench.metrics")
                assert ok, f"{path.name} imports {name}"


# ---- Hypothesis properties ----

# Small integers make ties and duplicates likely; arbitrary floats cover the rest.
_COORD = st.one_of(st.integers(-4, 4).map(float), st.floats(-10, 10, allow_nan=False, allow_infinity=False))


@st.composite
def point_sets(draw, min_size: int = 1, max_size: int = 12, d: int | None = None) -> np.ndarray:
    dim = draw(st.integers(2, 3)) if d is None else d
    n = draw(st.integers(min_size, max_size))
    return draw(hnp.arrays(np.float64, (n, dim), elements=_COORD))


@st.composite
def runs(draw) -> tuple[np.ndarray, np.ndarray]:
    """A ``(returns[n_prefs, n_episodes, d], prefs[n_prefs, d])`` pair."""
    n_prefs, n_episodes, d = draw(st.integers(1, 8)), draw(st.integers(1, 3)), draw(st.integers(2, 3))
    returns = draw(hnp.arrays(np.float64, (n_prefs, n_episodes, d), elements=_COORD))
    raw = draw(hnp.arrays(np.float64, (n_prefs, d), elements=st.floats(0.0, 1.0)))
    raw[:, 0] += 1e-3  # no all-zero row
    return returns, raw / raw.sum(axis=1, keepdims=True)


REF = np.array([-5.0, -5.0, -5.0])


def _tol(x: float) -> float:
    return 1e-9 * max(1.0, abs(x))


@PROPERTY
@given(point_sets(), st.data())
def test_dominated_point_leaves_hv_unchanged(pts: np.ndarray, data: st.DataObject) -> None:
    ref = REF[: pts.shape[1]]
    p = pts[data.draw(st.integers(0, len(pts) - 1))]
    delta = data.draw(hnp.arrays(np.float64, p.shape, elements=st.floats(0.0, 3.0)))
    assert M.hv(np.vstack([pts, p - delta]), ref) == M.hv(pts, ref)


@PROPERTY
@given(point_sets(d=3), point_sets(d=3))
def test_hv_never_decreases_when_points_are_added(pts: np.ndarray, more: np.ndarray) -> None:
    before = M.hv(pts, REF)
    assert M.hv(np.vstack([pts, more]), REF) >= before - _tol(before)


@PROPERTY
@given(point_sets(), st.data())
def test_point_on_reference_coordinate_adds_nothing(pts: np.ndarray, data: st.DataObject) -> None:
    d = pts.shape[1]
    ref = REF[:d]
    q = data.draw(hnp.arrays(np.float64, (d,), elements=st.floats(-5.0, 1e3)))
    q[data.draw(st.integers(0, d - 1))] = ref[0]
    assert M.hv(np.vstack([pts, q]), ref) == M.hv(pts, ref)


@PROPERTY
@given(point_sets(), st.data())
def test_duplicates_change_neither_hv_nor_cardinality(pts: np.ndarray, data: st.DataObject) -> None:
    ref = REF[: pts.shape[1]]
    idx = data.draw(st.lists(st.integers(0, len(pts) - 1), min_size=1, max_size=5))
    doubled = np.vstack([pts, pts[idx]])
    assert M.hv(doubled, ref) == M.hv(pts, ref)
    assert M.cardinality(doubled[:, None, :]) == M.cardinality(pts[:, None, :])


@PROPERTY
@given(point_sets(min_size=0))
def test_non_dominated_is_idempotent_and_correct(pts: np.ndarray) -> None:
    nd = M.non_dominated(pts)
    np.testing.assert_array_equal(M.non_dominated(nd), nd)
    np.testing.assert_array_equal(M.non_dominated(pts[::-1]), nd)
    for p in nd:  # no input point dominates a kept point
        assert not np.any(np.all(pts >= p, axis=1) & np.any(pts > p, axis=1))
    for p in pts:  # every input point is kept or dominated
        kept = np.any(np.all(nd == p, axis=1))
        assert kept or np.any(np.all(pts >= p, axis=1) & np.any(pts > p, axis=1))
    assert len(np.unique(nd, axis=0)) == len(nd)


@PROPERTY
@given(point_sets(d=2))
def test_non_dominated_2d_sweep_matches_general_path(pts: np.ndarray) -> None:
    # A constant third objective changes no dominance relation but takes the pairwise (d >= 3) path.
    lifted = np.hstack([pts, np.ones((len(pts), 1))])
    np.testing.assert_array_equal(M.non_dominated(lifted)[:, :2], M.non_dominated(pts))


@PROPERTY
@given(runs())
def test_eum_at_least_utility(run: tuple[np.ndarray, np.ndarray]) -> None:
    returns, prefs = run
    assert M.eum(returns, prefs) >= M.utility(returns, prefs)


@PROPERTY
@given(runs(), st.data())
def test_expected_dominance_pair_sums_to_at_least_one(run: tuple[np.ndarray, np.ndarray], data) -> None:
    a, prefs = run
    b = data.draw(hnp.arrays(np.float64, a.shape, elements=_COORD))
    assert M.expected_dominance(a, a, prefs) == 1.0
    # Each (λ, i) pair counts for at least one side; the two means may round below 1 (2/3 + 1/3).
    assert M.expected_dominance(a, b, prefs) + M.expected_dominance(b, a, prefs) >= 1.0 - 1e-12


@PROPERTY
@given(runs(), st.floats(0.01, 1.0))
def test_cvar_at_most_utility(run: tuple[np.ndarray, np.ndarray], alpha: float) -> None:
    returns, prefs = run
    ut = M.utility(returns, prefs)
    assert M.cvar(returns, prefs, alpha=alpha) <= ut + _tol(ut)


@PROPERTY
@given(runs(), st.data())
def test_normalised_utility_maps_random_to_0_and_expert_to_100(run, data: st.DataObject) -> None:
    random_returns, prefs = run
    shift = data.draw(hnp.arrays(np.float64, random_returns.shape, elements=st.floats(0.5, 5.0)))
    expert_returns = random_returns + shift
    low = M.scalarise(random_returns, prefs).mean(axis=1)
    high = M.scalarise(expert_returns, prefs).mean(axis=1)
    assert M.normalised_utility(random_returns, prefs, low, high) == pytest.approx(0.0, abs=1e-6)
    assert M.normalised_utility(expert_returns, prefs, low, high) == pytest.approx(100.0, abs=1e-6)
