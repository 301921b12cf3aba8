"""Write the per-preference normalisation data ``envs/data/norm_<env>.json``.

``low`` (score 0) is measured here: the uniform-random-action policy ignores λ, so its expected
return vector μ is shared by all preferences and R(λ) = λᵀμ. μ is the mean undiscounted return
of all 2,500 episodes of the protocol (the env's 500 λ × reset seeds 0–4) rolled out through the
harness evaluator. (A per-λ mean of only 5 episodes is too noisy: on DST it can coincide with
the optimum for some λ, which makes the per-λ normalisation blow up.) ``high`` (score 100) is the topline:
- envs with a known Pareto front: left out of the file; ``envs.normalisation`` derives the
  front's optimal utility max_f λᵀf per λ;
- MuJoCo envs with SAC experts (``--experts RESULTS_ROOT``: the complete ``sac-expert`` runs of the
  ``experts`` sweep stored there): E(λ) = max over experts e of λᵀG_e for every λ of the 500-λ
  evaluation set, G_e the expert's mean undiscounted return vector over its final evaluation (an
  expert ignores λ, so all its 500 × 5 episodes are rollouts of one policy) and over the seeds of
  the same config (same weight, budget and hash). Each expert is a policy, so the best of them is an
  attainable utility at every λ. Stored with ``topline = "sac-experts"``, the budget, the seeds and
  the expert runs' config hashes and weights. ``low`` is reused from the existing file when it was
  computed for the same Λ (``--remeasure-low`` measures it again);
- MuJoCo envs without experts: a constant per env — the MORL-FB UT the paper reports
  (tab:continuous) — stored with ``topline = "paper-constant"``, so reports name it.

    python benchmarks/make_normalisation.py dst walker2d ...   (default: every listed env)
    python benchmarks/make_normalisation.py --experts /tmp/expert_runs hopper3d halfcheetah2d

Prints, per env, the wall time and the CPU time of this process (``time.process_time``) of the
measurement.
"""

from __future__ import annotations

import argparse
import json
import time
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np

from morlbench import envs, results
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


def expert_returns(root: str | Path, env: str, prefs_hash: str) -> list[dict[str, Any]]:
    """The complete ``sac-expert`` runs of ``env`` under ``root``, grouped by config hash.

    One entry per config: ``config_hash``, ``weight``, ``budget``, ``steps``, ``seeds`` and ``G`` (the mean
    undiscounted return vector over the final evaluation's episodes and the config's seeds). Runs evaluated
    on another Λ than ``prefs_hash`` (e.g. the smoke protocol's subset is fine: the expert ignores λ) are kept;
    runs that are not complete are skipped.
    """
    del prefs_hash  # an expert's return does not depend on which λ rows it was rolled out for
    groups: dict[str, dict[str, Any]] = {}
    for rec in results.iter_runs(root):
        if rec.env != env or rec.algo != "sac-expert" or rec.status != "complete" or rec.manifest is None:
            continue
        _, g, _ = results.final_arrays(results.load_returns(rec.path))
        entry = groups.setdefault(rec.config_hash, {
            "config_hash": rec.config_hash,
            "weight": list(rec.manifest["config"]["weight"]),
            "budget": rec.manifest.get("budget"),
            "steps": rec.manifest.get("total_steps"),
            "seeds": [],
            "_G": [],
        })
        entry["seeds"].append(rec.seed)
        entry["_G"].append(g.reshape(-1, g.shape[-1]).mean(axis=0))
    out = []
    for entry in groups.values():
        entry["G"] = np.mean(entry.pop("_G"), axis=0).tolist()
        out.append(entry)
    return sorted(out, key=lambda e: e["weight"], reverse=True)


def expert_topline(prefs: np.ndarray, experts: list[dict[str, Any]]) -> np.ndarray:
    """E(λ) = max_e λᵀG_e per row of ``prefs (n, d)``."""
    g = np.asarray([e["G"] for e in experts], dtype=np.float64)  # (experts, d)
    return (np.asarray(prefs, dtype=np.float64) @ g.T).max(axis=1)


def _old_low(spec: envs.EnvSpec, folder: Path) -> list[float] | None:
    path = folder / f"norm_{spec.name}.json"
    if not path.is_file():
        return None
    old = json.loads(path.read_text())
    return old.get("low") if old.get("prefs_hash") == envs.prefs_hash(envs.eval_prefs(spec)) else None


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("envs", nargs="*", default=[s.name for s in SPECS])
    ap.add_argument("--experts", metavar="RESULTS_ROOT", help="derive the MuJoCo toplines from the sac-expert "
                    "runs stored under this results root (the experts sweep)")
    ap.add_argument("--remeasure-low", action="store_true", help="with --experts: measure the random policy "
                    "again instead of reusing the stored low")
    ap.add_argument("--out", type=Path, default=OUT, help=f"folder of the norm_<env>.json files (default {OUT})")
    args = ap.parse_args()
    for name in args.envs:
        spec = envs.resolve(name)
        wall, cpu = time.perf_counter(), time.process_time()
        old_low = None if (args.remeasure_low or not args.experts) else _old_low(spec, args.out)
        low, steps = (old_low, 0) if old_low is not None else random_low(spec)
        wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
        prefs = envs.eval_prefs(spec)
        data: dict[str, Any] = {
            "env": spec.name,
            "prefs_hash": envs.prefs_hash(prefs),
            "low": [round(x, 6) for x in low],
            "low_source": "R(λ) = λᵀμ, μ = mean undiscounted return of the uniform random policy over "
            "500 λ × 5 episodes (reset seeds 0–4), measured with benchmarks/make_normalisation.py "
            f"(mo-gymnasium {metadata.version('mo-gymnasium')})",
        }
        experts = expert_returns(args.experts, spec.name, data["prefs_hash"]) if args.experts else []
        if spec.known_front is None and experts:
            high = expert_topline(prefs, experts)
            if np.any(high <= np.asarray(low)):
                raise SystemExit(f"{name}: E(λ) <= R(λ) for {int(np.sum(high <= np.asarray(low)))} preferences "
                                 "(a data error: experts no better than the random policy); nothing written")
            budgets = sorted({str(e["budget"]) for e in experts})
            data["high"] = [round(float(x), 6) for x in high]
            data["topline"] = "sac-experts"
            data["high_source"] = (
                f"sac-experts: E(λ) = max over {len(experts)} SAC experts e of λᵀG_e (G_e: mean undiscounted "
                f"return of the expert's final evaluation and seeds), budget {'/'.join(budgets)}"
            )
            data["experts"] = [{k: e[k] for k in ("weight", "config_hash", "budget", "steps", "seeds", "G")}
                               for e in experts]
        elif spec.known_front is None:
            if spec.name not in PAPER_TOPLINE:
                print(f"{name}: no topline known (no front, no paper UT); writing low only")
            else:
                data["high"] = [PAPER_TOPLINE[spec.name]] * len(low)
                data["topline"] = "paper-constant"
                data["high_source"] = "constant: MORL-FB UT reported in the paper (tab:continuous); no SAC experts yet"
        if args.experts and spec.known_front is None and not experts:
            print(f"{name}: no complete sac-expert run under {args.experts}; topline stays the paper constant")
        (args.out / f"norm_{spec.name}.json").write_text(json.dumps(data) + "\n")
        print(f"{name}: mean random UT {np.mean(low):.3f} over {steps} env steps ({wall:.1f} s wall, {cpu:.1f} s CPU)")


if __name__ == "__main__":
    main()
