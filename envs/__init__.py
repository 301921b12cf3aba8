"""Environment registry: the paper's tasks by short name, and any MO-Gymnasium id as is.

    >>> from morlbench import envs
    >>> spec = envs.resolve("walker2d")
    >>> env = envs.make(spec)              # a raw (uncounted) env, for evaluation
    >>> prefs = envs.eval_prefs(spec)      # the fixed 500-λ evaluation set Λ
"""

from __future__ import annotations

import functools
import hashlib
import json
import warnings
from importlib import resources
from types import MappingProxyType
from typing import Any

import numpy as np

from morlbench.core import weights
from morlbench.core.protocol import EnvInfo
from morlbench.envs.specs import (
    BUDGET_NAMES,
    GENERIC_TERMINATION,
    SPECS,
    Budget,
    EnvSpec,
    UnknownEnvError,
    _discrete_budgets,
    _mujoco_budgets,
    lookup,
    spec_names,
    suggest,
)

__all__ = [
    "BUDGET_NAMES",
    "SPECS",
    "Budget",
    "EnvSpec",
    "UnknownEnvError",
    "discounted_front",
    "env_info",
    "eval_prefs",
    "known_front",
    "make",
    "prefs_hash",
    "resolve",
    "spec_names",
]

#: Size of the final evaluation set Λ (docs/protocol.md).
N_EVAL_PREFS = 500


def _quiet() -> None:
    """Silence Gymnasium's per-env notices about v4 ids and float32 casts (noise in every run)."""
    warnings.filterwarnings("ignore", message=r".*(is out of date|deprecat|np\.bool8|precision lowered).*")
    warnings.filterwarnings("ignore", category=DeprecationWarning)


def _mujoco_warning(message: str) -> None:
    # HalfCheetah's XML uses the deprecated `settotalmass`; MuJoCo would print that notice to
    # stdout and into ./MUJOCO_LOG.TXT for every env built. Everything else becomes a warning.
    if "settotalmass" in message:
        return
    warnings.warn(f"MuJoCo: {message.strip()}", RuntimeWarning, stacklevel=2)


def _route_mujoco_warnings() -> None:
    try:
        import mujoco
    except ImportError:  # pragma: no cover
        return
    mujoco.set_mju_user_warning(_mujoco_warning)


@functools.cache
def _registered() -> bool:
    """Import MO-Gymnasium and register morlbench's custom envs (once per process)."""
    _quiet()
    _route_mujoco_warnings()
    import mo_gymnasium  # noqa: F401  (registers the MO-Gymnasium ids)

    from morlbench.envs.custom import register_custom_envs

    register_custom_envs()
    return True


def _gym_registry() -> dict[str, Any]:
    import gymnasium as gym

    _registered()
    return gym.envs.registry


def resolve(name: str, *, ref_point: tuple[float, ...] | None = None) -> EnvSpec:
    """The spec of a short name, alias or registered MO-Gymnasium id.

    Args:
        name: ``walker2d``, ``hopper``, ``mo-reacher-v5``…
        ref_point: HV reference point for an unlisted id (listed envs keep their own unless
            one is given here explicitly).

    Raises:
        UnknownEnvError: with the closest short name.
    """
    spec = lookup(name)
    if spec is not None:
        if ref_point is not None:
            spec = _with_ref(spec, ref_point, "given by the user")
        return spec
    registry = _gym_registry()
    if name not in registry:
        hint = suggest(name)
        extra = f"; did you mean {hint!r}?" if hint else ""
        raise UnknownEnvError(
            f"unknown env {name!r}{extra} (short names: {', '.join(spec_names())}; "
            "or any registered MO-Gymnasium id, e.g. mo-hopper-v5)"
        )
    spec = _generic_spec(name)
    if ref_point is not None:
        spec = _with_ref(spec, ref_point, "given by the user")
    return spec


def _with_ref(spec: EnvSpec, ref_point: tuple[float, ...], source: str) -> EnvSpec:
    import dataclasses

    if len(ref_point) != spec.reward_dim:
        raise ValueError(f"reference point has {len(ref_point)} values, {spec.name} has {spec.reward_dim} objectives")
    return dataclasses.replace(spec, ref_point=tuple(float(x) for x in ref_point), ref_point_source=source)


@functools.cache
def _generic_spec(gym_id: str) -> EnvSpec:
    import gymnasium as gym

    _registered()
    env = _make_raw(gym_id, {})
    try:
        reward_dim = int(env.unwrapped.reward_dim)
        discrete = isinstance(env.action_space, gym.spaces.Discrete)
        horizon = int(env.spec.max_episode_steps or 1000) if env.spec is not None else 1000
        obs_dim = int(np.prod(env.observation_space.shape))
        action_dim = int(env.action_space.n) if discrete else int(np.prod(env.action_space.shape))
    finally:
        env.close()
    seed = int.from_bytes(hashlib.sha256(gym_id.encode()).digest()[:4], "little")
    return EnvSpec(
        name=gym_id,
        gym_id=gym_id,
        kwargs=MappingProxyType({}),
        objectives=tuple(f"objective_{i + 1}" for i in range(reward_dim)),
        obs_dim=obs_dim,
        action_kind="discrete" if discrete else "continuous",
        action_dim=action_dim,
        ref_point=None,
        ref_point_source="none known: pass --ref-point, or the report derives one and says so",
        gamma=0.99,
        max_episode_steps=horizon,
        pref_seed=seed,
        budgets=_discrete_budgets(200_000) if discrete else _mujoco_budgets(),
        description="MO-Gymnasium id (no curated data)",
        termination=GENERIC_TERMINATION.get(gym_id),
    )


