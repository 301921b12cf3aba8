"""GPI linear support with one weight-conditioned network: the shared core of ``gpi-ls`` and ``gpi-pd``.

Alegre, Bazzan, Roijers, Nowé & da Silva, "Sample-Efficient Multi-Objective Learning via Generalized
Policy Improvement Prioritization", AAMAS 2023, as morl-baselines implements it
(``morl_baselines/multi_policy/gpi_pd/gpi_pd{,_continuous_action}.py`` and ``linear_support.py``);
the two algorithm modules (``algorithms/gpi_ls.py``, ``algorithms/gpi_pd.py``) hold their configs
and docstrings and run this class. GPI-PD is GPI-LS plus two switches read from its config
(:class:`GPIPDConfig`): GPI prioritisation and Dyna with a learned model.

**GPI linear support** (:meth:`GPILinearSupport.begin_iteration`, :meth:`GPILinearSupport.finish_iteration`).
Iteration k trains for ``steps_per_iteration`` env steps on the weight w_k. At its start, once the CCS
of linear support (``morlbench.core.linear_support``, morl-baselines' maintenance rule) holds values,
every corner weight c of the CCS is evaluated **once** with the GPI policy over the CCS's weight
support (all corners × ``eval_episodes`` episodes stepping together through internal envs), and
gets the priority max_{v ∈ V_GPI} cᵀv − max_{V ∈ CCS} cᵀV over the set V_GPI of those values; the
queue is sorted by priority and shuffled when its top priority is exactly 0. w_k is the top of
the queue (the simplex corners first, while the CCS is empty). The training set is
M_k = unique(CCS weight support ∪ the next ``top_k`` queued corners ∪ {w_k}). At the end of the
iteration the policy is evaluated at every weight of M_k and each value is added to linear support.

**One conditioned network.** Discrete actions: two Q-networks Q(s, ·, w) ∈ ℝ^{|A|×d}, a state
embedding ReLU(Linear(obs)) times a weight embedding ReLU(Linear(w)) element-wise, then an MLP with
dropout and LayerNorm in every hidden layer (:class:`ConditionedQNet`). Continuous actions: TD3
(``morlbench.core.td3``) with an actor π(s, w) and twin critics Q(s, a, w) with dropout and LayerNorm.

**Training.** The behaviour weight is w_k at the start of the iteration and a uniform draw from
M_k at every later episode start. Each update draws a minibatch, repeats it once and pairs the
first copy with the behaviour weight, the second with weights drawn uniformly from M_k (the
support-set batch mix; no repetition while |M_k| = 1). Discrete: for every (row, action) the
target net with the smaller wᵀQ̄ gives the vector, the action maximising wᵀ of it gives the
target y = r + γ(1 − terminated)·Q̄; the loss is the mean over the two nets of morl-baselines'
Huber form (½x² below ``min_priority``, min_priority·x above, x = |Q − y|); the target nets are
hard copies every ``target_update_every`` env steps; ε-greedy GPI behaviour over M_k. Continuous:
the TD3 target with smoothing noise and the twin chosen by scalarised value, critic loss the mean
of the twins' MSEs, Polyak τ on the critics every update, the actor (−wᵀ mean_k Q_k(s, π(s, w), w))
and its Polyak update every ``policy_delay`` updates; behaviour π(s, w) plus the clipped smoothing
noise. ``gradient_updates`` updates per env step (discrete: one until ``single_update_until``).

**Prioritised replay** (``per``, ``morlbench.core.per``, no importance weights): discrete priority
max(wᵀ max_k |Q_k − y|, min_priority)^α over the first copy's real rows, continuous
max(0.05·wᵀ|Q_1 − y|, min_priority)^α; new transitions get the running maximum (initially 1e-5).
Discrete runs recompute every stored priority at the start of each iteration with w_k (online net 1
for Q(s, a), the greedy target of net 1; GPI-PD: its GPI target).

**GPI-PD** (:class:`GPIPDConfig`). ``gpi_priority`` (discrete only): priorities from the GPI target
y_GPI = r + γ(1 − terminated)·Q̄(s', a*, w*) with (a*, w*) = argmax over actions and a support
subset W' (w and 4 weights drawn from M_k when |M_k| > 5, else M_k) of wᵀ min_k Q̄_k(s', a, w'),
min_k by scalarised value; the iteration-start reset uses all of M_k. ``dyna``: a probabilistic
ensemble (``morlbench.core.dynamics``) fitted on the whole replay buffer every
``dynamics_train_every`` env steps; every ``dynamics_rollout_every`` steps from
``dynamics_rollout_starts`` on, ``dynamics_rollout_len``-step model rollouts from
``dynamics_rollout_batch`` replay states (drawn as minibatches are, in chunks of 10,000) with the
behaviour weight's policy (continuous: π(s, w) with smoothing noise; discrete: the GPI action over
M_k), transitions with uncertainty below ``dynamics_max_uncertainty`` into a model buffer, the
termination of imagined transitions from the env spec's rule (``EnvInfo.termination``); minibatches
then mix ``real_ratio`` real rows with model rows.

Acting: discrete ``act`` = GPI over M_k with λ (first net), continuous ``act`` = π(s, λ). Dropout
is active in every training computation (the reference never switches its networks to evaluation
mode) and off in ``act`` and in the linear-support evaluations (deterministic evaluation). Internal
evaluation rollouts use ``env.make(internal=True)`` and count as ``internal_eval_steps``.
"""

from __future__ import annotations

import contextlib
import copy
import math
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from morlbench.core import td3
from morlbench.core.buffers import ReplayBuffer, Transitions
from morlbench.core.dqn import envelope_target, gather_actions, linear_schedule, td_target
from morlbench.core.dynamics import ProbabilisticEnsemble, rollout
from morlbench.core.gpi import gpi_actions, gpi_candidates
from morlbench.core.linear_support import LinearSupport
from morlbench.core.nets import (
    RunningMeans,
    hard_update_,
    load_module_states,
    mlp,
    module_states,
    orthogonal_init_,
    set_dropout_generator,
)
from morlbench.core.per import PrioritizedReplayBuffer, clipped_priority
from morlbench.core.protocol import EnvHandle
from morlbench.core.sac import frozen, twin_reduce
from morlbench.core.seeding import SeedBundle, generator_states, restore_generators

#: Initial running-max priority of morl-baselines' prioritized buffer (its ``min_priority`` 1e-5).
PER_INITIAL_PRIORITY = 1e-5
#: Scale of the continuous TD error in the priority (morl-baselines ``gpi_pd_continuous_action.py``).
CONTINUOUS_PRIORITY_SCALE = 0.05
#: Relative tolerance of morl-baselines' ``unique_tol`` (``np.allclose(a, b, 1e-4)``).
UNIQUE_RTOL = 1e-4
#: Rows per model rollout chunk (the reference's 10,000).
ROLLOUT_CHUNK = 10_000
#: Rows per chunk of the iteration-start priority reset (the reference's 1,000).
RESET_CHUNK = 1_000

