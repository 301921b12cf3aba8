"""Re-evaluate a stored checkpoint (``morlbench eval``) without touching the run's own files.

The algorithm is rebuilt from the manifest's resolved config, its checkpoint is loaded
(with ``weights_only=True``), and the evaluation protocol runs on the first ``prefs``
preferences of the env's Λ. The table goes to ``<run>/evals/eval_<step>_<prefs>x<episodes>.parquet``.

Zero-shot cross-objective transfer (``morlbench eval RUN --env TARGET``, :func:`transfer`): the same
checkpoint evaluated on another env that shares the run env's dynamics, with the first ``prefs`` λ of the
*target* env's Λ. The algorithm infers z_λ for those λ from its replay buffer with every reward
relabelled into the target objective space (``morlbench.envs.relabel``), then acts on the target env.
Results go to ``<run>/transfer/<target>/``: ``returns.parquet`` (the return table's schema, phase
``final``) and ``transfer.json`` (source, target, checkpoint step, protocol, relabelling, timings, the
table's sha256), each written atomically, the JSON last. Nothing else of the run changes.
"""

from __future__ import annotations

import hashlib
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from morlbench import registry, results
from morlbench.core import config as cfgmod
from morlbench.core.config import ConfigError
from morlbench.core.seeding import SeedBundle

#: Folder of a run's transfer evaluations, one sub-folder per target env.
TRANSFER = "transfer"
#: The record of one transfer evaluation (written after its return table).
TRANSFER_JSON = "transfer.json"
TRANSFER_SCHEMA = 1


class EvalError(ValueError):
    """The run folder or the requested checkpoint cannot be evaluated."""


@dataclass(slots=True)
class _Loaded:
    """A run's algorithm rebuilt at one of its checkpoints."""

    manifest: dict[str, Any]
    spec: Any
    algo: Any
    step: int
    seeds: SeedBundle


def _load(run_dir: Path, step: int | None) -> _Loaded:
    from morlbench import envs
    from morlbench.checkpoint import CheckpointDir, load_file
    from morlbench.envs.handle import Handle, StepCounter

    if not run_dir.is_dir():
        raise EvalError(f"{run_dir}: not a run folder")
    try:
        manifest = results.read_manifest(run_dir)
    except results.StoreError as err:
        raise EvalError(str(err)) from None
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
        if found is None:
            raise EvalError(f"{run_dir}: no loadable checkpoint")
        step, state, _ = found
    elif step not in steps:
        raise EvalError(f"no checkpoint at step {step} (available: {', '.join(map(str, steps))})")
    else:
        state = load_file(ckpts.file(step))
    info = envs.env_info(spec)
    seeds = SeedBundle(int(manifest["seed"]))
    handle = Handle(info, lambda: envs.make(spec), StepCounter())
    import torch

    torch.manual_seed(seeds.int("torch-init"))
    algo = cls(cfg, handle, seeds=seeds, device="cpu")
    algo.load_state_dict(state["algo"])
    return _Loaded(manifest, spec, algo, int(step), seeds)


def _run_evaluation(loaded: _Loaded, spec: Any, lam: np.ndarray, episodes: int, *, width: int,
                    max_episode_steps: int | None, stop: Any = None) -> Any:
    from morlbench import envs
    from morlbench.evaluation import evaluate

    algo = loaded.algo
    begin = getattr(algo, "begin_evaluation", None)
    if begin is not None:
        begin(loaded.seeds.int("eval", loaded.step))
    horizon = spec.max_episode_steps if max_episode_steps is None else min(spec.max_episode_steps, max_episode_steps)
    return evaluate(
        algo.act, lambda: envs.make(spec), lam, episodes, gamma=spec.gamma,
        max_episode_steps=horizon, width=min(width, len(lam) * episodes),
        select=getattr(algo, "policy_ids", None), observe=getattr(algo, "observe", None), stop=stop,
    )


