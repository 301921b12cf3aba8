"""The seeded replay buffer with vector rewards (and optional preferences) used by every
off-policy algorithm.

``terminated`` is stored, never ``terminated or truncated``: a time-limit truncation is not a
terminal state (the official PD-MORL code treats gym's ``done``, time-limit truncation included, as
terminal).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
import torch


class Transitions(NamedTuple):
    """A batch of transitions; numpy arrays or torch tensors, leading dimension ``n``.

    Attributes:
        obs: ``(n, *obs_shape)``.
        action: ``(n, action_dim)`` float (continuous) or ``(n,)`` int64 (discrete).
        reward: ``(n, d)`` vector rewards.
        next_obs: ``(n, *obs_shape)``.
        terminated: ``(n,)`` float, 1.0 where the episode terminated (not truncated).
        pref: ``(n, d)`` preference stored with the transition, or ``None``.
    """

    obs: Any
    action: Any
    reward: Any
    next_obs: Any
    terminated: Any
    pref: Any = None

    def to_torch(self, device: str | torch.device = "cpu") -> Transitions:
        """The same batch as torch tensors on ``device``."""

        def conv(x: Any) -> Any:
            if x is None:
                return None
            return torch.as_tensor(x, device=device)

        return Transitions(*(conv(x) for x in self))


class ReplayBuffer:
    """FIFO ring buffer of transitions with uniform, seeded sampling.

    Args:
        capacity: maximum number of transitions kept.
        obs_shape: observation shape.
        action_shape: ``()`` for discrete actions, ``(action_dim,)`` for continuous.
        reward_dim: number of objectives.
        rng: the generator used for sampling (the "buffer" stream).
        pref_dim: store a preference per transition when set.
        action_dtype: ``np.int64`` for discrete actions, ``np.float32`` otherwise.
    """

    def __init__(
        self,
        capacity: int,
        obs_shape: tuple[int, ...],
        action_shape: tuple[int, ...],
        reward_dim: int,
        rng: np.random.Generator,
        *,
        pref_dim: int | None = None,
        action_dtype: Any = np.float32,
    ) -> None:
        self.capacity = int(capacity)
        self.rng = rng
        self.obs = np.zeros((self.capacity, *obs_shape), dtype=np.float32)
        self.next_obs = np.zeros((self.capacity, *obs_shape), dtype=np.float32)
        self.action = np.zeros((self.capacity, *action_shape), dtype=action_dtype)
        self.reward = np.zeros((self.capacity, reward_dim), dtype=np.float32)
        self.terminated = np.zeros((self.capacity,), dtype=np.float32)
        self.pref = np.zeros((self.capacity, pref_dim), dtype=np.float32) if pref_dim else None
        self.ptr = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(
        self,
        obs: np.ndarray,
        action: Any,
        reward: np.ndarray,
        next_obs: np.ndarray,
        terminated: bool | np.ndarray,
        pref: np.ndarray | None = None,
    ) -> None:
        """Add one transition, or a batch when ``reward`` is 2-D."""
        reward = np.asarray(reward, dtype=np.float32)
        if reward.ndim == 1:
            idx = np.array([self.ptr])
            obs, next_obs = np.asarray(obs)[None], np.asarray(next_obs)[None]
            action = np.asarray(action)[None]
            reward, terminated = reward[None], np.asarray([terminated])
            pref = None if pref is None else np.asarray(pref)[None]
        else:
            idx = (self.ptr + np.arange(len(reward))) % self.capacity
        self.obs[idx] = obs
        self.next_obs[idx] = next_obs
        self.action[idx] = action
        self.reward[idx] = reward
        self.terminated[idx] = np.asarray(terminated, dtype=np.float32)
        if self.pref is not None:
            if pref is None:
                raise ValueError("this buffer stores preferences: pass pref")
            self.pref[idx] = pref
        self.ptr = int((idx[-1] + 1) % self.capacity)
        self.size = min(self.size + len(idx), self.capacity)

    def indices(self, n: int) -> np.ndarray:
        """``n`` indices drawn uniformly with replacement."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty buffer")
        return self.rng.integers(0, self.size, size=n)

    def get(self, idx: np.ndarray) -> Transitions:
        """The transitions at ``idx`` (numpy)."""
        return Transitions(
            self.obs[idx],
            self.action[idx],
            self.reward[idx],
            self.next_obs[idx],
            self.terminated[idx],
            None if self.pref is None else self.pref[idx],
        )

    def sample(self, n: int) -> Transitions:
        """``n`` transitions drawn uniformly with replacement (numpy)."""
        return self.get(self.indices(n))

    def state_dict(self) -> dict[str, Any]:
        """Contents (filled part only), pointer and sampling-RNG state."""
        n = self.size
        state: dict[str, Any] = {
            "ptr": self.ptr,
            "size": n,
            "obs": self.obs[:n].copy(),
            "next_obs": self.next_obs[:n].copy(),
            "action": self.action[:n].copy(),
            "reward": self.reward[:n].copy(),
            "terminated": self.terminated[:n].copy(),
            "rng": self.rng.bit_generator.state,
        }
        if self.pref is not None:
            state["pref"] = self.pref[:n].copy()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        n = int(state["size"])
        if n > self.capacity:
            raise ValueError(f"checkpointed buffer holds {n} transitions, capacity is {self.capacity}")
        for name in ("obs", "next_obs", "action", "reward", "terminated"):
            getattr(self, name)[:n] = state[name]
        if self.pref is not None:
            self.pref[:n] = state["pref"]
        self.ptr = int(state["ptr"])
        self.size = n
        self.rng.bit_generator.state = state["rng"]
