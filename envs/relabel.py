"""Reward relabelling between envs that share dynamics, for zero-shot cross-objective transfer.

A :class:`Relabelling` maps stored transitions of a *source* env, ``(obs, action, reward, next_obs)``, to the
reward vectors the *target* env pays for the same transitions. Each target objective is a :class:`Term`,
data rather than code: a copy of a source objective (same name), or an affine function of one entry of the
next observation. :data:`RELABELLINGS` holds every supported ``(source, target)`` pair; an env relabels into
itself by copying every objective (:func:`relabelling` answers any ``source == target``).

The three Hopper envs (``hopper2d`` = ``mo-hopper2d-v0``, ``hopper3d`` = MO-Gymnasium's ``mo-hopper-v4``,
``hopper4d`` = ``mo-hopper4d-v0``) all run Gymnasium's Hopper v4 dynamics and add the healthy reward
h = 1.0 to every objective (``terminate_when_unhealthy`` is on, so h is paid on every step). Their observation
excludes x, so ``next_obs[0]`` is the torso height z = qpos[1] and ``next_obs[6]`` is qvel[1] (clipped to
[−10, 10], exactly as Hopper4d's z-velocity objective reads it), z_init = ``init_qpos[1]`` = 1.25:

- ``x_velocity`` (Δx / dt) and ``energy`` (−Σa²) are copied from the source reward (x is not observed);
- ``height`` = 10·(next_obs[0] − 1.25) + h;
- ``z_velocity`` = next_obs[6] + h.

The official MORL-FB release relabels with ``obs[:, 1] − 1.25`` (the torso angle) and without the factor 10,
through functions whose calls fail; this module implements the definitions of the target envs instead.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import numpy as np

from morlbench.envs.custom import HEIGHT_WEIGHT
from morlbench.envs.specs import lookup

#: Gymnasium Hopper v4's ``init_qpos[1]``: the torso height at reset before noise.
HOPPER_Z_INIT = 1.25
#: Hopper v4's healthy reward (added to every objective of the three Hopper envs).
HOPPER_HEALTHY = 1.0


class UnsupportedTransferError(ValueError):
    """No relabelling is known from the source env's rewards to the target env's."""


@dataclass(frozen=True, slots=True)
class Term:
    """One target objective: ``reward[:, source]`` when ``source`` is set, else ``scale·next_obs[:, obs] + offset``."""

    name: str
    source: int | None = None
    obs: int | None = None
    scale: float = 1.0
    offset: float = 0.0

    def __call__(self, reward: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        if self.source is not None:
            return reward[:, self.source]
        assert self.obs is not None
        return self.scale * next_obs[:, self.obs] + self.offset

    def describe(self, source_objectives: tuple[str, ...]) -> str:
        if self.source is not None:
            return f"{self.name} = source {source_objectives[self.source]}"
        sign = "+" if self.offset >= 0 else "−"
        return f"{self.name} = {self.scale:g}·next_obs[{self.obs}] {sign} {abs(self.offset):g}"


@dataclass(frozen=True, slots=True)
class Relabelling:
    """The target env's reward of a source transition, one :class:`Term` per target objective."""

    source: str
    target: str
    terms: tuple[Term, ...]
    source_objectives: tuple[str, ...]

    @property
    def identity(self) -> bool:
        return self.source == self.target

    @property
    def reward_dim(self) -> int:
        return len(self.terms)

    def __call__(self, obs: np.ndarray, action: np.ndarray, reward: np.ndarray, next_obs: np.ndarray) -> np.ndarray:
        """``(n, d_source)`` stored rewards (and the transitions' ``next_obs``) -> ``(n, d_target)`` float32."""
        if self.identity:
            return np.asarray(reward, dtype=np.float32)
        r = np.asarray(reward, dtype=np.float64).reshape(len(reward), -1)
        if r.shape[1] != len(self.source_objectives):
            raise ValueError(f"{self.source} rewards have {len(self.source_objectives)} objectives, got {r.shape[1]}")
        nxt = np.asarray(next_obs, dtype=np.float64).reshape(len(r), -1)
        return np.stack([t(r, nxt) for t in self.terms], axis=1).astype(np.float32)

    def describe(self) -> str:
        """One line: how each target objective is computed."""
        if self.identity:
            return f"{self.target}: the stored rewards (same env)"
        return f"{self.source} -> {self.target}: " + "; ".join(t.describe(self.source_objectives) for t in self.terms)


#: Per env family: the envs sharing its dynamics, and the objectives computable from the next observation.
_HOPPER_FROM_NEXT_OBS: Mapping[str, Term] = MappingProxyType({
    "height": Term("height", obs=0, scale=HEIGHT_WEIGHT, offset=HOPPER_HEALTHY - HEIGHT_WEIGHT * HOPPER_Z_INIT),
    "z_velocity": Term("z_velocity", obs=6, scale=1.0, offset=HOPPER_HEALTHY),
})
FAMILIES: Mapping[str, tuple[tuple[str, ...], Mapping[str, Term]]] = MappingProxyType({
    "hopper-v4": (("hopper2d", "hopper3d", "hopper4d"), _HOPPER_FROM_NEXT_OBS),
})


def _objectives(name: str) -> tuple[str, ...]:
    spec = lookup(name)
    assert spec is not None, name
    return spec.objectives


def _build(source: str, target: str, derived: Mapping[str, Term]) -> Relabelling | None:
    src = _objectives(source)
    terms = []
    for name in _objectives(target):
        if name in src:
            terms.append(Term(name, source=src.index(name)))
        elif name in derived:
            terms.append(derived[name])
        else:
            return None
    return Relabelling(source, target, tuple(terms), src)


def _registry() -> Mapping[tuple[str, str], Relabelling]:
    out = {}
    for members, derived in FAMILIES.values():
        for source in members:
            for target in members:
                if source != target:
                    rel = _build(source, target, derived)
                    if rel is not None:
                        out[(source, target)] = rel
    return MappingProxyType(out)


#: Every supported (source, target) pair of different envs.
RELABELLINGS: Mapping[tuple[str, str], Relabelling] = _registry()


def supported() -> list[str]:
    """``source->target`` for every supported pair of different envs."""
    return [f"{s}->{t}" for s, t in RELABELLINGS]


def _canonical(name: str) -> str:
    spec = lookup(name)
    return spec.name if spec is not None else name


def relabelling(source: str, target: str) -> Relabelling:
    """The relabelling from ``source`` rewards to ``target`` rewards (short names or aliases).

    Raises:
        UnsupportedTransferError: the pair is not supported (the message lists the supported pairs).
    """
    src, tgt = _canonical(source), _canonical(target)
    if src == tgt:
        spec = lookup(src)
        objectives = spec.objectives if spec is not None else ()
        return Relabelling(src, tgt, tuple(Term(n, source=i) for i, n in enumerate(objectives)), objectives)
    found = RELABELLINGS.get((src, tgt))
    if found is None:
        raise UnsupportedTransferError(
            f"no reward relabelling from {src} to {tgt} (supported: {', '.join(supported())}, "
            "or the run's own env)"
        )
    return found


__all__ = ["FAMILIES", "RELABELLINGS", "Relabelling", "Term", "UnsupportedTransferError", "relabelling", "supported"]
