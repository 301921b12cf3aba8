"""Tests of morlbench.stats: rliable fixtures, seeding (rliable ignores random_state), the ragged bootstrap."""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import numpy as np
import pytest
import scipy.stats

from morlbench import stats as S

# rliable's own test fixture: IQM, mean and median all 1.5.
X_RLIABLE = np.array([[1, 2], [2, 2], [1, 1], [2, 1]], dtype=float)
REPS = 1000


def _scores(seed: int, n_runs: int = 5, n_tasks: int = 4, shift: float = 0.0) -> np.ndarray:
    return np.random.default_rng(seed).normal(50.0 + shift, 15.0, size=(n_runs, n_tasks))


def _state_equal(a: tuple, b: tuple) -> bool:
    return a[0] == b[0] and np.array_equal(a[1], b[1]) and a[2:] == b[2:]


def test_rliable_imports_under_pinned_pandas() -> None:
    import pandas
    import rliable.library
    import rliable.metrics
    import rliable.plot_utils

    assert int(pandas.__version__.split(".")[0]) < 3
    assert callable(rliable.library.get_interval_estimates)
    assert callable(rliable.plot_utils.plot_interval_estimates)


def test_stats_imports_only_allowed_modules() -> None:
    allowed = {"numpy", "scipy", "pymoo", "pandas", "pyarrow", "rliable", "__future__"}
    for node in ast.walk(ast.parse(Path(S.__file__).read_text())):
        if isinstance(node, ast.Import):
            names = [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.module:
            assert node.level == 0, "morlbench.stats imports no other project module"
            names = [node.module]
        else:
            continue
        for name in names:
            top = name.split(".")[0]
            assert top in allowed or top in sys.stdlib_module_names, name


def test_aggregate_reexports_rliable_fixture() -> None:
    assert S.aggregate_iqm(X_RLIABLE) == pytest.approx(1.5)
    assert S.aggregate_median(X_RLIABLE) == pytest.approx(1.5)
    assert S.aggregate_mean(X_RLIABLE) == pytest.approx(1.5)


def test_interval_estimates_fixture_and_structure() -> None:
    out = S.interval_estimates({"x": X_RLIABLE}, seed=0, reps=REPS)
    assert list(out) == ["iqm", "median", "mean"]
    for metric in out:
        point, low, high = out[metric]["x"]
        assert point == pytest.approx(1.5)
        assert 1.0 <= low <= point <= high <= 2.0
        assert all(isinstance(v, float) for v in out[metric]["x"])


def test_optimality_gap() -> None:
    scores = np.array([[50.0, 120.0], [80.0, 100.0]])
    out = S.interval_estimates({"a": scores}, seed=0, reps=200, metrics=("optimality_gap",))
    assert out["optimality_gap"]["a"][0] == pytest.approx(100.0 - (50 + 100 + 80 + 100) / 4)


@pytest.mark.parametrize("backend", ["vectorised", "rliable"])
def test_seed_controls_intervals_despite_global_rng(backend) -> None:
    scores = {"a": _scores(1), "b": _scores(2, shift=5.0)}
    np.random.seed(123)
    first = S.interval_estimates(scores, seed=7, reps=REPS, backend=backend)
    np.random.rand(7)  # advance the global stream: rliable would otherwise draw different indices
    second = S.interval_estimates(scores, seed=7, reps=REPS, backend=backend)
    assert first == second
    other = S.interval_estimates(scores, seed=8, reps=REPS, backend=backend)
    assert other["iqm"]["a"][1:] != first["iqm"]["a"][1:]


def test_global_rng_state_is_restored() -> None:
    np.random.seed(99)
    np.random.rand(3)
    before = np.random.get_state()
    S.interval_estimates({"a": _scores(1)}, seed=0, reps=200)
    S.interval_estimates({"a": _scores(1)}, seed=0, reps=200, backend="rliable")
    S.performance_profile({"a": _scores(1)}, np.linspace(0, 100, 5), seed=0, reps=200)
    S.interval_estimates({"a": np.where(np.eye(5, 4) > 0, np.nan, _scores(1))}, seed=0, reps=200)
    assert _state_equal(np.random.get_state(), before)


def test_seeded_global_numpy_restores_on_error() -> None:
    np.random.seed(5)
    before = np.random.get_state()
    with pytest.raises(RuntimeError), S.seeded_global_numpy(1):
        raise RuntimeError
    assert _state_equal(np.random.get_state(), before)
    with S.seeded_global_numpy(1):
        inside = np.random.rand()
    np.random.seed(1)
    assert inside == np.random.rand()


def test_intervals_do_not_depend_on_other_algorithms() -> None:
    a, b = _scores(1), _scores(2)
    alone = S.interval_estimates({"a": a}, seed=3, reps=REPS)
    together = S.interval_estimates({"b": b, "a": a}, seed=3, reps=REPS)
    assert alone["mean"]["a"] == together["mean"]["a"]


def test_own_bootstrap_matches_rliable_on_rectangular_input() -> None:
    scores = _scores(4, n_runs=5, n_tasks=6)
    rl = S.interval_estimates({"a": scores}, seed=0, reps=2000, backend="rliable")
    names = ("iqm", "median", "mean")

    def statistic(tasks):
        return np.stack([S._BATCHED[m](tasks, 100.0) for m in names], axis=1)

    point, low, high = S._stratified_bootstrap(
        scores, statistic, reps=20000, confidence=0.95, rng=np.random.default_rng(0)
    )
    for j, m in enumerate(names):
        rl_point, rl_low, rl_high = rl[m]["a"]
        width = rl_high - rl_low
        assert point[j] == pytest.approx(rl_point, rel=1e-12)
        assert low[j] == pytest.approx(rl_low, abs=0.1 * width)
        assert high[j] == pytest.approx(rl_high, abs=0.1 * width)


def test_ragged_scores_use_available_runs() -> None:
    scores = _scores(5, n_runs=5, n_tasks=3)
    scores[4, 0] = np.nan  # task 0 has 4 runs
    scores[[2, 3, 4], 2] = np.nan  # task 2 has 2 runs
    out = S.interval_estimates({"a": scores}, seed=0, reps=REPS, metrics=("iqm", "median", "mean"))
    available = scores[~np.isnan(scores)]
    task_means = np.nanmean(scores, axis=0)
    assert out["iqm"]["a"][0] == pytest.approx(scipy.stats.trim_mean(available, 0.25))
    assert out["mean"]["a"][0] == pytest.approx(task_means.mean())
    assert out["median"]["a"][0] == pytest.approx(np.median(task_means))
    for point, low, high in (out[m]["a"] for m in out):
        assert low <= point <= high
    np.random.rand(3)
    assert S.interval_estimates({"a": scores}, seed=0, reps=REPS) == out


def test_ragged_bootstrap_resamples_within_tasks() -> None:
    # Task 1 has a single run: every replicate must keep it, so the mean's interval only reflects task 0.
    scores = np.array([[0.0, 10.0], [2.0, np.nan], [4.0, np.nan]])
    point, low, high = S.interval_estimates({"a": scores}, seed=0, reps=REPS, metrics=("mean",))["mean"]["a"]
    assert point == pytest.approx((2.0 + 10.0) / 2)
    assert (0.0 + 10.0) / 2 <= low <= point <= high <= (4.0 + 10.0) / 2


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"score_dict": {}}, "empty"),
        ({"score_dict": {"a": np.ones(3)}}, "2-D"),
        ({"score_dict": {"a": np.array([[1.0, np.nan], [2.0, np.nan]])}}, "no finite run"),
        ({"score_dict": {"a": np.array([[1.0, np.inf]])}}, "inf"),
        ({"score_dict": {"a": X_RLIABLE}, "metrics": ("iqr",)}, "metrics"),
        ({"score_dict": {"a": X_RLIABLE}, "reps": 0}, "reps"),
        ({"score_dict": {"a": X_RLIABLE}, "confidence": 1.0}, "confidence"),
        ({"score_dict": {"a": X_RLIABLE}, "seed": -1}, "seed"),
    ],
)
def test_interval_estimates_validation(kwargs: dict, match: str) -> None:
    kwargs = {"seed": 0, "reps": 10} | kwargs
    with pytest.raises(ValueError, match=match):
        S.interval_estimates(**kwargs)


