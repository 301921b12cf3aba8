"""``q-pensieve``: Q-Pensieve (Hung, Hsieh, Chiang & Hsieh, "Q-Pensieve: Boosting Sample Efficiency of
Multi-Objective RL Through Memory Sharing of Q-Snapshots", ICLR 2023).

A preference-conditioned multi-objective SAC whose policy improvement maximises over a **set of Q
functions** (the current critic and a FIFO "Q replay buffer" of critic snapshots) and a **set of
preferences**. Per gradient step, with one preference ω (U(0, 1)^d normalised) for the whole batch
and the preference set W = {ω} ∪ {set_size − 1 fresh draws}:

- target  y = r + γ(1 − terminated)·[Q̄_{k*}(s', a', ω) − α·log π(a' | s', ω)], a' ~ π(·|s', ω),
  k* = argmin_k ωᵀQ̄_k (the whole vector of the twin whose scalarised value is smaller), the
  entropy term on every objective;
- critic  Σ_k mean_batch[Σ_i ω_i (Q_{k,i}(s, a, ω) − y_i)²] (:func:`weighted_critic_loss`);
- actor   mean_s min_{c, ω'} [α·log π(a | s, ω) − min_k ωᵀQ^c_k(s, a, ω')], a ~ π(·|s, ω)
  reparameterised, c over the current critic and the snapshots, ω' over W — the ω-scalarised
  value is **maximised over snapshots × preferences** (:func:`pensieve_actor_loss`);
- α auto-tuned towards the target entropy −|A| (log α starts at 0);
- Polyak τ = 0.005 on the target critic and, every ``snapshot_every`` learning steps once more than
  ``snapshot_after`` have been taken, a deep copy of the critic into the FIFO of
  ``snapshot_capacity`` snapshots (:class:`CriticSnapshots`), both at the start of the step.

Behaviour: one preference per episode from the same sampler, uniform random actions for the first
``learning_starts`` steps, then a ~ π(·|s, ω). Evaluation acts with tanh(mean) scaled to the bounds.

The actor step evaluates (1 + snapshots)·set_size twin critics, 20 with the paper's values, the
method's main cost. ``actor_eval = "batched"`` (default) stacks the weights of every twin of every
critic in a :class:`morlbench.core.stacked.StackedMLP` and evaluates all of them at all preferences in
one call per layer; ``"loop"`` is the official double loop. Both give the same loss
(``tests/unit/test_q_pensieve.py``); ``benchmarks/q_pensieve_actor.py`` times them. On one CPU thread
the work is the same matrix products either way: the batched step was ~1.2-1.3x faster at the
``cpu`` preset's sizes and ~1.3x slower at the paper's 256x256 / batch 256, where its larger
temporaries are freshly page-faulted in every step under glibc's default malloc (with
``MALLOC_MMAP_THRESHOLD_`` raised it was ~1.2x faster at both sizes); ``--set actor_eval=loop``
selects the loop. The batching is aimed at GPUs, where the loop launches hundreds of small kernels per
step (not measured here).

Defaults are the official code's (``NYCU-RL-Bandits-Lab/Q-Pensieve``, ``main.py`` / ``agent.py``:
Adam, batch 256, 256×256 ReLU networks with xavier-uniform init, buffer 1e6, γ 0.99, τ 0.005, one
update per step after 10,000 random steps, snapshots every 1,000 learning steps after 20,000) with
the MORL-FB paper's tuned values (``tab:qp_tuning``: learning rate 1e-4, Q replay buffer 4,
preference set 4).

Deviations from the official code, and why:

- **Action scale and bias.** The official actor outputs tanh(u) ∈ [−1, 1] on every env and relies on
  MuJoCo clipping the control (Humanoid's range is ±0.4, so most of the squashed range is clipped away
  while the energy cost is computed on the unclipped action). Here the action is tanh(u)·scale + bias,
  always inside the env's bounds. The entropy (in the target, the actor loss and the α loss) is still
  measured on the [−1, 1] tanh output, as the official code measures it, so the target entropy −|A|
  means the same on every env: log π here = log-density of the scaled action + Σ log scale (zero for
  envs with [−1, 1] bounds).
- **Snapshot parameters are frozen.** The official snapshots are deep copies that keep
  ``requires_grad`` and accumulate gradients from every actor step without ever being stepped;
  here they never require gradients (the gradient with respect to the action is unchanged).
- **Both losses at the pre-step parameters.** The official step forms the critic and actor losses
  first, then steps Q1 and Q2, then back-propagates the actor loss through the current critic the Q
  steps have just changed in place: under a PyTorch whose optimisers write ``.data`` (≤ 1.4) that
  backward combines the old forward pass with the new weights, and current PyTorch refuses it as an
  in-place modification of a saved tensor. Here every gradient is taken at the parameters the losses
  were formed with, then critic, actor and α are stepped.
- One Adam over both twins instead of one per twin: each twin's loss depends only on its own
  parameters and Adam is per parameter, so the updates are the same.
- log π uses the stable form of the tanh correction (``core/sac.py::squashed_log_prob``) instead of
  log(1 − tanh²u + 1e-6); identical away from saturation.
- Initialisation: xavier-uniform as the official code, but mean and log-std are two output layers
  (the core actor) rather than one layer of width 2|A| split in half, so their xavier bound uses
  fan-out |A| instead of 2|A| (for |A| ≤ 17 at most 3 % larger at width 256, 6 % at width 128).
- Twin ties in the target (ωᵀQ̄_1 = ωᵀQ̄_2, a measure-zero event) pick the first twin; the official
  code picks the second.
- Replay is the shared ring buffer (uniform with replacement, as the official one); it stores
  ``terminated``, never time-limit truncation (the official code masks the time limit the same way).
  The behaviour preference is not stored: the official learner never reads it.
- The env's reward definitions are the suite's (the official repository ships its own envs with
  other rewards, e.g. its Hopper's jump objective); ``update_every`` / ``gradient_updates`` allow
  fewer updates per step for the ``cpu`` preset (defaults: one per step, as official).
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
import torch
from torch import nn

from morlbench.core import weights
from morlbench.core.buffers import ReplayBuffer
from morlbench.core.nets import load_module_states, module_states, soft_update_
from morlbench.core.protocol import EnvHandle
from morlbench.core.sac import TanhGaussianActor, VectorCritic, frozen, soft_target, twin_reduce
from morlbench.core.seeding import SeedBundle, generator_states, restore_generators
from morlbench.core.stacked import StackedMLP


@dataclass(frozen=True, slots=True, kw_only=True)
class Config:
    name: ClassVar[str] = "q-pensieve"

    lr: float = 1e-4
    """Adam learning rate of actor, critics and α (MORL-FB paper tab:qp_tuning; the official default is 3e-4)."""

    snapshot_capacity: int = 4
    """Size of the Q replay buffer, the FIFO of critic snapshots (official buf_num; tab:qp_tuning: 4). 0: none."""

    pref_set_size: int = 4
    """Size of the preference set W = {ω} ∪ {size − 1 fresh draws} of the actor step (official
    prefer / set_num; tab:qp_tuning: 4). 1: ω only."""

    snapshot_every: int = 1000
    """Learning steps between two critic snapshots (official q_freq)."""

    snapshot_after: int = 20000
    """Snapshots are taken only once more than this many learning steps have been taken (official 20000)."""

    pref_sampler: Literal["uniform", "dirichlet", "constrained"] = "uniform"
    """Training preferences (behaviour, one per episode, and the learner's ω and W): "uniform" is the
    official U(0, 1)^d / sum (biased to the centre of the simplex), "dirichlet" uniform Dirichlet(1),
    "constrained" uniform over the MORL-FB paper's small set Λ_train = {e_1, …, e_d, (1/d)·1} (its
    constrained-preference experiment; not in the official code)."""

    autotune_alpha: bool = True
    """Tune the entropy temperature α towards target_entropy (official entropy_tuning); log α starts at 0."""

    alpha: float = 0.2
    """Fixed entropy temperature when autotune_alpha is false (official ent_coef)."""

    target_entropy: float | None = None
    """Target entropy of the α tuning, measured on the [-1, 1] tanh output; None: −|A| (official)."""

    gamma: float = 0.99
    """Discount factor."""

    tau: float = 0.005
    """Polyak coefficient of the target critic, applied at the start of every learning step."""

    batch_size: int = 256
    """Minibatch size."""

    hidden: tuple[int, ...] = (256, 256)
    """Hidden widths of the actor and of each critic."""

    buffer_size: int = 1_000_000
    """Replay capacity (transitions)."""

    learning_starts: int = 10000
    """Uniform-random env steps before acting with π and updating (official start_steps)."""

    update_every: int = 1
    """Env steps between two rounds of updates (1: every step)."""

    gradient_updates: int = 1
    """Gradient updates per round (official updates_per_step)."""

    actor_eval: Literal["batched", "loop"] = "batched"
    """How the actor step evaluates the critics × preferences: "batched" (stacked weights, one call
    per layer) or "loop" (one call per critic and preference, as the official code). Same loss."""

    log_every: int = 500
    """Env steps between two yielded diagnostics."""

    def __post_init__(self) -> None:
        positive = ("pref_set_size", "snapshot_every", "batch_size", "buffer_size", "update_every",
                    "gradient_updates", "log_every")
        for key in positive:
            if getattr(self, key) <= 0:
                raise ValueError(f"{key} must be positive")
        for key in ("snapshot_capacity", "snapshot_after", "learning_starts"):
            if getattr(self, key) < 0:
                raise ValueError(f"{key} must be >= 0")
        if self.buffer_size <= self.batch_size:
            raise ValueError("buffer_size must exceed batch_size (updates need more transitions than a batch)")
        if self.alpha < 0:
            raise ValueError("alpha must be >= 0")
        if self.lr <= 0:
            raise ValueError("lr must be positive")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError("gamma must be in [0, 1]")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError("tau must be in (0, 1]")
        if not self.hidden or any(h <= 0 for h in self.hidden):
            raise ValueError("hidden must be a non-empty list of positive widths")


# -- losses ------------------------------------------------------------------------------------


def weighted_critic_loss(q: torch.Tensor, y: torch.Tensor, omega: torch.Tensor) -> torch.Tensor:
    """Σ_k mean_n[Σ_i ω_i (Q_{k,i} − y_i)²]: ``q (K, n, d)``, ``y (n, d)``, ``omega (d,)``."""
    return ((q - y.unsqueeze(0)).pow(2) @ omega).mean(dim=1).sum()


def pensieve_actor_loss(
    q: torch.Tensor, log_prob: torch.Tensor, omega: torch.Tensor, alpha: float
) -> tuple[torch.Tensor, torch.Tensor]:
    """mean_n min_{c, w} [α·log π_n − min_k ωᵀQ_{c,k,w,n}], the max over critics and preferences.

    Args:
        q: ``(C, K, W, n, d)``: critic ``c`` (0 the current one), twin ``k``, the critic evaluated at
            preference ``W[w]``, batch row ``n``.
        log_prob: ``(n,)`` log π(a | s, ω) of the sampled actions.
        omega: ``(d,)`` the batch's preference, which scalarises every value.
        alpha: entropy temperature.

    Returns:
        ``(loss, best)`` with ``best (n,)`` the flat index ``c·W + w`` of the maximising pair per row.
    """
    value = torch.einsum("ckwnd,d->ckwn", q, omega).min(dim=1).values
    best = value.flatten(0, 1).max(dim=0)
    return torch.mean(alpha * log_prob - best.values), best.indices


def alpha_loss(log_alpha: torch.Tensor, log_prob: torch.Tensor, target_entropy: float) -> torch.Tensor:
    """−mean[log α·(H̄ − H)] with H = −log π (detached): α grows while the entropy is below the target H̄."""
    return -(log_alpha * (target_entropy + log_prob.detach())).mean()


def _xavier_(module: nn.Module) -> nn.Module:
    """Xavier-uniform weights and zero biases on every Linear (the official initialiser)."""
    for m in module.modules():
        if isinstance(m, nn.Linear):
            nn.init.xavier_uniform_(m.weight)
            nn.init.zeros_(m.bias)
    return module


class CriticSnapshots:
    """The Q replay buffer: at most ``capacity`` frozen deep copies of the critic, first in first out.

    Slots fill in order; once full, a push overwrites the oldest slot (a ring, as the official
    ``QMemory``). ``slots`` is in slot order, :meth:`ordered` oldest first.
    """

    def __init__(self, capacity: int) -> None:
        self.capacity = int(capacity)
        self.slots: list[VectorCritic] = []
        self.ptr = 0  # next slot to write once full

    def __len__(self) -> int:
        return len(self.slots)

    def push(self, critic: VectorCritic) -> int:
        """Store a frozen copy of ``critic``; returns the slot written (-1 when capacity is 0)."""
        if self.capacity == 0:
            return -1
        snap = copy.deepcopy(critic).requires_grad_(False)
        slot = self.ptr if len(self.slots) == self.capacity else len(self.slots)
        if slot == len(self.slots):
            self.slots.append(snap)
        else:
            self.slots[slot] = snap
        self.ptr = (slot + 1) % self.capacity
        return slot

    def ordered(self) -> list[VectorCritic]:
        """Snapshots oldest first."""
        if len(self.slots) < self.capacity:
            return list(self.slots)
        return self.slots[self.ptr:] + self.slots[: self.ptr]

    def state_dict(self) -> dict[str, Any]:
        return {"ptr": self.ptr, "nets": [s.state_dict() for s in self.slots]}

    def load_state_dict(self, state: dict[str, Any], template: VectorCritic) -> None:
        self.slots = []
        for net in state["nets"]:
            snap = copy.deepcopy(template).requires_grad_(False)
            snap.load_state_dict(net)
            self.slots.append(snap)
        self.ptr = int(state["ptr"])


class QPensieve:
    """Preference-conditioned MO-SAC with a Q-snapshot buffer and a preference set; see the module docstring."""

    Config: ClassVar[type] = Config
    action_kinds: ClassVar[frozenset[str]] = frozenset({"continuous"})

    def __init__(self, cfg: Config, env: EnvHandle, *, seeds: SeedBundle, device: str = "cpu") -> None:
        self.cfg = cfg
        self.info = info = env.info
        self.device = torch.device(device)
        self.env = env.make()
        d, m = info.reward_dim, info.action_dim
        self.low = np.asarray(info.action_low, dtype=np.float32)
        self.high = np.asarray(info.action_high, dtype=np.float32)
        # Network init uses the global torch RNG, seeded by the runner right before construction.
        self.actor = _xavier_(TanhGaussianActor(info.obs_dim, d, m, cfg.hidden, self.low, self.high)).to(self.device)
        self.critic = _xavier_(VectorCritic(info.obs_dim, m, d, d, cfg.hidden, 2)).to(self.device)
        self.critic_target = copy.deepcopy(self.critic).requires_grad_(False)
        self.snapshots = CriticSnapshots(cfg.snapshot_capacity)
        self.n_twins = len(self.critic.nets)
        self.stack: StackedMLP | None = None
        if cfg.actor_eval == "batched":
            self.stack = StackedMLP(self.critic.nets[0], self.n_twins * (1 + cfg.snapshot_capacity))
        #: Σ log scale: log π of the [-1, 1] tanh output = log π of the scaled action + this.
        self.log_scale = float(self.actor.scale.log().sum())
        self.target_entropy = float(-m if cfg.target_entropy is None else cfg.target_entropy)
        self.log_alpha = torch.zeros(1, device=self.device, requires_grad=True)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=cfg.lr, fused=True)
        self.critic_opt = torch.optim.Adam(self.critic.parameters(), lr=cfg.lr, fused=True)
        self.alpha_opt = torch.optim.Adam([self.log_alpha], lr=cfg.lr, fused=True)
        self.buffer = ReplayBuffer(cfg.buffer_size, (info.obs_dim,), (m,), d, seeds.numpy("buffer"))
        self.reset_rng = seeds.numpy("env")
        self.explore_rng = seeds.numpy("explore")
        self.pref_rng = seeds.numpy("prefs")
        self.update_pref_rng = seeds.numpy("update-prefs")
        self.act_gen = seeds.torch("explore-action", device=self.device)
        self.update_gen = seeds.torch("update", device=self.device)
        self.obs: np.ndarray | None = None
        self.episode_pref: np.ndarray | None = None
        self.steps = 0
        self.episodes = 0
        self.updates = 0
        self.pending = 0  # updates still due at the current env step (resumable mid-round)
        # sums of critic loss, actor loss, log π, α, max from the current critic, max at ω; count
        self._window = np.zeros(7)

    @property
    def warmup_steps(self) -> int:
        """Uniform-random env steps before the first update (the harness labels them warm-up)."""
        return int(self.cfg.learning_starts)

    @property
    def alpha(self) -> float:
        return float(self.log_alpha.detach().exp()) if self.cfg.autotune_alpha else self.cfg.alpha

    # -- learning ------------------------------------------------------------------------
    def _draw_prefs(self, rng: np.random.Generator, n: int) -> np.ndarray:
        d = self.info.reward_dim
        if self.cfg.pref_sampler == "uniform":
            return weights.uniform_normalised(rng, d, n).astype(np.float32)
        if self.cfg.pref_sampler == "constrained":
            return weights.sample_from_set(rng, weights.constrained_set(d), n).astype(np.float32)
        return weights.dirichlet(rng, d, n).astype(np.float32)

    def update_prefs(self) -> tuple[torch.Tensor, torch.Tensor]:
        """``(ω (d,), W (set_size, d))`` for one learning step; ``W[0]`` is ω."""
        prefset = torch.as_tensor(self._draw_prefs(self.update_pref_rng, self.cfg.pref_set_size), device=self.device)
        return prefset[0], prefset

    def critic_loss(self, batch: Any, omega: torch.Tensor, alpha: float) -> torch.Tensor:
        """The ω-weighted TD loss of both twins at preference ``omega (d,)`` for every row."""
        obs, action, reward, next_obs, terminated = batch[:5]
        pref = omega.expand(obs.shape[0], -1)
        with torch.no_grad():
            next_action, next_log_prob = self.actor.sample(next_obs, pref, self.update_gen)
            next_q = twin_reduce(self.critic_target(next_obs, next_action, pref), "scalarised", pref)
            y = soft_target(reward, terminated, next_q, next_log_prob + self.log_scale, self.cfg.gamma, alpha)
        return weighted_critic_loss(self.critic(obs, action, pref), y, omega)

    def critic_set_values(self, obs: torch.Tensor, action: torch.Tensor, prefset: torch.Tensor) -> torch.Tensor:
        """Q^c_k(s, a, ω') of the current critic (c = 0) and the snapshots (slot order) at every ω' ∈ W.

        Returns ``(C, K, W, n, d)``, differentiable with respect to ``action`` only.
        """
        n, (w, d) = obs.shape[0], prefset.shape
        critics = [self.critic, *self.snapshots.slots]
        if self.stack is not None:
            x = torch.cat([obs.repeat(w, 1), action.repeat(w, 1), prefset.repeat_interleave(n, dim=0)], dim=-1)
            self.stack.load_many_(0, self.critic.nets)
            out = self.stack(x, count=self.n_twins * len(critics))
            return out.reshape(len(critics), self.n_twins, w, n, d)
        with frozen(self.critic):
            return torch.stack([
                torch.stack([c(obs, action, p.expand(n, -1)) for p in prefset], dim=1) for c in critics
            ])

    def actor_loss(
        self, obs: torch.Tensor, omega: torch.Tensor, prefset: torch.Tensor, alpha: float
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """``(loss, log π (n,), best (n,))`` of the actor step: a ~ π(·|s, ω), max over critics × W."""
        pref = omega.expand(obs.shape[0], -1)
        action, log_prob = self.actor.sample(obs, pref, self.update_gen)
        log_prob = log_prob + self.log_scale
        loss, best = pensieve_actor_loss(self.critic_set_values(obs, action, prefset), log_prob, omega, alpha)
        return loss, log_prob, best

    def take_snapshot(self) -> None:
        """Push a frozen copy of the critic into the FIFO (and its twins into the stacked slots)."""
        slot = self.snapshots.push(self.critic)
        if self.stack is not None and slot >= 0:
            self.stack.load_many_(self.n_twins * (1 + slot), self.snapshots.slots[slot].nets)

    def update(self, batch: Any) -> dict[str, float]:
        """One learning step: Polyak and snapshot, both losses at the current parameters, then the steps."""
        cfg = self.cfg
        self.updates += 1
        soft_update_(self.critic_target, self.critic, cfg.tau)
        if self.updates > cfg.snapshot_after and self.updates % cfg.snapshot_every == 0:
            self.take_snapshot()
        omega, prefset = self.update_prefs()
        alpha = self.alpha
        loss_q = self.critic_loss(batch, omega, alpha)
        loss_pi, log_prob, best = self.actor_loss(batch.obs, omega, prefset, alpha)
        for opt in (self.critic_opt, self.actor_opt, self.alpha_opt):
            opt.zero_grad(set_to_none=True)
        loss_q.backward()
        loss_pi.backward()
        if cfg.autotune_alpha:
            # The official α loss reads the entropy of a fresh sample of the same (pre-step) policy.
            with torch.no_grad():
                pref = omega.expand(batch.obs.shape[0], -1)
                log_prob_alpha = self.actor.sample(batch.obs, pref, self.update_gen)[1] + self.log_scale
            alpha_loss(self.log_alpha, log_prob_alpha, self.target_entropy).backward()
        self.critic_opt.step()
        self.actor_opt.step()
        if cfg.autotune_alpha:
            self.alpha_opt.step()
        n_w = prefset.shape[0]
        return {
            "train/critic_loss": float(loss_q.item()),
            "train/actor_loss": float(loss_pi.item()),
            "train/log_prob": float(log_prob.detach().mean().item()),
            "train/alpha": alpha,
            "train/max_from_current": float((best < n_w).float().mean().item()),
            "train/max_at_omega": float((best % n_w == 0).float().mean().item()),
        }

    # -- acting and the training loop ------------------------------------------------------
    @torch.no_grad()
    def _behaviour_action(self, obs: np.ndarray, pref: np.ndarray) -> np.ndarray:
        if self.steps < self.cfg.learning_starts:
            return self.explore_rng.uniform(self.low, self.high).astype(np.float32)
        o = torch.as_tensor(obs, device=self.device).unsqueeze(0)
        w = torch.as_tensor(pref, device=self.device).unsqueeze(0)
        return self.actor.sample(o, w, self.act_gen)[0][0].cpu().numpy()

    def _record(self, diag: dict[str, float]) -> None:
        keys = ("critic_loss", "actor_loss", "log_prob", "alpha", "max_from_current", "max_at_omega")
        self._window[:6] += [diag[f"train/{k}"] for k in keys]
        self._window[6] += 1.0

    def _log_point(self, until_env_step: int) -> dict[str, float]:
        """The averaged diagnostics every ``log_every`` steps (and at ``until_env_step``), else ``{}``."""
        if self.steps % self.cfg.log_every and self.steps != until_env_step:
            return {}
        out = {
            "train/episodes": float(self.episodes),
            "train/updates": float(self.updates),
            "train/buffer_size": float(len(self.buffer)),
            "train/snapshots": float(len(self.snapshots)),
        }
        count = self._window[6]
        if count > 0:
            crit, act, logp, alpha, current, own = (float(v) for v in self._window[:6] / count)
            out.update({"train/critic_loss": crit, "train/actor_loss": act, "train/entropy": -logp,
                        "train/alpha": alpha, "train/max_from_current": current, "train/max_at_omega": own})
        self._window[:] = 0.0
        return out

    def train(self, until_env_step: int) -> Iterator[dict[str, float]]:
        """Step the env to ``until_env_step``; yields after every update (or env step without one)."""
        cfg = self.cfg
        while True:
            if self.pending > 0:
                batch = self.buffer.sample(cfg.batch_size).to_torch(self.device)
                self._record(self.update(batch))
                self.pending -= 1
                yield {} if self.pending else self._log_point(until_env_step)
                continue
            if self.steps >= until_env_step:
                return
            if self.obs is None:
                obs, _ = self.env.reset(seed=int(self.reset_rng.integers(2**31)))
                self.obs = np.asarray(obs, dtype=np.float32).reshape(-1)
                self.episode_pref = self._draw_prefs(self.pref_rng, 1)[0]
            action = self._behaviour_action(self.obs, self.episode_pref)
            next_obs, reward, terminated, truncated, _ = self.env.step(action)
            next_obs = np.asarray(next_obs, dtype=np.float32).reshape(-1)
            self.buffer.add(self.obs, action, reward, next_obs, terminated)
            self.steps += 1
            self.obs = None if (terminated or truncated) else next_obs
            self.episodes += int(terminated or truncated)
            due = self.steps >= cfg.learning_starts and len(self.buffer) > cfg.batch_size
            if due and self.steps % cfg.update_every == 0:
                self.pending = cfg.gradient_updates
                continue
            yield self._log_point(until_env_step)

    # -- protocol --------------------------------------------------------------------------
    @torch.no_grad()
    def act(self, obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        """Deterministic tanh(mean)·scale + bias for a batch; touches no random stream."""
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(len(obs), -1), device=self.device)
        w = torch.as_tensor(np.asarray(prefs, dtype=np.float32), device=self.device)
        return self.actor.deterministic(o, w).cpu().numpy()

    _RNGS = ("reset_rng", "explore_rng", "pref_rng", "update_pref_rng", "act_gen", "update_gen")

    def _modules(self) -> dict[str, Any]:
        return {"actor": self.actor, "critic": self.critic, "critic_target": self.critic_target,
                "actor_opt": self.actor_opt, "critic_opt": self.critic_opt, "alpha_opt": self.alpha_opt}

    def state_dict(self) -> dict[str, Any]:
        """A snapshot (copies, not views) of everything training depends on."""
        state = {"steps": self.steps, "episodes": self.episodes, "updates": self.updates, "pending": self.pending,
                 "obs": self.obs, "episode_pref": self.episode_pref, "window": self._window,
                 "log_alpha": self.log_alpha.detach(), "snapshots": self.snapshots.state_dict(),
                 **module_states(self._modules()), "env": self.env.get_state(), **generator_states(self, self._RNGS)}
        return copy.deepcopy(state) | {"buffer": self.buffer.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.steps = int(state["steps"])
        self.episodes = int(state["episodes"])
        self.updates = int(state["updates"])
        self.pending = int(state["pending"])
        self.obs = None if state["obs"] is None else np.asarray(state["obs"], dtype=np.float32)
        pref = state["episode_pref"]
        self.episode_pref = None if pref is None else np.asarray(pref, dtype=np.float32)
        self._window = np.asarray(state["window"], dtype=np.float64).copy()
        with torch.no_grad():
            self.log_alpha.copy_(torch.as_tensor(state["log_alpha"]))
        load_module_states(self._modules(), state)
        self.snapshots.load_state_dict(state["snapshots"], self.critic)
        if self.stack is not None:
            for slot, snap in enumerate(self.snapshots.slots):
                self.stack.load_many_(self.n_twins * (1 + slot), snap.nets)
        self.buffer.load_state_dict(state["buffer"])
        self.env.set_state(state["env"])
        restore_generators(self, {k: state[k] for k in self._RNGS})
