"""``gpi-pd``: GPI Prioritized Dyna (Alegre, Bazzan, Roijers, Nowé & da Silva, "Sample-Efficient
Multi-Objective Learning via Generalized Policy Improvement Prioritization", AAMAS 2023), as
morl-baselines runs it (``multi_policy/gpi_pd/gpi_pd{,_continuous_action}.py``, the ``GPIPD`` and
``GPIPDContinuousAction`` classes, the implementation the MORL-FB paper ran).

GPI-LS (``gpi-ls``: GPI linear-support weights, one conditioned network, the support-set batch
mix) plus:

- **GPI prioritisation** (discrete actions, ``gpi_priority``): a transition's priority is its
  GPI TD error max(wᵀ·max_k|Q_k(s, a, w) − y_GPI|, min_priority)^α with
  y_GPI = r + γ(1 − terminated)·Q̄(s', a*, w*), (a*, w*) = argmax over actions and a support
  subset (w and 4 weights of M when |M| > 5) of wᵀ min_k Q̄_k(s', a, w'); every priority is
  recomputed with the GPI target over all of M at each iteration start. Continuous actions keep
  the TD priority of GPI-LS (the reference has no GPI target there).
- **Dyna with a probabilistic ensemble** (``dyna``, ``morlbench.core.dynamics``): 5 Gaussian MLPs
  predicting [r ‖ s' − s] ([256]×3 discrete, [200]×4 continuous), 2 elites by holdout MSE,
  holdout early stopping, per-layer weight decay, fitted on the whole replay buffer every 250 env
  steps; every 250 steps from step 5000 (discrete; 1000 continuous) rollouts of 1 (5) steps from
  25,000 (50,000) replay states with the behaviour weight's policy; imagined transitions whose
  ensemble uncertainty is below 1.5 (2.0) go to a model buffer of 100,000 (200,000); minibatches
  then hold 50 % (10 %) real rows. **Termination of imagined transitions comes from the env
  spec's rule** (``EnvInfo.termination``, ``morlbench.core.termination``), for every paper env:
  Hopper (2d/3d/4d), Walker2d, Ant3d, Humanoid (2d/5d), HalfCheetah, DST and Fruit Tree.

Defaults are morl-baselines' (None fields resolve by action kind); the ``paper`` preset sets the
MORL-FB paper's tuned values (``tab:gpils_tuning``: lr 0.0003, batch 256, 1024 hidden units,
rollout length 8, rollout every 312 steps, model fit every 139 steps, real ratio 0.0845) on the
MuJoCo tasks. The shared implementation is ``morlbench.core.gpi_ls`` (equations in its module
docstring). Corner and support evaluations use ``env.make(internal=True)`` and count as
``internal_eval_steps``.

Deviations from the reference, and why (those of ``gpi-ls`` apply too: one evaluation per
corner per iteration, evaluations with dropout off, iterations until the budget, scipy vertex
enumeration):

- **Termination functions from the env spec, never from the env id.** morl-baselines picks a
  hand-written function by env-id string and raises ``NotImplementedError`` for Walker2d and Ant
  (morl-baselines #115); its Humanoid rule hard-codes obs index 0 and z in (1, 2), its Deep Sea
  Treasure rule reads the concave map at ``int(10·s')``, which assumes float states. Here every
  rule is data in the env spec (the base env's healthy ranges; DST: the treasure cells, a
  prediction rounding to the nearest cell). An env whose spec records no rule is refused unless
  ``dyna = false``.
- Model rollouts start only after the first fit (the reference's default schedule fits first
  anyway); the fit holds out at least one row. Weight decays beyond the fifth layer repeat the
  last value (the reference's list has five entries).
- ``dynamics_fit_max_samples`` (None = the whole buffer, the reference) bounds one fit's rows;
  only the ``cpu`` preset sets it, since refitting on the whole buffer every 250 steps grows
  linearly with the run and dominates a CPU run.
- The elite of each imagined row and the Gaussian noise come from a seeded torch generator, the
  holdout split and the bootstrap from a seeded numpy generator (the reference uses the global
  ``np.random`` / ``torch.randn``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from morlbench.core.gpi_ls import GPILinearSupport, GPIPDConfig


@dataclass(frozen=True, slots=True, kw_only=True)
class Config(GPIPDConfig):
    """GPI-PD; every field is documented in ``morlbench.core.gpi_ls.GPIPDConfig``."""

    name: ClassVar[str] = "gpi-pd"


class GPIPD(GPILinearSupport):
    """GPI-PD: GPI-LS with GPI prioritisation and Dyna (``morlbench.core.gpi_ls``)."""

    Config: ClassVar[type] = Config
