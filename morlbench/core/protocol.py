"""The seams between the harness and the algorithms.

An algorithm sees the world only through an :class:`EnvHandle` (dimensions, discount, and
budget-counted environments) and is driven only through the :class:`Algorithm` protocol:
``train`` until an environment-step count, ``act`` greedily on a batch of (observation,
preference) pairs, and ``state_dict`` / ``load_state_dict`` for exact resumption.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, Protocol, runtime_checkable

import numpy as np

from morlbench.core.seeding import SeedBundle
from morlbench.core.termination import TerminationRule

ActionKind = Literal["discrete", "continuous"]


class BudgetExceeded(RuntimeError):
    """An algorithm tried to take an environment step beyond the step it was asked to train to."""


@dataclass(frozen=True, slots=True)
class EnvInfo:
    """What an algorithm may know about its environment before touching it.

    Attributes:
        name: the env's short name (``walker2d``) or its MO-Gymnasium id.
        obs_shape: observation shape.
        action_kind: ``"discrete"`` or ``"continuous"``.
        action_dim: number of actions (discrete) or length of the action vector (continuous).
        action_low: lower action bounds, shape ``(action_dim,)``; ``None`` for discrete actions.
        action_high: upper action bounds, shape ``(action_dim,)``; ``None`` for discrete actions.
        reward_dim: number of objectives ``d``.
        gamma: the env spec's discount, used for the stored discounted returns. Algorithms
            have their own ``gamma`` in their config.
        max_episode_steps: time limit of an episode.
        objective_names: one name per objective, in reward-vector order.
        known_front: the env's known Pareto front of γ-discounted returns as a function of γ,
            ``known_front(gamma) -> (m, d)``; ``known_front(1.0)`` is the frozen undiscounted
            front the metrics use. ``None`` where no front is known (MuJoCo tasks). Only
            algorithms whose reference uses the true front (PD-MORL's interpolator on DST and
            Fruit Tree) read it.
        termination: the env's rule for ``terminated`` (``morlbench.core.termination``), from
            its spec; ``None`` where the spec records none. Model-based methods (GPI-PD) judge
            imagined transitions with it.
        max_return: an upper bound of each objective's undiscounted episode return, ``inf``
            where the reward has none, from the spec; ``None``: unknown. PCN clips its desired
            returns to it.
        return_scale: the magnitude of each objective's undiscounted episode return, from the
            spec; ``None``: unknown. PCN scales its command inputs by it.
    """

    name: str
    obs_shape: tuple[int, ...]
    action_kind: ActionKind
    action_dim: int
    action_low: np.ndarray | None
    action_high: np.ndarray | None
    reward_dim: int
    gamma: float
    max_episode_steps: int
    objective_names: tuple[str, ...]
    known_front: Callable[[float], np.ndarray] | None = None
    termination: TerminationRule | None = None
    max_return: tuple[float, ...] | None = None
    return_scale: tuple[float, ...] | None = None

    @property
    def obs_dim(self) -> int:
        """Flat observation size."""
        return int(np.prod(self.obs_shape))

    @property
    def discrete(self) -> bool:
        return self.action_kind == "discrete"


@runtime_checkable
class CountedEnv(Protocol):
    """A Gymnasium environment handed out by :meth:`EnvHandle.make`.

    ``reset``/``step`` follow the Gymnasium API with a float32 vector reward of length
    ``reward_dim``. Every ``step`` is counted against the run's budget. ``get_state`` /
    ``set_state`` capture and restore the simulator state (MuJoCo qpos/qvel, grid position,
    time-limit counter, env RNG), so an algorithm can checkpoint in the middle of an episode.
    """

    observation_space: Any
    action_space: Any

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]: ...

    def step(self, action: Any) -> tuple[np.ndarray, np.ndarray, bool, bool, dict]: ...

    def close(self) -> None: ...

    def get_state(self) -> dict[str, Any]: ...

    def set_state(self, state: dict[str, Any]) -> None: ...


class EnvHandle(Protocol):
    """The only way an algorithm obtains environments."""

    info: EnvInfo

    def make(self, *, internal: bool = False) -> CountedEnv:
        """A new environment.

        Args:
            internal: ``False`` for training envs, whose steps count against the budget.
                ``True`` for rollouts an algorithm makes for its own selection (population or
                corner-weight evaluations); their steps are counted separately as
                ``internal_eval_steps`` and reported beside the budget.
        """
        ...


class Algorithm(Protocol):
    """What every algorithm module provides (one class per module, registered by name).

    The constructor never touches an environment beyond ``env.make``; ``train`` is a
    generator that takes environment steps until exactly ``until_env_step`` training steps
    have been taken in total (over all calls), yielding at *safe points*: points where
    ``state_dict()`` captures everything needed to continue bit-identically. The harness may
    stop iterating at any yield, checkpoint and later resume in a new process, so ``train``
    yields at every safe point, at least once per gradient update (once per env step while
    there is no update yet): an empty dict ``{}`` when there is nothing to log, and the
    averaged ``train/*`` diagnostics every ``log_every`` steps (the harness writes a train-log
    row only for a non-empty dict). That is how Ctrl-C, SIGTERM and a cluster's preemption
    signal take effect within one update. Algorithms never print, log to files or evaluate
    themselves.

    An algorithm may also provide ``warmup_steps`` (an ``int`` attribute or property): the env
    steps before its first update. The harness uses it only to label its progress bar and to
    leave the fast warm-up out of its time estimates.

    Further optional hooks the harness looks up by name (absent: not used):
    ``begin_evaluation(seed)`` before every evaluation (test-time inference, e.g. FB's z);
    ``policy_ids(prefs)`` the archived policy / command id per row (stored with the returns);
    ``observe(rewards, ended, kept)`` after each step of the rows of the last ``act`` call (PCN's command
    update); ``artifacts()`` → ``{name: {key: array}}`` written as ``RUN/artifacts/<name>.npz`` at every
    checkpoint and at the end (morl-fb's recorded z); ``set_reward_relabel(relabel, reward_dim)``
    zero-shot transfer to another objective space (``morlbench eval RUN --env TARGET``).
    """

    Config: ClassVar[type]
    #: action kinds the algorithm supports: a subset of {"discrete", "continuous"}.
    action_kinds: ClassVar[frozenset[str]]

    def __init__(self, cfg: Any, env: EnvHandle, *, seeds: SeedBundle, device: str) -> None: ...

    def train(self, until_env_step: int) -> Iterator[Mapping[str, float]]: ...

    def act(self, obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        """Greedy actions for a batch.

        Args:
            obs: ``(n, *obs_shape)`` observations.
            prefs: ``(n, d)`` preferences on the simplex, row-aligned with ``obs``.

        Returns:
            ``(n,)`` integer actions (discrete) or ``(n, action_dim)`` float actions within
            the action bounds (continuous). Must not advance any training random stream.
        """
        ...

    def state_dict(self) -> dict[str, Any]: ...

    def load_state_dict(self, state: dict[str, Any]) -> None: ...


def diagnostics_are_finite(diag: Mapping[str, float]) -> str | None:
    """Name of the first non-finite diagnostic, or ``None`` if all are finite."""
    for key, value in diag.items():
        try:
            if not np.isfinite(float(value)):
                return key
        except (TypeError, ValueError):
            continue
    return None
