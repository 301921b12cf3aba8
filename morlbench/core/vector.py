"""Several counted training envs stepped together, with autoreset and exact state capture.

:class:`SyncEnvs` plays the part of a Gymnasium synchronous vector env over envs an algorithm
got from ``EnvHandle.make()``: one call steps every copy (or only the first ``k`` of them), every
step of every copy goes through the copy's counted env and so counts in the budget, and a copy
whose episode ended is reset, with a seed drawn from the helper's own generator, the next time
the caller asks for observations. Used by PD-MORL's parallel workers; meant for any population
or multi-worker method (PGMORL).

Why not ``gymnasium.vector.SyncVectorEnv``: ``morlbench.core`` may not import Gymnasium (the
architecture test), its reward buffer is scalar (MO-Gymnasium wraps it for vector rewards), it
always steps every copy, so a run could not stop exactly at its budget when fewer steps remain
than copies, and its autoreset bookkeeping lives in private attributes that no state capture
covers. This helper has none of those problems in about a hundred lines.

Usage, per iteration::

    obs, fresh = envs.observe()            # resets finished copies; fresh[i] marks a new episode
    k = min(envs.num_envs, until - steps)  # never step past the budget
    out = envs.step(actions[:k])           # steps copies 0..k-1 only
    buffer.add(out.obs, actions[:k], out.reward, out.next_obs, out.terminated)

Shapes: ``n`` copies, ``k ≤ n`` stepped copies, flat float32 observations.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any, NamedTuple

import numpy as np

from morlbench.core.protocol import CountedEnv


class VectorStep(NamedTuple):
    """What one :meth:`SyncEnvs.step` call returns for the ``k`` stepped copies (copy ``i`` is row ``i``).

    Attributes:
        obs: ``(k, obs_dim)`` observations the actions were taken in.
        reward: ``(k, d)`` float32 vector rewards.
        next_obs: ``(k, obs_dim)`` observations after the step (the final one of an ended episode,
            never the next episode's first).
        terminated: ``(k,)`` bool, the episode reached a terminal state.
        truncated: ``(k,)`` bool, the episode was cut by the time limit (not terminal).
    """

    obs: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    terminated: np.ndarray
    truncated: np.ndarray


def _flat(obs: Any) -> np.ndarray:
    return np.asarray(obs, dtype=np.float32).reshape(-1)


class SyncEnvs:
    """``n`` counted envs stepped in lock-step; a finished copy is reset on the next :meth:`observe`.

    Args:
        envs: the copies, each from ``EnvHandle.make()`` (training envs: every step counts).
        rng: the generator reset seeds are drawn from (one ``integers(2**31)`` per reset, in copy
            order); its state is part of :meth:`get_state`.
    """

    def __init__(self, envs: Sequence[CountedEnv], rng: np.random.Generator) -> None:
        if not envs:
            raise ValueError("SyncEnvs needs at least one env")
        self.envs = list(envs)
        self.rng = rng
        self.obs: list[np.ndarray | None] = [None] * len(self.envs)
        self.episodes = 0
        """Episodes ended (terminated or truncated) over all copies."""

    @property
    def num_envs(self) -> int:
        return len(self.envs)

    def observe(self) -> tuple[np.ndarray, np.ndarray]:
        """Reset every copy that needs it, then return ``(obs (n, obs_dim), fresh (n,) bool)``.

        ``fresh[i]`` is True where copy ``i`` was reset by this call (a new episode starts), so the
        caller can draw per-episode quantities (a preference) for exactly those copies.
        """
        fresh = np.zeros(self.num_envs, dtype=bool)
        for i, env in enumerate(self.envs):
            if self.obs[i] is None:
                obs, _ = env.reset(seed=int(self.rng.integers(2**31)))
                self.obs[i] = _flat(obs)
                fresh[i] = True
        return np.stack(self.obs), fresh  # type: ignore[arg-type]

    def step(self, actions: Sequence[Any] | np.ndarray) -> VectorStep:
        """Step copies ``0..k-1`` with ``actions[0..k-1]`` (``k = len(actions) ≤ n``).

        Call :meth:`observe` first: every stepped copy must be inside an episode. A copy whose
        episode ends is marked for reset; copies ``k..n-1`` are left as they are.
        """
        k = len(actions)
        if not 0 < k <= self.num_envs:
            raise ValueError(f"step needs 1 to {self.num_envs} actions, got {k}")
        if any(o is None for o in self.obs[:k]):
            raise RuntimeError("a copy has no current episode: call observe() before step()")
        obs = np.stack(self.obs[:k])  # type: ignore[arg-type]
        next_obs, rewards = [], []
        terminated = np.zeros(k, dtype=bool)
        truncated = np.zeros(k, dtype=bool)
        for i in range(k):
            o, r, term, trunc, _ = self.envs[i].step(actions[i])
            next_obs.append(_flat(o))
            rewards.append(np.asarray(r, dtype=np.float32))
            terminated[i], truncated[i] = bool(term), bool(trunc)
            if term or trunc:
                self.obs[i] = None
                self.episodes += 1
            else:
                self.obs[i] = next_obs[-1]
        return VectorStep(obs, np.stack(rewards), np.stack(next_obs), terminated, truncated)

    def get_state(self) -> dict[str, Any]:
        """Every copy's env state, current observations, the reset generator and the episode count
        (plain data and numpy arrays, copies)."""
        return {
            "envs": [env.get_state() for env in self.envs],
            "obs": [None if o is None else o.copy() for o in self.obs],
            "rng": self.rng.bit_generator.state,
            "episodes": self.episodes,
        }

    def set_state(self, state: dict[str, Any]) -> None:
        """Restore :meth:`get_state` output into copies made the same way."""
        if len(state["envs"]) != self.num_envs:
            raise ValueError(f"state holds {len(state['envs'])} envs, this SyncEnvs has {self.num_envs}")
        for env, s in zip(self.envs, state["envs"], strict=True):
            env.set_state(s)
        self.obs = [None if o is None else _flat(o).copy() for o in state["obs"]]
        self.rng.bit_generator.state = state["rng"]
        self.episodes = int(state["episodes"])

    def close(self) -> None:
        for env in self.envs:
            env.close()
