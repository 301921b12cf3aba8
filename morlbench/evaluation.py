"""One batched evaluation function for every algorithm (docs/protocol.md).

All (λ, episode) pairs of an evaluation roll out together: a pool of environments steps in
lock-step, with one batched ``act(obs, prefs)`` call per time step over the pairs still
running. When a pair's episode ends its environment is reset for the next pending pair, so the
pool stays full until the tail. Episode ``i`` of every λ resets with seed ``reset_seeds[i]``
(0..E−1 by default). Actions are whatever ``act`` returns (greedy, by the protocol).

An evaluation can be stopped between two time steps (``stop``): it then raises
:class:`EvaluationInterrupted` and returns nothing, so no caller ever stores half of one.
"""

from __future__ import annotations

import copy
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

#: Default pool width: enough for batched policy calls to be efficient, small enough that
#: 500 MuJoCo envs fit comfortably in memory.
DEFAULT_WIDTH = 500


class EvaluationInterrupted(Exception):
    """``stop()`` returned True during an evaluation; nothing of it was returned."""


@dataclass(frozen=True, slots=True)
class EvalResult:
    """Returns of an evaluation.

    Attributes:
        returns: ``(n_prefs, n_episodes, d)`` undiscounted vector returns.
        disc_returns: ``(n_prefs, n_episodes, d)`` discounted returns (γ⁰ on the first reward).
        lengths: ``(n_prefs, n_episodes)`` episode lengths.
        policy_ids: ``(n_prefs,)`` id of the archived policy/command an algorithm selected per
            λ (non-conditioned methods), or ``None``.
        env_steps: environment steps taken by the evaluation.
        wall_s: wall-clock seconds.
    """

    returns: np.ndarray
    disc_returns: np.ndarray
    lengths: np.ndarray
    policy_ids: np.ndarray | None
    env_steps: int
    wall_s: float

    @property
    def all_finite(self) -> bool:
        return bool(np.isfinite(self.returns).all() and np.isfinite(self.disc_returns).all())


def _clone(template: Any, env_factory: Callable[[], Any]) -> Any:
    """A new env like ``template``: a deep copy (10× faster than rebuilding a MuJoCo model),
    or a fresh one from the factory when the env cannot be copied. Every episode starts with
    a seeded reset, so a copy and a fresh env evaluate identically (tested)."""
    try:
        return copy.deepcopy(template)
    except Exception:
        return env_factory()


def _report(observe: Callable[[np.ndarray, np.ndarray, np.ndarray], None] | None, rewards: np.ndarray,
            rows: list[int], finished: list[int], slot_pair: list[int]) -> None:
    """Call ``observe`` (if any) with the step's rewards, ended and kept flags of the slots ``rows``."""
    if observe is None:
        return
    ended = set(finished)
    observe(rewards, np.array([slot in ended for slot in rows], dtype=bool),
            np.array([slot_pair[slot] >= 0 for slot in rows], dtype=bool))


