"""``pcn``: Pareto Conditioned Networks (Reymond, Bargiacchi & Nowé, AAMAS 2022).

PCN as morl-baselines runs it (``morl_baselines/multi_policy/pcn/pcn.py``, a refactor of the
authors' ``mathieu-reymond/pareto-conditioned-networks``), the implementation the MORL-FB paper
ran. "Upside-down" RL: one policy π(a | s, R̂, ĥ) conditioned on a **command**, a desired return
R̂ ∈ ℝ^d and a desired horizon ĥ, learnt by supervised learning on its own best episodes.

- **Network.** s_emb = Sigmoid(Linear(obs, H)); c_emb = Sigmoid(Linear(d + 1, H)) applied to
  (R̂, ĥ) ⊙ ``scaling_factor``; output fc(s_emb ⊙ c_emb), fc = Linear(H, H) → ReLU → Linear(H, out),
  with LogSoftmax over the actions (discrete) or the action itself (continuous).
- **Episode buffer** of at most ``buffer_episodes`` whole episodes, each step stored with its
  return-to-go R_t = Σ_{k≥t} γ^{k−t} r_k (PCN's own γ, 1 by default). Every episode has a priority:
  minus its return's distance to the nearest non-dominated return of the buffer; minus 1e-5 for
  every episode that is not one of the (first-occurrence) non-dominated ones, duplicates of a
  non-dominated return included; then ×2 for every episode whose crowding distance (NSGA-II's, on
  returns min-max normalised per objective, extremes 1 per objective) is at most
  ``crowding_threshold``. A new episode enters with priority 1 and evicts the episode with the
  smallest (priority, insertion step) when the buffer is full.
- **Loop.** ``er_episodes`` uniform-random episodes fill the buffer; then every iteration makes
  ``model_updates`` gradient steps, chooses one command and collects ``step_episodes`` episodes
  with it. Update: ``batch_size`` episodes drawn uniformly with replacement, one uniform time step
  t of each; input (s_t, R_t, h = T − t), target a_t; loss = cross-entropy (discrete) or MSE
  (continuous); Adam.
- **Command.** Priorities are recomputed; of the ``er_episodes`` highest-priority episodes the
  non-dominated ones are kept and one is drawn uniformly: ĥ = its length − 2, R̂ = its return plus
  U(0, σ_j) on **one** uniformly drawn objective j (σ = the per-objective standard deviation of the
  kept returns).
- **Rollouts.** After every step R̂ ← min(R̂ − r_t, ``max_return``) element-wise and
  ĥ ← max(ĥ − 1, 1). Training actions are sampled from π (discrete) or π's output plus N(0,
  ``noise``²) (continuous).
- **PCN's own evaluation** re-runs the returns of the ``eval_commands`` highest-priority episodes
  (length − 2 as horizon) as commands with greedy actions (argmax; the network output, no noise).

Per-λ evaluation (``act``): the evaluated commands form a Pareto archive of their evaluated returns
v̂ (``morlbench.core.archive``; dominated ones dropped); for λ the archived command maximising λᵀv̂
is rolled out as PCN rolls a command out (R̂ − r, ĥ − 1 after every step) with greedy actions;
``policy_ids`` returns its id, the id of the buffer episode whose return and length gave the
command (episodes are numbered 0, 1, … in the order they end). ``act(obs, λ)`` sees no rewards, so
it follows each episode's command through the evaluator's ``observe`` hook
(``morlbench.evaluation.evaluate(observe=...)``, which the harness passes): after every step the
evaluator reports each row's reward and whether its episode ended. PCN's command evaluation runs
when the harness is about to evaluate (``begin_evaluation``; again only if the network or the
buffer changed since the last one), batched over the commands on ``env.make(internal=True)``
envs: its steps are ``internal_eval_steps``, never budget steps. It uses no training random stream
(reset seeds derive from the run seed and the step count) and does not touch the buffer's
priorities, so training is the same whatever the evaluation schedule.

**Command scale and clipping.** morl-baselines requires ``scaling_factor`` and defaults
``max_return`` to 100 per objective. On MuJoCo tasks the returns run into the thousands: clipping
R̂ − r to 100 after the first step turns every command into "return 100" (and unscaled returns
saturate the Sigmoid command embedding), which plausibly explains the MORL-FB paper's near-zero
PCN results (HalfCheetah UT 0.00). Here both come from the env spec unless set: ``max_return`` =
the spec's upper bound of each objective's return (DST (23.7, −1), Fruit Tree 10 per nutrient,
MuJoCo 1000 for the energy objectives with the healthy reward, 0 for HalfCheetah's control cost,
``inf``, i.e. no clipping, for velocities, height and elbow speeds), and ``scaling_factor`` =
(1 / return scale per objective, 1 / the env's time limit) from the spec's return scales (DST
(23.7, 50), Fruit Tree 10, MuJoCo 1000). An env without spec data (an unlisted MO-Gymnasium id)
gets no clipping and 1 / time limit for every command component. On dst (20k steps, hidden 256,
seed 0) these scales reached UT 6.61 / HV 948, morl-baselines' DST example's ``scaling_factor``
(1, 1, 0.1) UT 5.17 / HV 730.

Defaults are the MORL-FB paper's tuned values (``tab:pcn_tuning``: learning rate 0.0023, batch 64,
1024 hidden units) over morl-baselines' defaults (γ 1, noise 0.1, 20 initial and top-n episodes,
10 episodes and 50 updates per iteration, 100-episode buffer, 100 evaluated commands, crowding
threshold 0.2).

Deviations from the reference, and why:

- **Command rollouts in evaluation.** morl-baselines' generic per-λ interface (``eval(obs, w)``
  after ``set_desired_return_and_horizon``) keeps the command fixed for the whole episode, its own
  ``evaluate`` updates it. Here both PCN's evaluation and the harness's rollouts update it
  (``command_eval = "updated"``): measured on dst (20k steps, hidden 256, seed 0, 500 λ), the
  updated commands reach UT 6.61 / HV 948, the fixed ones UT 2.85 / HV 387 (the network is trained
  on returns-to-go and remaining horizons, not on the episode's initial command).
  ``command_eval = "fixed"`` evaluates and acts with fixed commands. A caller of
  ``morlbench.evaluation.evaluate`` that passes no ``observe`` gets fixed-command actions under the
  updated-command selection (on that run UT −9.6): pass ``observe=algo.observe``.
- **max_return and scaling_factor** come from the env spec (above), not morl-baselines' 100
  default and a required argument.
- **Exact budget.** Training stops at the requested env step, in the middle of an episode if need
  be, and continues there on the next call; morl-baselines collects whole iterations (``while
  global_step < total_timesteps``) and overshoots. An episode cut by the end of the budget never
  enters the buffer.
- **When PCN evaluates.** morl-baselines evaluates every total/1000 steps for its logs; here PCN's
  evaluation runs only when the harness evaluates (the learning-curve and final evaluations),
  which is when its result is used.
- **Continuous actions are clipped** to the action bounds in training (the executed and stored
  action) and in evaluation: ``act`` must return bounded actions, and training the same policy as
  is evaluated keeps the supervised targets valid actions. morl-baselines passes the raw output
  (plus noise) to the env, whose physics clamps it but whose control cost does not.
- **Seeded noise.** The continuous exploration noise comes from the run's ``explore`` stream
  (morl-baselines draws it from the unseeded global ``np.random``); as there, one N(0, σ²) draw is
  added to every action component (``noise_shared = true``; ``false`` draws one per component).
  Random initial actions come from the same stream instead of ``action_space.sample()``.
- **Ties.** Equal priorities rank by insertion (the newer episode ranks higher, as the heap's
  (priority, step) tuples order them), and the crowding distance sorts each objective stably;
  the reference's order among ties is that of an unstable sort over its heap layout. Priorities
  are computed in float64 (float32 there). The buffer is
  a list, not a heap (the same eviction rule); updates draw episodes uniformly from it as the
  reference does from its heap list.
- **Resets** of the training env are seeded from the ``env`` stream (unseeded in morl-baselines).
- **Before any episode** (the harness's step-0 evaluation) ``act`` uses the command R̂ = 0,
  ĥ = the time limit, id −1; with episodes but no PCN evaluation yet it chooses among the buffer's
  non-dominated returns by λᵀR (their recorded, not evaluated, returns).
- The diagnostics report the mean entropy per sample (morl-baselines logs the batch's sum).
"""

