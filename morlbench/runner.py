"""One (algorithm, env, seed) run: plan, train on the schedule, evaluate, checkpoint, store.

The harness owns everything that is not learning (STYLE principle 2). :func:`plan` resolves
and validates the request (nothing is computed or written if it fails), :func:`execute` runs
it: build the budget-counted env handle, construct the algorithm, resume from the newest
loadable checkpoint, then alternate ``algo.train(until_env_step=b)`` with learning-curve
evaluations and checkpoints at the schedule's boundaries, and finish with the final
500 λ × 5 episode evaluation. ``manifest.json`` is the last write of a finished run.
"""

from __future__ import annotations

import contextlib
import os
import platform
import random
import signal
import socket
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from morlbench import __version__, configs, registry, results
from morlbench.core import config as cfgmod
from morlbench.core import weights
from morlbench.core.config import ConfigError
from morlbench.core.protocol import diagnostics_are_finite
from morlbench.core.seeding import SeedBundle
from morlbench.envs.specs import Budget, EnvSpec, UnknownEnvError

#: The 21-point preference grid (0, 1), (0.05, 0.95), …, (1, 0) evaluated for 2-objective envs.
GRID_2D = weights.grid_2d(21)

#: Exit codes (STYLE §4): 0 success, 1 runtime failure, 2 usage error, 128 + signal when stopped.
EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2


class UsageError(ValueError):
    """A request that cannot run as given (exit code 2); raised before any compute."""


@dataclass(frozen=True)
class RunRequest:
    """What the user asked for (the ``morlbench run`` options).

    Attributes:
        algo: registered algorithm name.
        env: env short name, alias or MO-Gymnasium id.
        seed: run seed.
        budget: ``smoke`` | ``cpu`` | ``paper`` or a positive number of env steps.
        preset: config preset (``smoke`` | ``cpu`` | ``paper``); defaults to the budget's name,
            or ``paper`` for a numeric budget.
        overrides: ``--set`` values (already parsed, not yet type-checked).
        results: results root.
        device: torch device.
        ref_point: HV reference point for an env without one.
        eval_prefs: preferences of the final evaluation (the first ones of Λ).
        eval_episodes: episodes per preference of the final evaluation.
        eval_every: env steps between learning-curve evaluations (0 disables them).
        curve_prefs: preferences of a learning-curve evaluation.
        curve_episodes: episodes per preference of a learning-curve evaluation.
        checkpoint_every: env steps between checkpoints.
        eval_width: environments stepping together in an evaluation.
        threads: torch intra-op threads (``None``: ``MORLBENCH_THREADS`` or torch's default).
        require_resume: fail unless a checkpoint can be loaded (``--resume``).
        progress: show a progress bar on stderr (only when it is a terminal).
        command: the command line, for the manifest.
        label: row label for reports (e.g. a sweep variant's name); not part of the config hash.
    """

    algo: str
    env: str
    seed: int = 0
    budget: str | int = "paper"
    preset: str | None = None
    overrides: Mapping[str, Any] = field(default_factory=dict)
    results: Path = Path("runs")
    device: str = "cpu"
    ref_point: tuple[float, ...] | None = None
    eval_prefs: int = 500
    eval_episodes: int = 5
    eval_every: int | None = None
    curve_prefs: int | None = None
    curve_episodes: int | None = None
    checkpoint_every: int | None = None
    eval_width: int = 500
    threads: int | None = None
    require_resume: bool = False
    progress: bool = True
    command: tuple[str, ...] = ()
    label: str | None = None


@dataclass(frozen=True)
class RunPlan:
    """A validated request: everything needed to execute, nothing computed yet."""

    request: RunRequest
    spec: EnvSpec
    algo_cls: Any
    cfg: Any
    preset: str
    budget_name: str
    schedule: Budget
    prefs: np.ndarray
    prefs_hash: str
    config_hash: str
    run_dir: Path

    @property
    def total_steps(self) -> int:
        return self.schedule.steps

    def boundaries(self) -> list[int]:
        """Steps at which training pauses: curve evaluations, checkpoints and the end."""
        total = self.total_steps
        points = {total}
        for every in (self.schedule.eval_every, self.schedule.checkpoint_every):
            if every > 0:
                points.update(range(every, total, every))
        return sorted(points)

    def is_curve_step(self, step: int) -> bool:
        every = self.schedule.eval_every
        return every > 0 and step < self.total_steps and step % every == 0

    def is_checkpoint_step(self, step: int) -> bool:
        every = self.schedule.checkpoint_every
        return every > 0 and step % every == 0