#: Defaults of the kind-dependent fields left ``None`` / empty (morl-baselines' class defaults).
LS_KIND_DEFAULTS: dict[str, dict[str, Any]] = {
    "discrete": {"hidden": (256, 256, 256, 256), "buffer_size": 1_000_000, "min_priority": 0.01,
                 "single_update_until": 5000},
    "continuous": {"hidden": (256, 256), "buffer_size": 400_000, "min_priority": 0.1, "single_update_until": 0},
}
PD_KIND_DEFAULTS: dict[str, dict[str, Any]] = {
    "discrete": {"dynamics_hidden": (256, 256, 256), "dynamics_normalize_inputs": False, "dynamics_rollout_len": 1,
                 "dynamics_rollout_starts": 5000, "dynamics_rollout_batch": 25_000, "dynamics_buffer_size": 100_000,
                 "dynamics_max_uncertainty": 1.5, "real_ratio": 0.5},
    "continuous": {"dynamics_hidden": (200, 200, 200, 200), "dynamics_normalize_inputs": True,
                   "dynamics_rollout_len": 5, "dynamics_rollout_starts": 1000, "dynamics_rollout_batch": 50_000,
                   "dynamics_buffer_size": 200_000, "dynamics_max_uncertainty": 2.0, "real_ratio": 0.1},
}


def _resolve(cfg: Any, defaults: dict[str, Any]) -> dict[str, Any]:
    return {k: (v if getattr(cfg, k) in (None, ()) else getattr(cfg, k)) for k, v in defaults.items()}


@dataclass(frozen=True, slots=True, kw_only=True)
class GPILSConfig:
    """GPI-LS settings; defaults are morl-baselines' (None / [] resolve by action kind)."""

    name: ClassVar[str] = "gpi-ls"

    steps_per_iteration: int = 10_000
    """Env steps of one GPI-LS iteration (morl-baselines timesteps_per_iter)."""

    top_k: int = 4
    """Queued corner weights added to the training set M besides the CCS support and w."""

    eval_episodes: int = 5
    """Episodes per weight in the corner and support evaluations (internal env steps)."""

    eval_max_steps: int | None = None
    """Cap on the length of an internal evaluation episode; None = the env's time limit."""

    gamma: float = 0.99
    """Discount of the critics and of the linear-support value estimates."""

    lr: float = 3e-4
    """Adam learning rate of every network (paper-tuned 0.0003)."""

    batch_size: int = 128
    """Minibatch size before the support-set repetition (morl-baselines 128; paper-tuned 256)."""

    hidden: tuple[int, ...] = ()
    """Hidden widths; [] = [256, 256, 256, 256] discrete (first = embedding width), [256, 256]
    continuous (actor and critics)."""

    buffer_size: int | None = None
    """Replay capacity; None = 1,000,000 discrete, 400,000 continuous."""

    learning_starts: int = 100
    """Env steps of uniform random actions, and the step updates start."""

    gradient_updates: int = 20
    """Gradient updates per env step (UTD ratio)."""

    single_update_until: int | None = None
    """Discrete: one update per step before this env step, gradient_updates after; None = 5000
    (morl-baselines ties it to dynamics_rollout_starts, also with Dyna off); continuous: 0."""

    per: bool = True
    """Prioritized replay (the morl-baselines class the paper ran); false = the original GPI-LS."""

    per_alpha: float = 0.6
    """PER exponent α."""

    min_priority: float | None = None
    """PER priority floor (discrete also the Huber threshold); None = 0.01 discrete, 0.1 continuous."""

    num_nets: int = 2
    """Discrete: Q-networks (targets take the minimum by scalarised value)."""

    layernorm: bool = True
    """LayerNorm in the hidden layers of the Q-networks / critics."""

    dropout: float = 0.01
    """Dropout probability in the hidden layers of the Q-networks / critics."""

    epsilon_start: float = 0.01
    """Discrete ε-greedy: ε at learning_starts."""

    epsilon_end: float = 0.01
    """Discrete ε-greedy: final ε."""

    epsilon_decay_steps: int | None = None
    """Discrete: env steps of the linear ε decay after learning_starts; None keeps epsilon_start."""

    target_update_every: int = 1000
    """Discrete: env steps between hard copies of the Q-networks into their targets."""

    max_grad_norm: float | None = None
    """Discrete: gradient-norm clip; None disables it."""

    tau: float = 0.005
    """Continuous: Polyak coefficient of the target actor and critics."""

    policy_delay: int = 2
    """Continuous: critic updates per actor update."""

    policy_noise: float = 0.2
    """Continuous: σ of the target smoothing noise and of the exploration noise (fraction of the half-range)."""

    noise_clip: float = 0.5
    """Continuous: clip of both noises (fraction of the half-range)."""

    log_every: int = 1000
    """Env steps between two yielded diagnostics."""

    def __post_init__(self) -> None:
        positive = ("steps_per_iteration", "eval_episodes", "batch_size", "gradient_updates", "num_nets",
                    "target_update_every", "policy_delay", "log_every")
        for key in positive:
            if getattr(self, key) <= 0:
                raise ValueError(f"{key} must be positive")
        for key in ("eval_max_steps", "buffer_size", "epsilon_decay_steps"):
            value = getattr(self, key)
            if value is not None and value <= 0:
                raise ValueError(f"{key} must be positive or None")
        if self.top_k < 0 or self.learning_starts < 0:
            raise ValueError("top_k and learning_starts must be >= 0")
        if self.single_update_until is not None and self.single_update_until < 0:
            raise ValueError("single_update_until must be >= 0 or None")
        if self.lr <= 0 or not 0.0 <= self.gamma <= 1.0:
            raise ValueError("lr must be positive and gamma in [0, 1]")
        if self.min_priority is not None and self.min_priority <= 0:
            raise ValueError("min_priority must be positive")
        if self.per_alpha < 0 or not 0.0 <= self.dropout < 1.0:
            raise ValueError("per_alpha must be >= 0 and dropout in [0, 1)")
        if not (0.0 <= self.epsilon_start <= 1.0 and 0.0 <= self.epsilon_end <= 1.0):
            raise ValueError("epsilon_start and epsilon_end must be in [0, 1]")
        if not 0.0 < self.tau <= 1.0 or self.policy_noise < 0 or self.noise_clip < 0:
            raise ValueError("tau must be in (0, 1] and the noise scales >= 0")
        if self.max_grad_norm is not None and self.max_grad_norm <= 0:
            raise ValueError("max_grad_norm must be positive or None")
        if any(h <= 0 for h in self.hidden):
            raise ValueError("hidden widths must be positive")

    def resolved(self, kind: str) -> dict[str, Any]:
        """The kind-dependent fields: the Config's where set, the class defaults otherwise."""
        return _resolve(self, LS_KIND_DEFAULTS[kind])