from __future__ import annotations

import copy
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
import torch
from torch import nn

from morlbench.core import commands
from morlbench.core.archive import ParetoArchive, non_dominated_mask
from morlbench.core.nets import RunningMeans
from morlbench.core.protocol import EnvHandle
from morlbench.core.seeding import SeedBundle, generator_states, restore_generators

#: Priority penalty of every episode that is not a first-occurrence non-dominated one.
DUPLICATE_PENALTY = 1e-5


@dataclass(frozen=True, slots=True, kw_only=True)
class Config:
    name: ClassVar[str] = "pcn"

    lr: float = 0.0023
    """Adam learning rate (paper tab:pcn_tuning 0.0023; morl-baselines 1e-3)."""

    batch_size: int = 64
    """(episode, time step) samples per update (paper 64; morl-baselines 256)."""

    hidden: int = 1024
    """Width H of the state and command embeddings and of the hidden layer (paper 1024; morl-baselines 64)."""

    gamma: float = 1.0
    """Discount of the returns-to-go the commands are made of (PCN's own γ, morl-baselines 1.0)."""

    er_episodes: int = 20
    """Uniform-random episodes filling the buffer, and the top-n episodes of each command choice
    (morl-baselines num_er_episodes 20)."""

    step_episodes: int = 10
    """Episodes collected with each command (morl-baselines num_step_episodes 10)."""

    model_updates: int = 50
    """Gradient updates per iteration, before each command choice (morl-baselines 50)."""

    buffer_episodes: int = 100
    """Episodes the buffer holds (morl-baselines max_buffer_size 100)."""

    crowding_threshold: float = 0.2
    """Episodes with crowding distance at most this get their priority doubled (morl-baselines 0.2)."""

    eval_commands: int = 100
    """Highest-priority buffer returns PCN's evaluation re-runs as commands (morl-baselines
    num_points_pf 100); internal env steps."""

    command_eval: Literal["updated", "fixed"] = "updated"
    """How a command is rolled out in PCN's evaluation and in act: "updated" subtracts each reward
    from R̂ and counts ĥ down (PCN's rollout; act follows it through the evaluator's observe hook);
    "fixed" keeps (R̂, ĥ) for the whole episode (morl-baselines' eval(obs, w) interface)."""

    max_return: tuple[float, ...] | None = None
    """Upper bound R̂ is clipped to after each step, one per objective (inf: none); None: the env
    spec's bound (morl-baselines: 100 per objective)."""

    scaling_factor: tuple[float, ...] | None = None
    """Factors on (R̂, ĥ) before the command embedding, d + 1 values; None: 1 / the env spec's return
    scale per objective and 1 / the time limit for ĥ (morl-baselines: required)."""

    noise: float = 0.1
    """Continuous: standard deviation of the Gaussian added to the training action (morl-baselines 0.1)."""

    noise_shared: bool = True
    """Continuous: one noise draw added to every action component (morl-baselines), or one per component."""

    log_every: int = 500
    """Env steps between two yielded diagnostics dicts."""

    def __post_init__(self) -> None:
        positive = ("batch_size", "hidden", "er_episodes", "step_episodes", "buffer_episodes", "eval_commands",
                    "log_every")
        for key in positive:
            if getattr(self, key) <= 0:
                raise ValueError(f"{key} must be positive")
        if self.model_updates < 0:
            raise ValueError("model_updates must be >= 0")
        if self.lr <= 0:
            raise ValueError("lr must be positive")
        if not 0.0 <= self.gamma <= 1.0:
            raise ValueError("gamma must be in [0, 1]")
        if self.noise < 0 or self.crowding_threshold < 0:
            raise ValueError("noise and crowding_threshold must be >= 0")
        if self.scaling_factor is not None and not all(np.isfinite(self.scaling_factor)):
            raise ValueError("scaling_factor must be finite")
        if self.max_return is not None and any(np.isnan(self.max_return)):
            raise ValueError("max_return must not contain nan")


