"""``pgmorl``: Prediction-Guided Multi-Objective RL (Xu, Tian, Ma, Rus, Sueda & Matusik, ICML 2020).

PGMORL as morl-baselines runs it (``multi_policy/pgmorl/pgmorl.py`` with the learner
``single_policy/ser/mo_ppo.py``), extended beyond two objectives as the MORL-FB paper ran it
(Humanoid5d). An evolutionary population of weight-specialised MO-PPO agents
(``morlbench/core/ppo.py``: vector value head, advantage scalarised by the agent's weight):

- **Warm-up.** ``n`` tasks, one per weight of the simplex grid of spacing 1/``weight_divisions``
  (d = 2, δ = 0.2: 6 agents; d = 3, δ = 1/4: 15; d = 5, δ = 1/3: 35, the paper's n), each
  trained ``warmup_iterations`` PPO iterations (m_w).
- **Prediction model** (:class:`PerformancePredictor`). Every trained task leaves a sample
  (weight, v̂ before, v̂ after). To predict the effect of training the policy with evaluation v̂
  with weight w: the neighbours are the samples whose "before" lies within a relative threshold
  (|before − v̂| < 0.1·|v̂| in every objective; threshold and σ doubled until at least 4 distinct
  samples qualify), and, per objective j, f(x) = A·(e^{a(x−b)} − 1)/(e^{a(x−b)} + 1) + c is fitted
  to (w_j → Δv̂_j) by robust least squares (soft-L1, f_scale 20, bounds A ∈ [0, clip(range Δ, 1,
  500)], a ∈ [0.1, 20], b ∈ [−5, 5], c ∈ [−500, 500], start at 1), each residual weighted by the
  Gaussian kernel exp(−(‖(after − v̂)/|v̂|‖/σ)²/2), σ = 0.03 (:func:`fit_hyperbolic`).
- **Task selection** (:func:`greedy_select`). Candidates: every policy of the performance buffer
  with each of its ``num_weight_candidates`` (K) weights; each candidate's predicted point is
  v̂ + predicted Δ. For each of the n slots, the candidate maximising HV(front ∪ {prediction}) +
  α·sparsity(front ∪ {prediction}) is taken and its prediction appended to the front before the
  next slot (greedy); a candidate is taken at most once.
- **Evolution.** Each of the n agents becomes a copy of its selected policy (networks, optimiser
  state, observation statistics) with the selected weight, trains ``evolution_iterations`` PPO
  iterations (m_t), is evaluated, and offered to the performance buffer and the Pareto archive.
- **Performance buffer for any d** (:class:`PerformanceBuffer`). A point is centred on the origin
  (v̂ − origin, clipped at 0) and assigned to a direction bin; each bin keeps its ``buffer_size``
  (P_size) points of largest norm. d = 2: ``buffer_bins`` (P_num) equal angular bins over
  [0, π/2] (morl-baselines). d ≥ 3: ``buffer_bins`` unit directions, assignment by the largest
  cosine. The directions are the simplex grid with the fewest divisions s whose size
  C(s + d − 1, d − 1) reaches P_num; when it overshoots (d = 5, P_num 550: s = 9 gives 715) P_num
  of them are kept by farthest-point selection (deterministic: start at the first grid point,
  repeatedly add the grid point farthest from the kept ones, ties to the lower index). Cost is
  O(P_num·|grid|) once, never a product of weight grids. d = 3, P_num 210 is exactly the s = 19
  grid, the 210 bins the original scripts create.

Per-λ evaluation (``act``): the archived policy i* = argmax_i λᵀv̂_i over the final archive, rolled
out with its mean action on observations normalised by its frozen statistics; ``policy_ids``
returns its id (ids count the population evaluations: the k-th evaluated policy has id k).
Training envs: each agent steps its ``num_envs`` copies together (one vector step); every step of
every copy counts in the budget. The population's evaluations for v̂ run on an
``env.make(internal=True)`` env (``internal_eval_steps``), with the agent's frozen observation
statistics, raw rewards and the mean action.

Defaults are morl-baselines' PGMORL/MO-PPO defaults, which are the paper's PPO values
(``tab:ppo_param``) and, where they depend on d, resolved per d from ``tab:hyperparam_pgmorl``
(fields left ``None``): n via weight_divisions (5, 4, 3 for d = 2, 3, 5), m_w 80 / 200, m_t 20 / 40,
P_num 100 / 210 / 550, α −1 / −1e6 (d = 2 / d ≥ 3). K = 7 and P_size = 2 as the original scripts
pass them (the paper's table swaps the two columns).

Deviations from the reference, and why:

- Every agent has its own ``num_envs`` training copies and its own observation and reward
  statistics; the agents train one after the other (slot by slot, m iterations each, as
  morl-baselines orders them). morl-baselines shares one vector env and one observation RMS
  between all agents, and resets it with the same seed every iteration, so each iteration starts
  from the same states; here each copy is reset with a seed from its own stream when its episode
  ends, and an agent's statistics travel with its policy through selection, as in the original
  PGMORL, where each sample carries its observation RMS.
- Evaluation for v̂ uses the frozen observation statistics and the mean action (morl-baselines
  samples actions and evaluates on an unnormalised env); v̂ is the mean discounted (γ) vector
  return over ``eval_episodes`` episodes (``archive_returns`` may choose undiscounted).
- The HV reference point and the buffer origin: morl-baselines takes a user reference point.
  No such point is known per env here, so both are fixed at the component-wise minimum of the
  initial (untrained) population's v̂, measured at step 0. Points below it are clipped at 0 as
  in morl-baselines; a point with zero centred norm is not binned (in 2-D morl-baselines' angle
  puts it out of range too). If the buffer is empty at selection, the current population's
  last-evaluated policies are the candidates.
- K is used as the original scripts use it: each policy is scored with the K weights of the
  δ/2 grid nearest (Euclidean; ties to the lower grid index) to the weight it was last trained
  with. morl-baselines stores K but scores every weight of the δ/2 grid.
- A full bin replaces its smallest-norm point when the new point's norm is larger (keeping the
  P_size largest, as the paper describes); morl-baselines replaces the first stored point with a
  smaller norm.
- d ≥ 3 directions are unit vectors (largest cosine). morl-baselines' 3-D buffer takes the largest
  dot product with unnormalised simplex weights, which favours the vertices, and treats P_num as
  a grid resolution (210 gives 22,155 bins); here P_num is the number of bins for every d.
- The kernel divides by |v̂| + 1e-8 (morl-baselines divides by |v̂| and fails on a zero
  objective); the neighbourhood doubling stops after 30 doublings and then uses every sample;
  with no sample at all the prediction is Δ = 0.
- Exact budget: training stops at the requested env step, inside a PPO rollout if need be, and
  continues there on the next call; the population is re-evaluated only after complete tasks.
  morl-baselines trains whole iterations. The copies of an agent step together, one vector step
  after the other, each copy held in its own one-copy ``morlbench.core.vector.SyncEnvs`` (autoreset,
  seeded resets, state capture): a ``SyncEnvs`` of all copies steps only a prefix of them, so a run
  stopped between two copies of one vector step could not continue with the remaining copies.
- Before the first population evaluation (the harness's step-0 evaluation), ``act`` uses the
  slot whose weight maximises λᵀw, reported as id −1 − slot.
- No "post-processing" phase (the original's fine-tuning of the final front; also absent in
  morl-baselines). Continuous actions only (as the paper).
"""

