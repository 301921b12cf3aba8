"""Termination rules of environments, as data, and their vectorised evaluation.

A model-based learner (GPI-PD's Dyna rollouts) has to decide whether an imagined transition ends
the episode. The env spec states the env's own rule declaratively as a :class:`TerminationRule`,
which reaches the algorithm through ``EnvInfo.termination``; :func:`terminated` evaluates it on a
batch of next observations. No rule is ever chosen by the env's id.

A rule has three parts, any of which may be empty:

- ``healthy``: bounds on observation entries (MuJoCo's healthy z / angle / state ranges); the
  transition is terminal when any bound is violated (a NaN violates every bound);
- ``finite``: terminal when any observation entry is not finite (Ant's ``isfinite(state)``);
- ``goals``: regions of the observation space; terminal when the observation lies in one of them
  (Deep Sea Treasure's treasure cells, Fruit Tree's leaf row, Mountain Car's goal).

``TerminationRule()`` never terminates (HalfCheetah). An env without any rule in its spec has
``EnvInfo.termination = None``: an algorithm that needs one refuses to run there.

The MuJoCo rules read the observation, so they are exact where the base env's rule reads only
observed quantities (Walker2d, Humanoid, Ant's z) and a close approximation elsewhere: Hopper's
state range applies to the unclipped velocities, which the v4 observation clips to ±10, so a
Hopper state with a velocity beyond ±100 is terminal in the env but not by the rule (a state that
far out is never reached by a policy that still hops).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True, slots=True)
class ObsBounds:
    """Observation entries ``indices`` lie in the open interval (low, high), or the closed one.

    Attributes:
        indices: observation indices the bound applies to (every one of them).
        low: lower bound (``-inf``: none).
        high: upper bound (``inf``: none).
        closed: the bounds themselves are inside (``low ≤ x ≤ high``); otherwise strict.
    """

    indices: tuple[int, ...]
    low: float = -math.inf
    high: float = math.inf
    closed: bool = False

    def __post_init__(self) -> None:
        if not self.indices or any(i < 0 for i in self.indices):
            raise ValueError(f"ObsBounds needs non-negative indices, got {self.indices}")
        if not self.low <= self.high:
            raise ValueError(f"ObsBounds low {self.low} is above high {self.high}")


def cell(*coords: int) -> tuple[ObsBounds, ...]:
    """The goal region of one grid cell: every coordinate within ±0.5 of ``coords`` (so a real
    integer observation matches exactly, and a model's real-valued prediction rounds to it)."""
    return tuple(ObsBounds((i,), c - 0.5, c + 0.5) for i, c in enumerate(coords))


@dataclass(frozen=True, slots=True)
class TerminationRule:
    """When a transition ends its episode, judged from the next observation.

    Attributes:
        healthy: bounds that hold in every non-terminal state; terminal when any fails.
        finite: terminal when an observation entry is NaN or infinite.
        goals: terminal regions, each a tuple of bounds that must all hold.
        source: where the rule comes from (the base env's definition).
    """

    healthy: tuple[ObsBounds, ...] = ()
    finite: bool = False
    goals: tuple[tuple[ObsBounds, ...], ...] = ()
    source: str = ""

    def __post_init__(self) -> None:
        if any(not goal for goal in self.goals):
            raise ValueError("every goal region of a termination rule needs at least one bound")

    @property
    def never(self) -> bool:
        """The rule never terminates an episode."""
        return not (self.healthy or self.finite or self.goals)

    def max_index(self) -> int:
        """The largest observation index the rule reads (−1 for a rule that reads none)."""
        bounds = [*self.healthy, *(b for g in self.goals for b in g)]
        return max((max(b.indices) for b in bounds), default=-1)


def _inside(x: Any, b: ObsBounds) -> Any:
    """Row mask: every entry ``b.indices`` of ``x (n, obs_dim)`` within the bounds."""
    cols = x[:, list(b.indices)]
    ok = ((cols >= b.low) & (cols <= b.high)) if b.closed else ((cols > b.low) & (cols < b.high))
    return ok.all(1)


def terminated(rule: TerminationRule, next_obs: Any) -> Any:
    """The terminal flag of each row under ``rule``.

    Args:
        rule: the env's termination rule.
        next_obs: ``(n, obs_dim)`` next observations, a numpy array or a torch tensor.

    Returns:
        ``(n,)`` bool, of the input's kind (numpy or torch, on the input's device).
    """
    is_numpy = isinstance(next_obs, np.ndarray)
    x = next_obs.reshape(len(next_obs), -1)
    if rule.max_index() >= x.shape[1]:
        raise ValueError(f"termination rule reads observation index {rule.max_index()}, obs has {x.shape[1]}")
    if is_numpy:
        done = np.zeros(len(x), dtype=bool)
        if rule.finite:
            done |= ~np.isfinite(x).all(1)
    else:
        import torch

        done = torch.zeros(len(x), dtype=torch.bool, device=x.device)
        if rule.finite:
            done |= ~torch.isfinite(x).all(1)
    for b in rule.healthy:
        done |= ~_inside(x, b)
    for goal in rule.goals:
        hit = _inside(x, goal[0])
        for b in goal[1:]:
            hit &= _inside(x, b)
        done |= hit
    return done