# -- pieces a test can check by hand ----------------------------------------------------------
def crowding_distance(points: np.ndarray) -> np.ndarray:
    """NSGA-II crowding distance of each row of ``points (n, d)``, as PCN computes it.

    Each objective is min-max normalised (range + 1e-8); per objective the two extreme points (in
    a stable sort) get 1 and every other point the distance between its two neighbours; the
    distances are summed over objectives.
    """
    pts = np.asarray(points, dtype=np.float64)
    n, d = pts.shape
    pts = (pts - pts.min(axis=0)) / (np.ptp(pts, axis=0) + 1e-8)
    out = np.zeros(n)
    for j in range(d):
        order = np.argsort(pts[:, j], kind="stable")
        col = np.zeros(n)
        col[order[1:-1]] = np.abs(pts[order[2:], j] - pts[order[:-2], j])
        col[order[0]] = 1.0
        col[order[-1]] = 1.0
        out += col
    return out


def episode_priorities(returns: np.ndarray, threshold: float) -> np.ndarray:
    """PCN's buffer priority of each episode return (``(n, d)`` → ``(n,)``, higher is better).

    −(distance to the nearest non-dominated return); −1e-5 for every row that is not a
    first-occurrence non-dominated one; then ×2 where the crowding distance is <= ``threshold``.
    """
    r = np.asarray(returns, dtype=np.float64)
    nd = non_dominated_mask(r)
    front = r[nd]
    prio = -np.min(np.linalg.norm(r[:, None, :] - front[None, :, :], axis=-1), axis=1)
    prio[~nd] -= DUPLICATE_PENALTY
    prio[crowding_distance(r) <= threshold] *= 2.0
    return prio


