"""An evaluation stops between two time steps and returns nothing; its progress is reported."""

from __future__ import annotations

import numpy as np
import pytest

from morlbench import envs
from morlbench.evaluation import EvaluationInterrupted, evaluate


def _random_act(obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
    return np.zeros(len(obs), dtype=np.int64) + 1  # always "down": DST episodes end on a treasure


def _run(width: int = 4, **kw):
    spec = envs.resolve("dst")
    prefs = envs.eval_prefs(spec)[:6]
    return evaluate(_random_act, lambda: envs.make(spec), prefs, 2, gamma=0.99, max_episode_steps=50, width=width, **kw)


def test_a_stop_ends_the_evaluation_at_the_next_time_step_with_nothing_returned():
    calls = []

    def stop() -> bool:
        calls.append(1)
        return len(calls) > 3

    with pytest.raises(EvaluationInterrupted, match="stopped after"):
        _run(width=1, stop=stop)  # one env: one episode (of one step) per time step
    assert len(calls) == 4  # checked before every time step: the 4th one stopped it


def test_progress_counts_finished_episodes_and_stop_never_changes_the_numbers():
    seen = []
    res = _run(stop=lambda: False, progress=lambda done, total: seen.append((done, total)))
    plain = _run()
    np.testing.assert_array_equal(res.returns, plain.returns)
    np.testing.assert_array_equal(res.lengths, plain.lengths)
    assert seen and seen[-1] == (12, 12) and all(t == 12 for _, t in seen)
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)