def evaluate(
    act: Callable[[np.ndarray, np.ndarray], np.ndarray],
    env_factory: Callable[[], Any],
    prefs: np.ndarray,
    episodes: int,
    *,
    gamma: float,
    max_episode_steps: int,
    reset_seeds: np.ndarray | None = None,
    width: int = DEFAULT_WIDTH,
    select: Callable[[np.ndarray], np.ndarray] | None = None,
    envs: list[Any] | None = None,
    stop: Callable[[], bool] | None = None,
    progress: Callable[[int, int], None] | None = None,
    observe: Callable[[np.ndarray, np.ndarray, np.ndarray], None] | None = None,
) -> EvalResult:
    """Roll out every (λ, episode) pair of ``prefs × range(episodes)``.

    Args:
        act: batched greedy policy ``act(obs[n, ...], prefs[n, d]) -> actions[n, ...]``.
        env_factory: builds one uncounted env (vector rewards, the spec's time limit).
        prefs: ``(n_prefs, d)`` preferences.
        episodes: episodes per preference.
        gamma: discount of the stored discounted returns.
        max_episode_steps: hard cap on an episode's length (the env's own time limit applies too).
        reset_seeds: reset seed of each episode index, default ``0..episodes-1``.
        width: number of environments stepping together.
        select: optional ``select(prefs) -> ids`` recording which archived policy a
            non-conditioned algorithm uses for each λ.
        envs: a list of environments to reuse across evaluations; missing ones are built
            (cloned from the first, or with ``env_factory``) and appended to it in place.
        stop: called before every time step of the pool; when it returns True the evaluation
            ends at once with :class:`EvaluationInterrupted`.
        progress: ``progress(done, total)`` after every time step in which episodes ended
            (``done`` finished (λ, episode) pairs of ``total``).
        observe: optional ``observe(rewards (n, d), ended (n,), kept (n,))`` after every time
            step, for the ``n`` rows of the ``act`` call before it, in its row order: the reward
            of each row, whether its episode ended, and whether the row is in the next ``act``
            call (rows keep their relative order; an ended row that is kept starts a new
            episode). For policies whose action depends on the episode so far (PCN's command).

    Raises:
        EvaluationInterrupted: ``stop()`` returned True.
    """
    start = time.perf_counter()
    prefs = np.asarray(prefs, dtype=np.float64)
    n_prefs, d = prefs.shape
    seeds = np.arange(episodes) if reset_seeds is None else np.asarray(reset_seeds)
    if len(seeds) != episodes:
        raise ValueError(f"{len(seeds)} reset seeds for {episodes} episodes")
    n_pairs = n_prefs * episodes
    returns = np.zeros((n_pairs, d), dtype=np.float64)
    disc = np.zeros((n_pairs, d), dtype=np.float64)
    lengths = np.zeros(n_pairs, dtype=np.int64)
    policy_ids = None if select is None else np.asarray(select(prefs), dtype=np.int64)
    if n_pairs == 0:
        return EvalResult(returns.reshape(n_prefs, episodes, d), disc.reshape(n_prefs, episodes, d),
                          lengths.reshape(n_prefs, episodes), policy_ids, 0, 0.0)

    pool_size = min(width, n_pairs)
    cache = envs if envs is not None else []
    while len(cache) < pool_size:
        cache.append(_clone(cache[0], env_factory) if cache else env_factory())
    pool = cache[:pool_size]
    pref_rows = prefs.astype(np.float32)
    horizon = int(max_episode_steps)
    discounts = gamma ** np.arange(horizon, dtype=np.float64)

    # Per-slot bookkeeping in plain lists (cheaper than numpy scalars in the hot loop);
    # rewards go to a per-slot buffer and are summed once per episode.
    slot_pair = [-1] * pool_size
    slot_t = [0] * pool_size
    rewards = np.zeros((pool_size, horizon, d), dtype=np.float64)
    obs_buf = np.zeros((pool_size, *pool[0].observation_space.shape), dtype=np.float32)
    slot_pref = np.zeros((pool_size, d), dtype=np.float32)
    next_pair = 0

    def start_pair(slot: int) -> None:
        nonlocal next_pair
        pair = next_pair
        next_pair += 1
        slot_pair[slot] = pair
        slot_t[slot] = 0
        slot_pref[slot] = pref_rows[pair // episodes]
        obs_buf[slot], _ = pool[slot].reset(seed=int(seeds[pair % episodes]))

    def finish_pair(slot: int) -> None:
        pair, t = slot_pair[slot], slot_t[slot]
        r = rewards[slot, :t]
        returns[pair] = r.sum(axis=0)
        disc[pair] = discounts[:t] @ r
        lengths[pair] = t

    # pair p = (pref p // episodes, episode p % episodes)
    for slot in range(pool_size):
        start_pair(slot)

    steps = 0
    active = list(range(pool_size))
    done = 0
    while active:
        if stop is not None and stop():
            raise EvaluationInterrupted(f"stopped after {done} of {n_pairs} episodes")
        actions = act(obs_buf[active], slot_pref[active])
        rows = active
        step_rewards = np.zeros((len(rows), d))
        finished = []
        for k, slot in enumerate(active):
            obs, reward, terminated, truncated, _ = pool[slot].step(actions[k])
            t = slot_t[slot]
            rewards[slot, t] = reward
            step_rewards[k] = reward
            t += 1
            slot_t[slot] = t
            if terminated or truncated or t >= horizon:
                finished.append(slot)
            else:
                obs_buf[slot] = obs
        steps += len(active)
        if finished:
            for slot in finished:
                finish_pair(slot)
                if next_pair < n_pairs:
                    start_pair(slot)
                else:
                    slot_pair[slot] = -1
            active = [slot for slot in active if slot_pair[slot] >= 0]
            done += len(finished)
            if progress is not None:
                progress(done, n_pairs)
        _report(observe, step_rewards, rows, finished, slot_pair)
    return EvalResult(
        returns=returns.reshape(n_prefs, episodes, d),
        disc_returns=disc.reshape(n_prefs, episodes, d),
        lengths=lengths.reshape(n_prefs, episodes),
        policy_ids=policy_ids,
        env_steps=steps,
        wall_s=time.perf_counter() - start,
    )