from __future__ import annotations

import copy
import math
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
import torch

from morlbench.core.archive import ParetoArchive, non_dominated_mask
from morlbench.core.nets import RunningMeans
from morlbench.core.ppo import MOPPO, PPOSettings, RewardNormaliser, RunningMeanStd, gae, normalise_obs
from morlbench.core.protocol import EnvHandle
from morlbench.core.seeding import SeedBundle, generator_states, restore_generators
from morlbench.core.vector import SyncEnvs
from morlbench.core.weights import simplex_grid

#: Per-d defaults from the paper's tab:hyperparam_pgmorl (d = 2 row for d = 2, the d >= 3 rows otherwise).
WEIGHT_DIVISIONS = {2: 5, 3: 4, 4: 3, 5: 3}


@dataclass(frozen=True, slots=True, kw_only=True)
class Config:
    name: ClassVar[str] = "pgmorl"

    weight_divisions: int | None = None
    """Divisions of the warm-up weight grid, spacing δ = 1/divisions; the population is its size
    (None: 5, 4, 3 for d = 2, 3, 5, giving the paper's n = 6, 15, 35; 2 for other d)."""

    num_envs: int = 4
    """Training env copies per agent, stepped together (the paper's 4 processes)."""

    steps_per_iteration: int = 2048
    """Steps per copy in one PPO iteration (a batch is num_envs x this, as in morl-baselines)."""

    warmup_iterations: int | None = None
    """PPO iterations of each warm-up task, m_w (None: 80 for d = 2, 200 otherwise)."""

    evolution_iterations: int | None = None
    """PPO iterations of each evolutionary task, m_t (None: 20 for d = 2, 40 otherwise)."""

    num_weight_candidates: int = 7
    """K: candidate weights per policy at selection (original scripts: 7)."""

    buffer_bins: int | None = None
    """P_num: direction bins of the performance buffer (None: 100, 210, 550 for d = 2, 3, 5;
    otherwise the size of the 20-division simplex grid)."""

    buffer_size: int = 2
    """P_size: policies kept per bin (original scripts: 2)."""

    sparsity_coef: float | None = None
    """α, the sparsity term's coefficient in the selection score (None: −1 for d = 2, −1e6 otherwise)."""

    neighbourhood_threshold: float = 0.1
    """Relative distance of the prediction model's first neighbourhood."""

    sigma: float = 0.03
    """Width of the prediction model's Gaussian kernel."""

    f_scale: float = 20.0
    """Soft-L1 scale of the robust fit."""

    eval_episodes: int = 5
    """Episodes of each population evaluation (internal steps)."""

    archive_returns: Literal["discounted", "undiscounted"] = "discounted"
    """Return v̂ stands for: discounted with gamma (morl-baselines) or undiscounted."""

    gamma: float = 0.995
    """Discount of the critics, of the reward normalisation and of v̂ (paper 0.995)."""

    lr: float = 3e-4
    """Adam learning rate (paper 3e-4)."""

    hidden: tuple[int, ...] = (64, 64)
    """Hidden widths of the actor and the critic (64-64 tanh)."""

    gae_lambda: float = 0.95
    """GAE λ."""

    num_minibatches: int = 32
    """Minibatches per epoch (the paper's "batch size 32")."""

    update_epochs: int = 10
    """Epochs over each batch."""

    clip_coef: float = 0.2
    """PPO ratio clip, also the value clip."""

    ent_coef: float = 0.0
    """Entropy coefficient."""

    vf_coef: float = 0.5
    """Value-loss coefficient."""

    max_grad_norm: float = 0.5
    """Gradient norm clip."""

    normalise_rewards: bool = True
    """Per-objective reward normalisation of the training envs (MONormalizeReward, clip ±10)."""

    log_every: int = 2048
    """Env steps between two yielded diagnostics dicts."""

    def __post_init__(self) -> None:
        for key in ("num_envs", "steps_per_iteration", "num_weight_candidates", "buffer_size", "eval_episodes",
                    "num_minibatches", "update_epochs", "log_every"):
            if getattr(self, key) <= 0:
                raise ValueError(f"{key} must be positive")
        for key in ("weight_divisions", "warmup_iterations", "evolution_iterations", "buffer_bins"):
            value = getattr(self, key)
            if value is not None and value <= 0:
                raise ValueError(f"{key} must be positive")
        if self.lr <= 0 or self.sigma <= 0 or self.f_scale <= 0 or self.neighbourhood_threshold <= 0:
            raise ValueError("lr, sigma, f_scale and neighbourhood_threshold must be positive")
        if not 0.0 <= self.gamma <= 1.0 or not 0.0 <= self.gae_lambda <= 1.0:
            raise ValueError("gamma and gae_lambda must be in [0, 1]")
        if not self.hidden or any(h <= 0 for h in self.hidden):
            raise ValueError("hidden must be a non-empty list of positive widths")

    def resolved(self, d: int) -> dict[str, Any]:
        """The per-d fields, ``None`` resolved (see each field)."""
        bins = {2: 100, 3: 210, 5: 550}.get(d, math.comb(20 + d - 1, d - 1))
        return {
            "weight_divisions": self.weight_divisions or WEIGHT_DIVISIONS.get(d, 2),
            "warmup_iterations": self.warmup_iterations or (80 if d == 2 else 200),
            "evolution_iterations": self.evolution_iterations or (20 if d == 2 else 40),
            "buffer_bins": self.buffer_bins or bins,
            "sparsity_coef": self.sparsity_coef if self.sparsity_coef is not None else (-1.0 if d == 2 else -1e6),
        }


