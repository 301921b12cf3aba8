"""Topline sources of the normalised UT (score 100) and the rule that one aggregate uses one source.

Each env's normalisation data (``envs/data/norm_<env>.json``, copied into every run's manifest) name
their topline. Three sources exist:

- ``sac-experts``: E(λ) = max over single-objective SAC experts e of λᵀG_e (``benchmarks/make_normalisation.py
  --experts``);
- ``known-front``: the exact optimum max_f λᵀf of the env's known Pareto front (DST, Fruit Tree);
- ``paper-constant``: a constant per env, the MORL-FB UT the paper reports (the placeholder until experts
  exist).

Normalised scores against toplines of different sources are not on one scale, so the report refuses to
pool them in one aggregate unless ``--allow-mixed`` is given.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

SAC_EXPERTS = "sac-experts"
KNOWN_FRONT = "known-front"
PAPER_CONSTANT = "paper-constant"
UNSTATED = "unstated"


def source_of(norm: Mapping[str, Any] | None) -> str:
    """The topline source of one env's normalisation data (``topline`` key, else read from ``high_source``)."""
    if not norm:
        return UNSTATED
    explicit = norm.get("topline")
    if isinstance(explicit, str) and explicit:
        return explicit
    text = str(norm.get("high_source", "")).lower()
    # The paper-constant note says "no SAC experts yet": read it before looking for experts.
    if "constant" in text and "paper" in text:
        return PAPER_CONSTANT
    if "known pareto front" in text:
        return KNOWN_FRONT
    if "sac expert" in text or SAC_EXPERTS in text:
        return SAC_EXPERTS
    return UNSTATED


def sources(norms: Mapping[str, Mapping[str, Any] | None]) -> dict[str, str]:
    """env -> topline source."""
    return {env: source_of(norm) for env, norm in norms.items()}


def describe(by_env: Mapping[str, str]) -> str:
    """``dst: known-front; hopper3d: sac-experts``."""
    return "; ".join(f"{env}: {src}" for env, src in by_env.items())


def mixed_message(by_env: Mapping[str, str]) -> str | None:
    """The refusal message when the envs' toplines come from more than one source, else ``None``."""
    if len(set(by_env.values())) <= 1:
        return None
    return (
        "Normalised-UT aggregate refused: the envs' toplines (score 100) come from different sources "
        f"({describe(by_env)}), so their scores are not on one scale. Report a results root whose envs "
        "share one topline source, or pass --allow-mixed to pool them anyway."
    )
