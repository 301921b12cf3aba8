"""``sfols``: SFOLS, successor features with optimistic linear support (Alegre, Bazzan & da Silva,
"Optimistic Linear Support and Successor Features as a Basis for Optimal Policy Transfer", ICML 2022).

Discrete actions follow the official code (LucasAlegre/sfols, ``rl/successor_features/{sf_dqn,gpi,
ols}.py`` and ``experiments/run_reacher.py``, its SF-DQN run):

- **OLS over successor features.** Iteration k takes the highest-priority weight w_k of the OLS
  queue (the simplex corners first, priority +∞), trains a **new** successor-feature network
  ψ_k(s, ·) ∈ ℝ^{|A|×d} (obs → [256, 256] → |A|·d, not w-conditioned) for w_k for
  ``steps_per_iteration`` env steps, then estimates the value of the GPI policy at w_k (mean
  discounted vector return over ``eval_episodes`` = 5 episodes) and adds it to linear support
  (``morlbench.core.linear_support``, rule ``"sfols"``): a value strictly dominated by, or equal
  to, a CCS value is rejected and its policy dropped; CCS values the new one matches or beats at
  every visited weight are removed with their policies. Every corner weight of the new CCS gets
  priority = optimistic LP bound − best CCS value; those above ``ols_epsilon`` form the queue.
  Older policies stay in the GPI set.
- **GPI acting.** Behaviour: ε-greedy on a = argmax_a max_i w_kᵀψ_i(s, a) over all policies (uniform
  random actions for the first ``learning_starts`` steps of the run). ``act`` is the same GPI rule
  with λ (``morlbench.core.gpi``).
- **SF-DQN update** (one per env step, one replay buffer shared by all policies): a' = GPI action at
  s' under w_k over the online nets of all policies, y = φ + γ(1 − terminated)·ψ̄_k(s', a') from the
  new policy's target net; loss = mean of the official Huber form h(x) = ½x² for x < δ, δ·x
  otherwise, x = |ψ_k(s, a) − y| per element, δ = ``min_priority``; Adam; hard target copy every
  ``target_update_every`` env steps. The policy GPI chose at the latest greedy step of the current
  episode, if older, also gets one update toward its own weight with its own GPI target, its own
  target net and optimiser (its own step counter sets its target copies). With ``per``, priority
  = max(|w_kᵀδ|, min_priority)^0.6 (no importance weights), new transitions at the running max
  (initially 0.1, the official buffer's).

Continuous actions (the paper extends SFOLS "with a TD3 backbone" without specifying it; this
design is ours): per OLS iteration a TD3 agent (Fujimoto et al., ICML 2018; ``morlbench.core.td3``)
with twin critics ψ_k(s, a) ∈ ℝ^d that are not w-conditioned and an actor π_k(s) maximising
w_kᵀψ_k^{(1)}(s, π_k(s)); target y = φ + γ(1 − terminated)·ψ̄_{k,k*}(s', ã'), ã' the smoothed
target action, k* the twin with the smaller w_kᵀψ̄ (whole vector); actor step and Polyak updates
every ``policy_delay`` critic steps. Behaviour: π_k(s) + N(0, σ²) (the new agent's own TD3
exploration), uniform random actions for the first ``learning_starts`` steps of the run. Older
agents are frozen. GPI at test time and in the OLS evaluations: the candidate actions {π_j(s)} of
every agent, each scored by max_i λᵀψ_i^{(1)}(s, π_j(s)); the best candidate is taken. Defaults are
the MORL-FB paper's tuned values (``tab:sfols_tuning``: learning rate 0.0006 for actor and critics,
batch 256, 1024 hidden units, τ 0.0061, exploration σ 0.1736, target-smoothing σ 0.4232) and TD3's
own (policy delay 2, noise clip 0.5, 25,000 random start steps, two hidden layers).

Per-λ evaluation: GPI with λ over all policies (every policy in the set, the one being trained
included). ``policy_ids`` returns, per λ, the id of the policy GPI picks at the initial state of
reset seed 0 (continuous: the agent whose actor proposes the chosen action); a policy's id is the
OLS iteration that created it (0, 1, …), stable when others are pruned. The OLS value estimates
use ``env.make(internal=True)``: their steps are ``internal_eval_steps``, never budget steps.

Deviations from the reference, and why:

- **Fixed budget.** The official loop runs ``max_iter`` = 15 iterations and stops when the OLS queue
  is empty; the harness asks for every env step up to the budget. Here iteration k trains for
  ``steps_per_iteration`` steps; once the queue is empty or ``max_iterations`` iterations have
  run, the remaining steps keep training the newest policy of the set on its own weight, with no
  further OLS evaluation. The iteration in progress when the budget ends is in the GPI set but
  has no OLS value; presets choose a budget that is a multiple of ``steps_per_iteration``.
- **Discrete envs use SF-DQN**, DST included: the official DST experiment is tabular SF (α 0.3,
  replay batch 5 with PER). The dst and fruit-tree sections of ``sfols.toml`` take that run's
  exploration (ε 1 → 0.05 over the first 100,000 steps of the run, not restarted per iteration),
  its PER and its OLS ε 0.01; elsewhere the defaults are SFDQN's constructor defaults (lr 3e-4,
  fixed ε 0.01, hard target every 1000 steps, buffer 1e6, batch 256, γ 0.99, learning_starts 100,
  no PER, δ = 1), and OLS ε 0.001 with 200,000-step iterations elsewhere is the reacher run's.
- **Queue refresh.** After every addition all corner weights of the CCS are recomputed by vertex
  enumeration (``scipy``) and their priorities from the current visited set (morl-baselines'
  ``LinearSupport.next_weight`` does the same); the official OLS only adds the new corners next to
  the new value and keeps the old queue entries' priorities from when they were queued. Ties in
  priority keep the simplex corners first. The LP uses ``scipy.optimize.linprog`` (official: cvxpy).
- **OLS evaluation episodes** run together (``eval_episodes`` internal envs in lock-step, resets
  seeded from the ``internal-eval`` stream) with greedy GPI actions and the config's γ, as the
  official ``policy_evaluation_mo`` does one after the other on an unseeded env.
  ``eval_max_steps`` (None: the env's time limit) caps them; only the smoke preset sets it.
- One gradient update per env step: both official runs use ``gradient_updates = 1``; the option
  is not offered. The ε schedule restarts at every iteration when ``epsilon_restart`` (the
  official ``GPI.learn`` default ``reset_learning_starts=True``); every iteration starts a new
  training episode, as the official ``learn`` does.
- Network init is xavier-uniform with zero biases (official ``layer_init``; TD3 nets too), each
  policy's from its own torch seed (``policy-init``, its id), so a policy created mid-run does
  not depend on the global RNG.
- ``per`` is SF-DQN's option (the TD3 extension samples uniformly, as TD3 does).
"""

