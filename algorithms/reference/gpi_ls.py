"""``ref-gpi-ls``: morl-baselines' GPI-LS (``morl_baselines/multi_policy/gpi_pd/gpi_pd.py``, class ``GPIPD``,
and ``gpi_pd_continuous_action.py``, class ``GPIPDContinuousAction``, release 1.3.0, with the switches of
its ``GPILS`` / ``GPILSContinuousAction`` subclasses: ``dyna = False``, and ``gpi_pd = False`` for discrete
actions), driven under morlbench's protocol: the reference for ``gpi-ls``.

The driver is ``ref-gpi-pd``'s (``algorithms/reference/gpi_pd.py``, whose module docstring says
how the reference's weight selection, iterations, support evaluations and ``eval(obs, w)`` are run, and
every deviation from its ``train()``): exact budget with iterations until it ends, no logging-only
evaluations, seeds from the run's seeds, no resume (a resumed run restarts from step 0 and its manifest
says so). Without the model nothing is refused: every env of either action kind runs.

Hyperparameters are morl-baselines' defaults (fields left ``None`` / empty take the class default of the
action kind) except where ``gpi-ls``'s preset sets a value the reference also has; then both use it
(``ref_gpi_ls.toml`` mirrors ``gpi_ls.toml``; our names in brackets): ``timesteps_per_iter``
(``steps_per_iteration``), ``num_eval_episodes_for_front`` (``eval_episodes``), ``learning_rate`` (``lr``),
``batch_size``, ``net_arch`` (``hidden``), ``buffer_size``, ``learning_starts``, ``gradient_updates``,
``target_net_update_freq`` (``target_update_every``) and, for discrete actions, ``dynamics_rollout_starts``
(``single_update_until``: the reference makes one update per step before that step even without Dyna).
morlbench-only knobs (``eval_max_steps``, ``top_k``, fixed at 4 in the reference) have no counterpart.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from morlbench.algorithms.reference.gpi_pd import LSConfig, RefGPIPD


@dataclass(frozen=True, slots=True, kw_only=True)
class Config(LSConfig):
    name: ClassVar[str] = "ref-gpi-ls"


class RefGPILS(RefGPIPD):
    """morl-baselines' GPI-LS (``GPIPD`` without Dyna or GPI prioritisation) on morlbench's counted env."""

    Config: ClassVar[type] = Config

    @classmethod
    def check_env(cls, cfg: object, name: str, gym_id: str | None = None) -> None:
        """Model-free: every env runs."""
