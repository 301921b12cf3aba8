"""The state of one executing run: algorithm, counters, returns, train log, checkpoints, manifest."""

from __future__ import annotations

import contextlib
import os
import platform
import random
import signal
import socket
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from morlbench import results
from morlbench.core import config as cfgmod
from morlbench.core.seeding import SeedBundle
from morlbench.runner.faults import _Fault, _fire_in_evaluation
from morlbench.runner.plan import GRID_2D, TRACK_DRAWS, RunPlan
from morlbench.runner.provenance import _git_info, _now, _versions
from morlbench.runner.signals import StopFlag

#: Folder of a run's artifacts (``RUN/artifacts/<name>.npz``, from the algorithm's optional ``artifacts()``).
ARTIFACTS = "artifacts"

#: Seconds between two progress records in the manifest of a running run (``morlbench list runs``);
#: ``MORLBENCH_HEARTBEAT_S`` changes it (the tests use a fraction of a second).
HEARTBEAT_S = 10.0


def _heartbeat_s() -> float:
    try:
        return max(0.0, float(os.environ.get("MORLBENCH_HEARTBEAT_S", HEARTBEAT_S)))
    except ValueError:
        return HEARTBEAT_S


class _Run:
    """State of one executing run (kept out of the public API)."""

    def __init__(self, p: RunPlan, flag: StopFlag | None = None) -> None:
        from morlbench import envs
        from morlbench.envs.handle import Handle, StepCounter

        self.p = p
        self.dir = p.run_dir
        self.ckpts = _checkpoint_dir(self.dir)
        self.seeds = SeedBundle(p.request.seed)
        self.counter = StepCounter()
        spec = p.spec
        self.info = envs.env_info(spec)
        self.handle = Handle(self.info, lambda: envs.make(spec), self.counter)
        self.eval_envs: list[Any] = []
        self.returns = pd.DataFrame()
        self.log_rows: list[dict[str, Any]] = []
        self.wall = {"train_s": 0.0, "eval_s": 0.0, "eval_env_steps": 0}
        self.last_diag: dict[str, float] = {}
        self.started = _now()
        self.restarted: str | None = None
        self.resumes: list[int] = []
        self.git = _git_info()
        self.versions = _versions()
        self.last_checkpoint: int | None = None
        self.finished = False
        self.progress: dict[str, Any] | None = None
        self._beat = 0.0
        self.heartbeat_s = _heartbeat_s()
        self.fault: _Fault | None = None  # a fault of MORLBENCH_FAULT that fires in an evaluation
        self.flag = flag if flag is not None else StopFlag()

    # -- pieces -------------------------------------------------------------------------
    def build_algorithm(self) -> None:
        import torch

        torch.manual_seed(self.seeds.int("torch-init"))
        self.algo = self.p.algo_cls(self.p.cfg, self.handle, seeds=self.seeds, device=self.p.request.device)

    def manifest(self, status: str, **extra: Any) -> dict[str, Any]:
        p, req = self.p, self.p.request
        steps = self.counter.steps
        train_s = self.wall["train_s"]
        return {
            "status": status,
            "algo": req.algo,
            "label": req.label,
            "env": p.spec.name,
            "gym_id": p.spec.gym_id,
            "env_kwargs": dict(p.spec.kwargs),
            "reward_dim": p.spec.reward_dim,
            "objectives": list(p.spec.objectives),
            "ref_point": None if p.spec.ref_point is None else list(p.spec.ref_point),
            "ref_point_source": p.spec.ref_point_source,
            "env_data": self.env_data(),
            "seed": req.seed,
            "seeds": {name: self.seeds.int(name) for name in ("env", "torch-init", "eval")},
            "budget": p.budget_name,
            "preset": p.preset,
            "total_steps": p.total_steps,
            "schedule": {
                "eval_every": p.schedule.eval_every,
                "curve_prefs": p.schedule.curve_prefs,
                "curve_episodes": p.schedule.curve_episodes,
                "checkpoint_every": p.schedule.checkpoint_every,
                **({"track_prefs": p.track_prefs.tolist(), "track_episodes": TRACK_DRAWS * p.schedule.curve_episodes}
                   if len(p.track_prefs) else {}),
            },
            "eval": {
                "protocol": p.protocol.name,
                "prefs": len(p.prefs),
                "episodes": p.protocol.episodes,
                "max_episode_steps": p.protocol.max_episode_steps,
                "prefs_hash": p.prefs_hash,
                "pref_seed": p.spec.pref_seed,
                "reset_seeds": list(range(p.protocol.episodes)),
                "gamma": p.spec.gamma,
            },
            "config": cfgmod.to_dict(p.cfg),
            "config_hash": p.config_hash,
            "env_steps": steps,
            "resets": self.counter.resets,
            "internal_eval_steps": self.counter.internal_steps,
            "updates": int(self.last_diag.get("train/updates", 0)),
            "timings": {
                "train_s": round(train_s, 3),
                "eval_s": round(self.wall["eval_s"], 3),
                "eval_env_steps": int(self.wall["eval_env_steps"]),
                "train_s_per_100k_steps": round(train_s / steps * 1e5, 3) if steps else None,
            },
            "command": list(req.command) or sys.argv,
            "git": self.git,
            "versions": self.versions,
            "host": socket.gethostname(),
            "platform": platform.platform(),
            "device": req.device,
            "threads": _torch_threads(),
            "started_at": self.started,
            "updated_at": _now(),
            **({"restarted": self.restarted} if self.restarted else {}),
            **({"resumes": self.resumes} if self.resumes else {}),
            **({"progress": self.progress} if status == "running" and self.progress else {}),
            **({"resumed_from": self.resumes[-1]} if status == "running" and self.resumes else {}),
            **extra,
        }

    def heartbeat(self, phase: str, eta_s: float | None, *, force: bool = False) -> None:
        """Record where the running run is in its manifest (at most every :data:`HEARTBEAT_S`)."""
        now = time.monotonic()
        if not force and now - self._beat < self.heartbeat_s:
            return
        self._beat = now
        self.progress = {"phase": phase, "step": self.counter.steps, "total": self.p.total_steps,
                         "eta_s": None if eta_s is None else round(eta_s, 1), "at": _now()}
        results.write_manifest(self.dir, self.manifest("running"))

    def hard_exit(self, signum: int) -> None:
        """A second Ctrl-C: record ``interrupted`` at the newest checkpoint and exit at once.

        Every file of the run is written atomically (a temporary renamed into place), so an
        exit in the middle of a write leaves the old file and a temporary the next start removes.
        """
        code = 128 + signum
        try:
            if not self.finished:
                steps = self.ckpts.steps()
                at = steps[-1] if steps else 0
                name = signal.Signals(signum).name
                results.write_manifest(self.dir, self.manifest(
                    "interrupted", interrupted_at=at, env_steps=at, signal=name, exit_code=code,
                    error=f"a second {name} stopped it at once; it resumes from step {at}"))
        finally:
            os._exit(0 if self.finished else code)

    def env_data(self) -> dict[str, Any]:
        """Env-spec data the reports need, copied into the manifest (reports never import envs)."""
        from morlbench import envs

        if not hasattr(self, "_env_data"):
            front = envs.known_front(self.p.spec)
            self._env_data = {
                "known_front": None if front is None else front.tolist(),
                "hv_scale": self.p.spec.hv_scale,
                "ut_scale": self.p.spec.ut_scale,
                "normalisation": envs.normalisation(self.p.spec, len(self.p.prefs)),
            }
        return self._env_data

    def write_returns(self) -> None:
        results.atomic_write_parquet(self.dir / results.RETURNS, self.returns)

    def write_train_log(self) -> None:
        frame = pd.DataFrame(self.log_rows) if self.log_rows else pd.DataFrame({"step": [], "wall_s": []})
        results.atomic_write_parquet(self.dir / results.TRAIN_LOG, frame)

    def write_artifacts(self) -> None:
        """Write what the algorithm's optional ``artifacts()`` returns, ``{name: {key: array}}``, as
        ``artifacts/<name>.npz`` (atomically); algorithms without the method write nothing."""
        import io

        get = getattr(self.algo, "artifacts", None)
        for name, arrays in (get() if get is not None else {}).items():
            buf = io.BytesIO()
            np.savez(buf, **arrays)
            results.atomic_write_bytes(self.dir / ARTIFACTS / f"{results.check_name(name, 'artifact name')}.npz",
                                       buf.getvalue())

    def eval_size(self, phase: str) -> tuple[np.ndarray, int]:
        """``(prefs, episodes)`` of an evaluation of ``phase`` (curve | final | grid | track)."""
        p = self.p
        if phase == "track":
            return p.track_prefs, TRACK_DRAWS * p.schedule.curve_episodes
        if phase == "final":
            return p.prefs, p.protocol.episodes
        if phase == "grid":  # the 21-point grid of a 2-objective env, for front plots
            return GRID_2D, p.protocol.episodes
        return p.prefs[: p.schedule.curve_prefs], p.schedule.curve_episodes

    def evaluate(self, step: int, phase: str, *, stop: Callable[[], bool] | None = None,
                 progress: Callable[[int, int], None] | None = None) -> Any:
        """Run one evaluation, append its rows and rewrite ``returns.parquet``.

        Returns the :class:`~morlbench.evaluation.EvalResult` (falsy if a return is not
        finite). ``stop`` ends it early with ``EvaluationInterrupted``: nothing is stored.
        """
        from morlbench import envs
        from morlbench.evaluation import evaluate

        p, req = self.p, self.p.request
        prefs, episodes = self.eval_size(phase)
        n = len(prefs)
        begin = getattr(self.algo, "begin_evaluation", None)
        if begin is not None:
            begin(self.seeds.int("eval", step))
        width = min(req.eval_width, n * episodes)
        horizon = p.spec.max_episode_steps
        if p.protocol.max_episode_steps is not None:
            horizon = min(horizon, p.protocol.max_episode_steps)
        fault, self.fault = self.fault, None
        if fault is not None and (fault.phase != phase or step < fault.step):
            self.fault, fault = fault, None
        if fault is not None:
            stop = _fire_in_evaluation(fault, self.flag, stop)
        def rollouts(block_prefs: np.ndarray, block_episodes: int, reset_seeds: np.ndarray | None = None,
                     block_progress: Callable[[int, int], None] | None = progress) -> Any:
            return evaluate(
                self.algo.act,
                lambda: envs.make(p.spec),
                block_prefs,
                block_episodes,
                gamma=p.spec.gamma,
                max_episode_steps=horizon,
                width=width,
                reset_seeds=reset_seeds,
                select=getattr(self.algo, "policy_ids", None),
                observe=getattr(self.algo, "observe", None),
                envs=self.eval_envs,
                stop=stop,
                progress=block_progress,
            )

        res = self._track(step, prefs, rollouts, begin, progress) if phase == "track" else rollouts(prefs, episodes)
        self.wall["eval_s"] += res.wall_s
        self.wall["eval_env_steps"] += res.env_steps
        rows = results.returns_frame(
            step, phase, prefs[:n], np.arange(n), res.returns, res.disc_returns, res.lengths, res.policy_ids
        )
        if not self.returns.empty:
            keep = ~((self.returns["step"] == step) & (self.returns["phase"] == phase))
            self.returns = pd.concat([self.returns[keep], rows], ignore_index=True)
        else:
            self.returns = rows
        self.write_returns()
        return _Evaluated(res)

    def _track(self, step: int, prefs: np.ndarray, rollouts: Callable[..., Any], begin: Any,
               progress: Callable[[int, int], None] | None) -> Any:
        """The ``track`` evaluation: :data:`TRACK_DRAWS` blocks of ``curve_episodes`` episodes per λ, each
        after its own ``begin_evaluation`` seed (a fresh test-time z sample) and with its own reset seeds."""
        from morlbench.evaluation import EvalResult

        e = self.p.schedule.curve_episodes
        total = TRACK_DRAWS * len(prefs) * e
        parts = []
        for k in range(TRACK_DRAWS):
            if begin is not None:
                begin(self.seeds.int("track", step, k))
            done = k * len(prefs) * e

            def block_progress(n: int, _total: int, done: int = done) -> None:
                if progress is not None:
                    progress(done + n, total)

            parts.append(rollouts(prefs, e, np.arange(k * e, (k + 1) * e), block_progress))
        return EvalResult(
            np.concatenate([r.returns for r in parts], axis=1), np.concatenate([r.disc_returns for r in parts], axis=1),
            np.concatenate([r.lengths for r in parts], axis=1), parts[0].policy_ids,
            sum(r.env_steps for r in parts), sum(r.wall_s for r in parts))

    def checkpoint(self, step: int) -> None:
        import torch

        if self.last_checkpoint == step and self.ckpts.file(step).exists():
            return  # this state is stored already
        self.write_train_log()
        self.ckpts.save(
            step,
            {
                "step": step,
                "algo": self.algo.state_dict(),
                "counter": self.counter.state_dict(),
                "torch_rng": torch.get_rng_state(),
                "numpy_rng": list(np.random.get_state(legacy=True)),
                "python_rng": _py_state(),
                "wall": dict(self.wall),
                "last_diag": dict(self.last_diag),
                "config_hash": self.p.config_hash,
            },
        )
        self.write_artifacts()
        self.last_checkpoint = step

    def missing_curve_steps(self, frame: pd.DataFrame, step: int) -> list[int]:
        """Learning-curve evaluations before ``step`` that ``frame`` lacks."""
        p = self.p
        if p.schedule.eval_every <= 0:
            return []
        due = [0] + [b for b in p.boundaries() if b < step and p.is_curve_step(b)]
        return [s for s in due if s < step and not _has_rows(frame, s, "curve")]

    def restore(self) -> int:
        """Resume from the newest loadable checkpoint; returns its step (0 if none)."""
        import torch

        found = self.ckpts.load_latest()
        if found is None:
            if self.p.request.require_resume:
                raise RuntimeError(f"--resume given but {self.ckpts.path} holds no checkpoint")
            return 0
        step, state, problems = found
        for problem in problems:
            print(f"morlbench: skipped unreadable checkpoint {problem}", file=sys.stderr)
        if not getattr(self.algo, "resumable", True):
            # Reference adapters (ref-*) whose implementation cannot save its state: restart, and say so.
            why = (f"{self.p.request.algo} cannot resume from checkpoint {step} "
                   "(its implementation cannot save its state)")
            if self.p.request.require_resume:
                raise RuntimeError(f"--resume given but {why}")
            print(f"morlbench: {why}; restarting the run from step 0", file=sys.stderr)
            for old in self.ckpts.steps():
                with contextlib.suppress(OSError):
                    self.ckpts.file(old).unlink()
            self.restarted = why
            return 0
        if state.get("config_hash") != self.p.config_hash:
            raise RuntimeError(f"checkpoint {step} belongs to another config")
        stored = pd.DataFrame()
        if (self.dir / results.RETURNS).exists():
            try:
                frame = results.load_returns(self.dir)
                stored = frame[frame["step"] <= step].reset_index(drop=True)
            except results.StoreError as err:
                print(f"morlbench: {err}", file=sys.stderr)
        missing = self.missing_curve_steps(stored, step)
        if missing:
            # The evaluations before the checkpoint are lost (corrupt or deleted returns): only a
            # fresh start reproduces them. Never silent: say so, and drop the stale checkpoints.
            why = f"returns.parquet lacks the evaluations at steps {missing[:5]} before checkpoint {step}"
            if self.p.request.require_resume:
                raise RuntimeError(f"--resume given but {why}")
            print(f"morlbench: {why}; restarting the run from step 0", file=sys.stderr)
            for old in self.ckpts.steps():
                with contextlib.suppress(OSError):
                    self.ckpts.file(old).unlink()
            self.restarted = why
            return 0
        self.algo.load_state_dict(state["algo"])
        self.last_checkpoint = step
        self.counter.load_state_dict(state["counter"])
        torch.set_rng_state(state["torch_rng"])
        np.random.set_state(tuple(state["numpy_rng"]))
        random.setstate(_py_state_from(state["python_rng"]))
        self.wall.update(state["wall"])
        self.last_diag = dict(state.get("last_diag", {}))
        self.returns = stored
        if (self.dir / results.TRAIN_LOG).exists():
            with contextlib.suppress(Exception):
                log = pd.read_parquet(self.dir / results.TRAIN_LOG)
                self.log_rows = log[log["step"] <= step].to_dict("records")
        return step