from __future__ import annotations

import copy
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import torch
from torch import nn

from morlbench.core import td3
from morlbench.core.buffers import ReplayBuffer, Transitions
from morlbench.core.dqn import gather_actions, linear_schedule, td_target
from morlbench.core.gpi import gpi_actions, gpi_candidates
from morlbench.core.gpi_ls import huber  # the official piecewise loss, shared with GPI-LS
from morlbench.core.linear_support import LinearSupport
from morlbench.core.nets import RunningMeans, hard_update_, load_module_states, mlp, module_states
from morlbench.core.per import PrioritizedReplayBuffer, clipped_priority
from morlbench.core.protocol import EnvHandle
from morlbench.core.sac import frozen
from morlbench.core.seeding import SeedBundle, generator_states, restore_generators

#: Defaults of the kind-dependent fields left ``None`` / empty (SFDQN's for discrete actions; the
#: paper's tuned TD3 values and TD3's start steps for continuous ones; iteration lengths of the
#: official DST and reacher runs).
KIND_DEFAULTS: dict[str, dict[str, Any]] = {
    "discrete": {"lr": 3e-4, "hidden": (256, 256), "learning_starts": 100, "steps_per_iteration": 200_000},
    "continuous": {"lr": 6e-4, "hidden": (1024, 1024), "learning_starts": 25_000, "steps_per_iteration": 200_000},
}

#: Initial running-max priority of the official prioritized buffer.
PER_INITIAL_PRIORITY = 0.1
#: PER exponent α of the official SF-DQN.
PER_ALPHA = 0.6


