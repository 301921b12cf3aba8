"""``morld``: MORL/D, Multi-Objective RL based on Decomposition (Felten, Talbi & Danoy, JAIR 2024).

MORL/D as morl-baselines runs it (``multi_policy/morld/morld.py`` with the single-policy learners
``single_policy/ser/mosac_continuous_action.py`` and ``mosac_discrete_action.py``), the
implementation the MORL-FB paper ran. A MOEA/D-style decomposition:

- a population of ``pop_size`` single-weight MOSAC policies on Riesz s-energy weights (pymoo
  ``get_reference_directions("energy", d, pop_size, seed)``, also for d = 2), each with twin
  vector critics Q_k(s, a) ∈ ℝ^d that are **not** conditioned on w;
- policy i trains on the scalarised critic: y = s_i(r) + γ(1 − terminated)·(min_k s_i(Q̄_k(s', a'))
  − α·log π(a' | s')), the twins scalarised **before** the minimum; critic loss
  Σ_k MSE(s_i(Q_k(s, a)), y); actor loss mean[α·log π − min_k s_i(Q_k(s, a))]; α auto-tuned
  towards −|A| (continuous). s_i is the weighted sum w_iᵀx (``scalarisation = "ws"``) or the
  Tchebycheff −max_j w_ij·|x_j − z_j| with an adaptive utopia point z (``"tch"``, τ = 0.5);
- the loop: policies take turns (round-robin); the selected one trains for ``exchange_every`` env
  steps on the single training env (one update per step after ``learning_starts``, the TD3-style
  delayed actor with ``policy_freq`` compensating actor steps); then every other policy gets
  ``update_passes`` gradient updates; then every policy is evaluated (``eval_episodes`` episodes,
  the mean discounted vector return v̂) and offered to the Pareto archive; then the "transfer"
  cooperation (optional) and the PSA weight adaptation;
- PSA (δ = 0.1): for each policy, the archived point closest to its v̂ (squared distance > 0.01);
  w_j ← w_j·(1 + δ) where the policy is at least as good on objective j, w_j ← w_j/(1 + δ)
  otherwise; L1-renormalised;
- ``shared_buffer``: one replay buffer for the whole population (otherwise each policy has its
  own, filled only while it trains).

Discrete actions use MOSACDiscrete (CleanRL's discrete SAC): a categorical actor, twin critics
Q_k(s) ∈ ℝ^{|A|×d}, the soft value as the expectation under π (no sampling), target networks
copied every ``target_every`` steps (τ = 1), an update every ``update_every`` (4) steps, α tuned
towards 0.89·log|A|, Adam ε = 1e-4. Fields left ``None`` take the learner's own default for the
action kind (see each field). Both learners live in ``morlbench/core/learners/mosac.py``.

The population takes turns on one training env, as in morl-baselines: only the policy whose turn
it is steps the env (every step counts in the budget); the policies do not step together.

Evaluation per λ (``act``): the archived policy i* = argmax_i λᵀv̂_i, rolled out with its
deterministic action (tanh(mean) or argmax); ``policy_ids`` returns the archive id of i* (a
snapshot taken at population evaluation k of member j has id k·pop_size + j). The population's
own evaluation rollouts use ``env.make(internal=True)``: they count as ``internal_eval_steps``,
never against the budget.

Defaults are the MORL-FB paper's tuned values (``tab:morld_tuning``: learning rate 0.0013, batch
256, 1024 hidden units, pop 6, neighbourhood 1, weighted sum, PSA) over morl-baselines' MORL/D
and MOSAC defaults (γ 0.995, exchange every 4e4 steps, 10 update passes, uniform energy weights,
buffer 1e6, τ 0.005, learning_starts 1000, policy_freq 2, α auto-tuned) and the shared buffer of
the morl-baselines benchmark runs (``MORL-D(MOSAC)-SB+PSA``).

Deviations from the reference, and why:

- The paper's single "learning rate" is used for the actor, the critics and α (MOSAC has
  ``policy_lr`` 3e-4 and ``q_lr`` 1e-3, the latter also for α); ``lr`` and ``q_lr`` stay separate
  fields.
- Exact budget: training stops at the requested env step, in the middle of a turn if need be,
  and continues there on the next call. morl-baselines trains whole turns (``while global_step <
  total_timesteps``) and so overshoots a budget that is not a multiple of ``exchange_every``.
  The archive reflects the last completed exchange: steps of a final partial turn are trained
  but never evaluated, so presets choose an ``exchange_every`` dividing the budget.
- Internal evaluation runs the ``eval_episodes`` episodes of a policy in parallel on as many
  internal envs with seeded resets, and acts with the deterministic action by default
  (``eval_action = "mean"``): morl-baselines' MOSAC ``eval`` samples (morl-baselines issue #149), but the archive's v̂
  must describe the policy ``act`` rolls out. ``eval_action = "sample"`` restores sampling. The
  default 25 episodes are morl-baselines' 5 ``num_eval_episodes_for_front`` × 5 ``policy_eval``
  episodes.
- The archive keeps a copy of each archived actor only; morl-baselines deep-copies the whole
  policy (critics, optimisers and a copy of the replay buffer) into every archive entry.
- The training env is reset with seeds from the ``env`` stream (unseeded in morl-baselines);
  it is reset at the start of every turn, as MOSAC's ``train`` does.
- No reward normalisation: morl-baselines wraps a local variable in ``MONormalizeReward`` and
  never uses it, so its rewards are not normalised either.
- ``scalarisation = "tch"``: morl-baselines' Tchebycheff is a numpy closure that iterates over the
  rows of the batched critic tensor and fails for batches larger than d; here it is applied
  batch-wise with the same rule: every scalarised batch (rewards, Q-values of every policy,
  evaluation returns) first raises the utopia point z_j to max(z_j, max_rows x_j + τ); z is shared
  by the population, as the closure is.
- log π uses the stable tanh correction (``core/sac.py::squashed_log_prob``) instead of
  log(scale·(1 − tanh²u) + 1e-6); identical away from saturation. The log-std is squashed into
  [−5, 2] by tanh as in MOSAC (the core actor clamps at [−20, 2]).
- Transfer (``transfer = true``, off as in morl-baselines' default) copies the trained actor's
  parameters into its higher-id neighbours in the first round and keeps their Adam state:
  morl-baselines assigns a fresh Adam to an attribute (``optimizer``) MOSAC never reads, so its
  actor optimiser keeps its state too. Neighbours are the ``neighborhood_size`` nearest other
  initial weights by squared distance, ties to the lower index.
- Only SER evaluation and the MOSAC learners (the ones the paper ran); the EUPG/ESR variant is not
  provided.
- ``weight_init = "uniform"`` needs ``pop_size >= d`` and says so; pymoo's energy method fails with
  an obscure error below that (the smoke preset raises pop_size per env accordingly).
- Before the first population evaluation (the harness's step-0 evaluation), ``act`` uses the
  member whose weight maximises λᵀw, reported as id −1 − member.
- The work between turns (updates of the other policies, one evaluation per policy) yields
  between units so a stop request takes effect within one update or one policy evaluation.
"""

