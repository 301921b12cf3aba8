"""``ref-morld``: morl-baselines' MORL/D (``morl_baselines/multi_policy/morld/morld.py`` with its learners
``single_policy/ser/mosac_continuous_action.py`` and ``mosac_discrete_action.py``, release 1.3.0), driven
under morlbench's protocol: the reference for ``morld``.

How it is driven: morl-baselines' ``MORLD.train()`` runs a whole budget in one call, printing, evaluating
and saving checkpoints on its own, so this adapter runs the body of that loop itself with the agent's own
pieces: the population its constructor builds (one MOSAC / MOSACDiscrete policy per weight of its
``equally_spaced_weights`` or Dirichlet draw, buffers shared when ``shared_buffer``), the initial reset and
evaluation of every policy, then turns: its candidate selection (``__select_candidate``, round-robin), the
candidate's ``train`` loop for ``exchange_every`` env steps run one env step per yield as MOSAC runs it (env
reset at the start of the turn, uniform warm-up while the policy's ``global_step < learning_starts``, its
sampled action ``actor.get_action``, its buffer's ``add``, its ``update()`` once ``global_step >
learning_starts``: every step continuous, every ``update_frequency`` steps discrete), then MORL/D's step
counter and every policy's ``global_step`` advanced, its ``__update_others`` (``update_passes`` updates of
every other policy), its ``__eval_all_policies`` (every policy's ``policy_eval`` into its Pareto archive),
its ``__share`` (transfer) and ``__adapt_weights`` (PSA). The evaluations run on an
``env.make(internal=True)`` env: ``internal_eval_steps``, outside the budget. It stops at exactly
``until_env_step`` (a turn cut by the end of a ``train`` call continues on the next). The agent is built
with ``log=False`` and wandb disabled; what it prints is swallowed; it never saves or writes a file.

``act`` (the per-λ rule of morlbench's ``morld``): the archived policy i* = argmax_i λᵀv̂_i (v̂: the
reference's own evaluation, the mean discounted vector return), before the first evaluation the population
member whose weight maximises λᵀw; its deterministic action, tanh(mean) scaled to the action bounds or the
argmax of the logits, computed from its actor's ``forward``. ``policy_ids``: member j evaluated at the k-th
population evaluation (k = 0 before training) has id k·pop_size + j, as ``morld`` numbers them; before the
first evaluation −1 − j.

Deviations from the reference's ``train()``, and why:

- **Exact budget**: the reference trains whole turns (``while global_step < total_timesteps``) and
  overshoots; here training stops at the requested step and the archive reflects the last exchange.
- **Greedy actions in ``act``**: the reference's ``eval`` samples from its actor with torch's global
  generator (a training stream ``act`` must not advance); the adapter takes the mean / argmax, as
  ``morld`` acts. The reference's own evaluation (the archive's v̂) keeps its sampled actions.
- **Archive copies without the replay buffer**: ``ParetoArchive.add`` deep-copies the whole policy, replay
  buffer included (with the shared 10⁶-transition buffer, tens to hundreds of MB per entry); the adapter
  hands it the policies with their buffers detached for the copy, and puts them back. Nothing reads an
  archived policy's buffer; the copies' networks and the generators they draw are the reference's.
- **Evaluation episodes**: MORL/D runs ``num_eval_episodes_for_front`` calls of ``policy_eval``, each of
  its default 5 episodes, so a policy's v̂ is the mean of 5 × ``num_eval_episodes_for_front`` episodes
  (``morld``'s ``eval_episodes`` counts them all: 25 = 5 × 5, cpu 5 = 5 × 1; smoke 1 cannot be matched,
  the reference's smallest is 5).
- **Seeds**: MORL/D's ``seed`` (its ``np_random``, shared by the population as ``parent_rng``, the weights
  of ``equally_spaced_weights``), Python's, NumPy's (replay sampling) and torch's (actions, network
  initialisation) global generators, the action space's warm-up sampler and the first reset of the
  training and evaluation envs come from the run's seeds (the reference resets unseeded).
- **Resuming**: the reference's ``save()`` writes networks only, not the buffer or the generators, so the
  adapter has no resumable state: a resumed run restarts from step 0 and its manifest says so.

As in the reference (and ``morld``), rewards are not normalised: MORL/D wraps a local variable in
``MONormalizeReward`` and never uses it. Only SER evaluation and the MOSAC learners (the paper's).

Hyperparameters are morl-baselines' defaults (fields left ``None`` take the learner's default for the
action kind) except where ``morld``'s preset sets a value the reference also has; then both use it
(``ref_morld.toml`` mirrors ``morld.toml`` and the values ``morld`` uses in every preset, the MORL-FB
paper's tuned ones; our names in brackets): ``pop_size``, ``exchange_every``, ``update_passes``,
``shared_buffer`` (on; the reference's default is off), ``weight_adaptation_method`` (PSA; the reference's
default is none), ``policy_lr`` (``lr``: 0.0013; MOSAC 3e-4), ``q_lr`` (0.0013; MOSAC 1e-3, MOSACDiscrete
3e-4), ``batch_size`` (256; reference 128), ``net_arch`` (``hidden``: 1024 × 2, cpu 256 × 2; reference
256 × 2), ``buffer_size``, ``learning_starts``, ``num_eval_episodes_for_front`` (``eval_episodes`` / 5).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
import torch

from morlbench.algorithms.reference._common import quiet, require_reference, seed_globals, silenced
from morlbench.core.protocol import EnvHandle
from morlbench.core.seeding import SeedBundle

#: the learners' defaults per action kind (MOSAC / MOSACDiscrete), for the fields left None
KIND_DEFAULTS: dict[str, dict[str, Any]] = {
    "continuous": {"learning_starts": 1000, "tau": 0.005, "q_lr": 1e-3, "target_net_freq": 1},
    "discrete": {"learning_starts": 20_000, "tau": 1.0, "q_lr": 3e-4, "target_net_freq": 2000},
}


@dataclass(frozen=True, slots=True, kw_only=True)
class Config:
    name: ClassVar[str] = "ref-morld"

    pop_size: int = 6
    """Policies in the population."""

    exchange_every: int = 40_000
    """Env steps of one policy's turn."""

    update_passes: int = 10
    """After each turn, updates of every other policy."""

    shared_buffer: bool = False
    """One replay buffer for the population (reference default off; the presets set morld's on)."""

    scalarization_method: Literal["ws", "tch"] = "ws"
    """Weighted sum or Tchebycheff."""

    weight_init_method: Literal["uniform", "random"] = "uniform"
    """Riesz s-energy weights (needs pop_size >= d) or Dirichlet draws."""

    weight_adaptation_method: Literal["PSA", "none"] = "none"
    """Weight adaptation after each exchange (reference default none; the presets set morld's PSA)."""

    transfer: bool = False
    """The "transfer" sharing mechanism."""

    neighborhood_size: int = 1
    """Neighbours per policy (for transfer)."""

    num_eval_episodes_for_front: int = 5
    """``policy_eval`` calls of 5 episodes each per policy evaluation (internal env steps)."""

    gamma: float = 0.995
    """Discount (MORL/D's, passed to every policy)."""

    policy_lr: float = 3e-4
    """Adam learning rate of the actors (reference 3e-4; the presets set morld's 0.0013)."""

    q_lr: float | None = None
    """Adam learning rate of the critics and α; None: 1e-3 continuous, 3e-4 discrete."""

    batch_size: int = 128
    """Minibatch size (reference 128; the presets set morld's 256)."""

    net_arch: tuple[int, ...] = (256, 256)
    """Hidden widths of actors and critics."""

    buffer_size: int = 1_000_000
    """Replay capacity."""

    learning_starts: int | None = None
    """Uniform-random actions until a policy's step counter reaches this; None: 1000 continuous, 20000 discrete."""

    tau: float | None = None
    """Polyak coefficient of the target critics; None: 0.005 continuous, 1.0 discrete."""

    target_net_freq: int | None = None
    """Steps between target updates; None: 1 continuous, 2000 discrete."""

    policy_freq: int = 2
    """Continuous: delayed actor updates (policy_freq of them every policy_freq-th step)."""

    update_frequency: int = 4
    """Discrete: env steps between two updates."""

    alpha: float = 0.2
    """Fixed entropy temperature when autotune is off."""

    autotune: bool = True
    """Tune the temperature automatically."""

    target_entropy_scale: float = 0.89
    """Discrete: target entropy as a fraction of log|A|."""

    log_every: int = 500
    """Env steps between two yielded diagnostics."""

    def __post_init__(self) -> None:
        for key in ("pop_size", "exchange_every", "num_eval_episodes_for_front", "batch_size", "buffer_size",
                    "policy_freq", "update_frequency", "log_every"):
            if getattr(self, key) <= 0:
                raise ValueError(f"{key} must be positive")
        if self.pop_size < 2:
            raise ValueError("pop_size must be at least 2")
        if self.update_passes < 0 or self.neighborhood_size < 0:
            raise ValueError("update_passes and neighborhood_size must be >= 0")
        if self.neighborhood_size >= self.pop_size:
            raise ValueError("neighborhood_size must be smaller than pop_size")
        if self.learning_starts is not None and self.learning_starts < 0:
            raise ValueError("learning_starts must be >= 0")
        if not self.net_arch or any(h <= 0 for h in self.net_arch):
            raise ValueError("net_arch must be a non-empty list of positive widths")

    def kind(self, key: str, kind: str) -> Any:
        value = getattr(self, key)
        return KIND_DEFAULTS[kind][key] if value is None else value