@dataclass(frozen=True, slots=True, kw_only=True)
class Config:
    name: ClassVar[str] = "sfols"

    steps_per_iteration: int | None = None
    """Env steps of one OLS iteration (one new policy); None = 200,000 (the official reacher run;
    the DST run's 100,000 is set for dst and fruit-tree in sfols.toml)."""

    max_iterations: int = 15
    """OLS iterations at most (official max_iter 15); later steps keep training the newest policy."""

    ols_epsilon: float = 0.001
    """Minimum OLS priority of a queued corner weight (reacher run 0.001; DST run 0.01)."""

    eval_episodes: int = 5
    """Episodes of each OLS value estimate (official rep = 5); internal env steps."""

    eval_max_steps: int | None = None
    """Cap on the length of an OLS evaluation episode; None = the env's time limit."""

    gamma: float = 0.99
    """Discount of the successor features and of the OLS value estimates."""

    lr: float | None = None
    """Adam learning rate (all networks); None = 3e-4 discrete (SFDQN), 6e-4 continuous (paper)."""

    batch_size: int = 256
    """Minibatch size (SFDQN 256; paper-tuned TD3 256)."""

    hidden: tuple[int, ...] = ()
    """Hidden widths of the ψ network, actors and critics; [] = [256, 256] discrete (SFDQN),
    [1024, 1024] continuous (paper: 1024 units)."""

    buffer_size: int = 1_000_000
    """Capacity of the replay buffer all policies share (transitions)."""

    learning_starts: int | None = None
    """Env steps of uniform random actions at the start of the run, and the step updates start;
    None = 100 discrete (SFDQN), 25,000 continuous (TD3's start_timesteps)."""

    epsilon_start: float = 0.01
    """Discrete ε-greedy: ε at the start of the decay (SFDQN 0.01)."""

    epsilon_end: float = 0.01
    """Discrete ε-greedy: final ε."""

    epsilon_decay_steps: int | None = None
    """Discrete: env steps of the linear ε decay; None keeps epsilon_start (SFDQN)."""

    epsilon_restart: bool = True
    """Discrete: restart the ε decay at every OLS iteration (official GPI.learn default)."""

    target_update_every: int = 1000
    """Discrete: env steps between hard copies of the ψ network into its target (SFDQN 1000)."""

    min_priority: float = 1.0
    """Discrete: δ of the official Huber loss and PER's priority floor (SFDQN 1.0; reacher 0.01)."""

    per: bool = False
    """Discrete: prioritized replay (SFDQN default off; both official runs turn it on)."""

    update_gpi_policy: bool = True
    """Discrete: the older policy GPI last chose also gets one update per step (official)."""

    tau: float = 0.0061
    """Continuous: Polyak coefficient of the TD3 targets (paper-tuned)."""

    expl_noise: float = 0.1736
    """Continuous: exploration noise σ, fraction of the action half-range (paper-tuned)."""

    policy_noise: float = 0.4232
    """Continuous: target-policy smoothing noise σ, fraction of the half-range (paper-tuned)."""

    noise_clip: float = 0.5
    """Continuous: clip of the smoothing noise, fraction of the half-range (TD3)."""

    policy_delay: int = 2
    """Continuous: critic steps per actor step and target update (TD3)."""

    log_every: int = 1000
    """Env steps between two yielded diagnostics."""

    def __post_init__(self) -> None:
        positive = ("max_iterations", "eval_episodes", "batch_size", "buffer_size", "target_update_every",
                    "policy_delay", "log_every")
        for key in positive:
            if getattr(self, key) <= 0:
                raise ValueError(f"{key} must be positive")
        for key in ("steps_per_iteration", "eval_max_steps", "epsilon_decay_steps"):
            value = getattr(self, key)
            if value is not None and value <= 0:
                raise ValueError(f"{key} must be positive or None")
        if self.learning_starts is not None and self.learning_starts < 0:
            raise ValueError("learning_starts must be >= 0")
        if self.lr is not None and self.lr <= 0:
            raise ValueError("lr must be positive")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError("gamma must be in [0, 1]")
        if self.ols_epsilon < 0 or self.min_priority <= 0:
            raise ValueError("ols_epsilon must be >= 0 and min_priority > 0")
        if not (0.0 <= self.epsilon_start <= 1.0 and 0.0 <= self.epsilon_end <= 1.0):
            raise ValueError("epsilon_start and epsilon_end must be in [0, 1]")
        if not 0.0 < self.tau <= 1.0 or min(self.expl_noise, self.policy_noise, self.noise_clip) < 0:
            raise ValueError("tau must be in (0, 1] and the noise scales >= 0")
        if any(h <= 0 for h in self.hidden):
            raise ValueError("hidden widths must be positive")

    def resolved(self, kind: str) -> dict[str, Any]:
        """The kind-dependent fields, the Config's where set, :data:`KIND_DEFAULTS` otherwise."""
        return {k: (v if getattr(self, k) in (None, ()) else getattr(self, k)) for k, v in KIND_DEFAULTS[kind].items()}