def ranked(priorities: np.ndarray) -> np.ndarray:
    """Buffer indices by ascending priority, ties by position (older first): the last are the best."""
    return np.argsort(np.asarray(priorities, dtype=np.float64), kind="stable")


def draw_command(returns: np.ndarray, lengths: np.ndarray, top: np.ndarray,
                 rng: np.random.Generator) -> tuple[np.ndarray, np.float32, int]:
    """PCN's command from the episodes ``top`` (indices, in ranking order).

    Of their returns the non-dominated ones are kept; one is drawn uniformly; ĥ = its length − 2;
    R̂ = its return + U(0, σ_j) on one uniformly drawn objective j, σ = the kept returns' std.

    Returns:
        (R̂ float32 ``(d,)``, ĥ float32, the buffer index of the drawn episode).
    """
    cand = np.asarray(returns, dtype=np.float32)[top]
    keep = np.flatnonzero(non_dominated_mask(cand))
    nd_returns = cand[keep]
    i = int(rng.integers(0, len(nd_returns)))
    horizon = np.float32(np.asarray(lengths)[top][keep][i] - 2)
    std = nd_returns.std(axis=0)
    desired = nd_returns[i].copy()
    j = int(rng.integers(0, len(desired)))
    desired[j] += rng.uniform(high=std[j])
    return desired.astype(np.float32), horizon, int(top[keep][i])


def returns_to_go(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """``(T, d)`` float32 returns-to-go R_t = r_t + γ·R_{t+1} (float32 arithmetic, as PCN's)."""
    rtg = np.array(rewards, dtype=np.float32, copy=True)
    g = np.float32(gamma)
    for t in range(len(rtg) - 2, -1, -1):
        rtg[t] += g * rtg[t + 1]
    return rtg


def next_command(desired_return: np.ndarray, desired_horizon: float, reward: np.ndarray,
                 max_return: np.ndarray) -> tuple[np.ndarray, np.float32]:
    """The command after one step: (min(R̂ − r, max_return), max(ĥ − 1, 1)), float32."""
    ret = np.minimum(np.asarray(desired_return, dtype=np.float32) - np.asarray(reward, dtype=np.float32),
                     max_return).astype(np.float32)
    return ret, np.float32(max(float(desired_horizon) - 1.0, 1.0))


def supervised_loss(prediction: torch.Tensor, actions: torch.Tensor, discrete: bool) -> torch.Tensor:
    """Cross-entropy mean(−log π(a_t | ·)) of log-probabilities (discrete), or MSE to the actions."""
    if discrete:
        return -prediction.gather(1, actions.long().view(-1, 1)).mean()
    return nn.functional.mse_loss(prediction, actions)


class CommandPolicy(nn.Module):
    """π(· | s, R̂, ĥ): fc(Sigmoid(Linear(s)) ⊙ Sigmoid(Linear((R̂, ĥ) ⊙ scaling))), see the module docstring."""

    def __init__(self, obs_dim: int, reward_dim: int, out_dim: int, hidden: int, scaling: np.ndarray,
                 discrete: bool) -> None:
        super().__init__()
        self.register_buffer("scaling", torch.as_tensor(np.asarray(scaling, dtype=np.float32)))
        self.s_emb = nn.Sequential(nn.Linear(obs_dim, hidden), nn.Sigmoid())
        self.c_emb = nn.Sequential(nn.Linear(reward_dim + 1, hidden), nn.Sigmoid())
        layers: list[nn.Module] = [nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, out_dim)]
        if discrete:
            layers.append(nn.LogSoftmax(dim=-1))
        self.fc = nn.Sequential(*layers)

    def forward(self, obs: torch.Tensor, desired_return: torch.Tensor, desired_horizon: torch.Tensor) -> torch.Tensor:
        """``obs (n, obs_dim)``, ``desired_return (n, d)``, ``desired_horizon (n, 1)`` → ``(n, out)``."""
        command = torch.cat([desired_return, desired_horizon], dim=-1) * self.scaling
        return self.fc(self.s_emb(obs) * self.c_emb(command))


Phase = Literal["fill", "update", "collect"]


