"""Algorithm registry: name -> ``"module:Class"``, imported lazily.

The key equals the module name with ``-`` for ``_`` and the class's ``Config.name``
(``tests/test_registry.py`` checks both).
"""

from __future__ import annotations

import difflib
import importlib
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
}


class UnknownAlgorithmError(KeyError):
    def __str__(self) -> str:
        return str(self.args[0])


def names() -> list[str]:
    """Registered algorithm names, sorted."""
    return sorted(ALGORITHMS)


def suggest(name: str) -> str | None:
    hit = difflib.get_close_matches(name, list(ALGORITHMS), n=1, cutoff=0.4)
    return hit[0] if hit else None


def load(name: str) -> Any:
    """The algorithm class registered as ``name``."""
    if name not in ALGORITHMS:
        hint = suggest(name)
        extra = f"; did you mean {hint!r}?" if hint else ""
        raise UnknownAlgorithmError(f"unknown algorithm {name!r}{extra} (valid: {', '.join(names())})")
    module, _, cls = ALGORITHMS[name].partition(":")
    return getattr(importlib.import_module(module), cls)
