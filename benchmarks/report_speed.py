"""Time of ``morlbench report`` on a synthetic results store (issue target: ≤ 30 s CPU time).

Writes a store of ``--algos`` algorithms × ``--envs`` envs × ``--seeds`` seeds of complete runs with the
full evaluation protocol (500 λ × 5 episodes), ten learning-curve evaluations per run (the env's ``cpu``
budget curve set) and the runner's manifest fields, taking each env's preferences, reference point,
known front and normalisation data from its spec, then times ``morlbench report`` on it in a child
process with the default bootstrap replicates and ``--allow-mixed`` (the envs' toplines come from
different sources), measuring wall and CPU time of the child, plots included.

The returns are synthetic, not trained: per run a skill ``q`` in [0, 1] (algorithm skill plus seed
noise; ``random`` scores about 0), per λ a utility ``low + q·(high − low)`` from the env's normalisation
data; a discrete env with a known front returns the front point best for λ with probability ``q`` and a
random front point otherwise; a continuous env returns the utility along λ (``u·λ/|λ|²``) plus episode
noise.

    python benchmarks/report_speed.py                          # 12 × 10 × 5, default reps
    python benchmarks/report_speed.py --algos 4 --envs 3 --seeds 3 --keep /tmp/store
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from morlbench import envs, results

#: Envs of the synthetic store, in this order (the first ``--envs``).
ENVS = (
    "dst",
    "fruit-tree",
    "fruit-tree5",
    "halfcheetah2d",
    "walker2d",
    "hopper2d",
    "hopper3d",
    "ant3d",
    "humanoid2d",
    "hopper4d",
    "fruit-tree7",
    "humanoid5d",
)
#: Algorithm names (the registry's five, then made-up ones); ``random`` scores about 0.
ALGOS = ("morl-fb", "capql", "envelope", "fb", "random", *(f"algo-{k:02d}" for k in range(1, 20)))
EPISODES = 5
TOTAL_STEPS = 200_000
CURVE_EVALS = 10


def _skill(algo: str) -> float:
    if algo == "random":
        return 0.0
    return 0.2 + 0.75 * ((sum(map(ord, algo)) * 37) % 100) / 100.0


def _returns(
    rng: np.random.Generator, prefs: np.ndarray, q: float, norm: dict | None, front: np.ndarray | None, episodes: int
) -> np.ndarray:
    """``ndarray[n, episodes, d]`` returns of skill ``q`` for preferences ``prefs``."""
    n, d = prefs.shape
    if front is not None:
        best = np.argmax(prefs @ front.T, axis=1)
        lucky = rng.random((n, episodes)) < q
        pick = np.where(lucky, best[:, None], rng.integers(0, len(front), size=(n, episodes)))
        return front[pick]
    if norm is not None:
        low, high = np.asarray(norm["low"])[:n], np.asarray(norm["high"])[:n]
    else:
        low, high = np.zeros(n), np.full(n, 1000.0)
    u = low + np.clip(q + rng.normal(0.0, 0.05, size=n), -0.1, 1.2) * (high - low)
    direction = prefs / np.sum(prefs**2, axis=1, keepdims=True)
    g = u[:, None, None] * direction[:, None, :]
    return g + rng.normal(0.0, 0.02 * np.abs(high - low).mean() + 1e-6, size=(n, episodes, d))


def write_store(root: Path, n_algos: int, n_envs: int, n_seeds: int, seed: int = 0) -> int:
    """Writes the synthetic store; returns the number of runs."""
    rng = np.random.default_rng(seed)
    count = 0
    for env_name in ENVS[:n_envs]:
        spec = envs.resolve(env_name)
        prefs = envs.eval_prefs(spec)
        phash = envs.prefs_hash(prefs)
        norm = envs.normalisation(spec, len(prefs))
        front = envs.known_front(spec)
        curve_budget = spec.budgets["cpu"]
        ids = np.arange(len(prefs))
        env_data = {
            "known_front": None if front is None else front.tolist(),
            "hv_scale": spec.hv_scale,
            "ut_scale": spec.ut_scale,
            "normalisation": norm,
        }
        for algo in ALGOS[:n_algos]:
            for s in range(n_seeds):
                q = max(0.0, _skill(algo) + rng.normal(0.0, 0.05)) if algo != "random" else 0.0
                run = results.run_dir(root, env_name, algo, "0123456789", s)
                run.mkdir(parents=True, exist_ok=True)
                g = _returns(rng, prefs, q, norm, front, EPISODES)
                lengths = np.full(g.shape[:2], spec.max_episode_steps)
                frames = []
                n_curve, e_curve = curve_budget.curve_prefs, curve_budget.curve_episodes
                for k in range(CURVE_EVALS):
                    step = k * TOTAL_STEPS // CURVE_EVALS
                    cg = _returns(rng, prefs[:n_curve], q * (k + 1) / CURVE_EVALS, norm, front, e_curve)
                    frames.append(
                        results.returns_frame(
                            step, "curve", prefs[:n_curve], ids[:n_curve], cg, cg, lengths[:n_curve, :e_curve]
                        )
                    )
                frames.append(results.returns_frame(TOTAL_STEPS, "final", prefs, ids, g, g, lengths))
                results.atomic_write_parquet(run / results.RETURNS, pd.concat(frames, ignore_index=True))
                train_s = 3600.0 * (1.0 + rng.random())
                results.write_manifest(
                    run,
                    {
                        "status": "complete",
                        "algo": algo,
                        "label": None,
                        "env": env_name,
                        "seed": s,
                        "config_hash": "0123456789",
                        "budget": "cpu",
                        "preset": "cpu",
                        "total_steps": TOTAL_STEPS,
                        "reward_dim": spec.reward_dim,
                        "objectives": list(spec.objectives),
                        "ref_point": None if spec.ref_point is None else list(spec.ref_point),
                        "ref_point_source": spec.ref_point_source,
                        "env_data": env_data,
                        "eval": {
                            "prefs": len(prefs),
                            "episodes": EPISODES,
                            "prefs_hash": phash,
                            "protocol": "full",
                            "max_episode_steps": spec.max_episode_steps,
                        },
                        "env_steps": TOTAL_STEPS,
                        "internal_eval_steps": 0,
                        "updates": TOTAL_STEPS - 1000,
                        "timings": {
                            "train_s": train_s,
                            "eval_s": 300.0,
                            "eval_env_steps": len(prefs) * EPISODES * spec.max_episode_steps,
                            "train_s_per_100k_steps": train_s / TOTAL_STEPS * 1e5,
                        },
                        "host": "synthetic",
                        "device": "cpu",
                    },
                )
                count += 1
    return count


def time_report(root: Path, out: Path, extra: list[str]) -> dict[str, float]:
    """Wall and CPU seconds (user + system) of ``morlbench report`` in a child process."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    start = time.perf_counter()
    cmd = [sys.executable, "-c", "from morlbench.cli import app; app()", "--results", str(root), "report"]
    # --allow-mixed: the envs' toplines (score 100) come from different sources (known fronts for the
    # discrete envs, the paper's constants for MuJoCo), which the report pools only when asked to.
    cmd += ["--out", str(out), "--allow-mixed", *extra]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    wall = time.perf_counter() - start
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"wall_s": wall, "cpu_s": cpu}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--algos", type=int, default=12)
    ap.add_argument("--envs", type=int, default=10)
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--reps", type=int, default=None, help="bootstrap replicates (default: report's default)")
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--keep", type=Path, default=None, help="write the store (and report) here and keep them")
    args = ap.parse_args()
    if not (1 <= args.algos <= len(ALGOS) and 1 <= args.envs <= len(ENVS) and args.seeds >= 1):
        ap.error(f"--algos 1..{len(ALGOS)}, --envs 1..{len(ENVS)}, --seeds >= 1")
    base = args.keep or Path(tempfile.mkdtemp(prefix="morlbench-report-speed-"))
    root, out = base / "store", base / "report"
    if root.exists():
        shutil.rmtree(root)
    start = time.perf_counter()
    n = write_store(root, args.algos, args.envs, args.seeds)
    written = time.perf_counter() - start
    extra = [] if args.reps is None else ["--reps", str(args.reps)]
    extra += ["--no-plots"] if args.no_plots else []
    timing = time_report(root, out, extra)
    record = {
        "runs": n,
        "algos": args.algos,
        "envs": args.envs,
        "seeds": args.seeds,
        "reps": args.reps or "default",
        "plots": not args.no_plots,
        "store_written_s": round(written, 1),
        "report_wall_s": round(timing["wall_s"], 1),
        "report_cpu_s": round(timing["cpu_s"], 1),
        "target_cpu_s": 30.0,
        "cpu": platform.processor() or platform.machine(),
        "cores": os.cpu_count(),
    }
    print(json.dumps(record, indent=2))
    if args.keep is None:
        shutil.rmtree(base, ignore_errors=True)


if __name__ == "__main__":
    main()