from __future__ import annotations

import copy
import functools
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
import torch
from torch import nn

from morlbench.core.archive import ParetoArchive
from morlbench.core.buffers import ReplayBuffer
from morlbench.core.learners.mosac import MOSAC, MOSACSettings, greedy
from morlbench.core.nets import RunningMeans
from morlbench.core.protocol import EnvHandle
from morlbench.core.seeding import SeedBundle, generator_states, restore_generators

#: Learner defaults per action kind for the fields left ``None`` (MOSAC / MOSACDiscrete).
KIND_DEFAULTS: dict[str, dict[str, Any]] = {
    "continuous": {"learning_starts": 1000, "tau": 0.005, "update_every": 1, "target_every": 1, "adam_eps": 1e-8},
    "discrete": {"learning_starts": 20000, "tau": 1.0, "update_every": 4, "target_every": 2000, "adam_eps": 1e-4},
}


@dataclass(frozen=True, slots=True, kw_only=True)
class Config:
    name: ClassVar[str] = "morld"

    pop_size: int = 6
    """Number of single-weight policies (paper tab:morld_tuning: 6)."""

    exchange_every: int = 40_000
    """Env steps of one policy's turn before the population exchange (morl-baselines 4e4)."""

    update_passes: int = 10
    """After each turn, every other policy gets this many gradient updates (morl-baselines 10)."""

    shared_buffer: bool = True
    """One replay buffer for the whole population (the benchmark's MORL-D-SB; constructor default off)."""

    scalarisation: Literal["ws", "tch"] = "ws"
    """Scalarisation of rewards and critics: weighted sum (paper) or Tchebycheff with adaptive utopia."""

    tch_tau: float = 0.5
    """Margin added to the best value seen per objective to form the Tchebycheff utopia point."""

    weight_init: Literal["uniform", "random"] = "uniform"
    """Initial weights: Riesz s-energy directions (needs pop_size >= d) or Dirichlet(1) draws."""

    weight_adaptation: Literal["psa", "none"] = "psa"
    """Weight adaptation after every exchange: PSA (paper) or none."""

    psa_delta: float = 0.1
    """PSA's multiplicative step δ."""

    transfer: bool = False
    """Copy the trained actor into its higher-id neighbours during the first round (morl-baselines: off)."""

    neighborhood_size: int = 1
    """Neighbours per policy for transfer, by squared weight distance (paper: 1)."""

    eval_episodes: int = 25
    """Episodes per policy evaluation for the archive (morl-baselines 5 x 5); internal env steps."""

    eval_action: Literal["mean", "sample"] = "mean"
    """Actions of the internal evaluation: deterministic (as act) or sampled (MOSAC's eval)."""

    archive_returns: Literal["discounted", "undiscounted"] = "discounted"
    """Return v̂ the archive stores: discounted with gamma (morl-baselines) or undiscounted."""

    gamma: float = 0.995
    """Discount of the critics and of v̂ (MORL/D's default, passed to every MOSAC)."""

    lr: float = 0.0013
    """Adam learning rate of the actors (paper tab:morld_tuning 0.0013; MOSAC 3e-4)."""

    q_lr: float = 0.0013
    """Adam learning rate of the critics and of α (paper 0.0013; MOSAC 1e-3, MOSACDiscrete 3e-4)."""

    batch_size: int = 256
    """Minibatch size (paper 256; morl-baselines 128)."""

    hidden: tuple[int, ...] = (1024, 1024)
    """Hidden widths of actors and critics (paper 1024 units per layer; morl-baselines 256, 256)."""

    buffer_size: int = 1_000_000
    """Replay capacity (transitions), per buffer."""

    learning_starts: int | None = None
    """A policy acts uniformly at random until its step counter reaches this, and updates after it
    (None: 1000 continuous, 20000 discrete)."""

    tau: float | None = None
    """Polyak coefficient of the target critics (None: 0.005 continuous, 1.0 discrete)."""

    update_every: int | None = None
    """Env steps between two updates of the training policy (None: 1 continuous, 4 discrete)."""

    target_every: int | None = None
    """Target-critic update period in steps (None: 1 continuous, 2000 discrete)."""

    policy_freq: int = 2
    """Continuous: actor and α steps on every policy_freq-th update, policy_freq of them (TD3 delay)."""

    adam_eps: float | None = None
    """Adam ε of every optimiser (None: 1e-8 continuous, 1e-4 discrete)."""

    autotune: bool = True
    """Tune α towards the target entropy (−|A| continuous, target_entropy_scale·log|A| discrete)."""

    alpha: float = 0.2
    """Fixed α when autotune is off."""

    target_entropy_scale: float = 0.89
    """Discrete: target entropy as a fraction of the maximum entropy log|A| (MOSACDiscrete 0.89)."""

    log_every: int = 500
    """Env steps between two yielded diagnostics dicts."""

    def __post_init__(self) -> None:
        positive = ("pop_size", "exchange_every", "eval_episodes", "batch_size", "buffer_size", "policy_freq",
                    "log_every")
        for key in positive:
            if getattr(self, key) <= 0:
                raise ValueError(f"{key} must be positive")
        if self.pop_size < 2:
            raise ValueError("pop_size must be at least 2")
        for key in ("update_passes", "neighborhood_size"):
            if getattr(self, key) < 0:
                raise ValueError(f"{key} must be >= 0")
        for key in ("update_every", "target_every"):
            value = getattr(self, key)
            if value is not None and value <= 0:
                raise ValueError(f"{key} must be positive")
        if self.learning_starts is not None and self.learning_starts < 0:
            raise ValueError("learning_starts must be >= 0")
        if self.tau is not None and not 0.0 < self.tau <= 1.0:
            raise ValueError("tau must be in (0, 1]")
        if self.lr <= 0 or self.q_lr <= 0:
            raise ValueError("lr and q_lr must be positive")
        if self.adam_eps is not None and self.adam_eps <= 0:
            raise ValueError("adam_eps must be positive")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError("gamma must be in [0, 1]")
        if self.psa_delta < 0 or self.tch_tau < 0 or self.alpha < 0 or self.target_entropy_scale < 0:
            raise ValueError("psa_delta, tch_tau, alpha and target_entropy_scale must be >= 0")
        if not self.hidden or any(h <= 0 for h in self.hidden):
            raise ValueError("hidden must be a non-empty list of positive widths")

    def learner(self, kind: str) -> dict[str, Any]:
        """The ``None``-defaulted learner fields resolved for an action kind."""
        return {k: (v if getattr(self, k) is None else getattr(self, k)) for k, v in KIND_DEFAULTS[kind].items()}