def _summary(step: int, spec: Any, lam: np.ndarray, res: Any, prefix: str = "") -> str:
    from morlbench import metrics

    ut = metrics.utility(res.returns, lam)
    text = f"{prefix}step {step}: UT {ut:.4g}"
    if spec.ref_point is not None:
        text += f", HV {metrics.hypervolume(res.returns, np.asarray(spec.ref_point)):.4g}"
    return text + f" ({len(lam)} λ × {res.returns.shape[1]} episodes, {res.env_steps} env steps, {res.wall_s:.1f} s)"


def _check_size(prefs: int, episodes: int) -> None:
    from morlbench import envs

    if prefs <= 0 or episodes <= 0 or prefs > envs.N_EVAL_PREFS:
        raise EvalError(f"--prefs must be in 1..{envs.N_EVAL_PREFS} and --episodes positive")


def reevaluate(
    run_dir: str | Path, *, prefs: int = 500, episodes: int = 5, step: int | None = None, width: int = 500
) -> tuple[Path, str]:
    """Evaluate a checkpoint of ``run_dir``; returns (table path, one-line summary)."""
    from morlbench import envs

    run_dir = Path(run_dir)
    _check_size(prefs, episodes)
    loaded = _load(run_dir, step)
    spec = loaded.spec
    lam = envs.eval_prefs(spec)[:prefs]
    res = _run_evaluation(loaded, spec, lam, episodes, width=width, max_episode_steps=None)
    frame = results.returns_frame(loaded.step, "final", lam, np.arange(prefs), res.returns, res.disc_returns,
                                  res.lengths, res.policy_ids)
    out = run_dir / "evals" / f"eval_{loaded.step:012d}_{prefs}x{episodes}.parquet"
    results.atomic_write_parquet(out, frame)
    return out, _summary(loaded.step, spec, lam, res)


# ---------------------------------------------------------------------------- zero-shot transfer


def _message(err: Exception) -> str:
    """The text of an error (a KeyError's ``str`` adds quotes)."""
    return str(err.args[0]) if isinstance(err, KeyError) and err.args else str(err)


def transfer_dir(run_dir: str | Path, target: str) -> Path:
    """``<run>/transfer/<target short name>``."""
    from morlbench import envs

    try:
        name = envs.resolve(target).name
    except (KeyError, ValueError) as err:  # UnknownEnvError is a KeyError
        raise EvalError(_message(err)) from None
    return Path(run_dir) / TRANSFER / name.replace("/", "_")


def protocol_record(spec: Any, prefs: int, episodes: int, max_episode_steps: int | None) -> dict[str, Any]:
    """The protocol of a transfer evaluation on ``spec``, named ``full`` / ``smoke`` / ``custom`` by its values."""
    from morlbench import envs
    from morlbench.envs.specs import FULL_PROTOCOL

    name = "custom"
    for known in (FULL_PROTOCOL, spec.budget("smoke").protocol):
        if (prefs, episodes, max_episode_steps) == (known.prefs, known.episodes, known.max_episode_steps):
            name = known.name
    return {"name": name, "prefs": prefs, "episodes": episodes, "max_episode_steps": max_episode_steps,
            "prefs_hash": envs.prefs_hash(envs.eval_prefs(spec)[:prefs]), "pref_seed": spec.pref_seed,
            "reset_seeds": list(range(episodes))}


def read_transfer(folder: str | Path) -> dict[str, Any] | None:
    """The record of a stored transfer evaluation, or ``None`` when absent, unreadable or not matching its table."""
    import json

    folder = Path(folder)
    try:
        record = json.loads((folder / TRANSFER_JSON).read_text())
        data = (folder / results.RETURNS).read_bytes()
    except (OSError, ValueError):
        return None
    if not isinstance(record, dict) or record.get("returns_sha256") != hashlib.sha256(data).hexdigest():
        return None
    return record


def check_transfer(algo_cls: Any, source: str, target: str) -> Any:
    """The relabelling of ``source`` -> ``target`` for ``algo_cls``; :class:`EvalError` when either cannot transfer."""
    from morlbench.envs import relabel

    if getattr(algo_cls, "set_reward_relabel", None) is None:
        name = getattr(getattr(algo_cls, "Config", None), "name", getattr(algo_cls, "__name__", "?"))
        raise EvalError(f"{name} cannot transfer zero-shot to other objectives (it infers no policy from "
                        "rewards at test time; morl-fb and fb can)")
    try:
        return relabel.relabelling(source, target)
    except relabel.UnsupportedTransferError as err:
        raise EvalError(str(err)) from None


