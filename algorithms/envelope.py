"""``envelope``: Envelope Q-learning, EQL (Yang, Sun & Narasimhan, NeurIPS 2019).

A preference-conditioned vector DQN whose bootstrap takes the **envelope** over actions and
sampled preferences, as implemented in morl-baselines (``morl_baselines/multi_policy/envelope/
envelope.py``, the implementation the MORL-FB paper ran). Per update:

- draw N_w = 4 preferences W' ~ |N(0, I)|/L1 and repeat the minibatch once per w ∈ W' (row i
  of copy k is paired with w'_k; the same W' is also the envelope set);
- (a*, w*) = argmax_{a, w' ∈ W'} wᵀQ(s', a, w') with the online net, y = r + γ(1 − terminated)·
  Q̄(s', a*, w*) from the target net (``core/dqn.py::envelope_target``);
- loss L = (1 − λ_h)·MSE(Q(s, a, w), y) + λ_h·MSE(wᵀQ, wᵀy), with the homotopy weight λ_h moving
  linearly from 0 to 1 over ``homotopy_decay_steps`` env steps after ``learning_starts``
  (``None``: λ_h stays 0, pure L_A);
- gradient-norm clip 1, Adam 3e-4; hard target copy every 200 updates;
- prioritized replay: priority (|wᵀ(Q − y)| + c)^α, α = 0.6, computed on the first copy's rows,
  no importance-sampling weights (``core/per.py``).

Behaviour: one preference w ~ |N(0, I)|/L1 per episode, ε-greedy on wᵀQ(s, ·, w) (ε = 0.01);
uniform random actions for the first ``learning_starts`` steps. Evaluation is greedy on
λᵀQ(s, ·, λ). Defaults are morl-baselines' (the implementation the paper ran; the paper lists
no Envelope hyperparameters): MLP [obs ‖ w] → 4×256 → |A|·d, orthogonal init, buffer 1e6,
batch 256, learning_starts 100, γ 0.99, one update per step. For DST and Fruit Tree the env
specs' γ is 0.99 too; the MORL-FB paper's own discrete runs use γ 0.995 (its official discrete code), which
applies to MORL-FB, not to this baseline.

Deviations from the reference, and why:

- Homotopy is **on** in the ``cpu`` and ``paper`` presets (λ_h 0 → 1 over the budget): the
  paper's algorithm is EQL with the homotopy loss L_B; the class default ``None`` keeps
  morl-baselines' default: ``homotopy_decay_steps=None`` never moves λ_h from 0, so its default
  trains on the pure L_A loss.
- PER offset c: morl-baselines adds its ``min_priority`` attribute, which its buffer raises to
  the running maximum priority at every update (the same value new transitions get), so c
  grows and prioritisation flattens. ``per_offset = "running-max"`` (default) reproduces that;
  ``"fixed"`` uses the constant ``per_min_priority`` (textbook PER).
- The online and target nets are evaluated at (s', w'_k) once per unique next state and
  candidate (B·N_w rows), not once per repeated row (B·N_w² rows as in morl-baselines): the
  values are identical, the cost is N_w times smaller.
- ε can decay linearly (``epsilon_start`` → ``epsilon_end`` over ``epsilon_decay_steps``
  env steps after learning_starts); the default is the fixed 0.01 of the reference.
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
import torch

from morlbench.core import weights
from morlbench.core.buffers import ReplayBuffer
from morlbench.core.dqn import (
    VectorQNetwork,
    envelope_target,
    epsilon_greedy,
    gather_actions,
    greedy_actions,
    homotopy_loss,
    linear_schedule,
    td_target,
)
from morlbench.core.nets import hard_update_, load_module_states, module_states
from morlbench.core.per import PrioritizedReplayBuffer, offset_priority
from morlbench.core.protocol import EnvHandle
from morlbench.core.seeding import SeedBundle, generator_states, restore_generators


@dataclass(frozen=True, slots=True, kw_only=True)
class Config:
    name: ClassVar[str] = "envelope"

    lr: float = 3e-4
    """Adam learning rate."""

    gamma: float = 0.99
    """Discount factor."""

    batch_size: int = 256
    """Minibatch size before the N_w-fold repetition."""

    hidden: tuple[int, ...] = (256, 256, 256, 256)
    """Hidden widths of the Q network [obs ‖ w] → … → |A|·d."""

    buffer_size: int = 1_000_000
    """Replay capacity (transitions)."""

    learning_starts: int = 100
    """Uniform-random env steps before acting greedily and updating."""

    update_every: int = 1
    """Env steps between two rounds of updates (1: every step)."""

    gradient_updates: int = 1
    """Gradient updates per round."""

    target_update_every: int = 200
    """Gradient updates between two hard copies of the online net into the target net."""

    num_sample_w: int = 4
    """N_w: preferences sampled per update, both the batch pairings and the envelope set."""

    max_grad_norm: float | None = 1.0
    """Gradient-norm clip; None disables it."""

    homotopy_decay_steps: int | None = None
    """Env steps (after learning_starts) over which λ_h moves linearly 0 → 1; None keeps λ_h = 0
    (pure vector loss L_A, morl-baselines' default)."""

    epsilon_start: float = 0.01
    """ε of the ε-greedy behaviour policy at learning_starts."""

    epsilon_end: float = 0.01
    """Final ε (equal to epsilon_start: fixed ε)."""

    epsilon_decay_steps: int | None = None
    """Env steps (after learning_starts) of the linear ε decay; None keeps epsilon_start."""

    per: bool = True
    """Prioritized replay (true) or uniform replay (false)."""

    per_alpha: float = 0.6
    """PER exponent α of priority = (|wᵀδ| + c)^α."""

    per_offset: Literal["running-max", "fixed"] = "running-max"
    """PER offset c: "running-max" = the buffer's running max priority, as morl-baselines
    effectively does; "fixed" = per_min_priority."""

    per_min_priority: float = 1e-5
    """Initial max priority (new transitions before the first update) and the "fixed" offset."""

    log_every: int = 500
    """Env steps between two yielded diagnostics (safe points)."""

    def __post_init__(self) -> None:
        for key in (
            "batch_size", "buffer_size", "update_every", "gradient_updates", "target_update_every",
            "num_sample_w", "log_every",
        ):
            if getattr(self, key) <= 0:
                raise ValueError(f"{key} must be positive")
        for key in ("homotopy_decay_steps", "epsilon_decay_steps"):
            value = getattr(self, key)
            if value is not None and value <= 0:
                raise ValueError(f"{key} must be positive or None")
        if self.learning_starts < 0:
            raise ValueError("learning_starts must be >= 0")
        if self.lr <= 0:
            raise ValueError("lr must be positive")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError("gamma must be in [0, 1]")
        if self.max_grad_norm is not None and self.max_grad_norm <= 0:
            raise ValueError("max_grad_norm must be positive or None")
        if not (0.0 <= self.epsilon_start <= 1.0 and 0.0 <= self.epsilon_end <= 1.0):
            raise ValueError("epsilon_start and epsilon_end must be in [0, 1]")
        if self.per_alpha < 0 or self.per_min_priority <= 0:
            raise ValueError("per_alpha must be >= 0 and per_min_priority > 0")
        if not self.hidden or any(h <= 0 for h in self.hidden):
            raise ValueError("hidden must be a non-empty list of positive widths")


class Envelope:
    """Envelope Q-learning with PER and the homotopy loss; see the module docstring."""

    Config: ClassVar[type] = Config
    action_kinds: ClassVar[frozenset[str]] = frozenset({"discrete"})

    def __init__(self, cfg: Config, env: EnvHandle, *, seeds: SeedBundle, device: str = "cpu") -> None:
        self.cfg = cfg
        self.info = info = env.info
        self.device = torch.device(device)
        self.env = env.make()
        d = info.reward_dim
        # Network init uses the global torch RNG, seeded by the runner right before construction.
        self.q = VectorQNetwork(info.obs_dim, info.action_dim, d, cfg.hidden).to(self.device)
        self.q_target = copy.deepcopy(self.q).requires_grad_(False)
        self.opt = torch.optim.Adam(self.q.parameters(), lr=cfg.lr, fused=True)
        buffer_rng = seeds.numpy("buffer")
        if cfg.per:
            self.buffer: ReplayBuffer = PrioritizedReplayBuffer(
                cfg.buffer_size, (info.obs_dim,), (), d, buffer_rng,
                action_dtype=np.int64, initial_priority=cfg.per_min_priority,
            )
        else:
            self.buffer = ReplayBuffer(
                cfg.buffer_size, (info.obs_dim,), (), d, buffer_rng, action_dtype=np.int64
            )
        self.reset_rng = seeds.numpy("env")
        self.explore_rng = seeds.numpy("explore")
        self.pref_rng = seeds.numpy("prefs")
        self.obs: np.ndarray | None = None
        self.pref: np.ndarray | None = None
        self.steps = 0
        self.episodes = 0
        self.updates = 0
        self._window = np.zeros(2)  # sum of losses; count

    # -- schedules -------------------------------------------------------------------------
    def homotopy_lambda(self) -> float:
        """λ_h at the current env step."""
        return linear_schedule(0.0, 1.0, self.cfg.homotopy_decay_steps, self.steps - self.cfg.learning_starts)

    def epsilon(self) -> float:
        """ε at the current env step."""
        cfg = self.cfg
        return linear_schedule(cfg.epsilon_start, cfg.epsilon_end, cfg.epsilon_decay_steps,
                               self.steps - cfg.learning_starts)

    # -- learning ------------------------------------------------------------------------
    def update(self, batch: Any, candidates: torch.Tensor, lam: float) -> tuple[float, np.ndarray]:
        """One gradient step on a minibatch repeated once per candidate preference.

        Args:
            batch: ``Transitions`` of ``B`` rows (torch).
            candidates: ``(N_w, d)`` sampled preferences W'.
            lam: homotopy weight λ_h.

        Returns:
            the loss and the ``(B,)`` scalarised TD errors wᵀ(Q − y) of the first copy.
        """
        cfg = self.cfg
        obs, action, reward, next_obs, terminated, _ = batch
        b, k = obs.shape[0], candidates.shape[0]
        # Row k·B + i is transition i paired with candidate k.
        pref = candidates.repeat_interleave(b, dim=0)
        with torch.no_grad():
            # Q(s'_i, ·, w'_j) for every unique next state i and candidate j: (B, K, A, d).
            s2 = next_obs.unsqueeze(1).expand(b, k, -1)
            w2 = candidates.unsqueeze(0).expand(b, k, -1)
            q2_online, q2_target = self.q(s2, w2), self.q_target(s2, w2)
            tile = (k, 1, 1, 1)
            bootstrap = envelope_target(q2_online.repeat(tile), q2_target.repeat(tile), pref, candidates)
            y = td_target(reward.repeat(k, 1), terminated.repeat(k), bootstrap, cfg.gamma)
        q = gather_actions(self.q(obs.repeat(k, 1), pref), action.repeat(k))
        loss = homotopy_loss(q, y, pref, lam)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        if cfg.max_grad_norm is not None:
            torch.nn.utils.clip_grad_norm_(self.q.parameters(), cfg.max_grad_norm)
        self.opt.step()
        self.updates += 1
        if self.updates % cfg.target_update_every == 0:
            hard_update_(self.q_target, self.q)
        td = ((q[:b] - y[:b]).detach() * pref[:b]).sum(dim=-1)
        return float(loss.item()), td.cpu().numpy()

    def _learn(self) -> None:
        cfg = self.cfg
        idx = self.buffer.indices(cfg.batch_size)
        batch = self.buffer.get(idx).to_torch(self.device)
        candidates = weights.abs_normal(self.pref_rng, self.info.reward_dim, cfg.num_sample_w)
        cand = torch.as_tensor(candidates, dtype=torch.float32, device=self.device)
        loss, td = self.update(batch, cand, self.homotopy_lambda())
        if isinstance(self.buffer, PrioritizedReplayBuffer):
            offset = self.buffer.max_priority if cfg.per_offset == "running-max" else cfg.per_min_priority
            self.buffer.update_priorities(idx, offset_priority(td, offset, cfg.per_alpha))
        self._window += (loss, 1)

    @torch.no_grad()
    def _behaviour_action(self, obs: np.ndarray, pref: np.ndarray) -> int:
        n_actions = self.info.action_dim
        if self.steps < self.cfg.learning_starts:
            return int(self.explore_rng.integers(n_actions))
        o = torch.as_tensor(obs, device=self.device).unsqueeze(0)
        w = torch.as_tensor(pref, device=self.device).unsqueeze(0)
        greedy = greedy_actions(self.q(o, w), w).cpu().numpy()
        return int(epsilon_greedy(greedy, n_actions, self.epsilon(), self.explore_rng)[0])

    def _diagnostics(self) -> dict[str, float]:
        out = {
            "train/episodes": float(self.episodes),
            "train/updates": float(self.updates),
            "train/epsilon": self.epsilon(),
            "train/homotopy_lambda": self.homotopy_lambda(),
        }
        if self._window[1] > 0:
            out["train/loss"] = float(self._window[0] / self._window[1])
        if isinstance(self.buffer, PrioritizedReplayBuffer):
            out["train/max_priority"] = self.buffer.max_priority
        self._window[:] = 0.0
        return out

    @property
    def warmup_steps(self) -> int:
        """Random-action env steps before the first update (the harness labels them warm-up)."""
        return int(self.cfg.learning_starts)

    def train(self, until_env_step: int) -> Iterator[dict[str, float]]:
        cfg = self.cfg
        while self.steps < until_env_step:
            if self.obs is None:
                obs, _ = self.env.reset(seed=int(self.reset_rng.integers(2**31)))
                self.obs = np.asarray(obs, dtype=np.float32).reshape(-1)
                self.pref = weights.abs_normal(self.pref_rng, self.info.reward_dim, 1)[0].astype(np.float32)
            action = self._behaviour_action(self.obs, self.pref)
            next_obs, reward, terminated, truncated, _ = self.env.step(action)
            next_obs = np.asarray(next_obs, dtype=np.float32).reshape(-1)
            self.buffer.add(self.obs, action, reward, next_obs, terminated)
            self.steps += 1
            self.obs = None if (terminated or truncated) else next_obs
            self.episodes += int(terminated or truncated)
            if self.steps >= cfg.learning_starts and self.steps % cfg.update_every == 0:
                for _ in range(cfg.gradient_updates):
                    self._learn()
            if self.steps % cfg.log_every == 0 or self.steps == until_env_step:
                yield self._diagnostics()
            else:
                yield {}  # a safe point: the harness may stop here within one update

    # -- protocol --------------------------------------------------------------------------
    @torch.no_grad()
    def act(self, obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        """Greedy argmax_a λᵀQ(s, a, λ) for a batch; touches no random stream."""
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(len(obs), -1), device=self.device)
        w = torch.as_tensor(np.asarray(prefs, dtype=np.float32), device=self.device)
        return greedy_actions(self.q(o, w), w).cpu().numpy()

    _RNGS = ("reset_rng", "explore_rng", "pref_rng")

    def _modules(self) -> dict[str, Any]:
        return {"q": self.q, "q_target": self.q_target, "opt": self.opt}

    def state_dict(self) -> dict[str, Any]:
        """A snapshot (copies, not views) of everything training depends on."""
        state = {"steps": self.steps, "episodes": self.episodes, "updates": self.updates, "obs": self.obs,
                 "pref": self.pref, "window": self._window, **module_states(self._modules()),
                 "env": self.env.get_state(), **generator_states(self, self._RNGS)}
        return copy.deepcopy(state) | {"buffer": self.buffer.state_dict()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.steps = int(state["steps"])
        self.episodes = int(state["episodes"])
        self.updates = int(state["updates"])
        self.obs = None if state["obs"] is None else np.asarray(state["obs"], dtype=np.float32)
        self.pref = None if state["pref"] is None else np.asarray(state["pref"], dtype=np.float32)
        self._window = np.asarray(state["window"], dtype=np.float64).copy()
        load_module_states(self._modules(), state)
        self.buffer.load_state_dict(state["buffer"])
        self.env.set_state(state["env"])
        restore_generators(self, {k: state[k] for k in self._RNGS})
