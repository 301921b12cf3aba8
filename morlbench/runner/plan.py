"""Planning a run: resolve and validate a request before anything is computed or written."""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from morlbench import configs, registry, results
from morlbench.core import config as cfgmod
from morlbench.core import weights
from morlbench.core.config import ConfigError
from morlbench.envs.specs import FULL_PROTOCOL, Budget, EnvSpec, EvalProtocol, UnknownEnvError

#: The 21-point preference grid (0, 1), (0.05, 0.95), …, (1, 0) evaluated for 2-objective envs.
GRID_2D = weights.grid_2d(21)

#: Exit codes: 0 success, 1 runtime failure, 2 usage error, 128 + signal when stopped.
EXIT_OK, EXIT_FAILED, EXIT_USAGE = 0, 1, 2

#: The largest budget the store can represent: checkpoint files are named with 12 digits.
MAX_STEPS = 10**12 - 1

#: Named evaluation protocols (``--eval-protocol``).
PROTOCOLS = ("full", "smoke")

#: A tracked preference (``track_prefs``) is evaluated in this many blocks of ``curve_episodes``
#: episodes, each block after its own ``begin_evaluation`` seed: algorithms that infer z per
#: evaluation (morl-fb, fb) act with a fresh z sample in every block, as their training z vary, and
#: every episode has its own reset seed. 10 blocks: at the paper budget (30 curve evaluations of 1
#: episode) this adds 10 episodes of one λ per evaluation, ~1% of the training env steps.
TRACK_DRAWS = 10

