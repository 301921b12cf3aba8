"""Learning bands (slow suite): a short training run must clear bars the random policy cannot reach.

Each bar sits far above what the ``random`` algorithm scores on the same evaluation (measured over
seeds 0–4 and written next to the bar), and the test runs ``random`` too and checks that it stays
below, so a band can never be met by an algorithm that learns nothing. The discrete bands (every
learner on DST and Fruit Tree) are P12 in ``tests/test_promises.py``; this file holds the continuous
one. Run with ``pytest -m slow tests/test_learning_bands.py``.
"""

from __future__ import annotations

from pathlib import Path

import pytest

#: CAPQL on hopper3d, ``cpu`` preset (128×128 nets, learning_starts 1000), 20,000 env steps, final
#: evaluation over the first 20 λ of Λ × 2 episodes. Measured at seed 0: UT 312, HV 8.2e9 (161 s CPU,
#: one torch thread). The random policy, same evaluation, seeds 0–4: UT 8.3–10.9, HV 1.1e7–1.8e7.
HOPPER3D_CAPQL = {"budget": 20_000, "eval_prefs": 20, "eval_episodes": 2, "ut": 100.0, "hv": 1e9}


def _final_metrics(root: Path, algo: str, env: str, band: dict, seed: int = 0) -> tuple[float, float]:
    from morlbench import envs, results, runner
    from morlbench.metrics import hypervolume, utility

    req = runner.RunRequest(algo=algo, env=env, seed=seed, budget=band["budget"], preset="cpu", results=root,
                            eval_prefs=band["eval_prefs"], eval_episodes=band["eval_episodes"], eval_every=0,
                            checkpoint_every=None, progress=False)
    out = runner.run_one(req)
    assert out.status == "complete", out
    prefs, g, _ = results.final_arrays(results.load_returns(out.run_dir))
    return utility(g, prefs), hypervolume(g, envs.resolve(env).ref_point)


@pytest.mark.slow
def test_capql_learns_on_hopper3d(tmp_path):
    band = HOPPER3D_CAPQL
    ut_random, hv_random = _final_metrics(tmp_path, "random", "hopper3d", band)
    assert ut_random < band["ut"] / 5 and hv_random < band["hv"] / 20, "the bars must be out of random's reach"
    ut, hv = _final_metrics(tmp_path, "capql", "hopper3d", band)
    assert ut >= band["ut"], f"CAPQL UT {ut:.1f} < {band['ut']} (random {ut_random:.1f})"
    assert hv >= band["hv"], f"CAPQL HV {hv:.3g} < {band['hv']:.3g} (random {hv_random:.3g})"