# -- the prediction model ---------------------------------------------------------------------
def hyperbolic(x: np.ndarray, A: float, a: float, b: float, c: float) -> np.ndarray:
    """f(x) = A·(e^{a(x−b)} − 1)/(e^{a(x−b)} + 1) + c (= A·tanh(a(x − b)/2) + c)."""
    e = np.exp(a * (np.asarray(x, dtype=np.float64) - b))
    return A * (e - 1.0) / (e + 1.0) + c


def fit_hyperbolic(x: np.ndarray, y: np.ndarray, kernel: np.ndarray, f_scale: float = 20.0) -> np.ndarray:
    """Robust (soft-L1) least-squares fit of :func:`hyperbolic`, residuals weighted by ``kernel``.

    Bounds A ∈ [0, clip(max y − min y, 1, 500)], a ∈ [0.1, 20], b ∈ [−5, 5], c ∈ [−500, 500];
    the start is (1, 1, 1, 1) clipped into them. Returns ``(A, a, b, c)``.
    """
    from scipy.optimize import least_squares

    x, y, k = (np.asarray(v, dtype=np.float64) for v in (x, y, kernel))
    upper_a = float(np.clip(y.max() - y.min(), 1.0, 500.0))
    lower, upper = np.array([0.0, 0.1, -5.0, -500.0]), np.array([upper_a, 20.0, 5.0, 500.0])

    def residual(p: np.ndarray) -> np.ndarray:
        return (hyperbolic(x, *p) - y) * k

    res = least_squares(residual, np.clip(np.ones(4), lower, upper), loss="soft_l1", f_scale=f_scale,
                        bounds=(lower, upper))
    return res.x