@dataclass(frozen=True, slots=True, kw_only=True)
class GPIPDConfig(GPILSConfig):
    """GPI-PD settings: GPI-LS's plus GPI prioritisation and Dyna (None / [] resolve by action kind)."""

    name: ClassVar[str] = "gpi-pd"

    gpi_priority: bool = True
    """Discrete: PER priorities from the GPI target (needs per = true); continuous runs use TD priorities."""

    dyna: bool = True
    """Dyna: fit a dynamics ensemble and train on a real/model mix."""

    dynamics_hidden: tuple[int, ...] = ()
    """Hidden widths of each ensemble member; [] = [256, 256, 256] discrete, [200, 200, 200, 200] continuous."""

    ensemble_size: int = 5
    """Gaussian MLPs in the ensemble."""

    num_elites: int = 2
    """Members that generate imagined transitions (best holdout MSE)."""

    dynamics_lr: float = 1e-3
    """Adam learning rate of the ensemble fit."""

    dynamics_normalize_inputs: bool | None = None
    """Standardise the model inputs; None = false discrete, true continuous (morl-baselines)."""

    dynamics_train_every: int = 250
    """Env steps between two ensemble fits on the replay buffer (paper-tuned 139)."""

    dynamics_fit_max_samples: int | None = None
    """Rows of one fit (a uniform subset without replacement); None = the whole buffer (reference)."""

    dynamics_batch_size: int = 256
    """Minibatch size of the ensemble fit."""

    dynamics_holdout_ratio: float = 0.1
    """Fraction of the fit's rows held out for early stopping and elite selection."""

    dynamics_max_holdout: int = 5000
    """Cap on the holdout rows."""

    dynamics_patience: int = 5
    """Epochs without a member improving its holdout MSE by more than 1 % before the fit stops."""

    dynamics_max_epochs: int = 200
    """Cap on the epochs of one fit."""

    dynamics_rollout_len: int | None = None
    """Steps of a model rollout; None = 1 discrete, 5 continuous (paper-tuned 8)."""

    dynamics_rollout_starts: int | None = None
    """Env step of the first model rollout; None = 5000 discrete, 1000 continuous."""

    dynamics_rollout_every: int = 250
    """Env steps between two rounds of model rollouts (paper-tuned 312)."""

    dynamics_rollout_batch: int | None = None
    """Start states per round of rollouts; None = 25,000 discrete, 50,000 continuous."""

    dynamics_buffer_size: int | None = None
    """Model buffer capacity; None = 100,000 discrete, 200,000 continuous."""

    dynamics_max_uncertainty: float | None = None
    """Imagined transitions are kept below this ensemble uncertainty; None = 1.5 discrete, 2.0 continuous."""

    real_ratio: float | None = None
    """Fraction of real rows in a minibatch once the model buffer fills; None = 0.5 discrete, 0.1
    continuous (paper-tuned 0.0845)."""

    def __post_init__(self) -> None:
        GPILSConfig.__post_init__(self)
        positive = ("ensemble_size", "num_elites", "dynamics_train_every", "dynamics_batch_size",
                    "dynamics_max_holdout", "dynamics_patience", "dynamics_max_epochs", "dynamics_rollout_every")
        for key in positive:
            if getattr(self, key) <= 0:
                raise ValueError(f"{key} must be positive")
        for key in ("dynamics_fit_max_samples", "dynamics_rollout_len", "dynamics_rollout_batch",
                    "dynamics_buffer_size", "dynamics_max_uncertainty"):
            value = getattr(self, key)
            if value is not None and value <= 0:
                raise ValueError(f"{key} must be positive or None")
        if self.dynamics_rollout_starts is not None and self.dynamics_rollout_starts < 0:
            raise ValueError("dynamics_rollout_starts must be >= 0 or None")
        if self.num_elites > self.ensemble_size:
            raise ValueError("num_elites must not exceed ensemble_size")
        if self.dynamics_lr <= 0 or not 0.0 < self.dynamics_holdout_ratio < 1.0:
            raise ValueError("dynamics_lr must be positive and dynamics_holdout_ratio in (0, 1)")
        if self.real_ratio is not None and not 0.0 <= self.real_ratio <= 1.0:
            raise ValueError("real_ratio must be in [0, 1]")
        if self.gpi_priority and not self.per:
            raise ValueError("gpi_priority sets PER priorities: it needs per = true")
        if any(h <= 0 for h in self.dynamics_hidden):
            raise ValueError("dynamics_hidden widths must be positive")

    def resolved(self, kind: str) -> dict[str, Any]:
        out = GPILSConfig.resolved(self, kind) | _resolve(self, PD_KIND_DEFAULTS[kind])
        if kind == "discrete" and self.single_update_until is None:
            out["single_update_until"] = out["dynamics_rollout_starts"]
        return out


# -- networks -----------------------------------------------------------------------------------
class ConditionedQNet(nn.Module):
    """Q(s, ·, w) ∈ ℝ^{|A|×d}: MLP(ReLU(Linear(s)) ⊙ ReLU(Linear(w))), morl-baselines' ``QNet``.

    Args:
        obs_dim: flat observation size.
        n_actions: ``A``.
        reward_dim: ``d``.
        hidden: widths; ``hidden[0]`` is the embedding width, the rest the MLP's hidden layers.
        layernorm, dropout: in every hidden layer of the MLP (not the embeddings).
    """

    def __init__(self, obs_dim: int, n_actions: int, reward_dim: int, hidden: Sequence[int], *,
                 layernorm: bool = True, dropout: float = 0.01) -> None:
        super().__init__()
        if not hidden:
            raise ValueError("ConditionedQNet needs at least the embedding width")
        self.n_actions, self.reward_dim = int(n_actions), int(reward_dim)
        self.state_features = mlp(obs_dim, hidden[:1], None)
        self.weight_features = mlp(reward_dim, hidden[:1], None)
        self.net = mlp(hidden[0], hidden[1:], self.n_actions * self.reward_dim, layernorm=layernorm, dropout=dropout)
        orthogonal_init_(self)

    def forward(self, obs: torch.Tensor, pref: torch.Tensor) -> torch.Tensor:
        """``obs (..., obs_dim)``, ``pref (..., d)`` → ``(..., A, d)``."""
        out = self.net(self.state_features(obs) * self.weight_features(pref))
        return out.unflatten(-1, (self.n_actions, self.reward_dim))


