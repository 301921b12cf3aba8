"""The Pareto archive of population and command methods (core/archive.py), checked by hand."""

from __future__ import annotations

import numpy as np
import pytest

from morlbench import checkpoint
from morlbench.core.archive import ParetoArchive, non_dominated_mask


def _archive(points, ids=None) -> ParetoArchive:
    arch = ParetoArchive(len(points[0]))
    for k, p in enumerate(points):
        arch.add(k if ids is None else ids[k], p, payload=f"p{k}")
    return arch


def test_add_keeps_the_non_dominated_and_the_oldest_of_equals():
    arch = ParetoArchive(2)
    assert arch.add(10, [1.0, 2.0], "a")
    assert arch.add(11, [3.0, 0.0], "b")
    assert not arch.add(12, [1.0, 2.0], "dup")  # equal to an archived point: the older one stays
    assert not arch.add(13, [0.5, 2.0], "dominated")
    assert arch.add(14, [2.0, 1.0], "c")
    assert arch.ids.tolist() == [10, 11, 14]
    assert arch.add(15, [3.0, 2.0], "d")  # dominates all three
    assert arch.ids.tolist() == [15]
    np.testing.assert_array_equal(arch.values, [[3.0, 2.0]])
    assert arch.payload(15) == "d"
    with pytest.raises(KeyError):
        arch.payload(10)


def test_weakly_better_point_replaces_only_what_it_dominates():
    arch = _archive([[1.0, 2.0], [3.0, 0.0]], ids=[0, 1])
    assert arch.add(2, [1.0, 2.5])  # dominates (1, 2) (equal first objective), not (3, 0)
    assert arch.ids.tolist() == [1, 2]
    assert [arch.payload(i) for i in arch.ids] == ["p1", None]


def test_select_maximises_the_scalarised_value_ties_to_the_oldest():
    arch = _archive([[10.0, -5.0], [1.0, -1.0], [5.0, -3.0]], ids=[7, 8, 9])
    prefs = np.array([[0.9, 0.1], [0.1, 0.9], [0.5, 0.5]])
    # λ·v: row 0: 8.5, 0.8, 4.2 -> 7; row 1: -3.5, -0.8, -2.2 -> 8; row 2: 2.5, 0.0, 1.0 -> 7
    np.testing.assert_array_equal(arch.select(prefs), [0, 1, 0])
    np.testing.assert_array_equal(arch.select_ids(prefs), [7, 8, 7])
    tie = _archive([[2.0, 0.0], [0.0, 2.0]], ids=[3, 4])
    assert tie.select_ids([0.5, 0.5]).tolist() == [3]


def test_bad_input_is_refused_and_changes_nothing():
    arch = _archive([[1.0, 2.0]], ids=[5])
    with pytest.raises(ValueError, match="length 2"):
        arch.add(6, [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="finite"):
        arch.add(6, [np.nan, 2.0])
    with pytest.raises(ValueError, match="already archived"):
        arch.add(5, [9.0, 9.0])
    with pytest.raises(ValueError, match="shape"):
        arch.select(np.ones((2, 3)))
    assert arch.ids.tolist() == [5]
    with pytest.raises(ValueError, match="empty"):
        ParetoArchive(2).select([[0.5, 0.5]])


def test_mask_matches_adding_one_by_one():
    rng = np.random.default_rng(0)
    for _ in range(20):
        pts = rng.integers(0, 4, size=(12, 3)).astype(float)  # many ties and duplicates
        arch = _archive(pts)
        assert arch.ids.tolist() == np.flatnonzero(non_dominated_mask(pts)).tolist()
        vals = arch.values
        for i in range(len(vals)):  # mutually non-dominated and distinct
            others = np.delete(vals, i, axis=0)
            assert not np.any(np.all(others >= vals[i], axis=1))


def test_state_dict_round_trip():
    arch = _archive([[1.0, 2.0], [3.0, 0.0]], ids=[4, 9])
    state = checkpoint.loads(checkpoint.dumps(arch.state_dict()))
    other = ParetoArchive(2)
    other.load_state_dict(state)
    assert other.ids.tolist() == [4, 9] and other.payload(9) == "p1"
    np.testing.assert_array_equal(other.values, arch.values)
    assert not other.add(10, [1.0, 2.0])  # the restored archive keeps filtering
    with pytest.raises(ValueError, match="d = 2"):
        ParetoArchive(3).load_state_dict(state)
