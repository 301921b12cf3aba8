"""``pd-morl``: Preference-Driven MORL (Basaklar, Gumussoy & Ogras, "PD-MORL: Preference-Driven
Multi-Objective Reinforcement Learning Algorithm", ICLR 2023), continuous and discrete.

One preference-conditioned agent trained with hindsight preference relabelling and a
**cosine-similarity (angle) term** that pulls the vector value Q(s, a, w) toward the projected
preference w_p = I(w), where the interpolator I maps a preference to a unit direction in objective
space. Facts from the official code (``tbasaklar/PDMORL-Preference-Driven-Multi-Objective-
Reinforcement-Learning-Algorithm`` at 35aa1bc: ``lib/common_ptan/{agent,experience}.py``,
``lib/models/networks.py``, ``lib/utilities/settings.py``, ``PD-MORL/train_*_HER.py``).

Continuous (MO-TD3-HER, on :mod:`morlbench.core.td3`), per gradient step:

- y = r + γ(1 − terminated)·Q̄_{k*}(s', ã', w), ã' = clip(π̄(s', w) + clip(N(0, σ²), ±c)), the whole
  vector of the target twin k* = argmin_k wᵀQ̄_k (``core.td3.td3_target``);
- critic loss Σ_{k=1,2} [SmoothL1(Q_k(s, a, w), y) + mean θ_k], θ_k = deg(arccos(clamp(cos(w_p,
  Q_k(s, a, w)), 0, 0.9999))), the angle in **degrees** (:func:`angle_deg`);
- every ``policy_freq`` critic steps: actor loss −mean wᵀQ_1(s, π(s, w), w) + c_act·mean θ_1 with
  c_act = ``actor_angle_coef``, then Polyak τ on both targets (only on actor steps);
- gradient-norm clip 100 on the critic and the actor.

Discrete (MO-DDQN-HER, on :mod:`morlbench.core.dqn`), per gradient step: the **target** net picks
the cosine-weighted action a' = argmax_a clamp(cos(w_p, Q̄(s', a, w) + shift), 0, 0.9999)·wᵀQ̄(s', a, w)
(:func:`cosine_weighted_actions`; DST's official code adds +19 to the time objective before the
cosine, ``cosine_shift``) and evaluates it, y = r + γ(1 − terminated)·Q̄(s', a', w); SmoothL1 loss on
Q(s, a, w); Polyak τ after every step. Behaviour: ε-greedy on wᵀQ(s, ·, w), ε linear 0.8 → 0.05.

Both: ``n_envs`` = 10 env copies step together (the official 10 worker processes; every step of
every copy counts in the budget); each copy picks one preference per episode from its own slice of
a simplex grid (d = 2) or from Dirichlet(1) (d ≥ 3); uniform random actions for the first
``random_steps`` env steps; each transition is stored with its behaviour preference plus N_w = 3
copies relabelled with w' ~ |N(0, I)|/L1 rounded to 3 decimals (HER), the copies only after the
random phase; updates start once the buffer holds 2·batch·N_w transitions, then one gradient step
per env step (the official 10 per iteration of 10 transitions). Evaluation (``act``): π(s, λ)
(continuous) or argmax_a λᵀQ(s, a, λ) (discrete).

Interpolator (``interpolator``): ``"identity"``, I(w) = w, is the MORL-FB paper's PD-MORL
"without interpolator" on continuous tasks (the official continuous interpolator is fitted on
separately trained key policies, which the paper left out). Consequence (the angle term's blind
spot): the cosine is clamped at 0, so wherever cos(w, Q) ≤ 0 (i.e. wᵀQ ≤ 0, as with a negative
energy objective and a preference that weights energy heavily: at w = (0, 1), cos = Q_2/|Q| < 0
always) the angle is a constant 90° with zero gradient and the term does nothing; the clamp at
0.9999 also makes angles below 0.81° give no gradient. ``"rbf"`` is the paper's discrete setting
("w/i interpolator"): scipy ``RBFInterpolator`` (linear kernel) fitted on the d + 1 key preferences
e_1 … e_d and (1/d)·1, each mapped to the unit vector of its best point (max wᵀx) of the env's
known Pareto front of γ-discounted returns (``EnvInfo.known_front(gamma)``), shifted by
``cosine_shift``, exactly as the official DST and Fruit Tree scripts build theirs. ``"auto"``
(default) is ``rbf`` where the env has a known front (DST, Fruit Tree) and ``identity`` elsewhere.

Defaults are the official code's (``settings.py``; MuJoCo values for continuous tasks, the DST
values for discrete ones, where ``None`` / ``[]`` fields resolve by action kind); the MORL-FB
paper's tuned values (``tab:pdmorl_tuning``: lr 3e-4, exploration σ 0.15, smoothing σ 0.25,
policy delay 10) are the ``paper`` preset in ``pd_morl.toml``.

Deviations from the official code, and why:

- Workers: the 10 worker processes (each acting with the shared-memory networks while the main
  process learns, one transition per worker per iteration through queues) become 10 env copies
  stepping in lock-step in one process (``core.vector.SyncEnvs``), acting with the current
  networks. Same data rate and update ratio, deterministic, and the budget is exact: when fewer
  steps remain than copies, only the first copies step.
- Exploration preferences: for d = 2 the same grid and contiguous slices as the official code, but
  built on the integer lattice (``core.weights.simplex_grid``) rather than by the float filter
  ``sum == 1``, which keeps every point for d = 2 at the official steps but silently drops points for
  d ≥ 3 (5,027 of 5,151 at d = 3, step 0.01). For d ≥ 3, Dirichlet(1) per episode: the official full
  grid is infeasible (1001³ candidate tuples at step 0.001).
- Done flag: ``terminated`` only is stored; the official code stores ``done``, which includes the
  time-limit truncation (its README asks users to comment out gym's TimeLimit flag instead).
- Replay: the shared ring buffer instead of a Python list with ``pop(0)`` (O(n) per insert). The
  capacity counts HER copies, as the official list does, and sampling is uniform with replacement.
- Noise scales (exploration σ, smoothing σ and clip) are fractions of the action half-range; the
  official smoothing noise is absolute (0.2 / 0.5 in action units) and its exploration noise is
  σ·max_action. Identical on ±1 action bounds (every MuJoCo task here except Humanoid's ±0.4).
- The random phase (``random_steps``) and the ε schedule (``epsilon_decay_steps``) count total env
  steps: the official counts per worker (start_timesteps = 10,000 per worker, ε = 0.8 − t/100,000 per
  worker step), i.e. the defaults here are those values × 10 workers. ε is recomputed every step
  (the official updates it at each worker's episode end).
- ``cosine_shift`` generalises the official DST-only hard-coded +19 on the time objective; when set
  it is also applied inside the continuous angle terms (the official continuous agent has none;
  the default is none). The interpolator is not refitted during training: the official refit
  only applies to its key-policy interpolator (continuous), and its discrete scripts keep the
  front-based one fixed.
- The HER preferences are drawn only for transitions that get copies (the official draws a set for
  every insert and discards it in the random phase): a difference in random-number use only.
- Seeds: named streams of the run seed (the official seeds worker p with p·seed, so worker 0 gets
  seed 0 for every run seed).
- ``train_prefs = "constrained"`` (the MORL-FB paper's constrained-preference protocol, which it
  runs for PD-MORL; no official PD-MORL code has it): behaviour and HER preferences are drawn
  uniformly from Λ_train = {e_1, …, e_d, (1/d)·1}, exact (not rounded to 3 decimals).
- ``updates_per_step`` may be below 1 in the ``cpu`` preset to fit a CPU; the default 1 is the
  official ratio.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
import torch
import torch.nn.functional as F

from morlbench.core import td3, weights
from morlbench.core.buffers import ReplayBuffer, Transitions
from morlbench.core.dqn import (
    VectorQNetwork,
    epsilon_greedy,
    gather_actions,
    greedy_actions,
    linear_schedule,
    scalarise,
    td_target,
)
from morlbench.core.nets import RunningMeans, load_module_states, module_states, soft_update_, xavier_normal_init_
from morlbench.core.protocol import EnvHandle, EnvInfo
from morlbench.core.sac import frozen
from morlbench.core.seeding import SeedBundle, generator_states, restore_generators
from morlbench.core.vector import SyncEnvs

#: Upper clamp of the cosine before arccos (official): angles below ~0.81° give no gradient.
COS_MAX = 0.9999


@dataclass(frozen=True, slots=True, kw_only=True)
class Config:
    name: ClassVar[str] = "pd-morl"

    interpolator: Literal["auto", "identity", "rbf"] = "auto"
    """Projection I(w) of the angle term: "identity" I(w) = w (the paper's continuous "without
    interpolator"), "rbf" fitted on the env's known Pareto front (the paper's discrete setting;
    needs a known front), "auto" = rbf where the env has a known front, identity elsewhere."""

    cosine_shift: tuple[float, ...] = ()
    """Added to Q vectors (and to the front's key solutions) before every cosine; [] = none. The
    official DST code shifts the time objective by +19 (set in pd_morl.toml for dst)."""

    n_envs: int = 10
    """Env copies stepping together (the official 10 worker processes); all their steps count."""

    lr: float = 3e-4
    """Adam learning rate of actor and critic (continuous) or of the Q network (discrete)."""

    gamma: float | None = None
    """Discount; None = 0.995 on continuous tasks, 0.99 on discrete ones (official)."""

    tau: float = 0.005
    """Polyak coefficient of the target networks."""

    batch_size: int | None = None
    """Minibatch size; None = 256 continuous, 32 discrete (official)."""

    hidden: tuple[int, ...] = ()
    """Hidden widths; [] = [400, 400] for the actor and each critic (continuous) or
    [256, 256, 256, 256] for the Q network (discrete; official Fruit Tree: 512, in pd_morl.toml)."""

    buffer_size: int | None = None
    """Replay capacity in transitions, HER copies included; None = 2,000,000 continuous, 10,000
    discrete (official)."""

    num_her: int = 3
    """N_w: relabelled copies stored with every transition after the random phase."""

    random_steps: int | None = None
    """Total env steps of uniform random actions, also the step after which HER copies start;
    None = 100,000 continuous, 640 discrete (official 10,000 / 64 per worker × 10 workers)."""

    learning_starts: int | None = None
    """Buffer transitions (HER copies included) before updates start; None = 2·batch·N_w (official)."""

    updates_per_step: float = 1.0
    """Gradient steps per env step (official: 10 per iteration of 10 transitions = 1)."""

    grid_step: float | None = None
    """Spacing of the d = 2 exploration grid split across the copies; None = 0.001 continuous,
    0.01 discrete (official w_step_size). Its inverse must be an integer."""

    train_prefs: Literal["uniform", "constrained"] = "uniform"
    """Training preferences: "uniform" as above (exploration grid / Dirichlet, HER |N(0, I)|/L1);
    "constrained" draws the behaviour and the HER preferences uniformly from the MORL-FB paper's
    small set Λ_train = {e_1, …, e_d, (1/d)·1} (its constrained-preference experiment)."""

    expl_noise: float = 0.1
    """Continuous exploration noise σ (fraction of the action half-range); paper-tuned 0.15."""

    policy_noise: float = 0.2
    """Target-policy smoothing noise σ (fraction of the half-range); paper-tuned 0.25."""

    noise_clip: float = 0.5
    """Clip of the smoothing noise (fraction of the half-range)."""

    policy_freq: int = 10
    """Critic steps per actor step and target update (official MuJoCo 10, Hopper 20)."""

    actor_angle_coef: float = 10.0
    """c_act: weight of the angle term in the actor loss."""

    max_grad_norm: float | None = 100.0
    """Gradient-norm clip of critic and actor (continuous; the official discrete agent clips
    nothing, so it is not applied there); None disables it."""

    epsilon_start: float = 0.8
    """Discrete ε-greedy: ε at step 0."""

    epsilon_end: float = 0.05
    """Discrete ε-greedy: final ε."""

    epsilon_decay_steps: int | None = 750_000
    """Total env steps of the linear ε decay (official: −1e-5 per worker step from 0.8 over 10
    workers = 750,000 steps to 0.05); None keeps epsilon_start."""

    log_every: int = 1000
    """Env steps between two yielded diagnostics."""

    def __post_init__(self) -> None:
        optional = {k: getattr(self, k) for k in ("batch_size", "buffer_size", "epsilon_decay_steps")}
        starts = {k: getattr(self, k) for k in ("random_steps", "learning_starts")}
        divisions = 1.0 / self.grid_step if self.grid_step else 0.0
        problems = [
            (min(self.n_envs, self.policy_freq, self.log_every) <= 0,
             "n_envs, policy_freq and log_every must be positive"),
            (self.num_her < 0, "num_her must be >= 0"),
            (any(v is not None and v <= 0 for v in optional.values()),
             "batch_size, buffer_size and epsilon_decay_steps must be positive or None"),
            (any(v is not None and v < 0 for v in starts.values()),
             "random_steps and learning_starts must be >= 0 or None"),
            (self.lr <= 0 or not 0.0 < self.tau <= 1.0, "lr must be positive and tau in (0, 1]"),
            (self.gamma is not None and not 0.0 <= self.gamma <= 1.0, "gamma must be in [0, 1]"),
            (self.updates_per_step < 0, "updates_per_step must be >= 0"),
            (min(self.expl_noise, self.policy_noise, self.noise_clip, self.actor_angle_coef) < 0,
             "expl_noise, policy_noise, noise_clip and actor_angle_coef must be >= 0"),
            (self.max_grad_norm is not None and self.max_grad_norm <= 0, "max_grad_norm must be positive or None"),
            (any(h <= 0 for h in self.hidden), "hidden widths must be positive"),
            (self.grid_step is not None and (self.grid_step <= 0 or abs(divisions - round(divisions)) > 1e-6),
             "grid_step must be 1/k for an integer k"),
            (not (0.0 <= self.epsilon_end <= 1.0 and 0.0 <= self.epsilon_start <= 1.0),
             "epsilon_start and epsilon_end must be in [0, 1]"),
        ]
        for bad, message in problems:
            if bad:
                raise ValueError(message)


_BY_KIND: dict[str, dict[str, Any]] = {
    "continuous": {"gamma": 0.995, "batch_size": 256, "hidden": (400, 400), "buffer_size": 2_000_000,
                   "random_steps": 100_000, "grid_step": 0.001},
    "discrete": {"gamma": 0.99, "batch_size": 32, "hidden": (256, 256, 256, 256), "buffer_size": 10_000,
                 "random_steps": 640, "grid_step": 0.01},
}


def resolved(cfg: Config, discrete: bool) -> dict[str, Any]:
    """The effective kind-dependent values: the Config's where set, the official defaults otherwise."""
    base = _BY_KIND["discrete" if discrete else "continuous"]
    out = {key: (getattr(cfg, key) if getattr(cfg, key) not in (None, ()) else value) for key, value in base.items()}
    out["learning_starts"] = (
        2 * out["batch_size"] * cfg.num_her if cfg.learning_starts is None else cfg.learning_starts
    )
    return out


# -- the distinctive pieces, as functions on tensors --------------------------------------------
def angle_deg(q: torch.Tensor, direction: torch.Tensor, shift: torch.Tensor | None = None) -> torch.Tensor:
    """deg(arccos(clamp(cos(direction, q + shift), 0, 0.9999))) over the last axis.

    ``q (..., n, d)``, ``direction (n, d)`` (broadcast), ``shift (d,)`` or None → ``(..., n)``.
    """
    if shift is not None:
        q = q + shift
    cos = F.cosine_similarity(direction.expand_as(q), q, dim=-1)
    return torch.rad2deg(torch.arccos(cos.clamp(0.0, COS_MAX)))


def cosine_weighted_actions(
    q_next: torch.Tensor, pref: torch.Tensor, direction: torch.Tensor, shift: torch.Tensor | None = None
) -> torch.Tensor:
    """a' = argmax_a clamp(cos(w_p, Q̄(s', a) + shift), 0, 0.9999)·wᵀQ̄(s', a) (the scalarisation unshifted).

    ``q_next (n, A, d)``, ``pref (n, d)`` w, ``direction (n, d)`` w_p → ``(n,)`` int64 (first max on ties).
    """
    shifted = q_next if shift is None else q_next + shift
    cos = F.cosine_similarity(direction.unsqueeze(1).expand_as(shifted), shifted, dim=-1).clamp(0.0, COS_MAX)
    return (cos * scalarise(q_next, pref)).argmax(dim=-1)


def exploration_slices(d: int, n_envs: int, grid_step: float) -> list[np.ndarray]:
    """Copy i's exploration preferences: the i-th contiguous slice of the d = 2 integer-lattice grid
    of spacing ``grid_step`` (lexicographic, as ``np.array_split`` of the official sorted grid).
    Empty for d ≥ 3 (Dirichlet(1) instead)."""
    if d != 2:
        return [np.zeros((0, d))] * n_envs
    grid = weights.simplex_grid(2, round(1.0 / grid_step))
    return list(np.array_split(grid, n_envs))


def relabel_prefs(rng: np.random.Generator, d: int, n: int) -> np.ndarray:
    """``n`` HER preferences w' ~ |N(0, I)|/L1 rounded to 3 decimals (official), ``(n, d)`` float32."""
    return np.round(weights.abs_normal(rng, d, n), 3).astype(np.float32)


class RBFDirection:
    """I(w): scipy ``RBFInterpolator`` (linear kernel) from the d + 1 key preferences to the unit
    vectors of their best points on ``front + shift``. Deterministic; rebuilt, never checkpointed.

    Args:
        front: ``(m, d)`` Pareto front of γ-discounted returns.
        shift: ``(d,)`` added to the front before the best points are chosen and normalised.
    """

    def __init__(self, front: np.ndarray, shift: np.ndarray) -> None:
        from scipy.interpolate import RBFInterpolator

        d = front.shape[1]
        self.keys = weights.constrained_set(d)
        points = np.asarray(front, dtype=float) + shift
        best = points[np.argmax(self.keys @ points.T, axis=1)]
        self.values = best / np.linalg.norm(best, axis=1, keepdims=True)
        self._interp = RBFInterpolator(self.keys, self.values, kernel="linear")

    def __call__(self, pref: np.ndarray) -> np.ndarray:
        return self._interp(np.asarray(pref, dtype=float))


class PDMORL:
    """PD-MORL, continuous (MO-TD3-HER) and discrete (MO-DDQN-HER); see the module docstring."""

    Config: ClassVar[type] = Config
    action_kinds: ClassVar[frozenset[str]] = frozenset({"discrete", "continuous"})

    def __init__(self, cfg: Config, env: EnvHandle, *, seeds: SeedBundle, device: str = "cpu") -> None:
        self.cfg = cfg
        self.info = info = env.info
        self.discrete = info.discrete
        self.p = p = resolved(cfg, self.discrete)
        self.device = torch.device(device)
        d = info.reward_dim
        if cfg.cosine_shift and len(cfg.cosine_shift) != d:
            raise ValueError(f"cosine_shift has {len(cfg.cosine_shift)} values, {info.name} has {d} objectives")
        shift = np.asarray(cfg.cosine_shift or np.zeros(d), dtype=np.float64)
        self.shift = torch.as_tensor(shift, dtype=torch.float32, device=self.device) if cfg.cosine_shift else None
        self.interp = self._interpolator(info, cfg, p["gamma"], shift)
        self.envs = SyncEnvs([env.make() for _ in range(cfg.n_envs)], seeds.numpy("env"))
        self._build_networks(info)
        self.buffer = ReplayBuffer(
            p["buffer_size"], (info.obs_dim,), () if self.discrete else (info.action_dim,), d,
            seeds.numpy("buffer"), pref_dim=d, action_dtype=np.int64 if self.discrete else np.float32,
        )
        self.slices = exploration_slices(d, cfg.n_envs, p["grid_step"])
        self.train_set = weights.constrained_set(d) if cfg.train_prefs == "constrained" else None
        self.explore_rng = seeds.numpy("explore")
        self.pref_rng = seeds.numpy("prefs")
        self.her_rng = seeds.numpy("her")
        self.update_gen = seeds.torch("update", device=self.device)
        self.prefs = np.zeros((cfg.n_envs, d), dtype=np.float32)
        self.steps = 0
        self.updates = 0
        self.pending = 0
        self.update_credit = 0.0
        self.log_due = False
        self.means = RunningMeans()

    @staticmethod
    def _interpolator(info: EnvInfo, cfg: Config, gamma: float, shift: np.ndarray) -> RBFDirection | None:
        kind = cfg.interpolator
        if kind == "auto":
            kind = "rbf" if info.known_front is not None else "identity"
        if kind == "identity":
            return None
        if info.known_front is None:
            raise ValueError(f"interpolator = 'rbf' needs a known Pareto front; {info.name} has none "
                             "(use interpolator = 'identity')")
        return RBFDirection(info.known_front(gamma), shift)

    def _build_networks(self, info: EnvInfo) -> None:
        # Network init uses the global torch RNG, seeded by the runner right before construction.
        cfg, d, hidden = self.cfg, info.reward_dim, self.p["hidden"]
        if self.discrete:
            self.q = xavier_normal_init_(VectorQNetwork(info.obs_dim, info.action_dim, d, hidden)).to(self.device)
            self.q_target = copy.deepcopy(self.q).requires_grad_(False)
            self.opt = torch.optim.Adam(self.q.parameters(), lr=cfg.lr, fused=True)
            return
        m = info.action_dim
        self.actor = td3.DeterministicActor(info.obs_dim, d, m, hidden, info.action_low, info.action_high,
                                            init="xavier").to(self.device)
        self.critic = xavier_normal_init_(td3.VectorCritic(info.obs_dim, m, d, d, hidden, 2)).to(self.device)
        self.actor_target = copy.deepcopy(self.actor).requires_grad_(False)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.lr, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.lr, fused=True)

    # -- the projected preference ---------------------------------------------------------------
    def direction(self, pref: torch.Tensor) -> torch.Tensor:
        """w_p = I(w), ``(n, d)``: w itself (identity) or the RBF interpolator's output."""
        if self.interp is None:
            return pref
        out = self.interp(pref.detach().cpu().numpy())
        return torch.as_tensor(out, dtype=pref.dtype, device=pref.device)

    # -- continuous: MO-TD3-HER ----------------------------------------------------------------------
    def critic_objective(self, batch: Transitions) -> tuple[torch.Tensor, dict[str, float]]:
        """Σ_k [SmoothL1(Q_k, y) + mean θ_k] with y the vector TD3 target; and its parts."""
        cfg = self.cfg
        obs, action, reward, next_obs, terminated, pref = batch
        y = td3.td3_target(self.actor_target, self.critic_target, reward, next_obs, terminated, pref,
                           gamma=self.p["gamma"], noise_std=cfg.policy_noise, noise_clip=cfg.noise_clip,
                           generator=self.update_gen)
        q = self.critic(obs, action, pref)
        angle = angle_deg(q, self.direction(pref), self.shift)
        td = td3.critic_loss(q, y, "smooth_l1")
        loss = td + angle.mean(dim=-1).sum()
        return loss, {"train/critic_td": float(td.item()), "train/angle_deg": float(angle.mean().item())}

    def actor_objective(self, obs: torch.Tensor, pref: torch.Tensor) -> torch.Tensor:
        """−mean wᵀQ_1(s, π(s, w), w) + c_act·mean θ_1."""
        q1 = self.critic(obs, self.actor(obs, pref), pref)[0]
        angle = angle_deg(q1, self.direction(pref), self.shift)
        return td3.actor_loss(q1, pref) + self.cfg.actor_angle_coef * angle.mean()

    def _clip(self, module: torch.nn.Module) -> None:
        if self.cfg.max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(module.parameters(), self.cfg.max_grad_norm)

    def update_continuous(self, batch: Transitions) -> dict[str, float]:
        """One critic step; every ``policy_freq``-th, one actor step and the Polyak updates."""
        loss_q, diag = self.critic_objective(batch)
        self.critic_opt.zero_grad(set_to_none=True)
        loss_q.backward()
        self._clip(self.critic)
        self.critic_opt.step()
        self.updates += 1
        diag["train/critic_loss"] = float(loss_q.item())
        if self.updates % self.cfg.policy_freq == 0:
            with frozen(self.critic):
                loss_pi = self.actor_objective(batch.obs, batch.pref)
            self.actor_opt.zero_grad(set_to_none=True)
            loss_pi.backward()
            self._clip(self.actor)
            self.actor_opt.step()
            td3.soft_update_all(self.cfg.tau, (self.critic_target, self.critic), (self.actor_target, self.actor))
            diag["train/actor_loss"] = float(loss_pi.item())
        return diag

    # -- discrete: MO-DDQN-HER ----------------------------------------------------------------------
    @torch.no_grad()
    def discrete_target(self, reward: torch.Tensor, next_obs: torch.Tensor, terminated: torch.Tensor,
                        pref: torch.Tensor) -> torch.Tensor:
        """y = r + γ(1 − terminated)·Q̄(s', a', w) with a' the target net's cosine-weighted action."""
        q_next = self.q_target(next_obs, pref)
        best = cosine_weighted_actions(q_next, pref, self.direction(pref), self.shift)
        return td_target(reward, terminated, gather_actions(q_next, best), self.p["gamma"])

    def discrete_loss(self, batch: Transitions) -> torch.Tensor:
        """SmoothL1(Q(s, a, w), y)."""
        obs, action, reward, next_obs, terminated, pref = batch
        y = self.discrete_target(reward, next_obs, terminated, pref)
        return F.smooth_l1_loss(gather_actions(self.q(obs, pref), action), y)

    def update_discrete(self, batch: Transitions) -> dict[str, float]:
        """One gradient step and one Polyak step."""
        loss = self.discrete_loss(batch)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        soft_update_(self.q_target, self.q, self.cfg.tau)
        self.updates += 1
        return {"train/loss": float(loss.item())}

    # -- acting and collecting -----------------------------------------------------------------------
    def epsilon(self) -> float:
        cfg = self.cfg
        return linear_schedule(cfg.epsilon_start, cfg.epsilon_end, cfg.epsilon_decay_steps, self.steps)

    def _episode_pref(self, i: int) -> np.ndarray:
        if self.cfg.train_prefs == "constrained":
            return weights.sample_from_set(self.pref_rng, self.train_set, 1)[0].astype(np.float32)
        part = self.slices[i]
        if len(part):
            w = part[self.pref_rng.integers(len(part))]
        else:
            w = weights.dirichlet(self.pref_rng, self.info.reward_dim, 1)[0]
        return np.round(w, 3).astype(np.float32)

    @torch.no_grad()
    def _behaviour(self, obs: np.ndarray, pref: np.ndarray) -> np.ndarray:
        k = len(obs)
        random_rows = self.steps + np.arange(k) < self.p["random_steps"]
        info = self.info
        if self.discrete:
            uniform = self.explore_rng.integers(0, info.action_dim, size=k)
            if random_rows.all():
                return uniform
            o, w = torch.as_tensor(obs, device=self.device), torch.as_tensor(pref, device=self.device)
            greedy = greedy_actions(self.q(o, w), w).cpu().numpy()
            chosen = epsilon_greedy(greedy, info.action_dim, self.epsilon(), self.explore_rng)
            return np.where(random_rows, uniform, chosen)
        low, high = info.action_low, info.action_high
        uniform = self.explore_rng.uniform(low, high, size=(k, info.action_dim)).astype(np.float32)
        if random_rows.all():
            return uniform
        o, w = torch.as_tensor(obs, device=self.device), torch.as_tensor(pref, device=self.device)
        mean = self.actor(o, w).cpu().numpy()
        noise = self.explore_rng.normal(0.0, 1.0, size=mean.shape) * self.cfg.expl_noise * (high - low) / 2.0
        noisy = np.clip(mean + noise, low, high).astype(np.float32)
        return np.where(random_rows[:, None], uniform, noisy)

    def _store(self, out: Any, action: np.ndarray, pref: np.ndarray) -> None:
        """Each transition with its behaviour preference, then (after the random phase) N_w relabelled copies."""
        cfg, d = self.cfg, self.info.reward_dim
        with_copies = self.steps + np.arange(len(action)) + 1 > self.p["random_steps"]
        reps = np.where(with_copies, 1 + cfg.num_her, 1)
        rows = np.repeat(np.arange(len(action)), reps)
        prefs = pref[rows].copy()
        first = np.concatenate(([0], np.cumsum(reps)[:-1]))
        for i in np.flatnonzero(with_copies & (cfg.num_her > 0)):
            prefs[first[i] + 1:first[i] + 1 + cfg.num_her] = (
                relabel_prefs(self.her_rng, d, cfg.num_her) if self.train_set is None
                else weights.sample_from_set(self.her_rng, self.train_set, cfg.num_her))
        self.buffer.add(out.obs[rows], action[rows], out.reward[rows], out.next_obs[rows],
                        out.terminated[rows].astype(np.float32), prefs)

    def _collect(self, until_env_step: int) -> None:
        obs, fresh = self.envs.observe()
        for i in np.flatnonzero(fresh):
            self.prefs[i] = self._episode_pref(int(i))
        k = min(self.cfg.n_envs, until_env_step - self.steps)
        action = self._behaviour(obs[:k], self.prefs[:k])
        out = self.envs.step(action)
        self._store(out, action, self.prefs[:k])
        before, self.steps = self.steps, self.steps + k
        if len(self.buffer) >= self.p["learning_starts"]:
            self.update_credit += k * self.cfg.updates_per_step
            n = math.floor(self.update_credit + 1e-9)
            self.update_credit -= n
            self.pending += n
        log = self.cfg.log_every
        self.log_due = self.log_due or self.steps // log > before // log or self.steps == until_env_step

    def _learn(self) -> None:
        batch = self.buffer.sample(self.p["batch_size"]).to_torch(self.device)
        diag = self.update_discrete(batch) if self.discrete else self.update_continuous(batch)
        self.means.add(diag)

    def _diagnostics(self) -> dict[str, float]:
        out = {"train/episodes": float(self.envs.episodes), "train/updates": float(self.updates),
               "train/buffer_size": float(len(self.buffer))}
        if self.discrete:
            out["train/epsilon"] = self.epsilon()
        out.update(self.means.pop())
        return out

    def _safe_point(self) -> dict[str, float]:
        if self.pending == 0 and self.log_due:
            self.log_due = False
            return self._diagnostics()
        return {}

    @property
    def warmup_steps(self) -> int:
        """Env steps before the first update: until the buffer holds ``learning_starts`` transitions
        (one per step in the random phase, 1 + N_w after it), in whole collections of ``n_envs``."""
        need, random = self.p["learning_starts"], self.p["random_steps"]
        steps = need if need <= random else random + math.ceil((need - random) / (1 + self.cfg.num_her))
        return int(math.ceil(steps / self.cfg.n_envs) * self.cfg.n_envs)

    def train(self, until_env_step: int) -> Iterator[dict[str, float]]:
        """Collect ``n_envs`` transitions at a time (fewer at the end), then their gradient steps;
        yields after every gradient step (or collection without one), diagnostics every ``log_every``."""
        while True:
            while self.pending > 0:
                self._learn()
                self.pending -= 1
                yield self._safe_point()
            if self.steps >= until_env_step:
                return
            self._collect(until_env_step)
            if self.pending == 0:
                yield self._safe_point()

    # -- protocol -------------------------------------------------------------------------------------
    @torch.no_grad()
    def act(self, obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        """π(s, λ) (continuous) or argmax_a λᵀQ(s, a, λ) (discrete); touches no random stream."""
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(len(obs), -1), device=self.device)
        w = torch.as_tensor(np.asarray(prefs, dtype=np.float32), device=self.device)
        if self.discrete:
            return greedy_actions(self.q(o, w), w).cpu().numpy()
        return self.actor(o, w).cpu().numpy()

    _RNGS = ("explore_rng", "pref_rng", "her_rng", "update_gen")

    def _modules(self) -> dict[str, Any]:
        if self.discrete:
            return {"q": self.q, "q_target": self.q_target, "opt": self.opt}
        return {"actor": self.actor, "critic": self.critic, "actor_target": self.actor_target,
                "critic_target": self.critic_target, "actor_opt": self.actor_opt, "critic_opt": self.critic_opt}

    def state_dict(self) -> dict[str, Any]:
        """A snapshot (copies, not views) of everything training depends on."""
        state = {"steps": self.steps, "updates": self.updates, "pending": self.pending,
                 "update_credit": self.update_credit, "log_due": self.log_due, "prefs": self.prefs,
                 "means": {"sums": self.means.sums, "counts": self.means.counts},
                 **module_states(self._modules()), "envs": self.envs.get_state(),
                 **generator_states(self, self._RNGS)}
        return copy.deepcopy(state) | {"buffer": self.buffer.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.steps = int(state["steps"])
        self.updates = int(state["updates"])
        self.pending = int(state["pending"])
        self.update_credit = float(state["update_credit"])
        self.log_due = bool(state["log_due"])
        self.prefs = np.asarray(state["prefs"], dtype=np.float32).copy()
        self.means.sums = {k: float(v) for k, v in state["means"]["sums"].items()}
        self.means.counts = {k: int(v) for k, v in state["means"]["counts"].items()}
        load_module_states(self._modules(), state)
        self.buffer.load_state_dict(state["buffer"])
        self.envs.set_state(state["envs"])
        restore_generators(self, {k: state[k] for k in self._RNGS})
