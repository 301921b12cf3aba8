"""What every ``ref-*`` adapter shares: the extra check, quiet reference agents, seeded global RNGs."""

from __future__ import annotations

import contextlib
import importlib.util
import io
import os
import random
from collections.abc import Iterator

import numpy as np
import torch

from morlbench.core.seeding import SeedBundle

INSTALL_HINT = 'pip install -e ".[reference]"'


class ReferenceUnavailable(RuntimeError):
    """morl-baselines (the ``reference`` extra) is not installed, or cannot do what a run needs."""


def require_reference(name: str) -> None:
    """Raise a one-line :class:`ReferenceUnavailable` unless morl-baselines can be imported."""
    if importlib.util.find_spec("morl_baselines") is None:
        raise ReferenceUnavailable(f"{name} needs the reference extra (morl-baselines): {INSTALL_HINT}")


def quiet() -> None:
    """No wandb run, no network, whatever the reference agent's own ``log`` flag would do."""
    os.environ["WANDB_MODE"] = "disabled"
    os.environ.setdefault("WANDB_SILENT", "true")


@contextlib.contextmanager
def silenced() -> Iterator[None]:
    """Swallow what the reference prints (its linear support, ensemble fits and MORL/D print freely)."""
    with contextlib.redirect_stdout(io.StringIO()):
        yield


def seed_globals(seeds: SeedBundle) -> int:
    """Seed the global RNGs the reference draws from (Python ``random``, NumPy's global state, torch's
    global generator) from the run's seeds; returns the integer seed handed to the agent itself.

    morl-baselines samples replay batches with ``np.random``, SAC noise and CAPQL's cone weights with
    the global torch generator, and keeps its own ``np.random.default_rng(seed)``. The runner saves and
    restores these global states with every checkpoint.
    """
    random.seed(seeds.int("ref-python"))
    np.random.seed(seeds.int("ref-numpy", bits=32))
    torch.manual_seed(seeds.int("ref-torch"))
    return seeds.int("ref-agent", bits=31)