# -- the distinctive pieces -------------------------------------------------------------------
def xavier_uniform_init_(module: nn.Module) -> nn.Module:
    """Xavier-uniform weights and zero biases on every Linear (the official ``layer_init``)."""
    for m in module.modules():
        if isinstance(m, nn.Linear):
            nn.init.xavier_uniform_(m.weight)
            nn.init.zeros_(m.bias)
    return module


class Psi(nn.Module):
    """ψ(s, ·): obs → MLP → |A|·d, reshaped to ``(n, A, d)`` (the official ``Psi``)."""

    def __init__(self, obs_dim: int, n_actions: int, reward_dim: int, hidden: Sequence[int]) -> None:
        super().__init__()
        self.n_actions, self.reward_dim = int(n_actions), int(reward_dim)
        self.net = xavier_uniform_init_(mlp(obs_dim, hidden, self.n_actions * self.reward_dim))

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        return self.net(obs).unflatten(-1, (self.n_actions, self.reward_dim))


def sf_target(psi_next: torch.Tensor, target_next: torch.Tensor, reward: torch.Tensor, terminated: torch.Tensor,
              pref: torch.Tensor, gamma: float) -> torch.Tensor:
    """The SF-DQN target y = φ + γ(1 − terminated)·ψ̄(s', a'), a' the GPI action at s' under w.

    Args:
        psi_next: ``(P, n, A, d)`` online ψ_i(s', ·) of every policy (GPI set).
        target_next: ``(n, A, d)`` the updated policy's target-net ψ̄(s', ·).
        reward: ``(n, d)`` φ; terminated: ``(n,)``; pref: ``(n, d)`` the updated policy's weight.

    Returns:
        ``(n, d)``.
    """
    action, _ = gpi_actions(psi_next, pref)
    return td_target(reward, terminated, gather_actions(target_next, action), gamma)


class Member:
    """One policy of the GPI set: its id (the OLS iteration that created it), its weight, its
    networks and optimisers (``modules``), and its own step counter (target copies of a policy
    updated after its iteration)."""

    def __init__(self, pid: int, w: np.ndarray, modules: dict[str, Any]) -> None:
        self.pid = int(pid)
        self.w = np.asarray(w, dtype=np.float64).copy()
        self.modules = modules
        self.timesteps = 0
        self.updates = 0

    def __getattr__(self, name: str) -> Any:
        try:
            return self.__dict__["modules"][name]
        except KeyError:
            raise AttributeError(name) from None


