"""``gpi-ls``: GPI Linear Support (Alegre, Bazzan, Roijers, Nowé & da Silva, "Sample-Efficient
Multi-Objective Learning via Generalized Policy Improvement Prioritization", AAMAS 2023), as
morl-baselines runs it (``multi_policy/gpi_pd/gpi_pd{,_continuous_action}.py``: the ``GPILS`` and
``GPILSContinuousAction`` classes, the implementation the MORL-FB paper ran).

One weight-conditioned network, trained on the weights GPI linear support selects:

- **Weight selection.** Iteration k (``steps_per_iteration`` = 10,000 env steps) trains on w_k,
  the corner weight of the current CCS with the largest GPI-LS priority
  max_{v ∈ V_GPI} cᵀv − max_{V ∈ CCS} cᵀV, where V_GPI holds the values of the GPI policy (over
  the CCS's weight support) at every corner weight, 5 episodes each (the simplex corners first).
  The training set is M_k = CCS weight support ∪ the next 4 queued corners ∪ {w_k}; at the end of
  the iteration every weight of M_k is evaluated and added to linear support.
- **Support-set batch mix.** The behaviour weight is w_k, then a draw from M_k at every episode
  start; each minibatch is repeated, one copy paired with the behaviour weight, the other with
  weights drawn from M_k.
- **Discrete actions:** two Q-networks Q(s, ·, w) ∈ ℝ^{|A|×d} on the state embedding ⊙ weight
  embedding (256 units), then [256, 256, 256] with LayerNorm and dropout 0.01; min-of-two target
  by scalarised value, greedy target action, Huber loss, hard target copy every 1000 steps,
  ε = 0.01, batch 128, 20 updates per step (1 before step 5000); acting by GPI over M_k.
- **Continuous actions:** TD3 (``morlbench.core.td3``) with π(s, w) and twin critics Q(s, a, w)
  with LayerNorm and dropout 0.01, [256, 256], τ 0.005, policy delay 2, smoothing and
  exploration noise 0.2 clipped at 0.5, batch 128, buffer 400,000, 20 updates per step (UTD 20);
  acting by π(s, λ) (morl-baselines uses GPI only to select weights, since its PR #126).
- ``per = true`` (default): prioritized replay, as the morl-baselines class the paper ran has it
  on (priorities max(wᵀ·max_k|δ_k|, 0.01)^0.6 discrete, max(0.05·wᵀ|δ_1|, 0.1)^0.6 continuous,
  no importance weights; discrete priorities recomputed at every iteration start);
  ``per = false`` is the prioritisation-free GPI-LS of the original paper.

The implementation lives in ``morlbench.core.gpi_ls`` (shared with ``gpi-pd``, which is this
algorithm plus GPI prioritisation and Dyna; its module docstring has the equations). The
MORL-FB paper's tuned values (``tab:gpils_tuning``, captioned GPI-PD; the same minus dynamics for
GPI-LS: lr 0.0003, batch 256, 1024 hidden units) are the ``paper`` preset on the MuJoCo tasks;
the class defaults are morl-baselines'. Linear-support evaluations use
``env.make(internal=True)``: their steps are ``internal_eval_steps``, never budget steps.

Deviations from the reference, and why:

- **Corner evaluation once per corner.** morl-baselines' ``next_weight("gpi-ls")`` re-evaluates
  the GPI policy at *every* corner inside the loop over corners (a nested comprehension:
  |corners|² × 5 episodes per iteration, 7-8 h per 10⁵ DST steps, morl-baselines #100); the inner
  set is the same in every round, so here each corner is evaluated once per iteration, all
  corners × episodes stepping together, and every priority uses that one set.
- The weights of M_k are evaluated once each (the reference loops over M with its duplicates).
  Behaviour and batch weights are drawn from the deduplicated M_k (morl-baselines 1.1; older
  versions drew the behaviour weight from the list with duplicates).
- Evaluations (corners, M_k, ``act``) are greedy with dropout off: the reference never switches its
  networks to evaluation mode, so its evaluation rollouts carry dropout noise. In training the
  dropout masks come from a seeded generator (resumable), as every random draw here.
- **Fixed budget.** The reference runs total_steps // steps_per_iteration iterations; the harness
  asks for every env step, so iterations run until the budget ends (the GPI-LS queue, without a
  priority threshold, never empties).
- Vertex enumeration with scipy (``morlbench.core.linear_support``) instead of pycddlib, on the
  values as they are (the reference rounds them to 4 decimals first); queue ties keep the
  simplex corners first, then the lexicographic order of the corners.
- ``train`` yields after every gradient update (20 per env step), so a stop signal takes effect
  within one update; evaluations run between two yields.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from morlbench.core.gpi_ls import GPILinearSupport, GPILSConfig


@dataclass(frozen=True, slots=True, kw_only=True)
class Config(GPILSConfig):
    """GPI-LS; every field is documented in ``morlbench.core.gpi_ls.GPILSConfig``."""

    name: ClassVar[str] = "gpi-ls"


class GPILS(GPILinearSupport):
    """GPI-LS: one conditioned network on GPI linear-support weights (``morlbench.core.gpi_ls``)."""

    Config: ClassVar[type] = Config
