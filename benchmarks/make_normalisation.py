"""Write the per-preference normalisation data ``envs/data/norm_<env>.json``.

``low`` (score 0) is measured here: the uniform-random-action policy ignores λ, so its expected
return vector μ is shared by all preferences and R(λ) = λᵀμ. μ is the mean undiscounted return
of all 2,500 episodes of the protocol (the env's 500 λ × reset seeds 0–4) rolled out through the
harness evaluator. (A per-λ mean of only 5 episodes is too noisy: on DST it can coincide with
the optimum for some λ, which makes the per-λ normalisation blow up.) ``high`` (score 100) is the topline:
- envs with a known Pareto front: left out of the file; ``envs.normalisation`` derives the
  front's optimal utility max_f λᵀf per λ;
- MuJoCo envs: until single-objective SAC experts exist, a constant per env — the MORL-FB
  UT the paper reports (tab:continuous) — stored with that source, so reports name it.

    python benchmarks/make_normalisation.py dst walker2d ...   (default: every listed env)

Prints, per env, the wall time and the CPU time of this process (``time.process_time``) of the
measurement.
"""

from __future__ import annotations

import argparse
import json
import time
from importlib import metadata
from pathlib import Path

import numpy as np

from morlbench import envs
from morlbench.envs.specs import SPECS
from morlbench.evaluation import evaluate

#: MORL-FB UT of the paper's tab:continuous (a declared topline constant, not a measurement).
PAPER_TOPLINE = {
    "halfcheetah2d": 7690.0,
    "walker2d": 1870.0,
    "hopper3d": 2360.0,
    "ant3d": 3430.0,
    "humanoid2d": 813.0,
    "humanoid5d": 1110.0,
}
OUT = Path(__file__).resolve().parent.parent / "envs" / "data"


def random_low(spec: envs.EnvSpec, seed: int = 0) -> tuple[list[float], int]:
    prefs = envs.eval_prefs(spec)
    probe = envs.make(spec)
    rng = np.random.default_rng(seed)
    if spec.action_kind == "discrete":
        n = probe.action_space.n

        def act(obs: np.ndarray, lam: np.ndarray) -> np.ndarray:
            return rng.integers(0, n, size=len(obs))
    else:
        low, high = probe.action_space.low, probe.action_space.high

        def act(obs: np.ndarray, lam: np.ndarray) -> np.ndarray:
            return rng.uniform(low, high, size=(len(obs), len(low))).astype(np.float32)

    res = evaluate(act, lambda: envs.make(spec), prefs, 5, gamma=spec.gamma,
                   max_episode_steps=spec.max_episode_steps)
    mu = res.returns.reshape(-1, spec.reward_dim).mean(axis=0)
    return (prefs @ mu).tolist(), res.env_steps


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("envs", nargs="*", default=[s.name for s in SPECS])
    args = ap.parse_args()
    for name in args.envs:
        spec = envs.resolve(name)
        wall, cpu = time.perf_counter(), time.process_time()
        low, steps = random_low(spec)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        data = {
            "env": spec.name,
            "prefs_hash": envs.prefs_hash(envs.eval_prefs(spec)),
            "low": [round(x, 6) for x in low],
            "low_source": "R(λ) = λᵀμ, μ = mean undiscounted return of the uniform random policy over "
            "500 λ × 5 episodes (reset seeds 0–4), measured with benchmarks/make_normalisation.py "
            f"(mo-gymnasium {metadata.version('mo-gymnasium')})",
        }
        if spec.known_front is None:
            if spec.name not in PAPER_TOPLINE:
                print(f"{name}: no topline known (no front, no paper UT); writing low only")
            else:
                data["high"] = [PAPER_TOPLINE[spec.name]] * len(low)
                data["high_source"] = "constant: MORL-FB UT reported in the paper (tab:continuous); no SAC experts yet"
        (OUT / f"norm_{spec.name}.json").write_text(json.dumps(data) + "\n")
        print(f"{name}: mean random UT {np.mean(low):.3f} over {steps} env steps ({wall:.1f} s wall, {cpu:.1f} s CPU)")


if __name__ == "__main__":
    main()
