"""The return table: an evaluation written with ``returns_frame`` reads back exactly, row by row."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from morlbench import results


def _evaluation(n: int = 4, episodes: int = 3, d: int = 2, seed: int = 0):
    rng = np.random.default_rng(seed)
    prefs = rng.dirichlet(np.ones(d), size=n)
    g = rng.normal(size=(n, episodes, d))
    disc = g * 0.5 + rng.normal(size=g.shape) * 0.01
    lengths = rng.integers(1, 100, size=(n, episodes))
    return prefs, g, disc, lengths


def test_rows_are_one_per_pref_and_episode_in_order():
    prefs, g, disc, lengths = _evaluation()
    frame = results.returns_frame(700, "final", prefs, np.array([5, 1, 9, 2]), g, disc, lengths,
                                  policy_ids=np.array([3, 3, 0, 1]))
    assert len(frame) == 12
    row = frame.iloc[4]  # λ #1 (pref_id 1), episode 1
    assert (row.step, row.phase, row.pref_id, row.episode, row.length) == (700, "final", 1, 1, lengths[1, 1])
    assert (row.G_1, row.G_2, row.Gdisc_2, row.lambda_1) == (g[1, 1, 0], g[1, 1, 1], disc[1, 1, 1], prefs[1, 0])
    assert row.policy_id == 3
    assert frame.episode.tolist() == [0, 1, 2] * 4
    assert frame.pref_id.tolist() == [5] * 3 + [1] * 3 + [9] * 3 + [2] * 3


def test_written_evaluation_reads_back_exactly(tmp_path):
    prefs, g, disc, lengths = _evaluation(d=3)
    ids = np.array([0, 3, 4, 7])
    curve = results.returns_frame(100, "curve", prefs[:2], ids[:2], g[:2] - 1, disc[:2] - 1, lengths[:2])
    later = results.returns_frame(200, "curve", prefs[:2], ids[:2], g[:2] + 1, disc[:2] + 1, lengths[:2])
    final = results.returns_frame(200, "final", prefs, ids, g, disc, lengths)
    results.atomic_write_parquet(tmp_path / results.RETURNS, pd.concat([curve, later, final], ignore_index=True))
    frame = results.load_returns(tmp_path)
    p, gg, pid = results.final_arrays(frame)
    np.testing.assert_array_equal(p, prefs)
    np.testing.assert_array_equal(gg, g)
    np.testing.assert_array_equal(pid, ids)
    _, gd, _ = results.final_arrays(frame, discounted=True)
    np.testing.assert_array_equal(gd, disc)
    _, gc, _ = results.phase_arrays(frame, "curve")  # the last curve step by default
    np.testing.assert_array_equal(gc, g[:2] + 1)
    _, gc, _ = results.phase_arrays(frame, "curve", 100)
    np.testing.assert_array_equal(gc, g[:2] - 1)
    with pytest.raises(results.StoreError, match="no grid evaluation rows"):
        results.phase_arrays(frame, "grid")


def test_a_missing_column_is_a_one_line_store_error(tmp_path):
    prefs, g, disc, lengths = _evaluation()
    frame = results.returns_frame(1, "final", prefs, np.arange(4), g, disc, lengths).drop(columns=["Gdisc_2"])
    results.atomic_write_parquet(tmp_path / results.RETURNS, frame)
    with pytest.raises(results.StoreError, match="missing columns Gdisc_2"):
        results.load_returns(tmp_path)