def transfer(
    run_dir: str | Path,
    target: str,
    *,
    prefs: int = 500,
    episodes: int = 5,
    step: int | None = None,
    width: int = 500,
    max_episode_steps: int | None = None,
    stop: Any = None,
) -> tuple[Path, str]:
    """Evaluate a checkpoint of ``run_dir`` zero-shot on ``target``; returns (result folder, one-line summary).

    Raises:
        EvalError: bad sizes, a run or checkpoint that cannot be loaded, an algorithm that cannot
            transfer, or an unsupported (run env, target) pair.
        morlbench.evaluation.EvaluationInterrupted: ``stop()`` became true (nothing is stored).
    """
    from morlbench import envs

    run_dir = Path(run_dir)
    _check_size(prefs, episodes)
    if max_episode_steps is not None and max_episode_steps <= 0:
        raise EvalError("max_episode_steps must be positive")
    try:
        tspec = envs.resolve(target)
    except (KeyError, ValueError) as err:
        raise EvalError(_message(err)) from None
    try:
        manifest = results.read_manifest(run_dir)
    except results.StoreError as err:
        raise EvalError(str(err)) from None
    try:
        algo_cls = registry.load(manifest["algo"])
    except registry.UnknownAlgorithmError as err:
        raise EvalError(str(err)) from None
    rel = check_transfer(algo_cls, manifest["env"], tspec.name)
    loaded = _load(run_dir, step)
    sspec = loaded.spec
    if tspec.obs_dim != sspec.obs_dim or tspec.action_dim != sspec.action_dim:
        raise EvalError(f"{tspec.name} and {sspec.name} differ in observation or action size")
    try:
        loaded.algo.set_reward_relabel(None if rel.identity else rel, tspec.reward_dim)
    except ValueError as err:
        raise EvalError(f"{manifest['algo']}: {err}") from None
    lam = envs.eval_prefs(tspec)[:prefs]
    cpu0 = time.process_time()
    res = _run_evaluation(loaded, tspec, lam, episodes, width=width, max_episode_steps=max_episode_steps, stop=stop)
    cpu_s = time.process_time() - cpu0
    frame = results.returns_frame(loaded.step, "final", lam, np.arange(prefs), res.returns, res.disc_returns,
                                  res.lengths, res.policy_ids)
    out = transfer_dir(run_dir, tspec.name)
    results.atomic_write_parquet(out / results.RETURNS, frame)
    from morlbench.runner.provenance import _now

    record = {
        "schema": TRANSFER_SCHEMA,
        "algo": manifest["algo"],
        "seed": manifest.get("seed"),
        "config_hash": manifest.get("config_hash"),
        "source": sspec.name,
        "target": tspec.name,
        "gym_id": tspec.gym_id,
        "checkpoint_step": loaded.step,
        "protocol": protocol_record(tspec, prefs, episodes, max_episode_steps),
        "objectives": list(tspec.objectives),
        "reward_dim": tspec.reward_dim,
        "ref_point": None if tspec.ref_point is None else list(tspec.ref_point),
        "ref_point_source": tspec.ref_point_source,
        "relabelling": rel.describe(),
        "z_inference": ("the run's own test-time inference (same env)" if rel.identity else
                        "replay transitions drawn uniformly, rewards relabelled into the target objective space"),
        "timings": {"wall_s": round(res.wall_s, 3), "cpu_s": round(cpu_s, 3), "env_steps": int(res.env_steps)},
        "returns_sha256": hashlib.sha256((out / results.RETURNS).read_bytes()).hexdigest(),
        "created_at": _now(),
    }
    results.atomic_write_json(out / TRANSFER_JSON, record)
    return out, _summary(loaded.step, tspec, lam, res, prefix=f"{sspec.name} -> {tspec.name}, ")
