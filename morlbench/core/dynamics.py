"""A probabilistic ensemble dynamics model and the Dyna rollouts that fill a model buffer.

Used by GPI-PD (Alegre et al., "Sample-Efficient Multi-Objective Learning via Generalized Policy
Improvement Prioritization", AAMAS 2023), as morl-baselines implements it
(``morl_baselines/common/model_based/{probabilistic_ensemble,utils}.py``):

- :class:`ProbabilisticEnsemble`: ``E`` Gaussian MLPs (5 by default), evaluated together with one
  batched matrix product per layer, each mapping [s ‖ a] to the mean and log-variance of
  [r ‖ Δs] with Δs = s' − s. The log-variance is softly clamped between two learned bounds
  (max starts at 0.5, min at −10; the loss adds 0.01·(Σ max − Σ min)). Hidden layers are
  ReLU, weights orthogonal with gain √2, biases zero; inputs optionally standardised with the
  statistics of the data of the latest fit.
- :meth:`ProbabilisticEnsemble.fit`: a holdout split (10 %, at most 5,000 rows), one bootstrap
  resample of the training rows per member, minibatches of 256 with the Gaussian negative
  log-likelihood, Adam (1e-3) with a weight decay per layer (2.5e-5, 5e-5, 7.5e-5, 7.5e-5,
  1e-4), a fresh optimiser per fit, the bootstrap rows reshuffled every epoch. After every
  epoch the holdout MSE of each member picks the ``num_elites`` elites (2 by default); training
  stops after 5 epochs without a member improving its best holdout MSE by more than 1 %, or
  after 200 epochs.
- :meth:`ProbabilisticEnsemble.sample`: per row a draw from the Gaussian of one elite chosen
  uniformly at random, and the row's **uncertainty**: the summed standard deviation of the
  mixture of all ``E`` members (Lakshminarayanan et al., 2017).
- :func:`model_step` turns a draw into (r, s', terminated), the termination from the env's
  rule (``morlbench.core.termination``); :func:`rollout` runs ``k``-step rollouts from start
  states with a policy, keeps the transitions whose uncertainty is below a threshold and
  continues from every non-terminal next state (uncertain ones included, as the reference does).

Every random draw comes from an explicit generator: ``numpy`` for the holdout split, the
bootstrap and the reshuffles; ``torch`` for the Gaussian noise and the elite choice.

Shapes: ``E`` members, ``n`` rows, ``in`` / ``out`` the model's input and output widths,
``d`` objectives.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from morlbench.core.termination import TerminationRule, terminated

#: Weight decay of each layer in the fit (morl-baselines ``ProbabilisticEnsemble.fit``); a
#: deeper network repeats the last value.
WEIGHT_DECAYS = (0.000025, 0.00005, 0.000075, 0.000075, 0.0001)


class EnsembleLinear(nn.Module):
    """``E`` independent Linear layers: ``x (E, n, in) → (E, n, out)`` with one batched product."""

    def __init__(self, ensemble_size: int, in_dim: int, out_dim: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(torch.empty(ensemble_size, in_dim, out_dim))
        self.bias = nn.Parameter(torch.zeros(ensemble_size, 1, out_dim))
        nn.init.orthogonal_(self.weight, gain=nn.init.calculate_gain("relu"))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.baddbmm(self.bias, x, self.weight)


@dataclass(frozen=True, slots=True)
class FitResult:
    """What one :meth:`ProbabilisticEnsemble.fit` did.

    Attributes:
        holdout_losses: ``(E,)`` holdout MSE of each member after the last epoch.
        epochs: epochs run.
        elites: indices of the elite members, best first.
    """

    holdout_losses: np.ndarray
    epochs: int
    elites: tuple[int, ...]

    @property
    def mean_holdout_loss(self) -> float:
        return float(np.mean(self.holdout_losses))


class ProbabilisticEnsemble(nn.Module):
    """``E`` Gaussian MLPs ``in → hidden → 2·out`` (mean, log-variance), evaluated together.

    Args:
        in_dim: input width (observation plus action encoding).
        out_dim: output width (``d`` rewards plus ``obs_dim`` state differences).
        hidden: hidden widths, e.g. ``(200, 200, 200, 200)``.
        ensemble_size: number of members ``E``.
        num_elites: members used for sampling (the best on the holdout set).
        normalize_inputs: standardise inputs with the mean and std of the latest fit's data.
    """

    def __init__(
        self,
        in_dim: int,
        out_dim: int,
        hidden: Sequence[int],
        *,
        ensemble_size: int = 5,
        num_elites: int = 2,
        normalize_inputs: bool = True,
    ) -> None:
        super().__init__()
        if not hidden:
            raise ValueError("the ensemble needs at least one hidden layer")
        if not 1 <= num_elites <= ensemble_size:
            raise ValueError(f"num_elites must be in [1, {ensemble_size}], got {num_elites}")
        self.in_dim, self.out_dim = int(in_dim), int(out_dim)
        self.ensemble_size, self.num_elites = int(ensemble_size), int(num_elites)
        self.normalize_inputs = bool(normalize_inputs)
        widths = [self.in_dim, *hidden]
        self.layers = nn.ModuleList(EnsembleLinear(ensemble_size, a, b) for a, b in itertools.pairwise(widths))
        self.layers.append(EnsembleLinear(ensemble_size, widths[-1], 2 * self.out_dim))
        self.max_logvar = nn.Parameter(torch.full((1, self.out_dim), 0.5))
        self.min_logvar = nn.Parameter(torch.full((1, self.out_dim), -10.0))
        self.register_buffer("inputs_mu", torch.zeros(1, self.in_dim))
        self.register_buffer("inputs_sigma", torch.ones(1, self.in_dim))
        self.register_buffer("elites", torch.arange(self.num_elites))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(mean, logvar)``, each ``(E, n, out)``, for ``x (n, in)`` (every member sees the same
        rows) or ``x (E, n, in)`` (one batch per member)."""
        if self.normalize_inputs:
            x = (x - self.inputs_mu) / self.inputs_sigma
        h = x.unsqueeze(0).expand(self.ensemble_size, -1, -1) if x.dim() == 2 else x
        for layer in self.layers[:-1]:
            h = F.relu(layer(h))
        mean, logvar = self.layers[-1](h).chunk(2, dim=-1)
        logvar = self.max_logvar - F.softplus(self.max_logvar - logvar)
        logvar = self.min_logvar + F.softplus(logvar - self.min_logvar)
        return mean, logvar

    def loss(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """Gaussian NLL of ``y`` averaged over members, rows and outputs, plus the log-variance
        bound term 0.01·(Σ max_logvar − Σ min_logvar); ``x (E, n, in)`` or ``(n, in)``, ``y`` alike."""
        mean, logvar = self(x)
        if y.dim() == 2:
            y = y.unsqueeze(0).expand_as(mean)
        nll = F.gaussian_nll_loss(mean, y, logvar.exp(), reduction="none").mean()
        return nll + 0.01 * self.max_logvar.sum() - 0.01 * self.min_logvar.sum()

    @torch.no_grad()
    def mse(self, x: torch.Tensor, y: torch.Tensor) -> torch.Tensor:
        """``(E,)`` mean squared error of each member's mean on ``x (n, in)``, ``y (n, out)``."""
        mean, _ = self(x)
        return ((mean - y.unsqueeze(0)) ** 2).mean(dim=(1, 2))

    @torch.no_grad()
    def sample(self, x: torch.Tensor, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        """A draw per row from one elite member chosen uniformly, and the row's uncertainty.

        Args:
            x: ``(n, in)`` inputs.
            generator: the source of the elite choice and the Gaussian noise.

        Returns:
            ``(sample (n, out), uncertainty (n,))``: uncertainty = Σ_j std_j of the mixture of all
            members, var = mean_E(μ² + σ²) − (mean_E μ)².
        """
        mean, logvar = self(x)
        var = logvar.exp()
        mixture_mean = mean.mean(dim=0)
        mixture_var = (mean.pow(2) + var).mean(dim=0) - mixture_mean.pow(2)
        uncertainty = (mixture_var + 1e-12).clamp_min(0.0).sqrt().sum(dim=-1)
        n = x.shape[0]
        pick = torch.randint(self.num_elites, (n,), generator=generator, device=x.device)
        member = self.elites.to(x.device)[pick]
        rows = torch.arange(n, device=x.device)
        noise = torch.randn(mean.shape[1:], generator=generator, dtype=mean.dtype, device=x.device)
        draw = mean[member, rows] + var[member, rows].sqrt() * noise
        return draw, uncertainty

    def fit(
        self,
        x: np.ndarray,
        y: np.ndarray,
        rng: np.random.Generator,
        *,
        lr: float = 1e-3,
        batch_size: int = 256,
        holdout_ratio: float = 0.1,
        max_holdout: int = 5000,
        patience: int = 5,
        max_epochs: int = 200,
    ) -> FitResult:
        """Train on ``x (N, in)``, ``y (N, out)`` (N ≥ 2) with holdout early stopping; see the module
        docstring. Sets the input statistics (when normalising) and the elites."""
        n = len(x)
        if n < 2 or len(y) != n:
            raise ValueError(f"fit needs at least 2 rows of matching x and y, got {len(x)} and {len(y)}")
        device = self.inputs_mu.device
        if self.normalize_inputs:
            sigma = x.std(axis=0, keepdims=True)
            sigma[sigma < 1e-12] = 1.0
            self.inputs_mu.copy_(torch.as_tensor(x.mean(axis=0, keepdims=True), dtype=torch.float32))
            self.inputs_sigma.copy_(torch.as_tensor(sigma, dtype=torch.float32))
        groups: list[dict[str, Any]] = [
            {"params": layer.parameters(), "weight_decay": WEIGHT_DECAYS[min(i, len(WEIGHT_DECAYS) - 1)]}
            for i, layer in enumerate(self.layers)
        ]
        groups.append({"params": [self.max_logvar, self.min_logvar]})
        opt = torch.optim.Adam(groups, lr=lr)
        n_hold = min(max(int(n * holdout_ratio), 1), max_holdout, n - 1)
        perm = rng.permutation(n)
        train_x = torch.as_tensor(x[perm[n_hold:]], dtype=torch.float32, device=device)
        train_y = torch.as_tensor(y[perm[n_hold:]], dtype=torch.float32, device=device)
        hold_x = torch.as_tensor(x[perm[:n_hold]], dtype=torch.float32, device=device)
        hold_y = torch.as_tensor(y[perm[:n_hold]], dtype=torch.float32, device=device)
        n_train = len(train_x)
        boot = rng.integers(n_train, size=(self.ensemble_size, n_train))
        best = np.full(self.ensemble_size, np.inf)
        stale, epoch = 0, 0
        losses = np.zeros(self.ensemble_size)
        while stale < patience and epoch < max_epochs:
            for start in range(0, n_train, batch_size):
                idx = torch.as_tensor(boot[:, start : start + batch_size], device=device)
                loss = self.loss(train_x[idx], train_y[idx])
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
            boot = rng.permuted(boot, axis=1)
            losses = self.mse(hold_x, hold_y).cpu().numpy().astype(np.float64)
            self.elites.copy_(torch.as_tensor(np.argsort(losses, kind="stable")[: self.num_elites]))
            improved = (epoch == 0) | (best - losses > 0.01 * best)  # a relative gain above 1 %
            best = np.where(improved, losses, best)
            stale = 0 if improved.any() else stale + 1
            epoch += 1
        return FitResult(losses, epoch, tuple(int(i) for i in self.elites.cpu()))


class ModelStep(NamedTuple):
    """One imagined step of a batch: ``reward (n, d)``, ``next_obs (n, obs_dim)``,
    ``terminated (n,)`` bool, ``uncertainty (n,)`` (tensors)."""

    reward: torch.Tensor
    next_obs: torch.Tensor
    terminated: torch.Tensor
    uncertainty: torch.Tensor


@torch.no_grad()
def model_step(
    model: ProbabilisticEnsemble,
    obs: torch.Tensor,
    action_input: torch.Tensor,
    reward_dim: int,
    rule: TerminationRule,
    generator: torch.Generator,
) -> ModelStep:
    """Imagine (r, s', terminated) for ``obs (n, obs_dim)`` and the model's action encoding
    ``action_input (n, ·)`` (the action itself, or its one-hot code): the draw is [r ‖ Δs],
    s' = s + Δs, terminated from ``rule`` on s'."""
    draw, uncertainty = model.sample(torch.cat((obs, action_input), dim=-1), generator)
    reward, next_obs = draw[:, :reward_dim], obs + draw[:, reward_dim:]
    return ModelStep(reward, next_obs, terminated(rule, next_obs), uncertainty)


class Imagined(NamedTuple):
    """Transitions a :func:`rollout` kept (numpy): ``obs``, ``action`` (as the policy returned it),
    ``reward``, ``next_obs``, ``terminated`` (float 0/1), plus ``proposed`` (transitions imagined,
    kept or not) and ``mean_uncertainty``."""

    obs: np.ndarray
    action: np.ndarray
    reward: np.ndarray
    next_obs: np.ndarray
    terminated: np.ndarray
    proposed: int
    mean_uncertainty: float


@torch.no_grad()
def rollout(
    model: ProbabilisticEnsemble,
    start_obs: torch.Tensor,
    policy: Callable[[torch.Tensor], tuple[torch.Tensor, torch.Tensor]],
    *,
    horizon: int,
    reward_dim: int,
    rule: TerminationRule,
    max_uncertainty: float,
    generator: torch.Generator,
) -> Imagined:
    """``horizon``-step model rollouts from ``start_obs (n, obs_dim)``.

    Args:
        policy: ``obs -> (action, action_input)``: the action to store and its encoding for the
            model (continuous: the action twice; discrete: the index and its one-hot code).
        horizon: steps per rollout.
        reward_dim: ``d``.
        rule: the env's termination rule.
        max_uncertainty: a transition is kept when its uncertainty is strictly below this.
        generator: the model's sampling stream.
    """
    kept: list[tuple[torch.Tensor, ...]] = []
    obs, proposed, unc_sum = start_obs, 0, 0.0
    for _ in range(horizon):
        if len(obs) == 0:
            break
        action, action_input = policy(obs)
        step = model_step(model, obs, action_input, reward_dim, rule, generator)
        keep = step.uncertainty < max_uncertainty
        kept.append((obs[keep], action[keep], step.reward[keep], step.next_obs[keep], step.terminated[keep]))
        proposed += len(obs)
        unc_sum += float(step.uncertainty.sum())
        obs = step.next_obs[~step.terminated]
    if not kept:
        empty = np.zeros((0, start_obs.shape[1]), dtype=np.float32)
        return Imagined(empty, np.zeros((0,)), np.zeros((0, reward_dim), dtype=np.float32), empty.copy(),
                        np.zeros(0, dtype=np.float32), 0, float("nan"))
    parts = [torch.cat(p).cpu().numpy() for p in zip(*kept, strict=True)]
    return Imagined(parts[0].astype(np.float32), parts[1], parts[2].astype(np.float32), parts[3].astype(np.float32),
                    parts[4].astype(np.float32), proposed, unc_sum / max(proposed, 1))
