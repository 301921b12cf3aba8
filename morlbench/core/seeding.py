"""One run seed, many explicit random streams.

Every random draw in ``morlbench.core`` and ``morlbench.algorithms`` goes through a generator
obtained here, never through ``np.random.<fn>``, ``random.<fn>`` or a bare ``torch.randn``.
A stream is identified by a name, so adding a stream never shifts the others.
"""

from __future__ import annotations

import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

#: Streams the harness itself uses; algorithms may ask for any other name.
HARNESS_STREAMS = ("env", "eval", "torch-init")


def _name_key(name: str) -> int:
    return zlib.crc32(name.encode("utf-8"))


@dataclass(frozen=True, slots=True)
class SeedBundle:
    """Named, independent random streams derived from one integer seed.

    ``SeedBundle(3).numpy("explore")`` always returns a generator in the same state for the
    same (seed, name) pair, in any process, on any machine.
    """

    seed: int

    def sequence(self, name: str, *salt: int) -> np.random.SeedSequence:
        """The ``SeedSequence`` of stream ``name`` (optionally salted with more integers)."""
        return np.random.SeedSequence([int(self.seed), _name_key(name), *(int(s) for s in salt)])

    def int(self, name: str, *salt: int, bits: int = 63) -> int:
        """A non-negative integer seed for stream ``name`` (for APIs that take an int)."""
        value = int(self.sequence(name, *salt).generate_state(1, dtype=np.uint64)[0])
        return value & ((1 << bits) - 1)

    def numpy(self, name: str, *salt: int) -> np.random.Generator:
        """A fresh ``np.random.Generator`` for stream ``name``.

        ``salt`` derives sub-streams, e.g. ``numpy("eval-act", eval_seed)`` for a generator
        that depends only on (run seed, name, eval seed), not on history.
        """
        return np.random.Generator(np.random.PCG64(self.sequence(name, *salt)))

    def torch(self, name: str, *salt: int, device: str | torch.device = "cpu") -> torch.Generator:
        """A fresh ``torch.Generator`` on ``device`` for stream ``name``."""
        gen = torch.Generator(device=device)
        gen.manual_seed(self.int(name, *salt))
        return gen

    def child(self, name: str) -> SeedBundle:
        """A bundle for a sub-component (a population member, a worker)."""
        return SeedBundle(self.int(name, bits=62))


def generator_states(owner: object, names: Sequence[str]) -> dict[str, Any]:
    """The states of ``owner``'s generators named ``names`` (numpy or torch), for a checkpoint.

    numpy states are plain dicts of ints; torch states are CPU byte tensors.
    """
    out: dict[str, Any] = {}
    for name in names:
        gen = getattr(owner, name)
        out[name] = gen.bit_generator.state if isinstance(gen, np.random.Generator) else gen.get_state()
    return out


def restore_generators(owner: object, states: Mapping[str, Any]) -> None:
    """Put back states produced by :func:`generator_states` (one per generator attribute name)."""
    for name, state in states.items():
        gen = getattr(owner, name)
        if isinstance(gen, np.random.Generator):
            gen.bit_generator.state = state
        else:
            gen.set_state(state.cpu())