def test_probability_of_improvement_fixture() -> None:
    # P(X > Y): only X = 2 beats Y = 1.5, in 3 of 9 run pairs.
    x, y = np.array([[0.0], [1.0], [2.0]]), np.array([[1.5], [1.5], [1.5]])
    out = S.probability_of_improvement({"x": x, "y": y}, seed=0, reps=200)
    assert out[("x", "y")][0] == pytest.approx(1 / 3)
    assert out[("y", "x")][0] == pytest.approx(2 / 3)
    same = S.probability_of_improvement({"x": x, "z": x.copy()}, seed=0, reps=200)
    assert same[("x", "z")][0] == 0.5


def test_probability_of_improvement_matches_rliable() -> None:
    from rliable import library, metrics

    scores = {"a": _scores(1), "b": _scores(2, n_runs=3, shift=10.0), "c": np.round(_scores(3), -1)}
    scores["d"] = scores["c"].copy()
    scores["d"][0] += 10.0  # ties with c elsewhere
    out = S.probability_of_improvement(scores, seed=0, reps=4000)
    assert len(out) == 4 * 3
    for (x, y), (point, low, high) in out.items():
        assert point == pytest.approx(metrics.probability_of_improvement(scores[x], scores[y]), abs=1e-12)
        assert point + out[(y, x)][0] == pytest.approx(1.0)
        assert low <= point <= high
    with S.seeded_global_numpy(0):
        _, ci = library.get_interval_estimates(
            {"ab": (scores["a"], scores["b"])}, metrics.probability_of_improvement, reps=500
        )
    _, low, high = out[("a", "b")]
    assert low == pytest.approx(ci["ab"][0, 0], abs=0.05)
    assert high == pytest.approx(ci["ab"][1, 0], abs=0.05)


