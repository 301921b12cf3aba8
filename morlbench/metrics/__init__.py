"""Pure multi-objective metrics (maximisation convention); definitions in docs/metrics.md.

Point-set functions take ``points: ndarray[n, d]``; per-run functions take ``returns: ndarray[n_prefs,
n_episodes, d]`` with ``prefs: ndarray[n_prefs, d]``, compute the statistic per episode index over the
preference set and average over episodes. Imports only numpy and pymoo.
"""

from morlbench.metrics.indicators import (
    cardinality,
    cvar,
    eum,
    expected_dominance,
    front_eum,
    front_mul,
    hypervolume,
    igd,
    mul,
    normalised_utility,
    scalarise,
    sparsity,
    utility,
)
from morlbench.metrics.pareto import front_igd, front_sparsity, hv, non_dominated, strictly_dominating

__all__ = [
    "cardinality",
    "cvar",
    "eum",
    "expected_dominance",
    "front_eum",
    "front_igd",
    "front_mul",
    "front_sparsity",
    "hv",
    "hypervolume",
    "igd",
    "mul",
    "non_dominated",
    "normalised_utility",
    "scalarise",
    "sparsity",
    "strictly_dominating",
    "utility",
]