#: Config keys added after runs were stored: left out of the config hash at these values, so the runs
#: stored before keep their folders (any other value is hashed as usual).
_UNHASHED_DEFAULTS: dict[str, Any] = {"record_z": 0}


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
        eval_prefs: preferences of the final evaluation (the first ones of Λ); ``None``: the
            evaluation protocol's.
        eval_episodes: episodes per preference of the final evaluation; ``None``: the protocol's.
        eval_protocol: ``full`` | ``smoke``; ``None``: the budget's (``smoke`` for the smoke
            budget, ``full`` otherwise). ``eval_prefs`` / ``eval_episodes`` override its values.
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
        track_prefs: preferences also evaluated at every learning-curve evaluation and at the end
            (phase ``track`` of the return table, :data:`TRACK_DRAWS` × curve_episodes episodes each;
            the paper's return-vector scatter at training stages). Only the entries with the env's
            number of objectives apply, so one list serves a sweep over envs of several dimensions
            (``morlbench run`` refuses an entry of another dimension). Empty: none.
        transfer_to: envs to evaluate the final checkpoint on zero-shot after the final evaluation
            (``morlbench eval RUN --env TARGET``, stored in ``<run>/transfer/<target>/``); a sequence or
            a comma-separated string; not part of the config hash.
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
    eval_prefs: int | None = None
    eval_episodes: int | None = None
    eval_protocol: str | None = None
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
    track_prefs: tuple[tuple[float, ...], ...] = ()
    transfer_to: tuple[str, ...] | str = ()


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
    protocol: EvalProtocol = FULL_PROTOCOL
    track_prefs: np.ndarray = field(default_factory=lambda: np.zeros((0, 0)))
    transfer_to: tuple[str, ...] = ()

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


_STEPS = re.compile(r"^(?P<sign>[-+]?)(?P<num>\d+(?:\.\d+)?(?:[eE]\+?\d+)?)(?P<unit>[kKmM]?)$")
_UNITS = {"": 1, "k": 10**3, "m": 10**6}


def parse_steps(text: str | int) -> int:
    """A number of env steps: ``200000``, ``200_000``, ``2e5``, ``200k``, ``3M``.

    Raises:
        UsageError: not a positive whole number of steps, or more than :data:`MAX_STEPS`.
    """
    if isinstance(text, bool):
        raise UsageError(f"invalid budget {text!r}: expected a number of env steps")
    if isinstance(text, int):
        steps = text
    else:
        match = _STEPS.match(str(text).strip().replace("_", ""))
        if match is None:
            raise UsageError(f"invalid budget {text!r}: use smoke, cpu, paper or a number of env steps "
                             "(200000, 2e5, 200k, 3M)")
        from decimal import Decimal

        exact = Decimal(match["num"]) * _UNITS[match["unit"].lower()]
        if exact != exact.to_integral_value():
            raise UsageError(f"invalid budget {text!r}: not a whole number of env steps")
        steps = -int(exact) if match["sign"] == "-" else int(exact)
    if steps <= 0:
        raise UsageError(f"invalid budget {steps}: the number of env steps must be positive")
    if steps > MAX_STEPS:
        raise UsageError(f"invalid budget {text}: beyond what the store can represent "
                         f"(at most {MAX_STEPS:,} env steps)")
    return steps


def _parse_budget(budget: str | int, spec: EnvSpec) -> tuple[str, Budget]:
    if isinstance(budget, str) and budget in spec.budgets:
        return budget, spec.budget(budget)
    steps = parse_steps(budget)
    base = spec.budget("cpu")
    return str(steps), Budget(
        steps=steps,
        eval_every=max(steps // 10, 1),
        curve_prefs=base.curve_prefs,
        curve_episodes=base.curve_episodes,
        checkpoint_every=max(steps // 10, 1),
    )


def _protocol(req: RunRequest, schedule: Budget, spec: EnvSpec) -> EvalProtocol:
    """The run's evaluation protocol, named ``full``, ``smoke`` or ``custom`` by its values."""
    if req.eval_protocol is None:
        base = schedule.protocol
    elif req.eval_protocol == "full":
        base = FULL_PROTOCOL
    elif req.eval_protocol == "smoke":
        base = spec.budget("smoke").protocol
    else:
        raise UsageError(f"invalid eval protocol {req.eval_protocol!r} (valid: {', '.join(PROTOCOLS)})")
    for name, value in (("eval_prefs", req.eval_prefs), ("eval_episodes", req.eval_episodes)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value <= 0):
            raise UsageError(f"{name} must be a positive integer, got {value!r}")
    prefs = base.prefs if req.eval_prefs is None else req.eval_prefs
    episodes = base.episodes if req.eval_episodes is None else req.eval_episodes
    values = (prefs, episodes, base.max_episode_steps)
    name = "custom"
    for known in (FULL_PROTOCOL, spec.budget("smoke").protocol):
        if values == (known.prefs, known.episodes, known.max_episode_steps):
            name = known.name
    return EvalProtocol(name, prefs, episodes, base.max_episode_steps)


def _check_seed(seed: Any) -> None:
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < 2**63:
        raise UsageError(f"invalid seed {seed!r}: a seed is a whole number from 0 to 2**63 - 1")


def _check_device(device: str) -> None:
    """A device torch can use here; ``cuda`` on a machine without CUDA is refused up front."""
    if device == "cpu":
        return
    import torch

    try:
        dev = torch.device(device)
    except (RuntimeError, ValueError, TypeError):
        raise UsageError(f"invalid device {device!r} (for example cpu, cuda, cuda:1)") from None
    if dev.type == "cuda":
        if not torch.cuda.is_available():
            why = "this torch build has no CUDA" if torch.version.cuda is None else "no CUDA device is visible"
            raise UsageError(f"device {device!r} is not available: {why}; use --device cpu")
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise UsageError(f"device {device!r} is not available: {torch.cuda.device_count()} CUDA device(s) visible")
    elif dev.type == "mps":
        if not torch.backends.mps.is_available():
            raise UsageError(f"device {device!r} is not available on this machine; use --device cpu")
    elif dev.type != "cpu":
        raise UsageError(f"device {device!r} is not supported (use cpu or cuda)")


def plan(req: RunRequest) -> RunPlan:
    """Resolve and validate ``req``; raises :class:`UsageError` before any compute or write."""
    from morlbench import envs

    _check_seed(req.seed)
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
    check = getattr(algo_cls, "check_config", None)  # env-dependent config checks (e.g. sac-expert's weight)
    if check is not None:
        try:
            check(cfg, spec.reward_dim)
        except ValueError as err:
            raise UsageError(f"--set: {err}") from None
    check_env = getattr(algo_cls, "check_env", None)  # envs an algorithm cannot run (ref-gpi-pd's model)
    if check_env is not None:
        try:
            check_env(cfg, spec.name, spec.gym_id)
        except ValueError as err:
            raise UsageError(str(err)) from None
    protocol = _protocol(req, schedule, spec)
    if req.eval_width <= 0:
        raise UsageError(f"eval_width must be positive, got {req.eval_width}")
    if protocol.prefs > envs.N_EVAL_PREFS:
        raise UsageError(f"eval_prefs is at most {envs.N_EVAL_PREFS} (the size of Λ)")
    schedule = Budget(
        steps=schedule.steps,
        eval_every=schedule.eval_every if req.eval_every is None else req.eval_every,
        curve_prefs=min(req.curve_prefs or schedule.curve_prefs, protocol.prefs),
        curve_episodes=req.curve_episodes or schedule.curve_episodes,
        checkpoint_every=req.checkpoint_every or schedule.checkpoint_every,
        protocol=protocol,
    )
    if schedule.eval_every < 0 or schedule.checkpoint_every <= 0:
        raise UsageError("eval_every must be >= 0 and checkpoint_every > 0")
    _check_device(req.device)
    prefs = envs.eval_prefs(spec)[: protocol.prefs]
    phash = envs.prefs_hash(prefs)
    evaluation: dict[str, Any] = {"prefs": protocol.prefs, "episodes": protocol.episodes, "prefs_hash": phash}
    if protocol.max_episode_steps is not None:  # only capped protocols: full-protocol hashes stay as they were
        evaluation["max_episode_steps"] = protocol.max_episode_steps
    identity = {
        "algo": req.algo,
        "config": {k: v for k, v in cfgmod.to_dict(cfg).items() if _UNHASHED_DEFAULTS.get(k, ...) != v},
        "env": spec.name,
        "gym_id": spec.gym_id,
        "env_kwargs": dict(spec.kwargs),
        "steps": schedule.steps,
        "schedule": {"eval_every": schedule.eval_every, "curve_prefs": schedule.curve_prefs,
                     "curve_episodes": schedule.curve_episodes},
        "eval": evaluation,
    }
    track = _track_prefs(req.track_prefs, spec.reward_dim)
    chash = cfgmod.stable_hash({**identity, **_track_identity(track)})
    _check_results_root(Path(req.results))
    try:
        folder = results.run_dir(req.results, _env_folder(spec.name), req.algo, chash, req.seed)
    except ValueError as err:
        raise UsageError(str(err)) from None
    return RunPlan(req, spec, algo_cls, cfg, preset, budget_name, schedule, prefs, phash, chash, folder,
                   protocol=protocol, track_prefs=track,
                   transfer_to=_transfer_targets(req.transfer_to, algo_cls, spec))


def _transfer_targets(given: tuple[str, ...] | str, algo_cls: Any, spec: EnvSpec) -> tuple[str, ...]:
    """Canonical names of ``--transfer-to``; :class:`UsageError` for an env, algorithm or pair that cannot transfer."""
    from morlbench import envs
    from morlbench.reeval import EvalError, check_transfer

    names = given.split(",") if isinstance(given, str) else list(given)
    out: list[str] = []
    for raw in names:
        name = str(raw).strip()
        if not name:
            continue
        try:
            target = envs.resolve(name).name
        except (UnknownEnvError, ValueError) as err:
            raise UsageError(f"--transfer-to: {err.args[0] if err.args else err}") from None
        try:
            check_transfer(algo_cls, spec.name, target)
        except EvalError as err:
            raise UsageError(f"--transfer-to: {err}") from None
        if target not in out:
            out.append(target)
    return tuple(out)


def _track_identity(track: np.ndarray) -> dict[str, Any]:
    """The tracked λ in the config hash; nothing without them (runs keep the hashes they had before)."""
    return {"track_prefs": track.tolist()} if len(track) else {}


def _track_prefs(given: Any, d: int) -> np.ndarray:
    """The ``track_prefs`` entries of ``d`` objectives as a ``(k, d)`` float array; :class:`UsageError`
    unless each of them is a λ of the simplex."""
    rows = [list(p) for p in given or () if len(p) == d]
    for p in rows:
        ok = all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in p)
        if not ok or min(p) < 0 or abs(sum(p) - 1.0) > 1e-6:
            raise UsageError(f"invalid track_prefs entry {p}: expected {d} non-negative numbers summing to 1")
    return np.asarray(rows, dtype=np.float64).reshape(len(rows), d)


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