def test_probability_of_improvement_ragged_and_reproducible() -> None:
    from rliable import metrics

    a, b = _scores(1), _scores(2, shift=5.0)
    a[4, 1] = np.nan
    out = S.probability_of_improvement({"a": a, "b": b}, seed=3, reps=500)
    per_task = [
        metrics.probability_of_improvement(col_a[~np.isnan(col_a)][:, None], col_b[:, None])
        for col_a, col_b in zip(a.T, b.T, strict=True)
    ]
    assert out[("a", "b")][0] == pytest.approx(np.mean(per_task))
    np.random.rand(2)
    assert S.probability_of_improvement({"b": b, "a": a}, seed=3, reps=500) == out
    with_c = S.probability_of_improvement({"a": a, "c": _scores(9), "b": b}, seed=3, reps=500)
    assert with_c[("a", "b")] == out[("a", "b")]
    with pytest.raises(ValueError, match="same number of tasks"):
        S.probability_of_improvement({"a": a, "b": b[:, :2]}, seed=0, reps=10)
    with pytest.raises(ValueError, match="at least two"):
        S.probability_of_improvement({"a": a}, seed=0, reps=10)


def test_performance_profile_matches_rliable() -> None:
    from rliable import library

    scores = {"a": _scores(1), "b": _scores(2, shift=5.0)}
    taus = np.linspace(0.0, 100.0, 21)
    out = S.performance_profile(scores, taus, seed=0, reps=500)
    for algo, (profile, low, high) in out.items():
        assert profile.shape == low.shape == high.shape == taus.shape
        with S.seeded_global_numpy(S._derive_seed(0, "profile", algo)):
            ref, ref_ci = library.create_performance_profile({algo: scores[algo]}, taus, reps=500)
        # The vectorised path draws rliable's own resamples: identical, not merely close.
        np.testing.assert_array_equal(profile, ref[algo])
        np.testing.assert_array_equal(low, ref_ci[algo][0])
        np.testing.assert_array_equal(high, ref_ci[algo][1])


def _loop_profile(scores: np.ndarray, taus: np.ndarray, seed: int, reps: int) -> tuple:
    """The per-replicate profile bootstrap the report used before: rliable's loop, or the own ragged one."""
    from rliable import library

    algo_seed = S._derive_seed(seed, "profile", "a")
    if np.isnan(scores).any():

        def batched(tasks):
            return np.mean(np.concatenate(tasks, axis=1)[:, :, None] > taus[None, None, :], axis=1)

        return S._stratified_bootstrap(
            scores, batched, reps=reps, confidence=0.95, rng=np.random.default_rng(algo_seed), width=taus.size
        )
    with S.seeded_global_numpy(algo_seed):
        points, cis = library.get_interval_estimates(
            {"a": scores},
            lambda x: np.mean(x.reshape(-1)[:, None] > taus[None, :], axis=0),
            method="percentile",
            task_bootstrap=False,
            reps=reps,
            confidence_interval_size=0.95,
        )
    return points["a"], cis["a"][0], cis["a"][1]


@pytest.mark.parametrize("ragged", [False, True])
@pytest.mark.parametrize(("n_runs", "n_tasks"), [(1, 3), (3, 1), (5, 4)])
def test_performance_profile_vectorised_equals_the_loop(monkeypatch, ragged, n_runs, n_tasks) -> None:
    scores = np.round(_scores(11, n_runs=n_runs, n_tasks=n_tasks), 0)  # rounding makes ties with taus
    if ragged:
        scores = np.vstack([scores, np.full((1, n_tasks), np.nan)])
        scores[-1, 0] = 60.0  # one task has an extra run, the others a NaN
    taus = np.linspace(0.0, 100.0, 41)
    # Small blocks, several per call: the draws must still come in the loop's order (the ragged loop's
    # order depends on its block size, so both use the same one).
    monkeypatch.setattr(S, "_BLOCK_ELEMENTS", 997)
    monkeypatch.setattr(S, "_CACHE_ELEMENTS", 997)
    expected = _loop_profile(scores, taus, seed=5, reps=300)
    from rliable import library

    def no_loop(*args, **kwargs):
        raise AssertionError("performance_profile must not take rliable's per-replicate loop")

    monkeypatch.setattr(library, "get_interval_estimates", no_loop)
    got = S.performance_profile({"a": scores}, taus, seed=5, reps=300)["a"]
    for mine, theirs in zip(got, expected, strict=True):
        np.testing.assert_array_equal(mine, theirs)