class PerformancePredictor:
    """Samples (weight, v̂ before, v̂ after) and the per-objective hyperbolic prediction of Δv̂."""

    def __init__(self, threshold: float = 0.1, sigma: float = 0.03, f_scale: float = 20.0) -> None:
        self.threshold, self.sigma, self.f_scale = threshold, sigma, f_scale
        self.weights: list[np.ndarray] = []
        self.before: list[np.ndarray] = []
        self.after: list[np.ndarray] = []

    def add(self, weight: np.ndarray, before: np.ndarray, after: np.ndarray) -> None:
        self.weights.append(np.asarray(weight, dtype=np.float64).copy())
        self.before.append(np.asarray(before, dtype=np.float64).copy())
        self.after.append(np.asarray(after, dtype=np.float64).copy())

    def neighbours(self, value: np.ndarray) -> tuple[list[int], float]:
        """Indices of the neighbourhood of ``value`` and the kernel σ used with it."""
        value = np.asarray(value, dtype=np.float64)
        thr, sigma = self.threshold, self.sigma
        for _ in range(31):
            seen: list[tuple[float, ...]] = []
            idx = []
            for i, (b, a) in enumerate(zip(self.before, self.after, strict=True)):
                if np.all(np.abs(b - value) < thr * np.abs(value)) and tuple(a) not in seen:
                    idx.append(i)
                    seen.append(tuple(a))
            if len(idx) >= 4:
                return idx, sigma
            thr, sigma = thr * 2.0, sigma * 2.0
        return list(range(len(self.before))), sigma

    def predict(self, weight: np.ndarray, value: np.ndarray) -> np.ndarray:
        """Predicted v̂ after training the policy with evaluation ``value`` with ``weight``."""
        value = np.asarray(value, dtype=np.float64)
        if not self.before:
            return value.copy()
        idx, sigma = self.neighbours(value)
        w = np.stack([self.weights[i] for i in idx])
        delta = np.stack([self.after[i] - self.before[i] for i in idx])
        after = np.stack([self.after[i] for i in idx])
        dist = np.linalg.norm((after - value) / (np.abs(value) + 1e-8), axis=1)
        kernel = np.exp(-((dist / sigma) ** 2) / 2.0)
        out = value.copy()
        for j in range(len(value)):
            params = fit_hyperbolic(w[:, j], delta[:, j], kernel, self.f_scale)
            out[j] += float(hyperbolic(np.asarray(weight[j]), *params))
        return out

    def state_dict(self) -> dict[str, Any]:
        return {"weights": [w.copy() for w in self.weights], "before": [b.copy() for b in self.before],
                "after": [a.copy() for a in self.after]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        for key in ("weights", "before", "after"):
            setattr(self, key, [np.asarray(v, dtype=np.float64).copy() for v in state[key]])


# -- the selection ----------------------------------------------------------------------------
def hypervolume(points: np.ndarray, ref: np.ndarray) -> float:
    """HV of the points strictly above ``ref`` (maximisation; pymoo on the negated points)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, len(ref))
    pts = pts[np.all(pts > ref, axis=1)]
    if len(pts) == 0:
        return 0.0
    from pymoo.indicators.hv import HV

    return float(HV(ref_point=-np.asarray(ref, dtype=np.float64))(-pts))


def sparsity(points: np.ndarray) -> float:
    """PGMORL's sparsity of a front: Σ_j Σ_i (P̃_j(i) − P̃_j(i+1))² / (n − 1), P̃_j sorted; 0 for n < 2."""
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) < 2:
        return 0.0
    s = np.sort(pts, axis=0)
    return float(np.sum(np.diff(s, axis=0) ** 2) / (len(pts) - 1))


def front_score(front: np.ndarray, ref: np.ndarray, alpha: float) -> float:
    """HV + α·sparsity of the non-dominated part of ``front``."""
    nd = front[non_dominated_mask(front)] if len(front) else front
    return hypervolume(nd, ref) + alpha * sparsity(nd)


def greedy_select(front: np.ndarray, predictions: np.ndarray, n: int, ref: np.ndarray, alpha: float) -> list[int]:
    """Greedy task selection: ``n`` distinct row indices of ``predictions (m, d)``.

    Each pick maximises :func:`front_score` of (front ∪ picked predictions ∪ {candidate}); ties go
    to the lower index. When every candidate is taken, picking starts again over all of them.
    """
    d = predictions.shape[1]
    current = np.asarray(front, dtype=np.float64).reshape(-1, d)
    chosen: list[int] = []
    m = len(predictions)
    for _ in range(n):
        taken = set(chosen[len(chosen) - len(chosen) % m:])  # this round's picks
        free = [i for i in range(m) if i not in taken]
        best, best_score = free[0], -math.inf
        for i in free:
            score = front_score(np.vstack([current, predictions[i][None]]), ref, alpha)
            if score > best_score:
                best, best_score = i, score
        chosen.append(best)
        current = np.vstack([current, predictions[best][None]])
    return chosen


def nearest_weights(grid: np.ndarray, weight: np.ndarray, k: int) -> np.ndarray:
    """The ``k`` rows of ``grid`` nearest to ``weight`` (Euclidean; ties to the lower index)."""
    dist = np.linalg.norm(grid - np.asarray(weight, dtype=np.float64), axis=1)
    return grid[np.argsort(dist, kind="stable")[:k]]