# -- pieces a test can check by hand ----------------------------------------------------------
def energy_weights(d: int, n: int, seed: int) -> np.ndarray:
    """``n`` Riesz s-energy directions on the d-simplex (pymoo), ``(n, d)`` float64.

    pymoo optimises the directions (about a second per call), so results are cached per
    (d, n, seed), as morl-baselines' ``equally_spaced_weights`` is.
    """
    if n < d:
        raise ValueError(f"energy weights need pop_size >= d ({n} < {d}); use weight_init = \"random\"")
    return np.array(_energy_weights(int(d), int(n), int(seed)), dtype=np.float64)


@functools.lru_cache(maxsize=32)
def _energy_weights(d: int, n: int, seed: int) -> tuple[tuple[float, ...], ...]:
    from pymoo.util.ref_dirs import get_reference_directions

    return tuple(tuple(float(x) for x in row) for row in get_reference_directions("energy", d, n, seed=seed))


def nearest_neighbours(weights: np.ndarray, n: int) -> list[list[int]]:
    """For each row, the ``n`` other rows nearest by squared distance (ties: lower index first)."""
    w = np.asarray(weights, dtype=np.float64)
    dist = ((w[:, None, :] - w[None, :, :]) ** 2).sum(-1)
    out = []
    for i in range(len(w)):
        order = [int(j) for j in np.argsort(dist[i], kind="stable") if j != i]
        out.append(order[:n])
    return out