def _make_raw(gym_id: str, kwargs: dict[str, Any]) -> Any:
    import mo_gymnasium

    _registered()
    return mo_gymnasium.make(gym_id, **kwargs)


def make(spec: EnvSpec) -> Any:
    """A new, uncounted Gymnasium env for ``spec`` (vector reward, spec's time limit)."""
    kwargs = dict(spec.kwargs)
    if spec.gym_id.startswith("fruit-tree") or spec.gym_id.startswith("deep-sea-treasure"):
        kwargs.setdefault("max_episode_steps", spec.max_episode_steps)
    return _make_raw(spec.gym_id, kwargs)


def env_info(spec: EnvSpec) -> EnvInfo:
    """The :class:`EnvInfo` an algorithm receives (dims checked against a built env)."""
    import gymnasium as gym

    env = make(spec)
    try:
        space = env.action_space
        obs_shape = tuple(int(x) for x in env.observation_space.shape)
        if isinstance(space, gym.spaces.Discrete):
            kind, dim, low, high = "discrete", int(space.n), None, None
        else:
            kind, dim = "continuous", int(np.prod(space.shape))
            low = np.asarray(space.low, dtype=np.float32).reshape(-1)
            high = np.asarray(space.high, dtype=np.float32).reshape(-1)
        reward_dim = int(env.unwrapped.reward_dim)
    finally:
        env.close()
    if reward_dim != spec.reward_dim or dim != spec.action_dim or int(np.prod(obs_shape)) != spec.obs_dim:
        raise RuntimeError(
            f"{spec.name}: built env has obs {obs_shape}, actions {dim}, {reward_dim} objectives; "
            f"the spec says {spec.obs_dim}/{spec.action_dim}/{spec.reward_dim}"
        )
    return EnvInfo(
        name=spec.name,
        obs_shape=obs_shape,
        action_kind=kind,  # type: ignore[arg-type]
        action_dim=dim,
        action_low=low,
        action_high=high,
        reward_dim=reward_dim,
        gamma=spec.gamma,
        max_episode_steps=spec.max_episode_steps,
        objective_names=spec.objectives,
        known_front=None if spec.known_front is None else functools.partial(discounted_front, spec),
        termination=spec.termination,
        max_return=spec.max_return,
        return_scale=spec.return_scale,
    )


def eval_prefs(spec: EnvSpec, n: int = N_EVAL_PREFS) -> np.ndarray:
    """The evaluation preference set Λ: ``n`` λ ~ Dirichlet(1) from the spec's seed, ``(n, d)``.

    The same for every algorithm; learning-curve evaluations use its first rows.
    """
    return weights.dirichlet(np.random.default_rng(spec.pref_seed), spec.reward_dim, n)


def prefs_hash(prefs: np.ndarray) -> str:
    """Short sha256 of a preference set (float64 bytes), recorded in every manifest."""
    return hashlib.sha256(np.ascontiguousarray(prefs, dtype=np.float64).tobytes()).hexdigest()[:16]


def known_front(spec: EnvSpec) -> np.ndarray | None:
    """The frozen undiscounted Pareto front of the env, ``(m, d)``, or ``None``."""
    if spec.known_front is None:
        return None
    text = resources.files("morlbench.envs").joinpath("data", spec.known_front).read_text()
    return np.asarray(json.loads(text)["front"], dtype=float)


def discounted_front(spec: EnvSpec, gamma: float) -> np.ndarray:
    """The known Pareto front of γ-discounted returns, ``(m, d)``: the frozen file at γ = 1,
    MO-Gymnasium's ``pareto_front(gamma)`` of the built env otherwise (checked against the file's
    size). Raises ``ValueError`` for an env without a known front."""
    front = known_front(spec)
    if front is None:
        raise ValueError(f"{spec.name} has no known Pareto front")
    if gamma == 1.0:
        return front
    env = make(spec)
    try:
        points = np.asarray(env.unwrapped.pareto_front(gamma=float(gamma)), dtype=float)
    finally:
        env.close()
    if points.shape != front.shape:
        raise RuntimeError(f"{spec.name}: discounted front has shape {points.shape}, the frozen one {front.shape}")
    return points


def normalisation(spec: EnvSpec, n_prefs: int = N_EVAL_PREFS) -> dict[str, Any] | None:
    """Per-preference normalisation constants for the first ``n_prefs`` rows of Λ, or ``None``.

    ``low`` is the random policy's mean scalarised return per λ (normalised score 0) and
    ``high`` the topline (100), with their sources. Data files live in ``envs/data`` as
    ``norm_<name>.json`` (written by ``benchmarks/make_normalisation.py``); for envs with a
    known front and no expert data the topline is the front's optimal utility max_f λᵀf.
    """
    path = resources.files("morlbench.envs").joinpath("data", f"norm_{spec.name}.json")
    if not path.is_file():
        return None
    data = json.loads(path.read_text())
    if data.get("prefs_hash") != prefs_hash(eval_prefs(spec)):
        raise RuntimeError(f"{path}: normalisation data were computed for another preference set")
    out = {k: v for k, v in data.items() if k not in ("low", "high")}
    out["low"] = data["low"][:n_prefs]
    high = data.get("high")
    if high is None:
        front = known_front(spec)
        if front is None:
            return None
        lam = eval_prefs(spec)[:n_prefs]
        high = (lam @ front.T).max(axis=1).tolist()
        out["high_source"] = "optimal utility of the known Pareto front, max_f λᵀf (no expert data yet)"
    else:
        high = high[:n_prefs]
    out["high"] = high
    return out