def unique_weights(weights: Sequence[np.ndarray] | np.ndarray) -> np.ndarray:
    """Rows of ``weights`` without near-duplicates (``np.allclose`` at rtol 1e-4, as morl-baselines'
    ``unique_tol``), first occurrence kept, order preserved; ``(m, d)`` float64."""
    rows = [np.asarray(w, dtype=np.float64).reshape(-1) for w in weights]
    keep: list[np.ndarray] = []
    for row in rows:
        if not any(np.allclose(k, row, rtol=UNIQUE_RTOL) for k in keep):
            keep.append(row)
    d = rows[0].shape[0] if rows else 0
    return np.asarray(keep, dtype=np.float64).reshape(-1, d)


def huber(x: torch.Tensor, delta: float) -> torch.Tensor:
    """morl-baselines' ``huber``: mean of ½x² where x < δ, δ·x elsewhere (``x`` = absolute errors)."""
    return torch.where(x < delta, 0.5 * x.pow(2), delta * x).mean()


def min_by_scalarised(q: torch.Tensor, pref: torch.Tensor) -> torch.Tensor:
    """For each row and action, the vector of the net with the smaller wᵀQ.

    ``q (K, n, A, d)``, ``pref (n, d)`` → ``(n, A, d)`` (the first net on ties).
    """
    k, n, a, d = q.shape
    flat = twin_reduce(q.reshape(k, n * a, d), "scalarised", pref.repeat_interleave(a, dim=0))
    return flat.reshape(n, a, d)


def gpi_target_vectors(q_next: torch.Tensor, pref: torch.Tensor) -> torch.Tensor:
    """The GPI bootstrap of GPI-PD: ``q_next (K, n, P, A, d)`` the target nets at (s', ·, w'_p) for P
    support weights, ``pref (n, d)``; per row the nets are reduced by min_k wᵀQ̄_k (per weight and
    action) and the vector at argmax_{(p, a)} wᵀ min_k Q̄_k(s', a, w'_p) is returned, ``(n, d)``."""
    k, n, p, a, d = q_next.shape
    reduced = min_by_scalarised(q_next.reshape(k, n, p * a, d), pref).reshape(n, p, a, d)
    return envelope_target(reduced, reduced, pref, torch.empty(p, d))


@contextlib.contextmanager
def evaluation_mode(*modules: nn.Module) -> Iterator[None]:
    """Dropout off inside the block; the modules' previous modes afterwards."""
    modes = [m.training for m in modules]
    for m in modules:
        m.eval()
    try:
        yield
    finally:
        for m, mode in zip(modules, modes, strict=True):
            m.train(mode)