class _Evaluated:
    """An evaluation's result; truthy when every return is finite."""

    def __init__(self, res: Any) -> None:
        self.res = res

    def __bool__(self) -> bool:
        return bool(self.res.all_finite)


def _has_rows(frame: pd.DataFrame, step: int, phase: str) -> bool:
    return not frame.empty and bool(((frame["step"] == step) & (frame["phase"] == phase)).any())


def _checkpoint_dir(run_dir: Path) -> Any:
    from morlbench.checkpoint import CheckpointDir

    return CheckpointDir(run_dir / results.CHECKPOINTS, keep=2)


def _torch_threads() -> int | None:
    try:
        import torch

        return int(torch.get_num_threads())
    except Exception:
        return None


def _py_state() -> list[Any]:
    version, internal, gauss = random.getstate()
    return [version, list(internal), gauss]


def _py_state_from(state: list[Any]) -> tuple[Any, ...]:
    version, internal, gauss = state
    return (version, tuple(internal), gauss)


def existing_status(run_dir: Path) -> dict[str, Any] | None:
    """The manifest of a run folder if it has a readable one."""
    try:
        return results.read_manifest(run_dir)
    except results.StoreError:
        return None


def is_complete(run_dir: Path) -> bool:
    """A run counts only when its manifest says complete and its returns load."""
    manifest = existing_status(run_dir)
    if manifest is None or manifest["status"] != "complete":
        return False
    try:
        results.load_returns(run_dir)
    except results.StoreError:
        return False
    return True


def live_note(manifest: dict[str, Any]) -> str:
    """``live: training, ETA 3m05s, budget smoke`` for the manifest of a running run.

    The runner records its ``progress`` (phase, step, ETA) in the manifest every
    :data:`HEARTBEAT_S` seconds; a manifest without it (an older run) reads ``live``.
    """
    progress = manifest.get("progress")
    if not isinstance(progress, dict):
        return "live"
    from morlbench.runner.progress import duration

    parts = [str(progress.get("phase") or "running")]
    eta = progress.get("eta_s")
    if isinstance(eta, (int, float)):
        parts.append(f"ETA {duration(eta)}")
    if manifest.get("budget"):
        parts.append(f"budget {manifest['budget']}")
    return "live: " + ", ".join(parts)