def psa_weights(
    weights: np.ndarray, evals: np.ndarray, archive_values: np.ndarray, delta: float, min_sq_dist: float = 0.01
) -> np.ndarray:
    """One PSA step (Czyżak & Jaszkiewicz 1998, as MORL/D applies it).

    For each policy i: c = the archived value closest to v̂_i with squared distance > min_sq_dist
    (the first on ties); w_ij ← w_ij·(1 + δ) where v̂_ij >= c_j, w_ij/(1 + δ) otherwise; then
    w_i ← w_i / ||w_i||₁. A policy with no such c keeps its (renormalised) weight.

    Args:
        weights: ``(pop, d)`` current weights; evals: ``(pop, d)`` the policies' v̂;
        archive_values: ``(n, d)`` the archive's v̂ (after this round's additions).

    Returns:
        ``(pop, d)`` new weights.
    """
    weights = np.asarray(weights, dtype=np.float64)
    evals = np.asarray(evals, dtype=np.float64)
    archive_values = np.asarray(archive_values, dtype=np.float64).reshape(-1, weights.shape[1])
    out = weights.copy()
    for i in range(len(weights)):
        closest, best = None, math.inf
        for value in archive_values:
            dist = float(np.sum((evals[i] - value) ** 2))
            if best > dist > min_sq_dist:
                closest, best = value, dist
        w = weights[i].copy()
        if closest is not None:
            w = np.where(evals[i] >= closest, w * (1.0 + delta), w / (1.0 + delta))
        out[i] = w / np.abs(w).sum()
    return out


