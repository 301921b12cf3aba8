"""Algorithm registry: name -> ``"module:Class"``, imported lazily.

The key equals the module name with ``-`` for ``_`` and the class's ``Config.name``
(``tests/contract/test_contract.py`` checks both). ``ref-*`` keys (:data:`REFERENCE`) name the adapters
that drive morl-baselines' agents, ``ref-<name>`` -> ``morlbench.algorithms.reference.<name>``; they
need the optional ``reference`` extra and are left out of :func:`names` (which sweeps and the contract
tests iterate) unless asked for.
"""

from __future__ import annotations

import difflib
import importlib
import importlib.util
from typing import Any

ALGORITHMS: dict[str, str] = {
    "random": "morlbench.algorithms.random:RandomPolicy",
    "morl-fb": "morlbench.algorithms.morl_fb:MORLFB",
    "fb": "morlbench.algorithms.fb:FB",
    "capql": "morlbench.algorithms.capql:CAPQL",
    "envelope": "morlbench.algorithms.envelope:Envelope",
    "pd-morl": "morlbench.algorithms.pd_morl:PDMORL",
    "q-pensieve": "morlbench.algorithms.q_pensieve:QPensieve",
    "morld": "morlbench.algorithms.morld:MORLD",
    "sfols": "morlbench.algorithms.sfols:SFOLS",
    "gpi-ls": "morlbench.algorithms.gpi_ls:GPILS",
    "gpi-pd": "morlbench.algorithms.gpi_pd:GPIPD",
    "pcn": "morlbench.algorithms.pcn:PCN",
    "pgmorl": "morlbench.algorithms.pgmorl:PGMORL",
    "sac-expert": "morlbench.algorithms.sac_expert:SACExpert",
}


#: Reference adapters (morl-baselines' agents under morlbench's protocol; the ``reference`` extra).
REFERENCE: dict[str, str] = {
    "ref-capql": "morlbench.algorithms.reference.capql:RefCAPQL",
    "ref-envelope": "morlbench.algorithms.reference.envelope:RefEnvelope",
    "ref-pcn": "morlbench.algorithms.reference.pcn:RefPCN",
    "ref-pgmorl": "morlbench.algorithms.reference.pgmorl:RefPGMORL",
    "ref-gpi-ls": "morlbench.algorithms.reference.gpi_ls:RefGPILS",
    "ref-gpi-pd": "morlbench.algorithms.reference.gpi_pd:RefGPIPD",
    "ref-morld": "morlbench.algorithms.reference.morld:RefMORLD",
}

REFERENCE_HINT = 'pip install -e ".[reference]"'


class UnknownAlgorithmError(KeyError):
    def __str__(self) -> str:
        return str(self.args[0])


class ReferenceMissingError(UnknownAlgorithmError):
    """A ``ref-*`` algorithm was asked for without the ``reference`` extra installed."""


def reference_available() -> bool:
    """Whether morl-baselines (the ``reference`` extra) can be imported."""
    return importlib.util.find_spec("morl_baselines") is not None


def names(*, reference: bool = False) -> list[str]:
    """Registered algorithm names, sorted; with ``reference=True`` the ``ref-*`` adapters too."""
    return sorted([*ALGORITHMS, *(REFERENCE if reference else ())])


def known(name: str) -> bool:
    """Whether ``name`` is registered (an algorithm of ours or a reference adapter)."""
    return name in ALGORITHMS or name in REFERENCE


def suggest(name: str) -> str | None:
    hit = difflib.get_close_matches(name, [*ALGORITHMS, *REFERENCE], n=1, cutoff=0.4)
    return hit[0] if hit else None


def load(name: str, *, need_extra: bool = True) -> Any:
    """The algorithm class registered as ``name``.

    A ``ref-*`` name raises :class:`ReferenceMissingError` (one line naming the install command) when
    the extra is missing, unless ``need_extra=False`` (the adapter modules import morl-baselines only
    when an agent is built, so their class and ``Config`` load without it).
    """
    if name in REFERENCE:
        if need_extra and not reference_available():
            raise ReferenceMissingError(f"{name} needs the reference extra (morl-baselines): {REFERENCE_HINT}")
        target = REFERENCE[name]
    elif name in ALGORITHMS:
        target = ALGORITHMS[name]
    else:
        hint = suggest(name)
        extra = f"; did you mean {hint!r}?" if hint else ""
        raise UnknownAlgorithmError(f"unknown algorithm {name!r}{extra} (valid: {', '.join(names())})")
    module, _, cls = target.partition(":")
    return getattr(importlib.import_module(module), cls)
