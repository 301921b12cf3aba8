"""``ref-pcn``: morl-baselines' Pareto Conditioned Networks (``morl_baselines/multi_policy/pcn/pcn.py``,
release 1.3.0), driven under morlbench's protocol: the reference for ``pcn``.

How it is driven: morl-baselines' ``PCN.train()`` runs a whole budget in one call, prints, saves a model
file and evaluates on its own, so this adapter runs the body of that loop itself, one env step (or one
gradient update) per iteration, with the reference's own pieces: ``num_er_episodes`` uniform-random
episodes (``env.action_space.sample()``) fill its episode heap; then every iteration makes
``num_model_updates`` calls of its ``update()``, draws one command with its ``_choose_commands`` and
collects ``num_step_episodes`` episodes with its ``_act`` (sampled actions, or the output plus its
Gaussian noise), updating the command after every step as its ``_run_episode`` does (R̂ ← min(R̂ − r,
``max_return``), ĥ ← max(ĥ − 1, 1)); every finished episode enters the heap through its
``_add_episode`` (returns-to-go, priority 1, eviction of the smallest). It stops at exactly
``until_env_step`` (the harness counts the steps; an episode cut by the end of the budget never enters
the heap, and a later ``train`` call continues it) and yields after every step and every update. The
agent is built with ``log=False`` and wandb disabled; it never prints, saves or evaluates by itself.

PCN's own evaluation, and ``act`` (the per-λ rule of morlbench's ``pcn``): when the harness is about to
evaluate (``begin_evaluation``), the adapter runs what the reference's ``evaluate`` runs: its
``_nlargest(num_points_pf)`` episodes' returns and lengths as commands, one greedy episode each with
its ``_run_episode(eval_mode=True)`` on ``env.make(internal=True)`` envs (``internal_eval_steps``). The
evaluated returns v̂ form a Pareto archive (dominated ones dropped); for λ, ``act`` rolls out the
archived command maximising λᵀv̂, greedy actions from the reference's ``_act(eval_mode=True)`` (argmax,
or the network output), updating the command after every step as ``_run_episode`` does, through the
evaluator's ``observe`` hook. ``policy_ids`` returns the command's id: the ``global_step`` at which its
episode entered the heap (the heap's own tie-breaker, unique per episode).

Deviations from the reference's ``train()``, and why:

- **Exact budget**: the reference finishes whole iterations (``while global_step < total_timesteps``)
  and overshoots; here training stops at the requested step.
- **Its evaluation runs when the harness evaluates**, not every total/1000 steps, and leaves training
  untouched: the reference's ``evaluate`` re-ranks and re-heapifies the episode heap (``_nlargest``),
  which changes later evictions; the adapter runs it on a copy of the heap's list and puts the
  original back, so that training is the same whatever the evaluation schedule.
- **max_return and scaling_factor** come from the env spec, as ``pcn`` takes them (the spec's upper
  bound of each objective's return, ``inf`` where there is none; 1 / the spec's return scale per
  objective and 1 / the time limit for the horizon), unless set: the reference requires
  ``scaling_factor`` and defaults ``max_return`` to 100, which on MuJoCo clips every command to 100.
  Both algorithms then see the same command scale, so the comparison is of the algorithm.
- **Continuous actions of ``act`` are clipped** to the action bounds (the protocol needs bounded
  actions); in training the reference's raw output plus noise goes to the env, as there.
- **Seeds**: Python's, NumPy's (the continuous noise is ``np.random.normal``) and torch's global
  generators, the agent's ``seed`` (its ``np_random``: batches, commands, discrete actions), the action
  space's sampler and the first reset of each env come from the run's seeds (the reference resets
  unseeded).
- **Resuming**: the reference's ``save()`` writes only the model, not the heap or the generators, so the
  adapter has no resumable state: a resumed run restarts from step 0 and its manifest says so.

Hyperparameters are morl-baselines' defaults except where ``pcn``'s preset sets a value the reference
also has; then both use it (``ref_pcn.toml`` mirrors ``pcn.toml`` and the values ``pcn`` uses in every
preset, the MORL-FB paper's tuned ones): ``learning_rate`` (``lr``, 0.0023), ``batch_size`` (64),
``hidden_dim`` (``hidden``: 1024, cpu 256, smoke 32), ``gamma`` (1), ``noise`` (0.1), and in the smoke
preset ``num_er_episodes`` (``er_episodes``), ``num_step_episodes`` (``step_episodes``),
``num_model_updates`` (``model_updates``), ``max_buffer_size`` (``buffer_episodes``) and
``num_points_pf`` (``eval_commands``). The crowding threshold (0.2) is fixed in the reference.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
import torch

from morlbench.algorithms.reference._common import quiet, require_reference, seed_globals
from morlbench.core import commands
from morlbench.core.archive import ParetoArchive, non_dominated_mask
from morlbench.core.protocol import EnvHandle
from morlbench.core.seeding import SeedBundle


@dataclass(frozen=True, slots=True, kw_only=True)
class Config:
    name: ClassVar[str] = "ref-pcn"

    learning_rate: float = 1e-3
    """Adam learning rate (reference default 1e-3; the presets set pcn's 0.0023)."""

    gamma: float = 1.0
    """Discount of the returns-to-go."""

    batch_size: int = 256
    """(episode, time step) samples per update (reference default 256; the presets set pcn's 64)."""

    hidden_dim: int = 64
    """Width of the embeddings and the hidden layer (reference default 64)."""

    noise: float = 0.1
    """Continuous: standard deviation of the Gaussian added to training actions."""

    num_er_episodes: int = 20
    """Random episodes filling the heap, and the top-n episodes of each command choice."""

    num_step_episodes: int = 10
    """Episodes collected with each command."""

    num_model_updates: int = 50
    """Gradient updates per iteration."""

    max_buffer_size: int = 100
    """Episodes the heap holds."""

    num_points_pf: int = 100
    """Highest-ranked episodes the reference's evaluation re-runs as commands (internal steps)."""

    max_return: tuple[float, ...] | None = None
    """Clip of R̂ after each step, per objective; None: the env spec's bound (reference default 100)."""

    scaling_factor: tuple[float, ...] | None = None
    """Factors on (R̂, ĥ), d + 1 values; None: from the env spec as pcn (the reference requires it)."""

    log_every: int = 500
    """Env steps between two yielded diagnostics."""

    def __post_init__(self) -> None:
        for key in ("batch_size", "hidden_dim", "num_er_episodes", "num_step_episodes", "max_buffer_size",
                    "num_points_pf", "log_every"):
            if getattr(self, key) <= 0:
                raise ValueError(f"{key} must be positive")
        if self.num_model_updates < 0:
            raise ValueError("num_model_updates must be >= 0")
        if self.learning_rate <= 0 or self.noise < 0 or not 0.0 <= self.gamma <= 1.0:
            raise ValueError("learning_rate must be positive, noise >= 0 and gamma in [0, 1]")


class RefPCN:
    """morl-baselines' PCN agent trained step by step on morlbench's counted env; see the module docstring."""

    Config: ClassVar[type] = Config
    action_kinds: ClassVar[frozenset[str]] = frozenset({"discrete", "continuous"})
    #: the reference cannot save its state: a resumed run restarts from step 0 (the manifest says so).
    resumable: ClassVar[bool] = False

    def __init__(self, cfg: Config, env: EnvHandle, *, seeds: SeedBundle, device: str = "cpu") -> None:
        require_reference(Config.name)
        quiet()
        from morl_baselines.multi_policy.pcn.pcn import PCN, Transition

        self.cfg = cfg
        self.handle = env
        self.info = info = env.info
        self.env = env.make()
        seed = seed_globals(seeds)
        self.max_return = commands.max_return(info, cfg.max_return)  # the same command scale as pcn's
        self.agent = PCN(
            self.env, scaling_factor=commands.scaling(info, cfg.scaling_factor), learning_rate=cfg.learning_rate,
            gamma=cfg.gamma,
            batch_size=cfg.batch_size, hidden_dim=cfg.hidden_dim, noise=cfg.noise, log=False, seed=seed,
            device=device,
        )
        self.agent.global_step = 0
        self.agent.experience_replay = []
        self._transition = Transition
        self.env.action_space.seed(seed)
        self._reset_seed: int | None = seed
        self._eval_seed = seeds.int("ref-eval-env", bits=31)
        self._eval_env: Any = None
        if not info.discrete:
            self.low = np.asarray(info.action_low, dtype=np.float32)
            self.high = np.asarray(info.action_high, dtype=np.float32)
        self.steps = 0
        self.updates = 0
        self.episodes = 0
        self.phase = "fill"  # fill -> (update -> collect)*
        self.cursor = 0  # updates or episodes done in the phase
        self.command: tuple[np.ndarray, np.float32] | None = None
        self.obs: Any = None
        self.ep_command: tuple[np.ndarray, np.float32] | None = None
        self.transitions: list[Any] = []
        self._losses: list[float] = []
        self.archive = ParetoArchive(info.reward_dim)
        self._archive_key: tuple[int, int] | None = None
        self._rows: dict[str, Any] | None = None

    @property
    def warmup_steps(self) -> int:
        return int(self.cfg.num_er_episodes * self.info.max_episode_steps)

    # -- training ----------------------------------------------------------------------------
    def _diagnostics(self) -> dict[str, float]:
        out = {"train/episodes": float(self.episodes), "train/updates": float(self.updates),
               "train/buffer_size": float(len(self.agent.experience_replay))}
        if self._losses:
            out["train/loss"] = float(np.mean(self._losses))
            self._losses = []
        if self.command is not None:
            out["train/desired_horizon"] = float(self.command[1])
        return out

    def _env_step(self) -> None:
        agent = self.agent
        if self.obs is None:
            self.obs, _ = self.env.reset(seed=self._reset_seed)
            self._reset_seed = None  # the first reset seeds the env; later ones continue its RNG
            self.transitions = []
            if self.phase == "collect":
                assert self.command is not None
                self.ep_command = (self.command[0].copy(), np.float32(self.command[1]))
        if self.phase == "fill":
            action = self.env.action_space.sample()
        else:
            assert self.ep_command is not None
            action = agent._act(self.obs, self.ep_command[0], self.ep_command[1])
        next_obs, reward, terminated, truncated, _ = self.env.step(action)
        self.steps += 1
        agent.global_step = self.steps
        self.transitions.append(self._transition(self.obs, action, np.float32(reward).copy(), next_obs, terminated))
        if self.phase == "collect":  # as _run_episode updates the command
            desired, horizon = self.ep_command
            self.ep_command = (np.clip(desired - reward, None, self.max_return, dtype=np.float32),
                               np.float32(max(horizon - 1, 1.0)))
        if terminated or truncated:
            agent._add_episode(self.transitions, max_size=self.cfg.max_buffer_size, step=agent.global_step)
            self.transitions = []
            self.obs = None
            self.episodes += 1
            self.cursor += 1
            target = self.cfg.num_er_episodes if self.phase == "fill" else self.cfg.num_step_episodes
            if self.cursor == target:
                self.phase, self.cursor = "update", 0
        else:
            self.obs = next_obs

    def train(self, until_env_step: int) -> Iterator[dict[str, float]]:
        cfg = self.cfg
        while self.steps < until_env_step:
            if self.phase == "update":
                if self.cursor < cfg.num_model_updates:
                    loss, _ = self.agent.update()
                    self._losses.append(float(loss.detach().cpu()))
                    self.updates += 1
                    self.cursor += 1
                    yield {}
                    continue
                desired, horizon = self.agent._choose_commands(cfg.num_er_episodes)
                self.command = (np.asarray(desired, dtype=np.float32), np.float32(horizon))
                self.phase, self.cursor = "collect", 0
            self._env_step()
            if self.steps % cfg.log_every == 0 or self.steps == until_env_step:
                yield self._diagnostics()
            else:
                yield {}

    # -- the reference's evaluation (internal steps) -----------------------------------------
    def begin_evaluation(self, seed: int) -> None:
        """Called by the harness before each evaluation: re-run the reference's evaluation if the
        heap or the network changed since the last one, and forget the previous rows' commands."""
        self._rows = None
        key = (self.steps, self.updates)
        if key == self._archive_key:
            return
        self._archive_key = key
        self.archive = ParetoArchive(self.info.reward_dim)
        agent = self.agent
        if not agent.experience_replay:
            return
        if self._eval_env is None:
            self._eval_env = self.handle.make(internal=True)
            self._eval_env.reset(seed=self._eval_seed)
        heap = list(agent.experience_replay)
        try:
            n = min(self.cfg.num_points_pf, len(heap))
            episodes = agent._nlargest(n)
        finally:
            agent.experience_replay = heap  # the evaluation leaves the heap's priorities as they were
        for entry in episodes:
            transitions = entry[2]
            desired = np.float32(transitions[0].reward).copy()
            horizon = np.float32(len(transitions))
            rollout = agent._run_episode(self._eval_env, desired, horizon, self.max_return, eval_mode=True)
            rewards = np.stack([np.asarray(t.reward, dtype=np.float64) for t in rollout])
            value = (self.cfg.gamma ** np.arange(len(rewards)))[:, None] * rewards
            self.archive.add(int(entry[1]), value.sum(axis=0), {"return": desired, "horizon": horizon})

    # -- protocol ----------------------------------------------------------------------------
    def _commands(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Candidate (ids, values, R̂, ĥ): the archive, else the heap's non-dominated returns."""
        d = self.info.reward_dim
        if len(self.archive):
            payloads = [self.archive.payload(int(i)) for i in self.archive.ids]
            return (np.asarray(self.archive.ids, dtype=np.int64), np.asarray(self.archive.values),
                    np.stack([p["return"] for p in payloads]).astype(np.float32),
                    np.asarray([p["horizon"] for p in payloads], dtype=np.float32))
        heap = self.agent.experience_replay
        if heap:
            returns = np.stack([np.asarray(e[2][0].reward, dtype=np.float32) for e in heap])
            keep = np.flatnonzero(non_dominated_mask(returns))
            return (np.asarray([heap[i][1] for i in keep], dtype=np.int64), returns[keep].astype(np.float64),
                    returns[keep], np.asarray([len(heap[i][2]) for i in keep], dtype=np.float32))
        return (np.array([-1]), np.zeros((1, d)), np.zeros((1, d), dtype=np.float32),
                np.array([self.info.max_episode_steps], dtype=np.float32))

    def _selection(self, prefs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ids, values, desired, horizon = self._commands()
        lam = np.asarray(prefs, dtype=np.float64).reshape(len(prefs), -1)
        rows = np.argmax(lam @ values.T, axis=1)
        return ids[rows], desired[rows].copy(), horizon[rows].copy()

    def policy_ids(self, prefs: np.ndarray) -> np.ndarray:
        """Id of the command ``act`` starts each row's episode with, ``(n,)`` int64."""
        return self._selection(prefs)[0]

    @torch.no_grad()
    def act(self, obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        """The reference's greedy ``_act`` under each row's command (updated through :meth:`observe`)."""
        _, desired, horizon = self._selection(prefs)
        self._rows = commands.continue_rows(self._rows, desired, horizon, len(obs))
        o = np.asarray(obs, dtype=np.float32).reshape(len(obs), -1)
        out = [self.agent._act(o[i], desired[i], horizon[i], eval_mode=True) for i in range(len(o))]
        if self.info.discrete:
            return np.asarray(out, dtype=np.int64).reshape(len(o))
        return np.clip(np.asarray(out, dtype=np.float32).reshape(len(o), -1), self.low, self.high)

    def observe(self, rewards: np.ndarray, ended: np.ndarray, kept: np.ndarray) -> None:
        """The evaluator's report after a step: update each row's command as ``_run_episode`` does."""
        self._rows = commands.observed_rows(self._rows, rewards, ended, kept, self.max_return)

    def state_dict(self) -> dict[str, Any]:
        """Only the step count: the reference has no resumable state (see ``resumable``)."""
        return {"steps": self.steps, "resumable": False}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        raise RuntimeError(f"{Config.name} cannot resume from a checkpoint (morl-baselines cannot save its "
                           "state); the runner restarts it from step 0")