def weighted_sum(x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
    """wᵀx over the last axis: ``x (..., d)``, ``w (d,)`` → ``(...)``."""
    return x @ w


def tchebycheff(x: torch.Tensor, w: torch.Tensor, utopia: torch.Tensor) -> torch.Tensor:
    """−max_j w_j·|x_j − z_j| over the last axis (pymoo's Tchebicheff, negated to be maximised)."""
    return -(w * (x - utopia).abs()).amax(dim=-1)


def raise_utopia(utopia: np.ndarray, x: np.ndarray, tau: float) -> np.ndarray:
    """The utopia point after seeing ``x (..., d)``: z_j ← max(z_j, max_rows x_j + τ)."""
    rows = np.asarray(x, dtype=np.float64).reshape(-1, len(utopia))
    return np.maximum(utopia, rows.max(axis=0) + tau)


Phase = Literal["train", "update_others", "evaluate"]


class MORLD:
    """MORL/D with MOSAC policies, PSA and a Pareto archive; see the module docstring."""

    Config: ClassVar[type] = Config
    action_kinds: ClassVar[frozenset[str]] = frozenset({"discrete", "continuous"})

    def __init__(self, cfg: Config, env: EnvHandle, *, seeds: SeedBundle, device: str = "cpu") -> None:
        self.cfg = cfg
        self.handle = env
        self.info = info = env.info
        self.discrete = info.discrete
        self.device = torch.device(device)
        self.learner = cfg.learner(info.action_kind)
        d = info.reward_dim
        self.env = env.make()
        self._eval_envs: list[Any] = []
        if not self.discrete:
            self.low = np.asarray(info.action_low, dtype=np.float32)
            self.high = np.asarray(info.action_high, dtype=np.float32)
        self.weight_rng = seeds.numpy("weights")
        if cfg.weight_init == "uniform":
            init = energy_weights(d, cfg.pop_size, seeds.int("weights", bits=31))
        else:
            init = self.weight_rng.dirichlet(np.ones(d), size=cfg.pop_size)
        self.neighbours = nearest_neighbours(init, cfg.neighborhood_size)
        action_shape = () if self.discrete else (info.action_dim,)
        action_dtype = np.int64 if self.discrete else np.float32

        def buffer(salt: int) -> ReplayBuffer:
            return ReplayBuffer(cfg.buffer_size, (info.obs_dim,), action_shape, d, seeds.numpy("buffer", salt),
                                action_dtype=action_dtype)

        shared = buffer(0) if cfg.shared_buffer else None
        settings = MOSACSettings(
            gamma=cfg.gamma, lr=cfg.lr, q_lr=cfg.q_lr, hidden=cfg.hidden, batch_size=cfg.batch_size,
            tau=self.learner["tau"], target_every=self.learner["target_every"], policy_freq=cfg.policy_freq,
            adam_eps=self.learner["adam_eps"], autotune=cfg.autotune, alpha=cfg.alpha,
            target_entropy_scale=cfg.target_entropy_scale,
        )
        # Network init uses the global torch RNG, seeded by the runner right before construction.
        self.members = [
            MOSAC(i, init[i], info, settings, buffer(i) if shared is None else shared, seeds, self.device)
            for i in range(cfg.pop_size)
        ]
        self._template = copy.deepcopy(self.members[0].actor).requires_grad_(False)
        self.archive = ParetoArchive(d)
        self._snapshots: dict[int, nn.Module] = {}
        self.reset_rng = seeds.numpy("env")
        self.explore_rng = seeds.numpy("explore")
        self.eval_rng = seeds.numpy("internal-eval")
        self.utopia = np.full(d, -np.inf)
        self.obs: np.ndarray | None = None
        self.steps = 0
        self.episodes = 0
        self.updates = 0
        self.exchanges = 0  # completed population evaluations (the initial one included)
        self.iteration = 0  # completed rounds of the round-robin, as morl-baselines counts them
        self.current = -1  # member trained in the current turn
        self.next_member = 0
        self.segment_left = 0
        self.phase: Phase = "evaluate"  # morl-baselines evaluates the population before training
        self.cursor = 0
        self.evals: list[np.ndarray] = []
        self._window = RunningMeans()  # update diagnostics since the last log point

    @property
    def warmup_steps(self) -> int:
        """Env steps before the first gradient update (the first turn's learning_starts, or the
        first exchange's updates of the other policies, whichever comes first)."""
        return min(int(self.learner["learning_starts"]) + 1, self.cfg.exchange_every)

    # -- scalarisation -----------------------------------------------------------------------
    def scalarise(self, x: torch.Tensor, w: torch.Tensor) -> torch.Tensor:
        """s_w(x) over the last axis, ``(..., d)`` → ``(...)``; Tchebycheff first raises the
        population's utopia point with ``x``."""
        if self.cfg.scalarisation == "ws":
            return weighted_sum(x, w)
        self.utopia = raise_utopia(self.utopia, x.detach().cpu().numpy(), self.cfg.tch_tau)
        return tchebycheff(x, w, torch.as_tensor(self.utopia, dtype=x.dtype, device=x.device))

    # -- learning ----------------------------------------------------------------------------
    def update(self, m: MOSAC) -> dict[str, float]:
        """One MOSAC update of policy ``m`` on a batch from its buffer (its step counter unchanged)."""
        diag = m.update(self.scalarise)
        self.updates += 1
        self._window.add({**diag, "train/alpha": m.alpha})
        return diag

    def _behaviour_action(self, m: MOSAC, obs: np.ndarray) -> Any:
        if m.global_step < self.learner["learning_starts"]:
            if self.discrete:
                return int(self.explore_rng.integers(self.info.action_dim))
            return self.explore_rng.uniform(self.low, self.high).astype(np.float32)
        action = m.sample_actions(torch.as_tensor(obs, device=self.device).unsqueeze(0), m.act_gen)[0]
        return int(action.item()) if self.discrete else action.cpu().numpy()

    def _begin_turn(self) -> None:
        """Round-robin selection of the next policy to train (morl-baselines ``__select_candidate``)."""
        self.current = self.next_member
        if self.next_member + 1 == self.cfg.pop_size:
            self.iteration += 1
        self.next_member = (self.next_member + 1) % self.cfg.pop_size
        self.segment_left = self.cfg.exchange_every
        self.obs = None  # MOSAC's train() starts with a reset

    def _env_step(self) -> None:
        m = self.members[self.current]
        if self.obs is None:
            obs, _ = self.env.reset(seed=int(self.reset_rng.integers(2**31)))
            self.obs = np.asarray(obs, dtype=np.float32).reshape(-1)
        action = self._behaviour_action(m, self.obs)
        next_obs, reward, terminated, truncated, _ = self.env.step(action)
        next_obs = np.asarray(next_obs, dtype=np.float32).reshape(-1)
        m.buffer.add(self.obs, action, reward, next_obs, terminated)
        self.obs = None if (terminated or truncated) else next_obs
        self.episodes += int(terminated or truncated)
        if m.global_step > self.learner["learning_starts"] and m.global_step % self.learner["update_every"] == 0:
            self.update(m)
        m.global_step += 1
        self.steps += 1
        self.segment_left -= 1
        if self.segment_left == 0:  # end of the turn: the exchange follows
            for other in self.members:
                other.global_step = self.steps
            self.phase, self.cursor = "update_others", 0

    # -- the exchange between turns ----------------------------------------------------------
    def _exchange_unit(self) -> None:
        """One unit of the exchange: one update of another policy, or one policy's evaluation."""
        if self.phase == "update_others":
            pop = self.cfg.pop_size
            while self.cursor < self.cfg.update_passes * pop:
                m = self.members[self.cursor % pop]
                self.cursor += 1
                if m.index != self.current and len(m.buffer) > 0:
                    self.update(m)
                    return
            self.phase, self.cursor, self.evals = "evaluate", 0, []
            return
        j = self.cursor
        value = self.evaluate_member(self.members[j])
        payload = {k: v.detach().clone() for k, v in self.members[j].actor.state_dict().items()}
        self.archive.add(self.exchanges * self.cfg.pop_size + j, value, payload)
        self.evals.append(value)
        self.cursor += 1
        if self.cursor == self.cfg.pop_size:
            self._finish_exchange()

    def _finish_exchange(self) -> None:
        if self.current >= 0:  # not the evaluation before training
            self._share()
            if self.cfg.weight_adaptation == "psa":
                self.adapt_weights(np.stack(self.evals))
        self.exchanges += 1
        self.phase, self.cursor, self.evals = "train", 0, []
        kept = set(self.archive.ids.tolist())
        self._snapshots = {k: v for k, v in self._snapshots.items() if k in kept}

    @torch.no_grad()
    def evaluate_member(self, m: MOSAC) -> np.ndarray:
        """v̂ of member ``m``: its mean (discounted) vector return over ``eval_episodes`` internal episodes."""
        cfg, d = self.cfg, self.info.reward_dim
        n = cfg.eval_episodes
        while len(self._eval_envs) < n:
            self._eval_envs.append(self.handle.make(internal=True))
        envs = self._eval_envs[:n]
        seeds = self.eval_rng.integers(2**31, size=n)
        obs = np.stack([np.asarray(e.reset(seed=int(s))[0], dtype=np.float32).reshape(-1)
                        for e, s in zip(envs, seeds, strict=True)])
        undisc, disc = np.zeros((n, d)), np.zeros((n, d))
        discount = np.ones(n)
        running = list(range(n))
        t = 0
        while running:
            actions = self._eval_actions(m, obs[running])
            still = []
            for k, a in zip(running, actions, strict=True):
                o, r, terminated, truncated, _ = envs[k].step(a)
                undisc[k] += r
                disc[k] += discount[k] * r
                discount[k] *= cfg.gamma
                if not (terminated or truncated):
                    obs[k] = np.asarray(o, dtype=np.float32).reshape(-1)
                    still.append(k)
            running = still
            t += 1
            if t >= self.info.max_episode_steps:
                break
        if cfg.scalarisation == "tch":  # the scalarised evaluation raises the utopia point too
            self.utopia = raise_utopia(self.utopia, np.concatenate([undisc, disc]), cfg.tch_tau)
        returns = disc if cfg.archive_returns == "discounted" else undisc
        return returns.mean(axis=0)

    def _eval_actions(self, m: MOSAC, obs: np.ndarray) -> list[Any]:
        o = torch.as_tensor(obs, device=self.device)
        actions = m.greedy_actions(o) if self.cfg.eval_action == "mean" else m.sample_actions(o, m.eval_gen)
        return actions.tolist() if self.discrete else list(actions.cpu().numpy())

    @torch.no_grad()
    def _share(self) -> None:
        """Transfer: the trained actor into its higher-id neighbours, during the first round only."""
        if not (self.cfg.transfer and self.iteration == 0):
            return
        source = self.members[self.current].actor
        for n in self.neighbours[self.current]:
            if n > self.current:
                for t, s in zip(self.members[n].actor.parameters(), source.parameters(), strict=True):
                    t.copy_(s)

    def adapt_weights(self, evals: np.ndarray) -> None:
        """PSA on every member's weight, against the current archive (:func:`psa_weights`)."""
        weights = np.stack([m.weight for m in self.members])
        new = psa_weights(weights, evals, self.archive.values, self.cfg.psa_delta)
        for m, w in zip(self.members, new, strict=True):
            m.set_weight(w)

    # -- the driver --------------------------------------------------------------------------
    def _diagnostics(self) -> dict[str, float]:
        out = {
            "train/episodes": float(self.episodes),
            "train/updates": float(self.updates),
            "train/buffer_size": float(sum(len(b) for b in self._buffers())),
            "train/archive_size": float(len(self.archive)),
            "train/exchanges": float(self.exchanges),
            "train/member": float(self.current),
        }
        return out | self._window.pop()

    def train(self, until_env_step: int) -> Iterator[dict[str, float]]:
        while True:
            if self.phase != "train":
                self._exchange_unit()
                yield {}
                continue
            if self.steps >= until_env_step:
                return
            if self.segment_left == 0:
                self._begin_turn()
            self._env_step()
            yield self._diagnostics() if self.steps % self.cfg.log_every == 0 else {}

    # -- protocol ----------------------------------------------------------------------------
    def _selection(self, prefs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Per row, the policy id ``act`` uses: the archived entry maximising λᵀv̂, or, before
        the first population evaluation, −1 − i for the member i whose weight maximises λᵀw."""
        lam = np.asarray(prefs, dtype=np.float64).reshape(len(prefs), -1)
        if len(self.archive) == 0:
            weights = np.stack([m.weight for m in self.members])
            return -1 - np.argmax(lam @ weights.T, axis=1)
        return self.archive.select_ids(lam)

    def _actor(self, policy_id: int) -> nn.Module:
        if policy_id < 0:
            return self.members[-1 - policy_id].actor
        if policy_id not in self._snapshots:
            actor = copy.deepcopy(self._template)
            actor.load_state_dict(self.archive.payload(policy_id))
            self._snapshots[policy_id] = actor
        return self._snapshots[policy_id]

    def policy_ids(self, prefs: np.ndarray) -> np.ndarray:
        """Id of the policy ``act`` uses for each preference row, ``(n,)`` int64."""
        return self._selection(prefs).astype(np.int64)

    @torch.no_grad()
    def act(self, obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        """The deterministic action of the archived policy maximising λᵀv̂, per row; no random stream."""
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(len(obs), -1), device=self.device)
        ids = self._selection(prefs)
        if self.discrete:
            out = np.zeros(len(obs), dtype=np.int64)
        else:
            out = np.zeros((len(obs), self.info.action_dim), dtype=np.float32)
        for policy_id in np.unique(ids):
            rows = np.flatnonzero(ids == policy_id)
            actor = self._actor(int(policy_id))
            sel = o[torch.as_tensor(rows, device=self.device)]
            out[rows] = greedy(actor, sel, self.discrete).cpu().numpy()
        return out

    def _buffers(self) -> list[ReplayBuffer]:
        return [self.members[0].buffer] if self.cfg.shared_buffer else [m.buffer for m in self.members]

    _RNGS = ("weight_rng", "reset_rng", "explore_rng", "eval_rng")

    def state_dict(self) -> dict[str, Any]:
        """A snapshot (copies, not views) of everything training depends on."""
        state = {
            "steps": self.steps, "episodes": self.episodes, "updates": self.updates, "exchanges": self.exchanges,
            "iteration": self.iteration, "current": self.current, "next_member": self.next_member,
            "segment_left": self.segment_left, "phase": self.phase, "cursor": self.cursor,
            "evals": [e.copy() for e in self.evals], "obs": self.obs, "utopia": self.utopia,
            "window": {"sums": self._window.sums, "counts": self._window.counts}, "env": self.env.get_state(),
            **generator_states(self, self._RNGS),
            "members": [m.state_dict() for m in self.members], "archive": self.archive.state_dict(),
        }
        return copy.deepcopy(state) | {"buffers": [b.state_dict() for b in self._buffers()]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for key in ("steps", "episodes", "updates", "exchanges", "iteration", "current", "next_member",
                    "segment_left", "cursor"):
            setattr(self, key, int(state[key]))
        self.phase = state["phase"]
        self.evals = [np.asarray(e, dtype=np.float64).copy() for e in state["evals"]]
        self.obs = None if state["obs"] is None else np.asarray(state["obs"], dtype=np.float32).copy()
        self.utopia = np.asarray(state["utopia"], dtype=np.float64).copy()
        self._window.sums = {k: float(v) for k, v in state["window"]["sums"].items()}
        self._window.counts = {k: int(v) for k, v in state["window"]["counts"].items()}
        self.env.set_state(state["env"])
        restore_generators(self, {k: state[k] for k in self._RNGS})
        for m, s in zip(self.members, state["members"], strict=True):
            m.load_state_dict(s)
        for b, s in zip(self._buffers(), state["buffers"], strict=True):
            b.load_state_dict(s)
        self.archive.load_state_dict(copy.deepcopy(state["archive"]))
        self._snapshots = {}
