"""Re-evaluate a stored checkpoint (``morlbench eval``) without touching the run's own files.

The algorithm is rebuilt from the manifest's resolved config, its checkpoint is loaded
(with ``weights_only=True``), and the evaluation protocol runs on the first ``prefs``
preferences of the env's Λ. The table goes to ``<run>/evals/eval_<step>_<prefs>x<episodes>.parquet``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from morlbench import registry, results
from morlbench.core import config as cfgmod
from morlbench.core.config import ConfigError
from morlbench.core.seeding import SeedBundle


class EvalError(ValueError):
    """The run folder or the requested checkpoint cannot be evaluated."""


def reevaluate(
    run_dir: str | Path, *, prefs: int = 500, episodes: int = 5, step: int | None = None, width: int = 500
) -> tuple[Path, str]:
    """Evaluate a checkpoint of ``run_dir``; returns (table path, one-line summary)."""
    from morlbench import envs, metrics
    from morlbench.checkpoint import CheckpointDir, load_file
    from morlbench.envs.handle import Handle, StepCounter
    from morlbench.evaluation import evaluate

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise EvalError(f"{run_dir}: not a run folder")
    try:
        manifest = results.read_manifest(run_dir)
    except results.StoreError as err:
        raise EvalError(str(err)) from None
    if prefs <= 0 or episodes <= 0 or prefs > envs.N_EVAL_PREFS:
        raise EvalError(f"--prefs must be in 1..{envs.N_EVAL_PREFS} and --episodes positive")
    try:
        cls = registry.load(manifest["algo"])
        cfg = cfgmod.replace(cls.Config(), manifest["config"], source="manifest")
    except (registry.UnknownAlgorithmError, ConfigError) as err:
        raise EvalError(f"cannot rebuild the algorithm of {run_dir}: {err}") from None
    if not getattr(cls, "resumable", True):  # ref-* adapters keep no trained state in their checkpoints
        raise EvalError(f"{manifest['algo']} keeps no trained state in its checkpoints: it cannot be re-evaluated")
    ref = manifest.get("ref_point")
    spec = envs.resolve(manifest["env"], ref_point=None if ref is None else tuple(ref))
    ckpts = CheckpointDir(run_dir / results.CHECKPOINTS)
    steps = ckpts.steps()
    if not steps:
        raise EvalError(f"{run_dir}: no checkpoint to evaluate")
    if step is None:
        found = ckpts.load_latest(quarantine=False)  # never touch the run's own files
        assert found is not None
        step, state, _ = found
    elif step not in steps:
        raise EvalError(f"no checkpoint at step {step} (available: {', '.join(map(str, steps))})")
    else:
        state = load_file(ckpts.file(step))
    info = envs.env_info(spec)
    seeds = SeedBundle(int(manifest["seed"]))
    counter = StepCounter()
    handle = Handle(info, lambda: envs.make(spec), counter)
    import torch

    torch.manual_seed(seeds.int("torch-init"))
    algo = cls(cfg, handle, seeds=seeds, device="cpu")
    algo.load_state_dict(state["algo"])
    lam = envs.eval_prefs(spec)[:prefs]
    begin = getattr(algo, "begin_evaluation", None)
    if begin is not None:
        begin(seeds.int("eval", int(step)))
    res = evaluate(
        algo.act, lambda: envs.make(spec), lam, episodes, gamma=spec.gamma,
        max_episode_steps=spec.max_episode_steps, width=min(width, prefs * episodes),
        select=getattr(algo, "policy_ids", None), observe=getattr(algo, "observe", None),
    )
    frame = results.returns_frame(int(step), "final", lam, np.arange(prefs), res.returns, res.disc_returns,
                                  res.lengths, res.policy_ids)
    out = run_dir / "evals" / f"eval_{int(step):012d}_{prefs}x{episodes}.parquet"
    results.atomic_write_parquet(out, frame)
    ut = metrics.utility(res.returns, lam)
    summary = f"step {step}: UT {ut:.4g}"
    if spec.ref_point is not None:
        summary += f", HV {metrics.hypervolume(res.returns, np.asarray(spec.ref_point)):.4g}"
    summary += f" ({prefs} λ × {episodes} episodes, {res.env_steps} env steps, {res.wall_s:.1f} s)"
    return out, summary