@dataclass(frozen=True)
class RunOutcome:
    status: str
    run_dir: Path
    exit_code: int
    message: str = ""


def _parse_budget(budget: str | int, spec: EnvSpec) -> tuple[str, Budget]:
    if isinstance(budget, str) and budget in spec.budgets:
        return budget, spec.budget(budget)
    try:
        steps = int(str(budget).replace("_", ""))
    except ValueError:
        raise UsageError(
            f"invalid budget {budget!r}: use {', '.join(spec.budgets)} or a positive number of env steps"
        ) from None
    if steps <= 0:
        raise UsageError(f"invalid budget {steps}: the number of env steps must be positive")
    base = spec.budget("cpu")
    return str(steps), Budget(
        steps=steps,
        eval_every=max(steps // 10, 1),
        curve_prefs=base.curve_prefs,
        curve_episodes=base.curve_episodes,
        checkpoint_every=max(steps // 10, 1),
    )


def plan(req: RunRequest) -> RunPlan:
    """Resolve and validate ``req``; raises :class:`UsageError` before any compute."""
    from morlbench import envs

    try:
        algo_cls = registry.load(req.algo)
    except registry.UnknownAlgorithmError as err:
        raise UsageError(str(err)) from None
    try:
        spec = envs.resolve(req.env, ref_point=req.ref_point)
    except UnknownEnvError as err:
        raise UsageError(str(err)) from None
    except ValueError as err:
        raise UsageError(str(err)) from None
    if spec.action_kind not in algo_cls.action_kinds:
        raise UsageError(
            f"{req.algo} supports {'/'.join(sorted(algo_cls.action_kinds))} actions; "
            f"{spec.name} has {spec.action_kind} actions"
        )
    budget_name, schedule = _parse_budget(req.budget, spec)
    preset = req.preset or (budget_name if budget_name in configs.PRESETS else "paper")
    try:
        cfg = configs.resolve(algo_cls, req.algo, spec.name, preset, dict(req.overrides))
    except ConfigError as err:
        raise UsageError(str(err)) from None
    for name, value in (
        ("eval_prefs", req.eval_prefs),
        ("eval_episodes", req.eval_episodes),
        ("eval_width", req.eval_width),
    ):
        if value <= 0:
            raise UsageError(f"{name} must be positive, got {value}")
    if req.eval_prefs > envs.N_EVAL_PREFS:
        raise UsageError(f"eval_prefs is at most {envs.N_EVAL_PREFS} (the size of Λ)")
    schedule = Budget(
        steps=schedule.steps,
        eval_every=schedule.eval_every if req.eval_every is None else req.eval_every,
        curve_prefs=min(req.curve_prefs or schedule.curve_prefs, req.eval_prefs),
        curve_episodes=req.curve_episodes or schedule.curve_episodes,
        checkpoint_every=req.checkpoint_every or schedule.checkpoint_every,
    )
    if schedule.eval_every < 0 or schedule.checkpoint_every <= 0:
        raise UsageError("eval_every must be >= 0 and checkpoint_every > 0")
    prefs = envs.eval_prefs(spec)[: req.eval_prefs]
    phash = envs.prefs_hash(prefs)
    identity = {
        "algo": req.algo,
        "config": cfgmod.to_dict(cfg),
        "env": spec.name,
        "gym_id": spec.gym_id,
        "env_kwargs": dict(spec.kwargs),
        "steps": schedule.steps,
        "schedule": {"eval_every": schedule.eval_every, "curve_prefs": schedule.curve_prefs,
                     "curve_episodes": schedule.curve_episodes},
        "eval": {"prefs": req.eval_prefs, "episodes": req.eval_episodes, "prefs_hash": phash},
    }
    chash = cfgmod.stable_hash(identity)
    _check_results_root(Path(req.results))
    try:
        folder = results.run_dir(req.results, _env_folder(spec.name), req.algo, chash, req.seed)
    except ValueError as err:
        raise UsageError(str(err)) from None
    return RunPlan(req, spec, algo_cls, cfg, preset, budget_name, schedule, prefs, phash, chash, folder)


def _check_results_root(root: Path) -> None:
    """The results root must be (or be creatable as) a writable directory."""
    probe = root
    while not probe.exists() and probe.parent != probe:
        probe = probe.parent
    if not probe.is_dir():
        raise UsageError(f"results root {root}: {probe} is not a directory")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise UsageError(f"results root {root}: {probe} is not writable")


def _env_folder(name: str) -> str:
    return name.replace("/", "_")


# ---------------------------------------------------------------------------- provenance


def _git_info() -> dict[str, Any]:
    src = Path(__file__).resolve().parent.parent
    try:
        sha = subprocess.run(
            ["git", "-C", str(src), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5, check=True
        ).stdout.strip()
        dirty = bool(
            subprocess.run(
                ["git", "-C", str(src), "status", "--porcelain", "--untracked-files=no"],
                capture_output=True, text=True, timeout=5, check=True,
            ).stdout.strip()
        )
        return {"sha": sha, "dirty": dirty}
    except (OSError, subprocess.SubprocessError):
        return {"sha": None, "dirty": None}


def _versions() -> dict[str, str | None]:
    from importlib import metadata

    out: dict[str, str | None] = {"python": platform.python_version(), "morlbench": __version__}
    for pkg in ("torch", "numpy", "gymnasium", "mo-gymnasium", "mujoco", "pandas", "pyarrow"):
        try:
            out[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            out[pkg] = None
    return out


def _now() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


# ---------------------------------------------------------------------------- signals & faults


class _StopFlag:
    """Set by SIGINT/SIGTERM (and by submitit's checkpoint signal) while a run executes."""

    def __init__(self) -> None:
        self.signum: int | None = None

    def __call__(self, signum: int, frame: Any) -> None:
        self.signum = signum


#: Signals that stop a run at a checkpoint: SIGINT, SIGTERM, and SIGUSR2 (submitit's and Slurm's
#: timeout/preemption signal, which Slurm may deliver to every process of the job step).
STOP_SIGNALS: tuple[signal.Signals, ...] = (signal.SIGINT, signal.SIGTERM) + (
    (signal.SIGUSR2,) if hasattr(signal, "SIGUSR2") else ()
)


@contextlib.contextmanager
def _signal_handlers(flag: _StopFlag) -> Iterator[None]:
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, flag) for s in STOP_SIGNALS}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


_FAULT_KINDS = ("nan", "crash", "kill", "raise", "hang")
_FAULT_KEYS = ("seed", "algo", "env")


@dataclass(frozen=True)
class _Fault:
    kind: str
    step: int


def _fault(p: RunPlan | None = None) -> _Fault | None:
    """Fault injection for the reliability tests, from ``MORLBENCH_FAULT``.

    ``KIND@STEP[:KEY=VALUE[|VALUE…][,KEY=VALUE…]]``: KIND is ``nan`` (a NaN diagnostic),
    ``crash`` (``os._exit(1)``), ``kill`` (SIGKILL itself), ``raise`` (an exception) or ``hang``
    (wait, at most 10 min, for a stop signal); KEY is ``seed``, ``algo`` or ``env`` and limits
    the fault to matching runs (``crash@500:seed=1``, ``hang@100:seed=2|3``). The fault fires
    once, at the first diagnostic at or past STEP, in a run that started below STEP (a run
    resumed at or past STEP does not fire it again).
    """
    value = os.environ.get("MORLBENCH_FAULT")
    if not value:
        return None
    head, _, scope = value.partition(":")
    kind, _, step = head.partition("@")
    if kind not in _FAULT_KINDS:
        raise ValueError(f"MORLBENCH_FAULT: unknown kind {kind!r} (valid: {', '.join(_FAULT_KINDS)})")
    if p is not None and scope:
        actual = {"seed": str(p.request.seed), "algo": p.request.algo, "env": p.spec.name}
        for cond in scope.split(","):
            key, _, allowed = cond.partition("=")
            if key not in _FAULT_KEYS:
                valid = ", ".join(_FAULT_KEYS)
                raise ValueError(f"MORLBENCH_FAULT: unknown scope key {key!r} (valid: {valid})")
            if actual[key] not in allowed.split("|"):
                return None
    return _Fault(kind, int(step or 0))


def _hang(flag: _StopFlag, limit_s: float = 600.0) -> None:
    """The ``hang`` fault: block until a stop signal sets ``flag``.

    If ``MORLBENCH_FAULT_READY`` names a directory, a file named after this process id is created
    in it when the hang begins, so a test can send its signal while the run waits at the fault step
    (a signal that came earlier would stop the run at an earlier step).
    """
    ready = os.environ.get("MORLBENCH_FAULT_READY")
    if ready:
        Path(ready).mkdir(parents=True, exist_ok=True)
        (Path(ready) / str(os.getpid())).touch()
    deadline = time.monotonic() + limit_s
    while flag.signum is None and time.monotonic() < deadline:
        time.sleep(0.01)


# ---------------------------------------------------------------------------- run lock

#: Held (``flock``) by the process executing a run; a stale ``running`` manifest has no holder.
RUN_LOCK = ".lock"


@contextlib.contextmanager
def _run_lock(run_dir: Path) -> Iterator[bool]:
    """Hold the run folder's exclusive lock; yields False if another live process holds it."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX: no locking
        yield True
        return
    fd = os.open(run_dir / RUN_LOCK, os.O_RDWR | os.O_CREAT, 0o644)
    try:
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            yield False
            return
        except OSError as err:  # a filesystem without locks (some NFS setups): run unlocked
            print(f"morlbench: cannot lock {run_dir / RUN_LOCK} ({err}); running without a lock", file=sys.stderr)
            yield True
            return
        os.ftruncate(fd, 0)
        os.write(fd, f"{socket.gethostname()} {os.getpid()}\n".encode())
        try:
            yield True
        finally:
            fcntl.flock(fd, fcntl.LOCK_UN)
    finally:
        os.close(fd)


def run_lock_held(run_dir: str | Path) -> bool:
    """True while a live process executes the run in ``run_dir``."""
    try:
        import fcntl
    except ImportError:  # pragma: no cover
        return False
    try:
        fd = os.open(Path(run_dir) / RUN_LOCK, os.O_RDONLY)
    except OSError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except BlockingIOError:
        return True
    except OSError:  # no locking on this filesystem
        return False
    else:
        fcntl.flock(fd, fcntl.LOCK_UN)
        return False
    finally:
        os.close(fd)


# ---------------------------------------------------------------------------- execution


class _Progress:
    """A transient step bar with ETA on stderr; silent when stderr is not a terminal."""

    def __init__(self, enabled: bool, total: int, label: str, start: int) -> None:
        self.bar = None
        if not (enabled and sys.stderr.isatty()):
            return
        from rich.console import Console
        from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeRemainingColumn

        self.bar = Progress(
            TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TextColumn("steps"),
            TimeRemainingColumn(), console=Console(stderr=True), transient=True,
        )
        self.task = self.bar.add_task(label, total=total, completed=start)
        self.bar.start()

    def update(self, step: int, note: str | None = None) -> None:
        if self.bar is not None:
            self.bar.update(self.task, completed=step, **({"description": note} if note else {}))

    def close(self) -> None:
        if self.bar is not None:
            self.bar.stop()


class _Run:
    """State of one executing run (kept out of the public API)."""

    def __init__(self, p: RunPlan) -> None:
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
            },
            "eval": {
                "prefs": len(p.prefs),
                "episodes": req.eval_episodes,
                "prefs_hash": p.prefs_hash,
                "pref_seed": p.spec.pref_seed,
                "reset_seeds": list(range(req.eval_episodes)),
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
            "git": _git_info(),
            "versions": _versions(),
            "host": socket.gethostname(),
            "platform": platform.platform(),
            "device": req.device,
            "threads": _torch_threads(),
            "started_at": self.started,
            "updated_at": _now(),
            **({"restarted": self.restarted} if self.restarted else {}),
            **({"resumes": self.resumes} if self.resumes else {}),
            **extra,
        }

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

    def evaluate(self, step: int, phase: str) -> bool:
        """Run one evaluation, append its rows and rewrite ``returns.parquet``; False if non-finite."""
        from morlbench import envs
        from morlbench.evaluation import evaluate

        p, req = self.p, self.p.request
        prefs = p.prefs
        if phase == "final":
            n, episodes = len(p.prefs), req.eval_episodes
        elif phase == "grid":  # the 21-point grid of a 2-objective env, for front plots (DESIGN §3)
            prefs = GRID_2D
            n, episodes = len(prefs), req.eval_episodes
        else:
            n, episodes = p.schedule.curve_prefs, p.schedule.curve_episodes
        begin = getattr(self.algo, "begin_evaluation", None)
        if begin is not None:
            begin(self.seeds.int("eval", step))
        width = min(req.eval_width, n * episodes)
        res = evaluate(
            self.algo.act,
            lambda: envs.make(p.spec),
            prefs[:n],
            episodes,
            gamma=p.spec.gamma,
            max_episode_steps=p.spec.max_episode_steps,
            width=width,
            select=getattr(self.algo, "policy_ids", None),
            envs=self.eval_envs,
        )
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
        return res.all_finite

    def checkpoint(self, step: int) -> None:
        import torch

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


def execute(p: RunPlan) -> RunOutcome:
    """Run (or resume, or skip) a planned run. Never raises for a failing algorithm.

    The run folder's lock (:data:`RUN_LOCK`) is held throughout, so two processes never
    execute one run at once: the second returns status ``busy`` (exit code 1).
    """
    p.run_dir.mkdir(parents=True, exist_ok=True)
    with _run_lock(p.run_dir) as held:
        if not held:
            return RunOutcome("busy", p.run_dir, EXIT_FAILED, "another live process is executing this run")
        return _execute_locked(p)


def _execute_locked(p: RunPlan) -> RunOutcome:
    req = p.request
    manifest = existing_status(p.run_dir)
    if manifest is not None and manifest["status"] == "complete" and is_complete(p.run_dir):
        return RunOutcome("complete", p.run_dir, EXIT_OK, "already complete; nothing to do")
    if manifest is not None and manifest["status"] == "diverged":
        return RunOutcome(
            "diverged", p.run_dir, EXIT_FAILED,
            f"diverged at step {manifest.get('diverged_at')}; delete the folder to run it again",
        )
    threads = req.threads or (int(os.environ["MORLBENCH_THREADS"]) if os.environ.get("MORLBENCH_THREADS") else None)
    if threads:
        import torch

        torch.set_num_threads(threads)
    p.run_dir.mkdir(parents=True, exist_ok=True)
    results.clean_temp_files(p.run_dir)
    results.clean_temp_files(p.run_dir / results.CHECKPOINTS)
    run = _Run(p)
    flag = _StopFlag()
    try:
        run.build_algorithm()
        start_step = run.restore()
    except Exception as err:
        results.write_manifest(p.run_dir, run.manifest("failed", error=f"{type(err).__name__}: {err}",
                                                       exit_code=EXIT_FAILED))
        traceback.print_exc(file=sys.stderr)
        return RunOutcome("failed", p.run_dir, EXIT_FAILED, f"{type(err).__name__}: {err}")
    if start_step > 0 and manifest is not None and manifest.get("started_at"):
        run.started = manifest["started_at"]
    if start_step > 0:  # every resume of this run, in order (kept in the final manifest)
        run.resumes = [*((manifest or {}).get("resumes") or []), start_step]
    results.write_manifest(p.run_dir, run.manifest("running", resumed_from=start_step or None))
    bar = _Progress(req.progress, p.total_steps, f"{req.algo} on {p.spec.name} seed {req.seed}", start_step)
    try:
        with _signal_handlers(flag):
            return _loop(run, start_step, flag, bar)
    except Exception as err:
        traceback.print_exc(file=sys.stderr)
        results.write_manifest(
            p.run_dir, run.manifest("failed", error=f"{type(err).__name__}: {err}", exit_code=EXIT_FAILED)
        )
        return RunOutcome("failed", p.run_dir, EXIT_FAILED, f"{type(err).__name__}: {err}")
    finally:
        bar.close()


def _loop(run: _Run, start_step: int, flag: _StopFlag, bar: _Progress) -> RunOutcome:
    p = run.p
    fault = _fault(p)
    if fault is not None and start_step >= fault.step:
        fault = None  # a fault fires only in a run that crosses its step
    early = _before_training(run, start_step, bar)
    if early is not None:
        return early
    for boundary in p.boundaries():
        if boundary <= run.counter.steps:
            continue
        run.counter.allowance = boundary
        t0 = time.perf_counter()
        for diag in run.algo.train(boundary):
            diag = dict(diag)
            step = run.counter.steps
            if fault is not None and fault.step <= step:
                diag, fault = _fire(fault, diag, flag), None
            bad = diagnostics_are_finite(diag)
            run.last_diag.update(diag)
            run.log_rows.append({"step": step, "wall_s": run.wall["train_s"] + time.perf_counter() - t0, **diag})
            if bad is not None:
                run.wall["train_s"] += time.perf_counter() - t0
                return _diverged(run, step, f"non-finite {bad}")
            bar.update(step)
            if flag.signum is not None:
                break
        run.wall["train_s"] += time.perf_counter() - t0
        step = run.counter.steps
        if flag.signum is not None:
            return _interrupted(run, step, flag.signum)
        if step != boundary:
            raise RuntimeError(f"{p.request.algo}.train({boundary}) returned after {step} env steps")
        if p.is_curve_step(step) and not run.evaluate(step, "curve"):
            return _diverged(run, step, "non-finite evaluation return")
        if step == p.total_steps:
            return _finish(run, bar)
        if p.is_checkpoint_step(step):
            run.checkpoint(step)
        if flag.signum is not None:
            return _interrupted(run, step, flag.signum)
    raise RuntimeError("schedule ended before the budget")  # pragma: no cover


def _before_training(run: _Run, start_step: int, bar: _Progress) -> RunOutcome | None:
    """Evaluations due at the start step (step 0, or a resume point stopped before its
    evaluation); the end of the run if it resumed from the final checkpoint."""
    p = run.p
    if start_step == 0 and p.schedule.eval_every > 0 and run.returns.empty and not run.evaluate(0, "curve"):
        return _diverged(run, 0, "non-finite evaluation return")
    if (start_step > 0 and p.is_curve_step(start_step) and not _has_rows(run.returns, start_step, "curve")
            and not run.evaluate(start_step, "curve")):
        return _diverged(run, start_step, "non-finite evaluation return")
    if start_step >= p.total_steps:
        return _finish(run, bar)
    return None


def _finish(run: _Run, bar: _Progress) -> RunOutcome:
    """The end of the budget: final (and grid) evaluations unless stored, checkpoint, complete."""
    p = run.p
    step = p.total_steps
    grid = p.spec.reward_dim == 2
    if not (_has_rows(run.returns, step, "final") and (not grid or _has_rows(run.returns, step, "grid"))):
        bar.update(step, "final evaluation")
        if not run.evaluate(step, "final"):
            return _diverged(run, step, "non-finite evaluation return")
        if grid and not run.evaluate(step, "grid"):
            return _diverged(run, step, "non-finite evaluation return")
        run.checkpoint(step)
    results.write_manifest(p.run_dir, run.manifest("complete", exit_code=EXIT_OK, finished_at=_now()))
    return RunOutcome("complete", p.run_dir, EXIT_OK)


def _fire(fault: _Fault, diag: dict[str, float], flag: _StopFlag) -> dict[str, float]:
    if fault.kind == "hang":
        _hang(flag)
        return diag
    return _inject(fault.kind, diag)


def _inject(kind: str, diag: dict[str, float]) -> dict[str, float]:
    if kind == "nan":
        return {**diag, "train/fault": float("nan")}
    if kind == "crash":
        os._exit(EXIT_FAILED)
    if kind == "kill":
        os.kill(os.getpid(), signal.SIGKILL)
    if kind == "raise":
        raise RuntimeError("injected fault")
    return diag


def _diverged(run: _Run, step: int, why: str) -> RunOutcome:
    run.write_train_log()
    results.write_manifest(
        run.p.run_dir,
        run.manifest("diverged", diverged_at=step, error=why, exit_code=EXIT_FAILED, finished_at=_now()),
    )
    return RunOutcome("diverged", run.p.run_dir, EXIT_FAILED, f"diverged at step {step}: {why}")


def _interrupted(run: _Run, step: int, signum: int) -> RunOutcome:
    run.checkpoint(step)
    code = 128 + signum
    name = signal.Signals(signum).name
    results.write_manifest(
        run.p.run_dir, run.manifest("interrupted", interrupted_at=step, signal=name, exit_code=code)
    )
    return RunOutcome("interrupted", run.p.run_dir, code, f"stopped by {name} at step {step}; run again to resume")


def run_one(req: RunRequest) -> RunOutcome:
    """Plan and execute one run (raises :class:`UsageError` for a bad request)."""
    return execute(plan(req))