class RefMORLD:
    """morl-baselines' MORL/D population trained turn by turn on morlbench's counted env; see the module docstring."""

    Config: ClassVar[type] = Config
    action_kinds: ClassVar[frozenset[str]] = frozenset({"discrete", "continuous"})
    #: the reference cannot save its state: a resumed run restarts from step 0 (the manifest says so).
    resumable: ClassVar[bool] = False

    @staticmethod
    def check_config(cfg: Config, reward_dim: int) -> None:
        """Refuse (before any compute: exit code 2) what the reference cannot run."""
        if cfg.weight_init_method == "uniform" and cfg.pop_size < reward_dim:
            raise ValueError(f"ref-morld: uniform (energy) weights need pop_size >= {reward_dim} objectives, "
                             f"got {cfg.pop_size}")

    def __init__(self, cfg: Config, env: EnvHandle, *, seeds: SeedBundle, device: str = "cpu") -> None:
        require_reference(Config.name)
        quiet()
        from morl_baselines.multi_policy.morld.morld import MORLD

        self.cfg = cfg
        self.info = info = env.info
        self.kind = kind = "discrete" if info.discrete else "continuous"
        self.env = env.make()
        seed = seed_globals(seeds)
        args: dict[str, Any] = dict(buffer_size=cfg.buffer_size, tau=cfg.kind("tau", kind), batch_size=cfg.batch_size,
                                    learning_starts=cfg.kind("learning_starts", kind), net_arch=list(cfg.net_arch),
                                    policy_lr=cfg.policy_lr, q_lr=cfg.kind("q_lr", kind),
                                    target_net_freq=cfg.kind("target_net_freq", kind), alpha=cfg.alpha,
                                    autotune=cfg.autotune, device=device)
        if kind == "continuous":
            args["policy_freq"] = cfg.policy_freq
        else:
            args.update(update_frequency=cfg.update_frequency, target_entropy_scale=cfg.target_entropy_scale)
        with silenced():
            self.agent = MORLD(
                self.env, scalarization_method=cfg.scalarization_method, evaluation_mode="ser",
                policy_name="MOSAC" if kind == "continuous" else "MOSACDiscrete", policy_args=args, gamma=cfg.gamma,
                pop_size=cfg.pop_size, seed=seed, exchange_every=cfg.exchange_every,
                neighborhood_size=cfg.neighborhood_size, shared_buffer=cfg.shared_buffer,
                sharing_mechanism=["transfer"] if cfg.transfer else [], update_passes=cfg.update_passes,
                weight_init_method=cfg.weight_init_method,
                weight_adaptation_method=None if cfg.weight_adaptation_method == "none" else "PSA", log=False,
                device=device,
            )
        self.env.action_space.seed(seed)
        self._reset_seed: int | None = seed
        self.eval_env = env.make(internal=True)
        self.eval_env.reset(seed=seeds.int("ref-eval-env", bits=31))
        self.steps = 0
        self.t = 0  # env steps of the running turn
        self.turns = 0
        self.evaluations = 0
        self.started = False
        self.policy: Any = None
        self.obs: Any = None
        self._ids: dict[int, tuple[Any, int]] = {}  # id() of an archived individual -> (it, its policy id)
        if kind == "continuous":
            self.low = np.asarray(info.action_low, dtype=np.float32)
            self.high = np.asarray(info.action_high, dtype=np.float32)

    @property
    def warmup_steps(self) -> int:
        return int(self.cfg.kind("learning_starts", self.kind))

    # -- the reference's evaluation of every policy (internal steps) --------------------------
    def _evaluate_all(self) -> list[np.ndarray]:
        agent = self.agent
        members = agent.population
        buffers = [p.wrapped.get_buffer() for p in members]
        for p in members:  # the archive's deep copies leave the (shared) replay buffer behind
            p.wrapped.set_buffer(None)
        try:
            with silenced():
                evals = agent._MORLD__eval_all_policies(self.eval_env, self.cfg.num_eval_episodes_for_front, 50,
                                                        np.zeros(self.info.reward_dim), None)
        finally:
            for p, buffer in zip(members, buffers, strict=True):
                p.wrapped.set_buffer(buffer)
        base = self.evaluations * self.cfg.pop_size
        for ind, value in zip(agent.archive.individuals, agent.archive.evaluations, strict=True):
            if id(ind) not in self._ids:  # a copy made by this evaluation: its member by its value's identity
                j = next(k for k, v in enumerate(evals) if v is value)
                self._ids[id(ind)] = (ind, base + j)
        self.evaluations += 1
        return evals

    # -- training ----------------------------------------------------------------------------
    def _start(self) -> None:
        self.env.reset(seed=self._reset_seed)  # train()'s reset before the first evaluation
        self._reset_seed = None
        self._evaluate_all()
        self.started = True

    def _begin_turn(self) -> None:
        with silenced():
            self.policy = self.agent._MORLD__select_candidate()
        self.obs, _ = self.env.reset()
        self.t = 0

    def _step(self) -> None:
        p = self.policy.wrapped
        if p.global_step < p.learning_starts:
            action = self.env.action_space.sample()
        else:
            obs_t = torch.as_tensor(self.obs).float().to(p.device).unsqueeze(0)
            action = p.actor.get_action(obs_t)[0][0].detach().cpu().numpy()
        next_obs, reward, terminated, truncated, _ = self.env.step(action)
        self.steps += 1
        self.t += 1
        p.buffer.add(obs=self.obs, next_obs=next_obs, action=action, reward=reward, done=terminated)
        self.obs = next_obs
        if terminated or truncated:
            self.obs, _ = self.env.reset()
        if p.global_step > p.learning_starts and (self.kind == "continuous"
                                                  or p.global_step % p.update_frequency == 0):
            p.update()
        p.global_step += 1

    def _end_turn(self) -> None:
        agent = self.agent
        agent.global_step += self.cfg.exchange_every
        for member in agent.population:
            member.wrapped.global_step = agent.global_step
        with silenced():
            agent._MORLD__update_others(self.policy)
        evals = self._evaluate_all()
        with silenced():
            agent._MORLD__share(self.policy)
            agent._MORLD__adapt_weights(evals)
        self.turns += 1
        self.policy = None

    def _diagnostics(self) -> dict[str, float]:
        return {"train/turns": float(self.turns), "train/archive_size": float(len(self.agent.archive.individuals)),
                "train/alpha": float(np.mean([p.wrapped.alpha for p in self.agent.population]))}

    def train(self, until_env_step: int) -> Iterator[dict[str, float]]:
        if not self.started:
            self._start()
        while self.steps < until_env_step:
            if self.policy is None:
                self._begin_turn()
            self._step()
            if self.t == self.cfg.exchange_every:
                self._end_turn()
            if self.steps % self.cfg.log_every == 0 or self.steps == until_env_step:
                yield self._diagnostics()
            else:
                yield {}

    # -- protocol ----------------------------------------------------------------------------
    def _candidates(self) -> tuple[np.ndarray, list[Any], np.ndarray]:
        archive = self.agent.archive
        if archive.individuals:
            ids = np.asarray([self._ids[id(ind)][1] for ind in archive.individuals], dtype=np.int64)
            return ids, list(archive.individuals), np.asarray(archive.evaluations, dtype=np.float64)
        members = self.agent.population
        weights = np.stack([np.asarray(p.weights, dtype=np.float64) for p in members])
        return -1 - np.arange(len(members)), list(members), weights

    def policy_ids(self, prefs: np.ndarray) -> np.ndarray:
        """Id of the policy ``act`` uses for each preference row, ``(n,)`` int64."""
        ids, _, values = self._candidates()
        lam = np.asarray(prefs, dtype=np.float64).reshape(len(prefs), -1)
        return ids[np.argmax(lam @ values.T, axis=1)]

    @torch.no_grad()
    def act(self, obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        """The deterministic action of the policy maximising λᵀv̂, per row; no random stream."""
        _ids, policies, values = self._candidates()
        lam = np.asarray(prefs, dtype=np.float64).reshape(len(prefs), -1)
        rows_of = np.argmax(lam @ values.T, axis=1)
        o = np.asarray(obs, dtype=np.float32).reshape(len(obs), -1)
        if self.kind == "discrete":
            out = np.zeros(len(o), dtype=np.int64)
        else:
            out = np.zeros((len(o), self.info.action_dim), dtype=np.float32)
        for k in np.unique(rows_of):
            rows = np.flatnonzero(rows_of == k)
            actor = policies[int(k)].wrapped.actor
            x = torch.as_tensor(o[rows])
            if self.kind == "discrete":
                out[rows] = torch.argmax(actor(x), dim=1).cpu().numpy()
            else:
                mean, _ = actor(x)
                out[rows] = (torch.tanh(mean) * actor.action_scale + actor.action_bias).cpu().numpy()
        if self.kind == "continuous":
            return np.clip(out, self.low, self.high)
        return out

    def state_dict(self) -> dict[str, Any]:
        """Only the step count: the reference has no resumable state (see ``resumable``)."""
        return {"steps": self.steps, "resumable": False}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        raise RuntimeError(f"{Config.name} cannot resume from a checkpoint (morl-baselines cannot save its "
                           "state); the runner restarts it from step 0")