def test_performance_profile_ragged() -> None:
    scores = _scores(1)
    scores[0, :2] = np.nan
    taus = np.array([0.0, 50.0, 1e3])
    profile, low, high = S.performance_profile({"a": scores}, taus, seed=0, reps=500)["a"]
    available = scores[~np.isnan(scores)]
    np.testing.assert_allclose(profile, [(available > t).mean() for t in taus])
    assert profile[0] == low[0] == high[0] == 1.0
    assert profile[2] == low[2] == high[2] == 0.0
    assert np.all(low <= profile) and np.all(profile <= high)
    with pytest.raises(ValueError, match="taus"):
        S.performance_profile({"a": scores}, np.array([]), seed=0)


def test_backends_agree_and_bad_backend_fails() -> None:
    scores = {"a": _scores(4, n_runs=5, n_tasks=6)}
    own = S.interval_estimates(scores, seed=0, reps=4000)
    rl = S.interval_estimates(scores, seed=0, reps=4000, backend="rliable")
    for m in own:
        assert own[m]["a"][0] == pytest.approx(rl[m]["a"][0], rel=1e-12)
        width = rl[m]["a"][2] - rl[m]["a"][1]
        assert abs(own[m]["a"][1] - rl[m]["a"][1]) <= 0.15 * width + 1e-12
        assert abs(own[m]["a"][2] - rl[m]["a"][2]) <= 0.15 * width + 1e-12
    with pytest.raises(ValueError, match="backend"):
        S.interval_estimates(scores, seed=0, reps=10, backend="nope")


def test_probability_of_improvement_replicates_equal_the_pairwise_products(monkeypatch) -> None:
    # The pooled computation against the plain pairwise one it replaces: c_aᵀ C_ab c_b per task, in float32,
    # summed in float64. Exact integer arithmetic makes the two bit-identical, ties and ragged tasks included.
    scores = {"a": np.round(_scores(1), -1), "b": np.round(_scores(2, n_runs=3, shift=10.0), -1), "c": _scores(3)}
    scores["a"][4, 1] = np.nan
    columns = {name: S._task_columns(v) for name, v in scores.items()}
    counts = {
        name: S._resample_counts(cols, 700, np.random.default_rng(S._derive_seed(4, "poi", name)))
        for name, cols in columns.items()
    }
    monkeypatch.setattr(S, "_CACHE_ELEMENTS", 1000)  # several replicate blocks
    got = S._poi_replicates(columns, counts, 700)
    assert list(got) == [("a", "b"), ("a", "c"), ("b", "c")]
    for (x, y), boot in got.items():
        expected = np.zeros(700)
        for xa, xb, ca, cb in zip(columns[x], columns[y], counts[x], counts[y], strict=True):
            kernel = S._poi_matrix(xa, xb)
            expected += np.sum((ca @ kernel.astype(np.float32)) * cb, axis=1, dtype=np.float64) / kernel.size
        np.testing.assert_array_equal(boot, expected)


def test_stats_loads_rliable_only_when_asked() -> None:
    # rliable imports scipy.stats (about a second of CPU time); the report's own paths never need either.
    import subprocess

    code = (
        "import sys, numpy as np; from morlbench import stats as S; "
        "S.interval_estimates({'a': np.ones((3, 2))}, seed=0, reps=10); "
        "S.performance_profile({'a': np.ones((3, 2))}, np.array([0.5]), seed=0, reps=10); "
        "assert 'rliable' not in sys.modules and 'scipy.stats' not in sys.modules, 'eager import'; "
        "assert S.aggregate_iqm(np.ones((2, 2))) == 1.0 and 'rliable' in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


def test_own_trim_mean_is_scipys() -> None:
    rng = np.random.default_rng(0)
    for n in (1, 2, 3, 4, 5, 9, 50):
        x = np.round(rng.normal(size=(200, n)), 1)
        np.testing.assert_array_equal(S._trim_mean_quarter(x), scipy.stats.trim_mean(x, 0.25, axis=1))