# -- the performance buffer -------------------------------------------------------------------
def buffer_directions(d: int, bins: int) -> np.ndarray:
    """``(bins, d)`` unit directions for d >= 3 (see the module docstring)."""
    s = 1
    while math.comb(s + d - 1, d - 1) < bins:
        s += 1
    grid = simplex_grid(d, s)
    if len(grid) > bins:
        kept = [0]
        dist = np.linalg.norm(grid - grid[0], axis=1)
        while len(kept) < bins:
            nxt = int(np.argmax(dist))
            kept.append(nxt)
            dist = np.minimum(dist, np.linalg.norm(grid - grid[nxt], axis=1))
        grid = grid[sorted(kept)]
    return grid / np.linalg.norm(grid, axis=1, keepdims=True)


class PerformanceBuffer:
    """Direction bins over the centred objective space, each keeping its ``size`` largest-norm points.

    Entries are ``(id, value, payload)`` tuples; the payload is stored as given.
    """

    def __init__(self, d: int, bins: int, size: int) -> None:
        self.d, self.num_bins, self.size = d, bins, size
        self.directions = None if d == 2 else buffer_directions(d, bins)
        self.origin: np.ndarray | None = None
        self.bins: list[list[tuple[int, np.ndarray, Any]]] = [[] for _ in range(bins)]

    def bin_of(self, value: np.ndarray) -> int | None:
        """The bin of ``value`` relative to :attr:`origin`, ``None`` when its centred norm is 0."""
        origin = np.zeros(self.d) if self.origin is None else self.origin
        c = np.clip(np.asarray(value, dtype=np.float64) - origin, 0.0, None)
        norm = float(np.linalg.norm(c))
        if norm == 0.0:
            return None
        if self.directions is None:
            theta = math.acos(float(np.clip(c[1] / (norm + 1e-3), -1.0, 1.0)))
            k = int(theta // (math.pi / 2.0 / self.num_bins))
            return k if 0 <= k < self.num_bins else None
        return int(np.argmax(self.directions @ (c / norm)))

    def _norm(self, value: np.ndarray) -> float:
        origin = np.zeros(self.d) if self.origin is None else self.origin
        return float(np.linalg.norm(np.clip(value - origin, 0.0, None)))

    def add(self, entry_id: int, value: np.ndarray, payload: Any) -> bool:
        """Offer a point; return whether it is stored."""
        value = np.asarray(value, dtype=np.float64)
        k = self.bin_of(value)
        if k is None:
            return False
        bucket = self.bins[k]
        if len(bucket) < self.size:
            bucket.append((int(entry_id), value.copy(), payload))
            return True
        norms = [self._norm(v) for _, v, _ in bucket]
        low = int(np.argmin(norms))
        if norms[low] < self._norm(value):
            bucket[low] = (int(entry_id), value.copy(), payload)
            return True
        return False

    @property
    def entries(self) -> list[tuple[int, np.ndarray, Any]]:
        return [e for bucket in self.bins for e in bucket]

    def state_dict(self) -> dict[str, Any]:
        return {"origin": None if self.origin is None else self.origin.copy(),
                "bins": [[(i, v.copy(), p) for i, v, p in b] for b in self.bins]}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.origin = None if state["origin"] is None else np.asarray(state["origin"], dtype=np.float64).copy()
        self.bins = [[(int(i), np.asarray(v, dtype=np.float64).copy(), p) for i, v, p in b] for b in state["bins"]]


# -- the algorithm ----------------------------------------------------------------------------
Phase = Literal["evaluate", "train"]


class Slot:
    """One member of the population: its MO-PPO learner, weight, statistics, envs and rollout."""

    def __init__(self, index: int, weight: np.ndarray, algo: PGMORL, seeds: SeedBundle) -> None:
        cfg, info = algo.cfg, algo.info
        self.index = index
        self.weight = np.asarray(weight, dtype=np.float64)
        self.model = MOPPO(info.obs_dim, info.action_dim, info.reward_dim, algo.settings)
        self.obs_rms = RunningMeanStd((info.obs_dim,))
        self.rew_norm = RewardNormaliser(cfg.num_envs, info.reward_dim, cfg.gamma)
        self.envs = [SyncEnvs([algo.handle.make()], seeds.numpy("env", index, e)) for e in range(cfg.num_envs)]
        self.act_gen = seeds.torch("act", index)
        self.shuffle_gen = seeds.torch("shuffle", index)
        T, E, d = cfg.steps_per_iteration, cfg.num_envs, info.reward_dim
        self.buf = {
            "obs": np.zeros((T, E, info.obs_dim), np.float32), "actions": np.zeros((T, E, info.action_dim), np.float32),
            "logp": np.zeros((T, E), np.float32), "values": np.zeros((T, E, d), np.float32),
            "rewards": np.zeros((T, E, d), np.float32), "dones": np.zeros((T, E), np.float32),
            "last_obs": np.zeros((E, info.obs_dim), np.float32),
        }
        self.t = 0
        self.col = 0

    def policy_payload(self) -> dict[str, Any]:
        """Everything a selected policy carries: networks, optimiser state, observation statistics."""
        return copy.deepcopy({"model": self.model.state_dict(), "optim": self.model.optimizer.state_dict(),
                              "obs_rms": self.obs_rms.state_dict()})

    def load_policy(self, payload: dict[str, Any]) -> None:
        self.model.load_state_dict(payload["model"])
        self.model.optimizer.load_state_dict(copy.deepcopy(payload["optim"]))
        self.obs_rms.load_state_dict(payload["obs_rms"])

    def state_dict(self) -> dict[str, Any]:
        return copy.deepcopy({
            "weight": self.weight, "policy": self.policy_payload(), "rew_norm": self.rew_norm.state_dict(),
            "envs": [e.get_state() for e in self.envs], "act_gen": self.act_gen.get_state(),
            "shuffle_gen": self.shuffle_gen.get_state(), "buf": self.buf, "t": self.t, "col": self.col,
        })

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.weight = np.asarray(state["weight"], dtype=np.float64).copy()
        self.load_policy(state["policy"])
        self.rew_norm.load_state_dict(state["rew_norm"])
        for env, s in zip(self.envs, state["envs"], strict=True):
            env.set_state(copy.deepcopy(s))
        self.act_gen.set_state(state["act_gen"].cpu())
        self.shuffle_gen.set_state(state["shuffle_gen"].cpu())
        self.buf = {k: np.asarray(v).copy() for k, v in state["buf"].items()}
        self.t, self.col = int(state["t"]), int(state["col"])


class PGMORL:
    """PGMORL with MO-PPO agents, prediction-guided task selection and an n-D performance buffer."""

    Config: ClassVar[type] = Config
    action_kinds: ClassVar[frozenset[str]] = frozenset({"continuous"})

    def __init__(self, cfg: Config, env: EnvHandle, *, seeds: SeedBundle, device: str = "cpu") -> None:
        self.cfg = cfg
        self.handle = env
        self.info = info = env.info
        if info.discrete:
            raise ValueError("pgmorl supports continuous actions only")
        self.device = torch.device(device)
        d = info.reward_dim
        self.par = cfg.resolved(d)
        self.settings = PPOSettings(
            hidden=tuple(cfg.hidden), lr=cfg.lr, gamma=cfg.gamma, gae_lambda=cfg.gae_lambda,
            num_minibatches=cfg.num_minibatches, update_epochs=cfg.update_epochs, clip_coef=cfg.clip_coef,
            ent_coef=cfg.ent_coef, vf_coef=cfg.vf_coef, max_grad_norm=cfg.max_grad_norm,
        )
        self.low = np.asarray(info.action_low, dtype=np.float32)
        self.high = np.asarray(info.action_high, dtype=np.float32)
        self.grid = simplex_grid(d, self.par["weight_divisions"])
        self.candidate_grid = simplex_grid(d, 2 * self.par["weight_divisions"])
        # Network init uses the global torch RNG, seeded by the runner right before construction.
        self.slots = [Slot(i, w, self, seeds) for i, w in enumerate(self.grid)]
        self.archive = ParetoArchive(d)
        self.buffer = PerformanceBuffer(d, self.par["buffer_bins"], cfg.buffer_size)
        self.predictor = PerformancePredictor(cfg.neighbourhood_threshold, cfg.sigma, cfg.f_scale)
        self.eval_env = env.make(internal=True)
        self.eval_rng = seeds.numpy("internal-eval")
        self.steps = 0
        self.updates = 0
        self.generation = 0  # completed population evaluations
        self.next_id = 0
        self.phase: Phase = "evaluate"  # the untrained population is evaluated first
        self.cursor = 0  # slot being evaluated or trained
        self.iters_done = 0  # PPO iterations of the current slot's task
        self.before = [np.zeros(d) for _ in self.slots]  # v̂ of each slot's policy when its task began
        self.evals: list[np.ndarray] = []
        self._window = RunningMeans()
        self._act_cache: dict[int, tuple[MOPPO, RunningMeanStd]] = {}

    @property
    def pop_size(self) -> int:
        return len(self.slots)

    @property
    def warmup_steps(self) -> int:
        """Env steps before the first PPO update (one batch)."""
        return self.cfg.num_envs * self.cfg.steps_per_iteration

    def _iterations(self) -> int:
        return self.par["warmup_iterations"] if self.generation <= 1 else self.par["evolution_iterations"]

    # -- rollouts and updates ----------------------------------------------------------------
    def _step_copy(self, s: Slot) -> None:
        """Step copy ``s.col`` of slot ``s`` once, storing the transition at ``(s.t, s.col)``."""
        e, t = s.col, s.t
        raw, fresh = s.envs[e].observe()
        if fresh[0]:
            s.obs_rms.update(raw)
        obs = normalise_obs(raw[0], s.obs_rms)
        action, logp, value = s.model.sample(torch.as_tensor(obs[None]), s.act_gen)
        a = action[0].numpy()
        out = s.envs[e].step([np.clip(a, self.low, self.high)])
        done = bool(out.terminated[0] or out.truncated[0])
        s.obs_rms.update(out.next_obs)
        reward = out.reward[0]
        if self.cfg.normalise_rewards:
            reward = s.rew_norm(e, reward, bool(out.terminated[0]))
        b = s.buf
        b["obs"][t, e], b["actions"][t, e], b["logp"][t, e] = obs, a, float(logp[0])
        b["values"][t, e], b["rewards"][t, e], b["dones"][t, e] = value[0].numpy(), reward, float(done)
        b["last_obs"][e] = normalise_obs(out.next_obs[0], s.obs_rms)
        self.steps += 1
        s.col += 1
        if s.col == self.cfg.num_envs:
            s.col, s.t = 0, s.t + 1

    def _update(self, s: Slot) -> dict[str, float]:
        """One PPO update of slot ``s`` on its full rollout."""
        b = {k: torch.as_tensor(v) for k, v in s.buf.items()}
        with torch.no_grad():
            next_value = s.model.critic(b["last_obs"])
        adv, ret = gae(b["rewards"], b["values"], b["dones"], next_value, self.cfg.gamma, self.cfg.gae_lambda)
        flat = {"obs": b["obs"].flatten(0, 1), "actions": b["actions"].flatten(0, 1), "logp": b["logp"].flatten(),
                "values": b["values"].flatten(0, 1), "advantages": adv.flatten(0, 1), "returns": ret.flatten(0, 1)}
        weight = torch.as_tensor(s.weight, dtype=torch.float32)
        diag = s.model.update(flat, weight, s.shuffle_gen)
        s.t = 0
        self.updates += 1
        self._window.add(diag)
        return diag

    # -- population evaluation ---------------------------------------------------------------
    @torch.no_grad()
    def evaluate_policy(self, model: MOPPO, rms: RunningMeanStd) -> np.ndarray:
        """v̂: the mean vector return over ``eval_episodes`` internal episodes, mean action, frozen statistics."""
        d = self.info.reward_dim
        total = np.zeros(d)
        for _ in range(self.cfg.eval_episodes):
            obs, _ = self.eval_env.reset(seed=int(self.eval_rng.integers(2**31)))
            ret, discount = np.zeros(d), 1.0
            for _ in range(self.info.max_episode_steps):
                o = normalise_obs(np.asarray(obs, dtype=np.float32).reshape(1, -1), rms)
                a = np.clip(model.actor_mean(torch.as_tensor(o))[0].numpy(), self.low, self.high)
                obs, r, terminated, truncated, _ = self.eval_env.step(a)
                ret += (discount if self.cfg.archive_returns == "discounted" else 1.0) * np.asarray(r, np.float64)
                discount *= self.cfg.gamma
                if terminated or truncated:
                    break
            total += ret
        return total / self.cfg.eval_episodes

    def _evaluate_unit(self) -> None:
        s = self.slots[self.cursor]
        value = self.evaluate_policy(s.model, s.obs_rms)
        self.evals.append(value)
        entry = self.next_id
        self.next_id += 1
        payload = s.policy_payload() | {"weight": s.weight.copy()}
        if self.generation > 0:
            self.predictor.add(s.weight, self.before[s.index], value)
        self.archive.add(entry, value, {"model": payload["model"], "obs_rms": payload["obs_rms"]})
        self.cursor += 1
        if self.cursor == self.pop_size:
            self._finish_evaluation()

    def _finish_evaluation(self) -> None:
        evals = np.stack(self.evals)
        if self.generation == 0:  # the untrained population fixes the origin and the HV reference
            self.buffer.origin = evals.min(axis=0)
        first = self.next_id - self.pop_size
        for i, s in enumerate(self.slots):
            self.buffer.add(first + i, evals[i], s.policy_payload() | {"weight": s.weight.copy()})
        if self.generation >= 1:
            self._select(evals)
        self.before = [e.copy() for e in evals] if self.generation == 0 else self.before
        self.generation += 1
        self.phase, self.cursor, self.iters_done, self.evals = "train", 0, 0, []
        kept = set(self.archive.ids.tolist())
        self._act_cache = {k: v for k, v in self._act_cache.items() if k in kept}

    def _select(self, evals: np.ndarray) -> None:
        """Prediction-guided selection of the next n (policy, weight) tasks; loads them into the slots."""
        entries = self.buffer.entries
        if not entries:
            first = self.next_id - self.pop_size
            entries = [(first + i, evals[i], s.policy_payload() | {"weight": s.weight.copy()})
                       for i, s in enumerate(self.slots)]
        cands, preds = [], []
        for k, (_, value, payload) in enumerate(entries):
            for w in nearest_weights(self.candidate_grid, payload["weight"], self.cfg.num_weight_candidates):
                cands.append((k, w))
                preds.append(self.predictor.predict(w, value))
        picks = greedy_select(self.archive.values, np.stack(preds), self.pop_size, self.buffer.origin,
                              self.par["sparsity_coef"])
        for s, p in zip(self.slots, picks, strict=True):
            k, w = cands[p]
            s.load_policy(entries[k][2])
            s.weight = np.asarray(w, dtype=np.float64).copy()
            self.before[s.index] = np.asarray(entries[k][1], dtype=np.float64).copy()

    # -- the driver --------------------------------------------------------------------------
    def _diagnostics(self) -> dict[str, float]:
        return {"train/updates": float(self.updates), "train/generation": float(self.generation),
                "train/archive_size": float(len(self.archive)),
                "train/buffer_size": float(len(self.buffer.entries)),
                "train/slot": float(self.cursor)} | self._window.pop()

    def train(self, until_env_step: int) -> Iterator[dict[str, float]]:
        while True:
            if self.phase == "evaluate":
                self._evaluate_unit()
                yield {}
                continue
            s = self.slots[self.cursor]
            if s.t == self.cfg.steps_per_iteration:
                self._update(s)
                self.iters_done += 1
                if self.iters_done == self._iterations():
                    self.cursor, self.iters_done = self.cursor + 1, 0
                    if self.cursor == self.pop_size:
                        self.phase, self.cursor = "evaluate", 0
                yield {}
                continue
            if self.steps >= until_env_step:
                return
            self._step_copy(s)
            yield self._diagnostics() if self.steps % self.cfg.log_every == 0 else {}

    # -- protocol ----------------------------------------------------------------------------
    def policy_ids(self, prefs: np.ndarray) -> np.ndarray:
        """Id of the policy ``act`` uses for each preference row, ``(n,)`` int64: the archived policy
        maximising λᵀv̂, or, before the first population evaluation, −1 − i for the slot i whose
        weight maximises λᵀw."""
        lam = np.asarray(prefs, dtype=np.float64).reshape(len(prefs), -1)
        if len(self.archive) == 0:
            weights = np.stack([s.weight for s in self.slots])
            return (-1 - np.argmax(lam @ weights.T, axis=1)).astype(np.int64)
        return self.archive.select_ids(lam)

    def _policy(self, policy_id: int) -> tuple[MOPPO, RunningMeanStd]:
        if policy_id < 0:
            s = self.slots[-1 - policy_id]
            return s.model, s.obs_rms
        if policy_id not in self._act_cache:
            payload = self.archive.payload(policy_id)
            model = MOPPO(self.info.obs_dim, self.info.action_dim, self.info.reward_dim, self.settings)
            model.load_state_dict(payload["model"])
            rms = RunningMeanStd((self.info.obs_dim,))
            rms.load_state_dict(payload["obs_rms"])
            rms.frozen = True
            self._act_cache[policy_id] = (model, rms)
        return self._act_cache[policy_id]

    @torch.no_grad()
    def act(self, obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        """The mean action of the archived policy maximising λᵀv̂, per row; no random stream."""
        obs = np.asarray(obs, dtype=np.float32).reshape(len(obs), -1)
        ids = self.policy_ids(prefs)
        out = np.zeros((len(obs), self.info.action_dim), dtype=np.float32)
        for pid in np.unique(ids):
            rows = np.flatnonzero(ids == pid)
            model, rms = self._policy(int(pid))
            mean = model.actor_mean(torch.as_tensor(normalise_obs(obs[rows], rms))).numpy()
            out[rows] = np.clip(mean, self.low, self.high)
        return out

    def state_dict(self) -> dict[str, Any]:
        """A snapshot (copies) of everything training depends on."""
        return copy.deepcopy({
            "steps": self.steps, "updates": self.updates, "generation": self.generation, "next_id": self.next_id,
            "phase": self.phase, "cursor": self.cursor, "iters_done": self.iters_done,
            "before": self.before, "evals": self.evals,
            "window": {"sums": self._window.sums, "counts": self._window.counts},
            "eval_env": self.eval_env.get_state(), **generator_states(self, ("eval_rng",)),
            "slots": [s.state_dict() for s in self.slots], "archive": self.archive.state_dict(),
            "buffer": self.buffer.state_dict(), "predictor": self.predictor.state_dict(),
        })

    def load_state_dict(self, state: dict[str, Any]) -> None:
        state = copy.deepcopy(state)
        for key in ("steps", "updates", "generation", "next_id", "cursor", "iters_done"):
            setattr(self, key, int(state[key]))
        self.phase = state["phase"]
        self.before = [np.asarray(b, dtype=np.float64) for b in state["before"]]
        self.evals = [np.asarray(e, dtype=np.float64) for e in state["evals"]]
        self._window.sums = {k: float(v) for k, v in state["window"]["sums"].items()}
        self._window.counts = {k: int(v) for k, v in state["window"]["counts"].items()}
        self.eval_env.set_state(state["eval_env"])
        restore_generators(self, {"eval_rng": state["eval_rng"]})
        for s, st in zip(self.slots, state["slots"], strict=True):
            s.load_state_dict(st)
        self.archive.load_state_dict(state["archive"])
        self.buffer.load_state_dict(state["buffer"])
        self.predictor.load_state_dict(state["predictor"])
        self._act_cache = {}