# -- the agent ------------------------------------------------------------------------------------
class GPILinearSupport:
    """GPI-LS (and, with a :class:`GPIPDConfig`, GPI-PD) on one conditioned network; see the module
    docstring. Algorithm modules subclass it to bind their ``Config``."""

    Config: ClassVar[type] = GPILSConfig
    action_kinds: ClassVar[frozenset[str]] = frozenset({"discrete", "continuous"})

    def __init__(self, cfg: GPILSConfig, env: EnvHandle, *, seeds: SeedBundle, device: str = "cpu") -> None:
        self.cfg = cfg
        self.handle = env
        self.info = info = env.info
        self.discrete = info.discrete
        self.device = torch.device(device)
        self.p = cfg.resolved(info.action_kind)
        self.pd: GPIPDConfig | None = cfg if isinstance(cfg, GPIPDConfig) else None
        self.dyna = self.pd is not None and self.pd.dyna
        self.gpi_priority = self.pd is not None and self.pd.gpi_priority and self.discrete
        if self.dyna and info.termination is None:
            raise ValueError(f"{info.name}: its env spec records no termination rule, which GPI-PD's model rollouts "
                             "need (--set dyna=false runs without the model)")
        d = info.reward_dim
        self.env = env.make()
        self._eval_envs: list[Any] = []
        self.reset_rng = seeds.numpy("env")
        self.explore_rng = seeds.numpy("explore")
        self.weight_rng = seeds.numpy("weights")
        self.eval_rng = seeds.numpy("internal-eval")
        self.model_rng = seeds.numpy("model-fit")
        self.update_gen = seeds.torch("update", device=self.device)
        self.dropout_gen = seeds.torch("dropout", device=self.device)
        self.model_gen = seeds.torch("model-sample", device=self.device)
        self._build_networks()
        action_shape = () if self.discrete else (info.action_dim,)
        action_dtype = np.int64 if self.discrete else np.float32
        if cfg.per:
            self.buffer: ReplayBuffer = PrioritizedReplayBuffer(
                self.p["buffer_size"], (info.obs_dim,), action_shape, d, seeds.numpy("buffer"),
                action_dtype=action_dtype, initial_priority=PER_INITIAL_PRIORITY)
        else:
            self.buffer = ReplayBuffer(self.p["buffer_size"], (info.obs_dim,), action_shape, d, seeds.numpy("buffer"),
                                       action_dtype=action_dtype)
        self.model: ProbabilisticEnsemble | None = None
        self.model_buffer: ReplayBuffer | None = None
        if self.dyna:
            pd = self.pd
            assert pd is not None
            a_in = info.action_dim
            # Ensemble init from its own torch seed, so adding Dyna does not shift the agent's init.
            with torch.random.fork_rng(devices=[]):
                torch.manual_seed(seeds.int("model-init"))
                self.model = ProbabilisticEnsemble(
                    info.obs_dim + a_in, info.obs_dim + d, self.p["dynamics_hidden"], ensemble_size=pd.ensemble_size,
                    num_elites=pd.num_elites, normalize_inputs=self.p["dynamics_normalize_inputs"]).to(self.device)
            self.model_buffer = ReplayBuffer(self.p["dynamics_buffer_size"], (info.obs_dim,), action_shape, d,
                                             seeds.numpy("model-buffer"), action_dtype=action_dtype)
        self.ls = LinearSupport(d, epsilon=-math.inf, rule="morl-baselines")
        self.steps = 0
        self.episodes = 0
        self.updates = 0
        self.iterations = 0
        self.iter_steps = 0
        self.pending_updates = 0
        self.pending_eval = False
        self.pending_begin = False
        self.fresh_iteration = True
        self.model_fitted = False
        self.obs: np.ndarray | None = None
        self.w = np.zeros(d)
        self.behaviour_w = np.zeros(d)
        self.support = np.zeros((0, d))
        self.last_priority = math.nan
        self.means = RunningMeans()
        self.begin_iteration()

    # -- networks -------------------------------------------------------------------------------
    def _build_networks(self) -> None:
        """Online and target networks and optimisers; init from the global torch RNG (seeded by the
        runner right before construction), dropout masks from the ``dropout`` stream."""
        cfg, info, hidden = self.cfg, self.info, self.p["hidden"]
        if self.discrete:
            self.q_nets = nn.ModuleList(
                ConditionedQNet(info.obs_dim, info.action_dim, info.reward_dim, hidden, layernorm=cfg.layernorm,
                                dropout=cfg.dropout) for _ in range(cfg.num_nets)).to(self.device)
            self.q_targets = copy.deepcopy(self.q_nets).requires_grad_(False)
            self.opt = torch.optim.Adam(self.q_nets.parameters(), lr=cfg.lr, fused=True)
            nets: list[nn.Module] = [self.q_nets, self.q_targets]
        else:
            self.actor = td3.DeterministicActor(info.obs_dim, info.reward_dim, info.action_dim, hidden,
                                                info.action_low, info.action_high).to(self.device)
            self.critic = td3.VectorCritic(info.obs_dim, info.action_dim, info.reward_dim, info.reward_dim, hidden, 2,
                                           layernorm=cfg.layernorm, dropout=cfg.dropout).to(self.device)
            self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
            self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
            self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.lr, fused=True)
            self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.lr, fused=True)
            nets = [self.actor, self.critic, self.actor_target, self.critic_target]
        for net in nets:
            set_dropout_generator(net, self.dropout_gen)
        self._nets = nets

    def _modules(self) -> dict[str, Any]:
        if self.discrete:
            out: dict[str, Any] = {"q_nets": self.q_nets, "q_targets": self.q_targets, "opt": self.opt}
        else:
            out = {"actor": self.actor, "critic": self.critic, "actor_target": self.actor_target,
                   "critic_target": self.critic_target, "actor_opt": self.actor_opt, "critic_opt": self.critic_opt}
        if self.model is not None:
            out["model"] = self.model
        return out

    def _t(self, x: Any) -> torch.Tensor:
        return torch.as_tensor(np.asarray(x, dtype=np.float32), device=self.device)

    # -- GPI --------------------------------------------------------------------------------------
    @torch.no_grad()
    def gpi_discrete(self, obs: torch.Tensor, pref: torch.Tensor, support: torch.Tensor) -> torch.Tensor:
        """argmax_a max_i wᵀQ_1(s, a, w_i) over the weights ``support (P, d)``; ``obs (n, obs_dim)``,
        ``pref (n, d)`` → ``(n,)`` actions."""
        p, n = support.shape[0], obs.shape[0]
        psi = self.q_nets[0](obs.unsqueeze(0).expand(p, n, -1), support.unsqueeze(1).expand(p, n, -1))
        return gpi_actions(psi, pref)[0]

    @torch.no_grad()
    def gpi_continuous(self, obs: torch.Tensor, pref: torch.Tensor, support: torch.Tensor) -> torch.Tensor:
        """The candidate π(s, w_j) (w_j ∈ ``support``) maximising max_i wᵀQ_1(s, π(s, w_j), w_i)
        (morl-baselines' continuous GPI, used for its corner evaluations) → ``(n, m)``."""
        p, n = support.shape[0], obs.shape[0]
        s = obs.unsqueeze(0).expand(p, n, -1)
        actions = self.actor(s, support.unsqueeze(1).expand(p, n, -1))  # (J, n, m)
        x_obs = s.unsqueeze(0).expand(p, p, n, -1)
        x_act = actions.unsqueeze(0).expand(p, p, n, -1)
        x_w = support.reshape(p, 1, 1, -1).expand(p, p, n, -1)  # [i, j]: critic weight w_i, candidate j
        psi = self.critic.nets[0](torch.cat((x_obs, x_act, x_w), dim=-1))  # (P, J, n, d)
        best, _ = gpi_candidates(psi, pref)
        return actions[best, torch.arange(n, device=obs.device)]

    def _support_t(self, support: np.ndarray | None = None) -> torch.Tensor:
        return self._t(self.support if support is None else support)

    # -- linear support ----------------------------------------------------------------------------
    @torch.no_grad()
    def evaluate(self, weights: np.ndarray, policy: Callable[[torch.Tensor, torch.Tensor], torch.Tensor]) -> np.ndarray:
        """Mean discounted vector return of ``policy`` at each weight, ``(m, d)`` float64.

        All ``m × eval_episodes`` episodes step together through internal envs (reset seeds from the
        ``internal-eval`` stream); ``policy(obs (k, obs_dim), w (k, d)) -> actions`` is batched.
        """
        cfg, d = self.cfg, self.info.reward_dim
        weights = np.asarray(weights, dtype=np.float64).reshape(-1, d)
        e = cfg.eval_episodes
        n = len(weights) * e
        while len(self._eval_envs) < n:
            self._eval_envs.append(self.handle.make(internal=True))
        envs = self._eval_envs[:n]
        seeds = self.eval_rng.integers(2**31, size=n)
        obs = np.stack([np.asarray(env.reset(seed=int(s))[0], dtype=np.float32).reshape(-1)
                        for env, s in zip(envs, seeds, strict=True)])
        prefs = np.repeat(weights, e, axis=0)
        returns, discount = np.zeros((n, d)), np.ones(n)
        running = np.arange(n)
        limit = cfg.eval_max_steps or self.info.max_episode_steps
        with evaluation_mode(*self._nets):
            for _ in range(limit):
                if running.size == 0:
                    break
                actions = policy(self._t(obs[running]), self._t(prefs[running])).cpu().numpy()
                still = []
                for k, a in zip(running, actions, strict=True):
                    o, r, terminated, truncated, _ = envs[k].step(int(a) if self.discrete else a)
                    returns[k] += discount[k] * np.asarray(r, dtype=np.float64)
                    discount[k] *= cfg.gamma
                    if not (terminated or truncated):
                        obs[k] = np.asarray(o, dtype=np.float32).reshape(-1)
                        still.append(k)
                running = np.asarray(still, dtype=np.int64)
        return returns.reshape(len(weights), e, d).mean(axis=1)

    def _gpi_policy(self, support: np.ndarray) -> Callable[[torch.Tensor, torch.Tensor], torch.Tensor]:
        s = self._support_t(support)
        if self.discrete:
            return lambda obs, w: self.gpi_discrete(obs, w, s)
        return lambda obs, w: self.gpi_continuous(obs, w, s)

    def begin_iteration(self) -> None:
        """Corner priorities from one GPI evaluation per corner (once the CCS holds values), the next
        weight w, the training set M, the iteration-start priority reset and a new episode."""
        ls, d = self.ls, self.info.reward_dim
        ccs_support = unique_weights(ls.support) if ls.support else np.zeros((0, d))
        if ls.ccs:
            corners = ls.corner_weights()
            values = self.evaluate(corners, self._gpi_policy(ccs_support))
            priorities = [ls.gpi_ls_priority(c, values) for c in corners]
            ls.set_queue(corners, priorities, skip_visited=False)
            if ls.queue and ls.queue[0][0] == 0.0:  # all tied at zero: shuffle (morl-baselines next_weight)
                order = self.weight_rng.permutation(len(ls.queue))
                ls.queue = [ls.queue[i] for i in order]
        self.last_priority = ls.queue[0][0] if ls.queue else math.nan
        w = ls.next_weight()
        if w is None:  # no corner at all (cannot happen with the unthresholded queue): keep training w
            w = self.w
        top = [qw for _, qw in ls.queue[: self.cfg.top_k]]
        self.w = np.asarray(w, dtype=np.float64)
        self.support = unique_weights([*ccs_support, *top, self.w])
        self.behaviour_w = self.w.copy()
        self.iterations += 1
        self.iter_steps = 0
        self.pending_begin = False
        self.fresh_iteration = True
        self.obs = None  # morl-baselines' train_iteration starts with a reset
        if self.discrete and self.cfg.per and len(self.buffer) > 0:
            self.reset_priorities()

    def finish_iteration(self) -> None:
        """Evaluate the policy at every weight of M and add the values to linear support. The next
        iteration begins when the next env step is taken, so an evaluation of the agent between two
        iterations acts, as in the reference, by GPI over the M it was just trained on."""
        policy = self._gpi_policy(self.support) if self.discrete else (lambda obs, w: self.actor(obs, w))
        values = self.evaluate(self.support, policy)
        for w, v in zip(self.support, values, strict=True):
            self.ls.add_solution(v, w)
        self.pending_eval = False
        self.pending_begin = True

    # -- priorities ---------------------------------------------------------------------------------
    @torch.no_grad()
    def gpi_bootstrap(self, next_obs: torch.Tensor, pref: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
        """GPI-PD's bootstrap vector (:func:`gpi_target_vectors`) from the target nets at
        (s', ·, w') for ``weights (P, d)`` → ``(n, d)``."""
        n, p = next_obs.shape[0], weights.shape[0]
        s = next_obs.unsqueeze(1).expand(n, p, -1)
        w = weights.unsqueeze(0).expand(n, p, -1)
        q = torch.stack([t(s, w) for t in self.q_targets])  # (K, n, P, A, d)
        return gpi_target_vectors(q, pref)

    @torch.no_grad()
    def reset_priorities(self) -> None:
        """Every stored priority from w (morl-baselines ``_reset_priorities``): |wᵀ(r + γ(1 − terminated)
        ·b − Q_1(s, a, w))| clipped at min_priority, to the power α, with b the GPI bootstrap over M
        (GPI-PD) or the target net 1's vector at argmax_a wᵀQ_1(s', a, w)."""
        assert isinstance(self.buffer, PrioritizedReplayBuffer)
        cfg, n = self.cfg, len(self.buffer)
        w = self._t(self.w)
        support = self._support_t()
        prios = np.empty(n)
        for start in range(0, n, RESET_CHUNK):
            idx = np.arange(start, min(start + RESET_CHUNK, n))
            b = self.buffer.get(idx).to_torch(self.device)
            pref = w.expand(len(idx), -1)
            q_a = gather_actions(self.q_nets[0](b.obs, pref), b.action)
            if self.gpi_priority:
                boot = self.gpi_bootstrap(b.next_obs, pref, support)
            else:
                greedy = (self.q_nets[0](b.next_obs, pref) * pref.unsqueeze(1)).sum(-1).argmax(-1)
                boot = gather_actions(self.q_targets[0](b.next_obs, pref), greedy)
            td = ((td_target(b.reward, b.terminated, boot, cfg.gamma) - q_a) * pref).sum(-1)
            prios[idx] = clipped_priority(td.cpu().numpy(), self.p["min_priority"], cfg.per_alpha)
        self.buffer.update_priorities(np.arange(n), prios)

    # -- learning -----------------------------------------------------------------------------------
    def _sample(self) -> tuple[Transitions, np.ndarray, int]:
        """A minibatch (real rows first), the replay indices of its real rows and their number."""
        cfg = self.cfg
        b = cfg.batch_size
        mixing = (self.model_buffer is not None and len(self.model_buffer) > 0
                  and self.steps >= self.p["dynamics_rollout_starts"])
        n_real = int(b * self.p["real_ratio"]) if mixing else b
        idx = self.buffer.indices(n_real)
        real = self.buffer.get(idx)
        if mixing:
            assert self.model_buffer is not None
            fake = self.model_buffer.sample(b - n_real)
            real = Transitions(*(np.concatenate((x, y)) for x, y in zip(real[:5], fake[:5], strict=True)))
        return real.to_torch(self.device), idx, n_real

    def _batch_weights(self, batch: Transitions) -> tuple[Transitions, torch.Tensor]:
        """The support-set batch mix: with |M| > 1 the batch twice, the first copy with the behaviour
        weight, the second with weights drawn uniformly from M; ``(batch, w (rows, d))``."""
        n = batch.obs.shape[0]
        w = self._t(self.behaviour_w)
        if len(self.support) <= 1:
            return batch, w.expand(n, -1)
        batch = Transitions(*(torch.cat((x, x)) for x in batch[:5]))
        drawn = self._support_t()[torch.as_tensor(self.weight_rng.integers(len(self.support), size=n))]
        return batch, torch.cat((w.expand(n, -1), drawn))

    def update_discrete(self, batch: Transitions, idx: np.ndarray, n_real: int) -> dict[str, float]:
        """One gradient step of the Q-networks, then the priorities of the batch's real rows."""
        cfg = self.cfg
        batch, w = self._batch_weights(batch)
        obs, action, reward, next_obs, terminated, _ = batch
        with torch.no_grad():
            next_q = torch.stack([t(next_obs, w) for t in self.q_targets])  # (K, N, A, d)
            reduced = min_by_scalarised(next_q, w)
            greedy = (reduced * w.unsqueeze(1)).sum(-1).argmax(-1)
            y = td_target(reward, terminated, gather_actions(reduced, greedy), cfg.gamma)
            y_gpi = None
            if self.gpi_priority:
                p = len(self.support)
                if p > 5:
                    pick = self.weight_rng.choice(p, size=4, replace=False)
                    sampled = torch.cat((self._t(self.behaviour_w)[None], self._support_t()[torch.as_tensor(pick)]))
                else:
                    sampled = self._support_t()
                y_gpi = td_target(reward, terminated, self.gpi_bootstrap(next_obs, w, sampled), cfg.gamma)
        q = torch.stack([gather_actions(net(obs, w), action) for net in self.q_nets])  # (K, N, d)
        delta = self.p["min_priority"]
        loss = torch.stack([huber((qk - y).abs(), delta) for qk in q]).mean()
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.max_grad_norm is not None:
            for net in self.q_nets:
                torch.nn.utils.clip_grad_norm_(net.parameters(), cfg.max_grad_norm)
        self.opt.step()
        diag = {"train/loss": float(loss.item())}
        if isinstance(self.buffer, PrioritizedReplayBuffer):
            target = y if y_gpi is None else y_gpi
            err = (q.detach() - target).abs().max(dim=0).values[:n_real]
            self.buffer.update_priorities(
                idx, clipped_priority((err * w[:n_real]).sum(-1).cpu().numpy(), delta, cfg.per_alpha))
        return diag

    def update_continuous(self, batch: Transitions, idx: np.ndarray, n_real: int) -> dict[str, float]:
        """One TD3 critic step (Polyak on the critics), every ``policy_delay``-th also the actor step."""
        cfg = self.cfg
        batch, w = self._batch_weights(batch)
        obs, action, reward, next_obs, terminated, _ = batch
        y = td3.td3_target(self.actor_target, self.critic_target, reward, next_obs, terminated, w, gamma=cfg.gamma,
                           noise_std=cfg.policy_noise, noise_clip=cfg.noise_clip, generator=self.update_gen)
        q = self.critic(obs, action, w)
        loss_q = td3.critic_loss(q, y, "mse") / q.shape[0]
        self.critic_opt.zero_grad(set_to_none=True)
        loss_q.backward()
        self.critic_opt.step()
        diag = {"train/critic_loss": float(loss_q.item())}
        if isinstance(self.buffer, PrioritizedReplayBuffer):
            err = CONTINUOUS_PRIORITY_SCALE * (q[0].detach() - y).abs()[:n_real]
            prio = clipped_priority((err * w[:n_real]).sum(-1).cpu().numpy(), self.p["min_priority"], cfg.per_alpha)
            self.buffer.update_priorities(idx, prio)
        td3.soft_update_all(cfg.tau, (self.critic_target, self.critic))
        if self.updates % cfg.policy_delay == 0:
            with frozen(self.critic):
                loss_pi = td3.actor_loss(self.critic(obs, self.actor(obs, w), w).mean(dim=0), w)
            self.actor_opt.zero_grad(set_to_none=True)
            loss_pi.backward()
            self.actor_opt.step()
            td3.soft_update_all(cfg.tau, (self.actor_target, self.actor))
            diag["train/actor_loss"] = float(loss_pi.item())
        return diag

    def _learn(self) -> None:
        batch, idx, n_real = self._sample()
        update = self.update_discrete if self.discrete else self.update_continuous
        self.means.add(update(batch, idx, n_real))
        self.updates += 1

    # -- Dyna ---------------------------------------------------------------------------------------
    def _model_action_input(self, action: np.ndarray | torch.Tensor) -> torch.Tensor:
        a = torch.as_tensor(action, device=self.device)
        if self.discrete:
            return torch.nn.functional.one_hot(a.long().reshape(-1), self.info.action_dim).float()
        return a.float()

    def fit_model(self) -> None:
        """Fit the ensemble on the replay buffer (all of it, or a uniform subset of
        ``dynamics_fit_max_samples`` rows): inputs [s ‖ a] (one-hot a for discrete actions),
        targets [r ‖ s' − s]."""
        pd, model = self.pd, self.model
        assert pd is not None and model is not None
        n = len(self.buffer)
        if n < 2:
            return
        cap = pd.dynamics_fit_max_samples
        idx = np.arange(n) if cap is None or cap >= n else np.sort(self.model_rng.choice(n, size=cap, replace=False))
        data = self.buffer.get(idx)
        x = np.hstack((data.obs, self._model_action_input(data.action).cpu().numpy()))
        y = np.hstack((data.reward, data.next_obs - data.obs))
        result = model.fit(x, y, self.model_rng, lr=pd.dynamics_lr, batch_size=pd.dynamics_batch_size,
                           holdout_ratio=pd.dynamics_holdout_ratio, max_holdout=pd.dynamics_max_holdout,
                           patience=pd.dynamics_patience, max_epochs=pd.dynamics_max_epochs)
        self.model_fitted = True
        self.means.add({"train/model_holdout_loss": result.mean_holdout_loss, "train/model_epochs": result.epochs})

    @torch.no_grad()
    def rollout_model(self) -> None:
        """Model rollouts from replay states with the behaviour weight's policy into the model buffer."""
        assert self.model is not None and self.model_buffer is not None and self.info.termination is not None
        cfg, w = self.cfg, self._t(self.behaviour_w)
        support = self._support_t()

        def policy(obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            pref = w.expand(obs.shape[0], -1)
            if self.discrete:
                action = self.gpi_discrete(obs, pref, support)
            else:
                action = td3.smoothed_target_actions(self.actor, obs, pref, cfg.policy_noise, cfg.noise_clip,
                                                     self.update_gen)
            return action, self._model_action_input(action)

        kept = proposed = 0
        total = self.p["dynamics_rollout_batch"]
        for start in range(0, total, ROLLOUT_CHUNK):
            size = min(ROLLOUT_CHUNK, total - start)
            start_obs = self._t(self.buffer.get(self.buffer.indices(size)).obs)
            out = rollout(self.model, start_obs, policy, horizon=self.p["dynamics_rollout_len"],
                          reward_dim=self.info.reward_dim, rule=self.info.termination,
                          max_uncertainty=self.p["dynamics_max_uncertainty"], generator=self.model_gen)
            if len(out.obs):
                self.model_buffer.add(out.obs, out.action, out.reward, out.next_obs, out.terminated)
            kept, proposed = kept + len(out.obs), proposed + out.proposed
            if math.isfinite(out.mean_uncertainty):
                self.means.add({"train/model_uncertainty": out.mean_uncertainty})
        self.means.add({"train/model_kept_fraction": kept / max(proposed, 1)})

    # -- acting and stepping --------------------------------------------------------------------------
    def epsilon(self) -> float:
        """Discrete ε at the current env step."""
        cfg = self.cfg
        return linear_schedule(cfg.epsilon_start, cfg.epsilon_end, cfg.epsilon_decay_steps,
                               self.steps - cfg.learning_starts)

    @torch.no_grad()
    def _behaviour(self, obs: np.ndarray) -> Any:
        info, rng = self.info, self.explore_rng
        if self.steps < self.cfg.learning_starts:
            if self.discrete:
                return int(rng.integers(info.action_dim))
            return rng.uniform(info.action_low, info.action_high).astype(np.float32)
        o, w = self._t(obs)[None], self._t(self.behaviour_w)[None]
        if self.discrete:
            coin, uniform = rng.random(), int(rng.integers(info.action_dim))
            if coin < self.epsilon():
                return uniform
            return int(self.gpi_discrete(o, w, self._support_t())[0])
        mean = self.actor(o, w)[0].cpu().numpy()
        low, high = info.action_low, info.action_high
        noise = np.clip(rng.normal(0.0, 1.0, size=mean.shape) * self.cfg.policy_noise, -self.cfg.noise_clip,
                        self.cfg.noise_clip) * (high - low) / 2.0
        return np.clip(mean + noise, low, high).astype(np.float32)

    def _updates_this_step(self) -> int:
        return self.cfg.gradient_updates if self.steps >= self.p["single_update_until"] else 1

    def _env_step(self) -> None:
        if self.obs is None:
            obs, _ = self.env.reset(seed=int(self.reset_rng.integers(2**31)))
            self.obs = np.asarray(obs, dtype=np.float32).reshape(-1)
            if not self.fresh_iteration:  # morl-baselines draws the next episode's weight from M
                self.behaviour_w = self.support[int(self.weight_rng.integers(len(self.support)))].copy()
            self.fresh_iteration = False
        action = self._behaviour(self.obs)
        next_obs, reward, terminated, truncated, _ = self.env.step(action)
        next_obs = np.asarray(next_obs, dtype=np.float32).reshape(-1)
        self.buffer.add(self.obs, action, reward, next_obs, terminated)
        self.steps += 1
        self.iter_steps += 1
        self.obs = None if (terminated or truncated) else next_obs
        self.episodes += int(terminated or truncated)
        if self.steps < self.cfg.learning_starts:
            self._end_step()
            return
        if self.dyna:
            pd = self.pd
            assert pd is not None
            if self.steps % pd.dynamics_train_every == 0:
                self.fit_model()
            if (self.model_fitted and self.steps >= self.p["dynamics_rollout_starts"]
                    and self.steps % pd.dynamics_rollout_every == 0):
                self.rollout_model()
        self.pending_updates = self._updates_this_step()

    def _end_step(self) -> None:
        """After the step's updates: the discrete hard target copy, and the end of the iteration."""
        cfg = self.cfg
        if self.discrete and self.steps >= cfg.learning_starts and self.steps % cfg.target_update_every == 0:
            hard_update_(self.q_targets, self.q_nets)
        if self.iter_steps >= cfg.steps_per_iteration:
            self.pending_eval = True

    # -- the driver ---------------------------------------------------------------------------------
    @property
    def warmup_steps(self) -> int:
        """Uniform-random env steps before the first update."""
        return int(self.cfg.learning_starts)

    def _diagnostics(self) -> dict[str, float]:
        out = {
            "train/episodes": float(self.episodes), "train/updates": float(self.updates),
            "train/iteration": float(self.iterations), "train/ccs_size": float(len(self.ls.ccs)),
            "train/support_size": float(len(self.support)),
        }
        if math.isfinite(self.last_priority):  # +inf while the queue holds the simplex corners
            out["train/corner_priority"] = float(self.last_priority)
        if self.discrete:
            out["train/epsilon"] = self.epsilon()
        if isinstance(self.buffer, PrioritizedReplayBuffer):
            out["train/max_priority"] = self.buffer.max_priority
        if self.model_buffer is not None:
            out["train/model_buffer"] = float(len(self.model_buffer))
        return out | self.means.pop()

    def train(self, until_env_step: int) -> Iterator[dict[str, float]]:
        """Env steps until ``until_env_step``, each followed by its gradient updates, with the
        linear-support evaluations between iterations (the support values when an iteration ends,
        the corner priorities when the next one begins); yields after every env step, every update
        and every evaluation."""
        while True:
            if self.pending_updates > 0:
                self._learn()
                self.pending_updates -= 1
                if self.pending_updates == 0:
                    self._end_step()
                yield {}
                continue
            if self.pending_eval:
                self.finish_iteration()
                yield {}
                continue
            if self.steps >= until_env_step:
                return
            if self.pending_begin:
                self.begin_iteration()
                yield {}
                continue
            self._env_step()
            yield self._diagnostics() if self.steps % self.cfg.log_every == 0 else {}

    # -- protocol -----------------------------------------------------------------------------------
    @torch.no_grad()
    def act(self, obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        """Discrete: GPI over M with λ; continuous: π(s, λ). Dropout off; touches no random stream."""
        o = self._t(np.asarray(obs, dtype=np.float32).reshape(len(obs), -1))
        w = self._t(np.asarray(prefs, dtype=np.float32).reshape(len(obs), -1))
        with evaluation_mode(*self._nets):
            if self.discrete:
                return self.gpi_discrete(o, w, self._support_t()).cpu().numpy()
            return self.actor(o, w).cpu().numpy()

    _RNGS = ("reset_rng", "explore_rng", "weight_rng", "eval_rng", "model_rng", "update_gen", "dropout_gen",
             "model_gen")
    _COUNTERS = ("steps", "episodes", "updates", "iterations", "iter_steps", "pending_updates")
    _FLAGS = ("pending_eval", "pending_begin", "fresh_iteration", "model_fitted")

    def state_dict(self) -> dict[str, Any]:
        """A snapshot (copies, not views) of everything training depends on."""
        state = {**{k: getattr(self, k) for k in (*self._COUNTERS, *self._FLAGS)}, "obs": self.obs, "w": self.w,
                 "behaviour_w": self.behaviour_w, "support": self.support, "last_priority": self.last_priority,
                 "means": {"sums": self.means.sums, "counts": self.means.counts}, "ls": self.ls.state_dict(),
                 **module_states(self._modules()), "env": self.env.get_state(), **generator_states(self, self._RNGS)}
        state = copy.deepcopy(state) | {"buffer": self.buffer.state_dict()}
        if self.model_buffer is not None:
            state["model_buffer"] = self.model_buffer.state_dict()
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for key in self._COUNTERS:
            setattr(self, key, int(state[key]))
        for key in self._FLAGS:
            setattr(self, key, bool(state[key]))
        self.obs = None if state["obs"] is None else np.asarray(state["obs"], dtype=np.float32).copy()
        self.w = np.asarray(state["w"], dtype=np.float64).copy()
        self.behaviour_w = np.asarray(state["behaviour_w"], dtype=np.float64).copy()
        self.support = np.asarray(state["support"], dtype=np.float64).reshape(-1, self.info.reward_dim).copy()
        self.last_priority = float(state["last_priority"])
        self.means.sums = {k: float(v) for k, v in state["means"]["sums"].items()}
        self.means.counts = {k: int(v) for k, v in state["means"]["counts"].items()}
        self.ls.load_state_dict(state["ls"])
        load_module_states(self._modules(), state)
        self.buffer.load_state_dict(state["buffer"])
        if self.model_buffer is not None:
            self.model_buffer.load_state_dict(state["model_buffer"])
        self.env.set_state(state["env"])
        restore_generators(self, {k: state[k] for k in self._RNGS})