class PCN:
    """Pareto Conditioned Networks with a Pareto archive of evaluated commands; see the module docstring."""

    Config: ClassVar[type] = Config
    action_kinds: ClassVar[frozenset[str]] = frozenset({"discrete", "continuous"})

    def __init__(self, cfg: Config, env: EnvHandle, *, seeds: SeedBundle, device: str = "cpu") -> None:
        self.cfg = cfg
        self.handle = env
        self.info = info = env.info
        self.seeds = seeds
        self.discrete = info.discrete
        self.device = torch.device(device)
        d = info.reward_dim
        self.env = env.make()
        self._eval_envs: list[Any] = []
        if not self.discrete:
            self.low = np.asarray(info.action_low, dtype=np.float32)
            self.high = np.asarray(info.action_high, dtype=np.float32)
        self.max_return = commands.max_return(self.info, self.cfg.max_return)
        self.scaling = commands.scaling(self.info, self.cfg.scaling_factor)
        # Network init uses the global torch RNG, seeded by the runner right before construction.
        self.model = CommandPolicy(info.obs_dim, d, info.action_dim, cfg.hidden, self.scaling,
                                   self.discrete).to(self.device)
        self.opt = torch.optim.Adam(self.model.parameters(), lr=cfg.lr, fused=True)
        self.reset_rng = seeds.numpy("env")
        self.explore_rng = seeds.numpy("explore")
        self.sample_rng = seeds.numpy("buffer")
        self.command_rng = seeds.numpy("command")
        # the buffer: one dict per episode (obs, actions, rtg, step, id), with its priority
        self.buffer: list[dict[str, Any]] = []
        self.priorities: list[float] = []
        self.steps = 0
        self.episodes = 0  # completed training episodes = the next episode id
        self.updates = 0
        self.phase: Phase = "fill"
        self.cursor = 0  # updates (update phase) or episodes (fill / collect) done in the phase
        self.command = (np.zeros(d, dtype=np.float32), np.float32(0.0))  # the iteration's command
        self.ep_command = (np.zeros(d, dtype=np.float32), np.float32(0.0))  # the running episode's
        self.obs: np.ndarray | None = None
        self.ep_obs: list[np.ndarray] = []
        self.ep_actions: list[Any] = []
        self.ep_rewards: list[np.ndarray] = []
        self.archive = ParetoArchive(d)
        self.archive_key: tuple[int, int, int] | None = None
        self._archive_commands: tuple[np.ndarray, np.ndarray] | None = None
        self._rows: dict[str, Any] | None = None  # the commands of the rows of the last act call
        self._window = RunningMeans()

    # -- the buffer --------------------------------------------------------------------------
    def _returns(self) -> np.ndarray:
        """``(n, d)`` float32 return of every buffer episode (its first return-to-go)."""
        return np.stack([ep["rtg"][0] for ep in self.buffer])

    def _lengths(self) -> np.ndarray:
        return np.asarray([len(ep["rtg"]) for ep in self.buffer], dtype=np.int64)

    def add_episode(self, episode: dict[str, Any]) -> None:
        """Append with priority 1, first evicting the smallest (priority, step) if the buffer is full."""
        if len(self.buffer) >= self.cfg.buffer_episodes:
            worst = int(np.argmin(np.asarray(self.priorities)))  # first minimum = the oldest among ties
            del self.buffer[worst], self.priorities[worst]
        self.buffer.append(episode)
        self.priorities.append(1.0)

    def choose_command(self) -> tuple[np.ndarray, np.float32]:
        """Recompute every priority, then draw the iteration's command (:func:`draw_command`)."""
        prio = episode_priorities(self._returns(), self.cfg.crowding_threshold)
        self.priorities = [float(p) for p in prio]
        top = ranked(prio)[-self.cfg.er_episodes:]
        desired, horizon, _ = draw_command(self._returns(), self._lengths(), top, self.command_rng)
        self.command = (desired, horizon)
        return self.command

    # -- learning ----------------------------------------------------------------------------
    def update(self) -> dict[str, float]:
        """One supervised step on ``batch_size`` (episode, time step) samples of the buffer."""
        cfg = self.cfg
        idx = self.sample_rng.integers(0, len(self.buffer), size=cfg.batch_size)
        lengths = self._lengths()[idx]
        t = self.sample_rng.integers(0, lengths)
        eps = [self.buffer[i] for i in idx]
        obs = np.stack([ep["obs"][k] for ep, k in zip(eps, t, strict=True)])
        actions = np.stack([ep["actions"][k] for ep, k in zip(eps, t, strict=True)])
        rtg = np.stack([ep["rtg"][k] for ep, k in zip(eps, t, strict=True)])
        horizon = (lengths - t).astype(np.float32)[:, None]
        dev = self.device
        prediction = self.model(torch.as_tensor(obs, device=dev), torch.as_tensor(rtg, device=dev),
                                torch.as_tensor(horizon, device=dev))
        target = torch.as_tensor(actions, device=dev)
        loss = supervised_loss(prediction, target, self.discrete)
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        self.opt.step()
        self.updates += 1
        diag = {"train/loss": float(loss.item())}
        if self.discrete:
            logp = prediction.detach()
            diag["train/entropy"] = float(-(logp.exp() * logp).sum(-1).mean().item())
        self._window.add(diag)
        return diag

    @torch.no_grad()
    def _forward(self, obs: np.ndarray, desired_return: np.ndarray, desired_horizon: np.ndarray) -> torch.Tensor:
        dev = self.device
        o = torch.as_tensor(np.asarray(obs, dtype=np.float32).reshape(len(obs), -1), device=dev)
        r = torch.as_tensor(np.asarray(desired_return, dtype=np.float32).reshape(len(obs), -1), device=dev)
        h = torch.as_tensor(np.asarray(desired_horizon, dtype=np.float32).reshape(len(obs), 1), device=dev)
        return self.model(o, r, h)

    def greedy(self, obs: np.ndarray, desired_return: np.ndarray, desired_horizon: np.ndarray) -> np.ndarray:
        """Evaluation actions for a batch of commands: argmax, or the output clipped to the bounds."""
        out = self._forward(obs, desired_return, desired_horizon).cpu().numpy()
        if self.discrete:
            return out.argmax(axis=1).astype(np.int64)
        return np.clip(out, self.low, self.high).astype(np.float32)

    def _behaviour_action(self, obs: np.ndarray) -> Any:
        rng = self.explore_rng
        if self.phase == "fill":  # uniform-random initial episodes
            if self.discrete:
                return int(rng.integers(self.info.action_dim))
            return rng.uniform(self.low, self.high).astype(np.float32)
        desired, horizon = self.ep_command
        out = self._forward(obs[None], desired[None], np.asarray([horizon]))[0].cpu().numpy()
        if self.discrete:
            p = np.exp(out.astype(np.float64))
            return int(rng.choice(self.info.action_dim, p=p / p.sum()))
        size = None if self.cfg.noise_shared else out.shape
        action = out + rng.normal(0.0, self.cfg.noise, size=size)
        return np.clip(action, self.low, self.high).astype(np.float32)

    def _env_step(self) -> None:
        if self.obs is None:
            obs, _ = self.env.reset(seed=int(self.reset_rng.integers(2**31)))
            self.obs = np.asarray(obs, dtype=np.float32).reshape(-1)
            self.ep_obs, self.ep_actions, self.ep_rewards = [], [], []
            self.ep_command = (self.command[0].copy(), np.float32(self.command[1]))
        action = self._behaviour_action(self.obs)
        next_obs, reward, terminated, truncated, _ = self.env.step(action)
        reward = np.asarray(reward, dtype=np.float32).reshape(-1)
        self.ep_obs.append(self.obs)
        self.ep_actions.append(action)
        self.ep_rewards.append(reward)
        self.steps += 1
        if self.phase == "collect":
            self.ep_command = next_command(self.ep_command[0], self.ep_command[1], reward, self.max_return)
        if terminated or truncated:
            self._finish_episode()
        else:
            self.obs = np.asarray(next_obs, dtype=np.float32).reshape(-1)

    def _finish_episode(self) -> None:
        action_dtype = np.int64 if self.discrete else np.float32
        self.add_episode({
            "obs": np.stack(self.ep_obs).astype(np.float32),
            "actions": np.asarray(self.ep_actions, dtype=action_dtype),
            "rtg": returns_to_go(np.stack(self.ep_rewards), self.cfg.gamma),
            "step": self.steps,
            "id": self.episodes,
        })
        self.episodes += 1
        self.obs = None
        self.ep_obs, self.ep_actions, self.ep_rewards = [], [], []
        self.cursor += 1
        target = self.cfg.er_episodes if self.phase == "fill" else self.cfg.step_episodes
        if self.cursor == target:
            self.phase, self.cursor = "update", 0

    # -- the driver --------------------------------------------------------------------------
    def _diagnostics(self) -> dict[str, float]:
        out = {
            "train/episodes": float(self.episodes),
            "train/updates": float(self.updates),
            "train/buffer_size": float(len(self.buffer)),
            "train/desired_horizon": float(self.command[1]),
        }
        return out | self._window.pop()

    def train(self, until_env_step: int) -> Iterator[dict[str, float]]:
        cfg = self.cfg
        while self.steps < until_env_step:
            if self.phase == "update":
                if self.cursor < cfg.model_updates:
                    self.update()
                    self.cursor += 1
                    yield {}
                    continue
                self.choose_command()
                self.phase, self.cursor = "collect", 0
            self._env_step()
            yield self._diagnostics() if self.steps % cfg.log_every == 0 else {}

    # -- PCN's command evaluation ------------------------------------------------------------
    def begin_evaluation(self, seed: int) -> None:
        """Called by the harness before each evaluation: refresh the archive of evaluated commands
        and forget the commands of the previous evaluation's episodes."""
        self.evaluate_commands()
        self._rows = None

    def evaluate_commands(self) -> None:
        """Re-run the ``eval_commands`` highest-priority buffer returns as commands (internal envs,
        batched) and archive their evaluated returns; nothing if nothing changed since the last run."""
        key = (self.steps, self.updates, self.episodes)
        if key == self.archive_key:
            return
        self.archive = ParetoArchive(self.info.reward_dim)
        self.archive_key = key
        self._archive_commands = None
        if not self.buffer:
            return
        returns = self._returns()
        top = ranked(episode_priorities(returns, self.cfg.crowding_threshold))[-self.cfg.eval_commands:]
        desired = returns[top].astype(np.float32)
        horizon = (self._lengths()[top] - 2).astype(np.float32)
        values = self.rollout_commands(desired, horizon)
        for k, i in enumerate(top):
            self.archive.add(int(self.buffer[i]["id"]), values[k], {"return": desired[k], "horizon": horizon[k]})

    def rollout_commands(self, desired_return: np.ndarray, desired_horizon: np.ndarray) -> np.ndarray:
        """One greedy episode per command, all in lock-step on internal envs; ``(n, d)`` returns
        discounted with PCN's γ."""
        n, d, gamma = len(desired_return), self.info.reward_dim, self.cfg.gamma
        while len(self._eval_envs) < n:
            self._eval_envs.append(self.handle.make(internal=True))
        envs = self._eval_envs[:n]
        reset_seeds = self.seeds.numpy("command-eval", self.steps).integers(2**31, size=n)
        obs = np.stack([np.asarray(e.reset(seed=int(s))[0], dtype=np.float32).reshape(-1)
                        for e, s in zip(envs, reset_seeds, strict=True)])
        ret_cmd = np.array(desired_return, dtype=np.float32, copy=True)
        hor_cmd = np.array(desired_horizon, dtype=np.float32, copy=True)
        values = np.zeros((n, d))
        discount = np.ones(n)
        running = list(range(n))
        for _ in range(self.info.max_episode_steps):
            if not running:
                break
            actions = self.greedy(obs[running], ret_cmd[running], hor_cmd[running])
            still = []
            for k, i in enumerate(running):
                o, r, terminated, truncated, _ = envs[i].step(actions[k])
                r = np.asarray(r, dtype=np.float32).reshape(-1)
                values[i] += discount[i] * r
                discount[i] *= gamma
                if self.cfg.command_eval == "updated":
                    ret_cmd[i], hor_cmd[i] = next_command(ret_cmd[i], hor_cmd[i], r, self.max_return)
                if not (terminated or truncated):
                    obs[i] = np.asarray(o, dtype=np.float32).reshape(-1)
                    still.append(i)
            running = still
        return values

    # -- protocol ----------------------------------------------------------------------------
    def _commands(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Candidate (ids, values, R̂, ĥ): the archive, else the buffer's non-dominated returns."""
        d = self.info.reward_dim
        if len(self.archive):
            if self._archive_commands is None:
                payloads = [self.archive.payload(int(i)) for i in self.archive.ids]
                self._archive_commands = (np.stack([p["return"] for p in payloads]).astype(np.float32),
                                          np.asarray([p["horizon"] for p in payloads], dtype=np.float32))
            return self.archive.ids, self.archive.values, *self._archive_commands
        if self.buffer:
            returns = self._returns()
            keep = np.flatnonzero(non_dominated_mask(returns))
            ids = np.asarray([self.buffer[i]["id"] for i in keep], dtype=np.int64)
            return ids, returns[keep].astype(np.float64), returns[keep], (self._lengths()[keep] - 2).astype(np.float32)
        return (np.array([-1]), np.zeros((1, d)), np.zeros((1, d), dtype=np.float32),
                np.array([self.info.max_episode_steps], dtype=np.float32))

    def _selection(self, prefs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ids, values, desired, horizon = self._commands()
        lam = np.asarray(prefs, dtype=np.float64).reshape(len(prefs), -1)
        rows = np.argmax(lam @ values.T, axis=1)  # ties: the first (oldest) candidate
        return ids[rows].astype(np.int64), desired[rows], horizon[rows]

    def policy_ids(self, prefs: np.ndarray) -> np.ndarray:
        """Id of the command ``act`` uses for each preference row, ``(n,)`` int64."""
        return self._selection(prefs)[0]

    def act(self, obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        """Greedy actions under each row's command; touches no random stream.

        A row starts an episode with the command maximising λᵀv̂. When the evaluator reported the
        previous call's rewards (:meth:`observe`) and ``command_eval = "updated"``, the rows of an
        episode under way continue with their updated commands (R̂ − r, ĥ − 1); otherwise every
        row uses its λ's command as is.
        """
        _, desired, horizon = self._selection(prefs)
        self._rows = commands.continue_rows(self._rows, desired, horizon, len(obs))
        return self.greedy(obs, desired, horizon)

    def observe(self, rewards: np.ndarray, ended: np.ndarray, kept: np.ndarray) -> None:
        """The evaluator's report after a step of the rows of the last :meth:`act` call: update
        their commands, mark the rows whose episode ended as new, drop the rows not kept."""
        updated = self.cfg.command_eval == "updated"
        self._rows = commands.observed_rows(self._rows, rewards, ended, kept, self.max_return) if updated else None

    _RNGS = ("reset_rng", "explore_rng", "sample_rng", "command_rng")

    def state_dict(self) -> dict[str, Any]:
        """A snapshot (copies, not views) of everything training depends on."""
        obs_dim, d = self.info.obs_dim, self.info.reward_dim
        action_shape = () if self.discrete else (self.info.action_dim,)
        action_dtype = np.int64 if self.discrete else np.float32
        state = {
            "steps": self.steps, "episodes": self.episodes, "updates": self.updates, "phase": self.phase,
            "cursor": self.cursor, "obs": self.obs,
            "command": [self.command[0], float(self.command[1])],
            "ep_command": [self.ep_command[0], float(self.ep_command[1])],
            "ep_obs": np.asarray(self.ep_obs, dtype=np.float32).reshape(-1, obs_dim),
            "ep_actions": np.asarray(self.ep_actions, dtype=action_dtype).reshape(-1, *action_shape),
            "ep_rewards": np.asarray(self.ep_rewards, dtype=np.float32).reshape(-1, d),
            "buffer": self.buffer, "priorities": np.asarray(self.priorities, dtype=np.float64),
            "model": self.model.state_dict(), "opt": self.opt.state_dict(), "env": self.env.get_state(),
            "window": {"sums": self._window.sums, "counts": self._window.counts},
            "archive": self.archive.state_dict(), "archive_key": None if self.archive_key is None
            else list(self.archive_key),
            **generator_states(self, self._RNGS),
        }
        return copy.deepcopy(state)

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for key in ("steps", "episodes", "updates", "cursor"):
            setattr(self, key, int(state[key]))
        self.phase = state["phase"]
        self.obs = None if state["obs"] is None else np.asarray(state["obs"], dtype=np.float32).copy()
        self.command = (np.asarray(state["command"][0], dtype=np.float32).copy(), np.float32(state["command"][1]))
        self.ep_command = (np.asarray(state["ep_command"][0], dtype=np.float32).copy(),
                           np.float32(state["ep_command"][1]))
        self.ep_obs = [np.asarray(o, dtype=np.float32) for o in np.array(state["ep_obs"], copy=True)]
        actions = np.array(state["ep_actions"], copy=True)
        self.ep_actions = [int(a) for a in actions] if self.discrete else [a for a in actions]
        self.ep_rewards = [r for r in np.array(state["ep_rewards"], dtype=np.float32, copy=True)]
        self.buffer = [{"obs": np.array(ep["obs"], copy=True), "actions": np.array(ep["actions"], copy=True),
                        "rtg": np.array(ep["rtg"], copy=True), "step": int(ep["step"]), "id": int(ep["id"])}
                       for ep in state["buffer"]]
        self.priorities = [float(p) for p in np.asarray(state["priorities"], dtype=np.float64)]
        self.model.load_state_dict(state["model"])
        self.opt.load_state_dict(state["opt"])
        self.env.set_state(state["env"])
        self._window.sums = {k: float(v) for k, v in state["window"]["sums"].items()}
        self._window.counts = {k: int(v) for k, v in state["window"]["counts"].items()}
        self.archive = ParetoArchive(self.info.reward_dim)
        self.archive.load_state_dict(copy.deepcopy(state["archive"]))
        self.archive_key = None if state["archive_key"] is None else tuple(int(k) for k in state["archive_key"])
        self._archive_commands = None
        restore_generators(self, {k: state[k] for k in self._RNGS})