class SFOLS:
    """SFOLS: SF-DQN (discrete) or per-iteration TD3 (continuous) under OLS, acting by GPI."""

    Config: ClassVar[type] = Config
    action_kinds: ClassVar[frozenset[str]] = frozenset({"discrete", "continuous"})

    def __init__(self, cfg: Config, env: EnvHandle, *, seeds: SeedBundle, device: str = "cpu") -> None:
        self.cfg = cfg
        self.handle = env
        self.info = info = env.info
        self.discrete = info.discrete
        self.p = cfg.resolved(info.action_kind)
        if cfg.per and not self.discrete:
            raise ValueError("per is an option of the discrete SF-DQN; the TD3 extension samples uniformly")
        self.device = torch.device(device)
        self.seeds = seeds
        d = info.reward_dim
        self.env = env.make()
        self._eval_envs: list[Any] = []
        action_shape = () if self.discrete else (info.action_dim,)
        action_dtype = np.int64 if self.discrete else np.float32
        if cfg.per:
            self.buffer: ReplayBuffer = PrioritizedReplayBuffer(
                cfg.buffer_size, (info.obs_dim,), action_shape, d, seeds.numpy("buffer"),
                action_dtype=action_dtype, initial_priority=PER_INITIAL_PRIORITY,
            )
        else:
            self.buffer = ReplayBuffer(cfg.buffer_size, (info.obs_dim,), action_shape, d, seeds.numpy("buffer"),
                                       action_dtype=action_dtype)
        self.ls = LinearSupport(d, epsilon=cfg.ols_epsilon, rule="sfols")
        self.reset_rng = seeds.numpy("env")
        self.explore_rng = seeds.numpy("explore")
        self.eval_rng = seeds.numpy("internal-eval")
        self.update_gen = seeds.torch("update", device=self.device)
        self.members: list[Member] = []
        self.steps = 0
        self.episodes = 0
        self.updates = 0
        self.iterations = 0  # OLS iterations started
        self.iter_steps = 0  # env steps of the current iteration
        self.iter_start = 0  # env step at which the current iteration started
        self.pending_eval = False
        self.ended = False
        self.obs: np.ndarray | None = None
        self.gpi_choice: int | None = None  # id of the policy GPI chose at the latest greedy step
        self.last_value: np.ndarray | None = None
        self.means = RunningMeans()
        self._s0: np.ndarray | None = None
        w = self.ls.next_weight()
        assert w is not None
        self._begin_iteration(w)

    # -- policies -------------------------------------------------------------------------------
    def _new_member(self, pid: int, w: np.ndarray) -> Member:
        info, hidden, lr = self.info, self.p["hidden"], self.p["lr"]
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seeds.int("policy-init", pid))
            if self.discrete:
                psi = Psi(info.obs_dim, info.action_dim, info.reward_dim, hidden).to(self.device)
                modules: dict[str, Any] = {"psi": psi}
            else:
                actor = xavier_uniform_init_(td3.DeterministicActor(
                    info.obs_dim, 0, info.action_dim, hidden, info.action_low, info.action_high)).to(self.device)
                critic = xavier_uniform_init_(td3.VectorCritic(
                    info.obs_dim, info.action_dim, 0, info.reward_dim, hidden, 2)).to(self.device)
                modules = {"actor": actor, "critic": critic}
        if self.discrete:
            modules["psi_target"] = copy.deepcopy(modules["psi"]).requires_grad_(False)
            modules["opt"] = torch.optim.Adam(modules["psi"].parameters(), lr=lr, fused=True)
        else:
            modules["actor_target"] = copy.deepcopy(modules["actor"]).requires_grad_(False)
            modules["critic_target"] = copy.deepcopy(modules["critic"]).requires_grad_(False)
            modules["actor_opt"] = torch.optim.Adam(modules["actor"].parameters(), lr=lr, fused=True)
            modules["critic_opt"] = torch.optim.Adam(modules["critic"].parameters(), lr=lr, fused=True)
        return Member(pid, w, modules)

    def _begin_iteration(self, w: np.ndarray) -> None:
        if self.members:
            self.members[-1].timesteps = self.steps  # its own counter from here on (official num_timesteps)
        self.members.append(self._new_member(self.iterations, w))
        self.iterations += 1
        self.iter_steps = 0
        self.iter_start = self.steps
        self.obs = None  # the official learn() starts with a reset
        self.gpi_choice = None

    @property
    def current(self) -> Member:
        """The policy being trained: the newest of the set."""
        return self.members[-1]

    def member(self, pid: int) -> Member | None:
        return next((m for m in self.members if m.pid == pid), None)

    # -- GPI ------------------------------------------------------------------------------------
    def psi_all(self, obs: torch.Tensor) -> torch.Tensor:
        """Discrete: ``(P, n, A, d)`` online ψ_i(s, ·) of every policy of the set."""
        return torch.stack([m.psi(obs) for m in self.members])

    def candidate_actions(self, obs: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Continuous: ``(actions (J, n, m), psi (P, J, n, d))``: every actor's action and every
        first-twin critic ψ_i^{(1)}(s, π_j(s))."""
        actions = torch.stack([m.actor(obs) for m in self.members])  # (J, n, m)
        j, n = actions.shape[:2]
        x = torch.cat((obs.unsqueeze(0).expand(j, n, -1), actions), dim=-1).reshape(j * n, -1)
        psi = torch.stack([m.critic.nets[0](x).reshape(j, n, -1) for m in self.members])
        return actions, psi

    @torch.no_grad()
    def gpi(self, obs: torch.Tensor, pref: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """GPI actions ``(n,)`` / ``(n, m)`` and the index (into :attr:`members`) of the policy
        whose proposal is taken (discrete: the maximising policy; continuous: the candidate's actor)."""
        if self.discrete:
            return gpi_actions(self.psi_all(obs), pref)
        actions, psi = self.candidate_actions(obs)
        best, _ = gpi_candidates(psi, pref)
        return actions[best, torch.arange(obs.shape[0], device=obs.device)], best

    # -- learning: discrete SF-DQN ----------------------------------------------------------------
    def sf_loss(self, m: Member, batch: Transitions, psi_next: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Huber loss of policy ``m``'s ψ toward its GPI target, and the ``(B, d)`` TD errors ψ − y."""
        obs, action, reward, next_obs, terminated, _ = batch
        pref = torch.as_tensor(m.w, dtype=torch.float32, device=self.device).expand(obs.shape[0], -1)
        with torch.no_grad():
            y = sf_target(psi_next, m.psi_target(next_obs), reward, terminated, pref, self.cfg.gamma)
        td = gather_actions(m.psi(obs), action) - y
        return huber(td.abs(), self.cfg.min_priority), td.detach()

    def _step_sf(self, m: Member, loss: torch.Tensor) -> None:
        m.opt.zero_grad(set_to_none=True)
        loss.backward()
        m.opt.step()
        m.updates += 1
        self.updates += 1

    def update_discrete(self, batch: Transitions, idx: np.ndarray | None = None) -> dict[str, float]:
        """One SF-DQN step of the current policy (and PER priorities), its target copy when due,
        then the update of the older policy GPI last chose."""
        cfg, cur = self.cfg, self.current
        with torch.no_grad():
            psi_next = self.psi_all(batch.next_obs)
        loss, td = self.sf_loss(cur, batch, psi_next)
        self._step_sf(cur, loss)
        diag = {"train/loss": float(loss.item())}
        if isinstance(self.buffer, PrioritizedReplayBuffer) and idx is not None:
            w = torch.as_tensor(cur.w, dtype=torch.float32, device=self.device)
            self.buffer.update_priorities(idx, clipped_priority((td @ w).cpu().numpy(), cfg.min_priority, PER_ALPHA))
        if self.steps % cfg.target_update_every == 0:
            hard_update_(cur.psi_target, cur.psi)
        other = None if self.gpi_choice is None or self.gpi_choice == cur.pid else self.member(self.gpi_choice)
        if cfg.update_gpi_policy and other is not None:
            other_loss, _ = self.sf_loss(other, batch, psi_next)
            self._step_sf(other, other_loss)
            other.timesteps += 1
            if other.timesteps % cfg.target_update_every == 0:
                hard_update_(other.psi_target, other.psi)
            diag["train/gpi_policy_loss"] = float(other_loss.item())
        return diag

    # -- learning: continuous TD3 ---------------------------------------------------------------
    def update_continuous(self, batch: Transitions) -> dict[str, float]:
        """One TD3 critic step of the current agent; every ``policy_delay``-th also the actor step
        and the Polyak updates of both targets."""
        cfg, m = self.cfg, self.current
        obs, action, reward, next_obs, terminated, _ = batch
        pref = torch.as_tensor(m.w, dtype=torch.float32, device=self.device).expand(obs.shape[0], -1)
        y = td3.td3_target(m.actor_target, m.critic_target, reward, next_obs, terminated, pref, gamma=cfg.gamma,
                           noise_std=cfg.policy_noise, noise_clip=cfg.noise_clip, generator=self.update_gen,
                           conditioned=False)
        loss_q = td3.critic_loss(m.critic(obs, action), y, "mse")
        m.critic_opt.zero_grad(set_to_none=True)
        loss_q.backward()
        m.critic_opt.step()
        m.updates += 1
        self.updates += 1
        diag = {"train/critic_loss": float(loss_q.item())}
        if m.updates % cfg.policy_delay == 0:
            with frozen(m.critic):
                loss_pi = td3.actor_loss(m.critic(obs, m.actor(obs))[0], pref)
            m.actor_opt.zero_grad(set_to_none=True)
            loss_pi.backward()
            m.actor_opt.step()
            td3.soft_update_all(cfg.tau, (m.critic_target, m.critic), (m.actor_target, m.actor))
            diag["train/actor_loss"] = float(loss_pi.item())
        return diag

    def _learn(self) -> None:
        idx = self.buffer.indices(self.cfg.batch_size)
        batch = self.buffer.get(idx).to_torch(self.device)
        self.means.add(self.update_discrete(batch, idx) if self.discrete else self.update_continuous(batch))

    # -- acting and collecting --------------------------------------------------------------------
    def epsilon(self) -> float:
        """Discrete ε at the current step."""
        cfg = self.cfg
        start = max(self.iter_start, self.p["learning_starts"]) if cfg.epsilon_restart else self.p["learning_starts"]
        return linear_schedule(cfg.epsilon_start, cfg.epsilon_end, cfg.epsilon_decay_steps, self.steps - start)

    def _behaviour(self, obs: np.ndarray) -> Any:
        info, rng = self.info, self.explore_rng
        if self.steps < self.p["learning_starts"]:
            if self.discrete:
                return int(rng.integers(info.action_dim))
            return rng.uniform(info.action_low, info.action_high).astype(np.float32)
        o = torch.as_tensor(obs, device=self.device).unsqueeze(0)
        if self.discrete:
            coin, uniform = rng.random(), int(rng.integers(info.action_dim))
            if coin < self.epsilon():
                return uniform
            w = torch.as_tensor(self.current.w, dtype=torch.float32, device=self.device).unsqueeze(0)
            action, index = self.gpi(o, w)
            self.gpi_choice = self.members[int(index[0])].pid
            return int(action[0])
        with torch.no_grad():
            mean = self.current.actor(o)[0].cpu().numpy()
        low, high = info.action_low, info.action_high
        noise = rng.normal(0.0, 1.0, size=mean.shape) * self.cfg.expl_noise * (high - low) / 2.0
        return np.clip(mean + noise, low, high).astype(np.float32)

    def _env_step(self) -> None:
        if self.obs is None:
            obs, _ = self.env.reset(seed=int(self.reset_rng.integers(2**31)))
            self.obs = np.asarray(obs, dtype=np.float32).reshape(-1)
            self.gpi_choice = None
        action = self._behaviour(self.obs)
        next_obs, reward, terminated, truncated, _ = self.env.step(action)
        next_obs = np.asarray(next_obs, dtype=np.float32).reshape(-1)
        self.buffer.add(self.obs, action, reward, next_obs, terminated)
        self.steps += 1
        self.iter_steps += 1
        self.obs = None if (terminated or truncated) else next_obs
        self.episodes += int(terminated or truncated)
        if self.steps >= self.p["learning_starts"]:
            self._learn()
        if not self.ended and self.iter_steps >= self.p["steps_per_iteration"]:
            self.pending_eval = True

    # -- OLS ----------------------------------------------------------------------------------------
    @torch.no_grad()
    def evaluate(self, w: np.ndarray) -> np.ndarray:
        """The GPI policy's mean discounted vector return at ``w`` over ``eval_episodes`` internal
        episodes stepped together, ``(d,)``."""
        cfg, d = self.cfg, self.info.reward_dim
        n = cfg.eval_episodes
        while len(self._eval_envs) < n:
            self._eval_envs.append(self.handle.make(internal=True))
        envs = self._eval_envs[:n]
        seeds = self.eval_rng.integers(2**31, size=n)
        obs = np.stack([np.asarray(e.reset(seed=int(s))[0], dtype=np.float32).reshape(-1)
                        for e, s in zip(envs, seeds, strict=True)])
        pref = torch.as_tensor(w, dtype=torch.float32, device=self.device)
        returns, discount = np.zeros((n, d)), np.ones(n)
        running = list(range(n))
        limit = cfg.eval_max_steps or self.info.max_episode_steps
        for _ in range(limit):
            if not running:
                break
            o = torch.as_tensor(obs[running], device=self.device)
            actions = self.gpi(o, pref.expand(len(running), -1))[0].cpu().numpy()
            still = []
            for k, a in zip(running, actions, strict=True):
                step_obs, r, terminated, truncated, _ = envs[k].step(int(a) if self.discrete else a)
                returns[k] += discount[k] * np.asarray(r, dtype=np.float64)
                discount[k] *= cfg.gamma
                if not (terminated or truncated):
                    obs[k] = np.asarray(step_obs, dtype=np.float32).reshape(-1)
                    still.append(k)
            running = still
        return returns.mean(axis=0)

    def finish_iteration(self) -> None:
        """Evaluate the GPI policy at the current weight, add the value to linear support, drop
        the policies it rejects or makes obsolete, refresh the queue and start the next iteration
        (or, when OLS has ended, keep training the newest policy)."""
        cur = self.current
        older = self.members[:-1]
        if len(older) != len(self.ls.ccs):
            raise RuntimeError(f"{len(older)} trained policies for {len(self.ls.ccs)} CCS values")
        value = self.evaluate(cur.w)
        added = self.ls.add_solution(value, cur.w)
        if added.kept:
            self.members = [m for i, m in enumerate(older) if i not in added.removed] + [cur]
        else:
            self.members = older
        self.last_value = value
        self.ls.refresh_ols_queue()
        self.pending_eval = False
        w = self.ls.next_weight() if self.iterations < self.cfg.max_iterations else None
        if w is None:
            self.ended = True
            self.gpi_choice = None
        else:
            self._begin_iteration(w)

    # -- the driver ---------------------------------------------------------------------------------
    @property
    def warmup_steps(self) -> int:
        """Uniform-random env steps before the first update."""
        return int(self.p["learning_starts"])

    def _diagnostics(self) -> dict[str, float]:
        out = {
            "train/episodes": float(self.episodes), "train/updates": float(self.updates),
            "train/iteration": float(self.iterations), "train/policies": float(len(self.members)),
            "train/ccs_size": float(len(self.ls.ccs)), "train/queue_size": float(len(self.ls.queue)),
            "train/ols_ended": float(self.ended),
        }
        if self.discrete:
            out["train/epsilon"] = self.epsilon()
        if self.last_value is not None:
            out["train/ols_value"] = float(self.last_value @ self.ls.visited[-1])
        return out | self.means.pop()

    def train(self, until_env_step: int) -> Iterator[dict[str, float]]:
        """Env steps (one update each after learning_starts) until ``until_env_step``, with the OLS
        evaluation and queue update between iterations; yields after each step and each evaluation."""
        while True:
            if self.pending_eval:
                self.finish_iteration()
                yield {}
                continue
            if self.steps >= until_env_step:
                return
            self._env_step()
            yield self._diagnostics() if self.steps % self.cfg.log_every == 0 else {}

    # -- protocol -----------------------------------------------------------------------------------
    def _tensors(self, obs: np.ndarray, prefs: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(len(obs), -1), device=self.device)
        w = torch.as_tensor(np.asarray(prefs, dtype=np.float32).reshape(len(obs), -1), device=self.device)
        return o, w

    def act(self, obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        """GPI with λ over every policy of the set, per row; touches no random stream."""
        action, _ = self.gpi(*self._tensors(obs, prefs))
        return action.cpu().numpy()

    def policy_ids(self, prefs: np.ndarray) -> np.ndarray:
        """Per λ, the id of the policy GPI picks at the initial state of reset seed 0, ``(n,)`` int64."""
        if self._s0 is None:
            env = self.handle.make(internal=True)
            self._s0 = np.asarray(env.reset(seed=0)[0], dtype=np.float32).reshape(-1)
            env.close()
        prefs = np.asarray(prefs, dtype=np.float32).reshape(len(prefs), -1)
        _, index = self.gpi(*self._tensors(np.repeat(self._s0[None], len(prefs), axis=0), prefs))
        pids = np.array([m.pid for m in self.members], dtype=np.int64)
        return pids[index.cpu().numpy()]

    _RNGS = ("reset_rng", "explore_rng", "eval_rng", "update_gen")
    _COUNTERS = ("steps", "episodes", "updates", "iterations", "iter_steps", "iter_start")

    def state_dict(self) -> dict[str, Any]:
        """A snapshot (copies, not views) of everything training depends on."""
        members = [{"pid": m.pid, "w": m.w, "timesteps": m.timesteps, "updates": m.updates,
                    **module_states(m.modules)} for m in self.members]
        state = {**{k: getattr(self, k) for k in self._COUNTERS}, "pending_eval": self.pending_eval,
                 "ended": self.ended, "obs": self.obs, "gpi_choice": self.gpi_choice, "last_value": self.last_value,
                 "means": {"sums": self.means.sums, "counts": self.means.counts}, "ls": self.ls.state_dict(),
                 "members": members, "env": self.env.get_state(), **generator_states(self, self._RNGS)}
        return copy.deepcopy(state) | {"buffer": self.buffer.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for key in self._COUNTERS:
            setattr(self, key, int(state[key]))
        self.pending_eval, self.ended = bool(state["pending_eval"]), bool(state["ended"])
        self.obs = None if state["obs"] is None else np.asarray(state["obs"], dtype=np.float32).copy()
        self.gpi_choice = None if state["gpi_choice"] is None else int(state["gpi_choice"])
        self.last_value = None if state["last_value"] is None else np.asarray(state["last_value"], dtype=np.float64)
        self.means.sums = {k: float(v) for k, v in state["means"]["sums"].items()}
        self.means.counts = {k: int(v) for k, v in state["means"]["counts"].items()}
        self.ls.load_state_dict(state["ls"])
        self.members = []
        for s in state["members"]:
            m = self._new_member(int(s["pid"]), np.asarray(s["w"], dtype=np.float64))
            load_module_states(m.modules, s)
            m.timesteps, m.updates = int(s["timesteps"]), int(s["updates"])
            self.members.append(m)
        self.buffer.load_state_dict(state["buffer"])
        self.env.set_state(state["env"])
        restore_generators(self, {k: state[k] for k in self._RNGS})
