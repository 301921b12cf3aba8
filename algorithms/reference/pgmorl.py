"""``ref-pgmorl``: morl-baselines' PGMORL (``morl_baselines/multi_policy/pgmorl/pgmorl.py`` with its learner
``morl_baselines/single_policy/ser/mo_ppo.py``, release 1.3.0), driven under morlbench's protocol: the
reference for ``pgmorl``.

How it is driven: morl-baselines' ``PGMORL`` builds its own environments from an env id and its
``train()`` runs a whole budget in one call, printing and evaluating on its own. The adapter builds the
agent with the env id resolved to morlbench's **counted** envs (while the agent is constructed,
``mo_gymnasium.make`` hands out ``env.make()`` envs, so its ``make_env`` wrappers — action clipping,
observation normalisation and clipping, per-objective reward normalisation and clipping, episode
statistics — and its ``MOSyncVectorEnv`` wrap them, as they wrap their own), then runs the body of
``train()`` itself with the agent's own pieces: the warm-up population (one MO-PPO agent per weight of
its ``generate_weights(delta_weight)`` grid), ``warmup_iterations`` iterations of every agent in turn,
then generations of its task selection (``__task_weight_selection``: prediction model, HV + sparsity,
deep copies with new weights) and ``evolutionary_iterations`` iterations, every generation followed by
the evaluation of every agent (``policy_eval``), whose result goes into its performance buffer, its
Pareto archive and its prediction model. An MO-PPO iteration is run as its ``train`` runs it — the vector
env reset with the agent's seed, ``steps_per_iteration`` vector steps of ``get_action_and_value`` into its
batch, its ``__compute_advantages`` and ``update()`` — one vector step per yield. The population's
evaluations run on an ``env.make(internal=True)`` env (``internal_eval_steps``); everything the agent
prints is swallowed and it never logs (``log=False``, wandb disabled).

Budget: every step of every sub-env counts (a sub-env that the vector env auto-resets is not stepped
and not counted). Training stops at exactly ``until_env_step``: when fewer steps are left than the
vector step needs, the first sub-envs take them alone (their transitions are dropped) and the agent's
iteration is restarted from its reset if ``train`` is called again (the reference resets the vector
env with the same seed at every iteration anyway).

``act`` (the per-λ rule of morlbench's ``pgmorl``): the policy of the reference's Pareto archive with
the largest λᵀv̂ (v̂: its own evaluation's discounted vector return), before the first evaluation the
current agent whose weight maximises λᵀw; its mean action (``actor_mean``) on the observation
normalised and clipped by the training vector env's first sub-env wrappers (statistics frozen while
acting), clipped to the action bounds. ``policy_ids``: ids count the evaluations (the k-th evaluated
agent has id k); before the first evaluation −1 − i for agent i.

Deviations from the reference's ``train()``, and why:

- **The origin and HV reference point** (user arguments of the reference) are, as ``pgmorl`` takes
  them, the component-wise minimum of the untrained population's v̂ at step 0: no such point is known
  per env, and both algorithms then use the same rule.
- **``eval_episodes``** (the reference's ``policy_eval`` default 5, not a PGMORL argument) mirrors
  ``pgmorl``'s value per preset, so that both spend the same internal evaluation steps.
- **Iterations until the budget**: the reference derives its number of iterations from
  ``total_timesteps`` (at least warm-up + one generation); here generations continue until the
  budget ends. ``anneal_lr`` is not offered (it needs that number).
- **Greedy actions** are the mean on normalised observations: the reference's ``eval`` samples
  actions (from torch's global generator, which ``act`` must not advance) and its own evaluation
  feeds raw observations to a policy trained on normalised ones.
- **Seeds**: the agent's ``seed`` (its MO-PPO agents, its vector env's resets), and Python's, NumPy's
  and torch's global generators come from the run's seeds; the evaluation env's first reset too.
- **Resuming**: the reference cannot save its population, so a resumed run restarts from step 0 and its
  manifest says so.

The reference supports 2 and 3 objectives only (its performance buffer): a run on an env with more is
refused before training (exit code 2); continuous actions only.

Hyperparameters are morl-baselines' defaults except where ``pgmorl``'s preset sets a value the
reference also has; then both use it (``ref_pgmorl.toml`` mirrors ``pgmorl.toml``, with d-dependent
values per env): ``num_envs``, ``steps_per_iteration``, ``warmup_iterations``,
``evolutionary_iterations`` (``evolution_iterations``), ``num_weight_candidates``,
``num_performance_buffer`` (``buffer_bins``), ``performance_buffer_size`` (``buffer_size``),
``delta_weight`` (1 / ``weight_divisions``), ``sparsity_coef``, ``gamma``, ``learning_rate`` (``lr``),
``net_arch`` (``hidden``), ``num_minibatches``, ``update_epochs``, ``ent_coef``, ``vf_coef``.
"""

from __future__ import annotations

import contextlib
import io
import types
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, ClassVar

import gymnasium as gym
import numpy as np
import torch

from morlbench.algorithms.reference._common import ReferenceUnavailable, quiet, require_reference, seed_globals
from morlbench.core.protocol import EnvHandle
from morlbench.core.seeding import SeedBundle


@dataclass(frozen=True, slots=True, kw_only=True)
class Config:
    name: ClassVar[str] = "ref-pgmorl"

    num_envs: int = 4
    """Sub-envs of the shared vector env."""

    steps_per_iteration: int = 2048
    """Vector steps of one MO-PPO iteration."""

    warmup_iterations: int = 80
    """Iterations of every warm-up agent."""

    evolutionary_iterations: int = 20
    """Iterations of every agent per generation."""

    num_weight_candidates: int = 7
    """K (stored by the reference; its selection scores every weight of the δ/2 grid)."""

    num_performance_buffer: int = 100
    """Bins of the performance buffer (3 objectives: its grid resolution)."""

    performance_buffer_size: int = 2
    """Policies per bin."""

    delta_weight: float = 0.2
    """Spacing of the warm-up weight grid (the population is its size)."""

    sparsity_coef: float = -1.0
    """α of HV + α·sparsity in the task selection."""

    gamma: float = 0.995
    """Discount factor."""

    net_arch: tuple[int, ...] = (64, 64)
    """Hidden widths of the actor and the vector critic."""

    num_minibatches: int = 32
    """Minibatches per PPO epoch."""

    update_epochs: int = 10
    """PPO epochs per iteration."""

    learning_rate: float = 3e-4
    """Adam learning rate."""

    clip_coef: float = 0.2
    """PPO clip coefficient."""

    ent_coef: float = 0.0
    """Entropy coefficient."""

    vf_coef: float = 0.5
    """Value-loss coefficient."""

    clip_vloss: bool = True
    """Clip the value loss."""

    max_grad_norm: float = 0.5
    """Gradient-norm clip."""

    norm_adv: bool = True
    """Normalise advantages per minibatch."""

    target_kl: float | None = None
    """Early stop of the epochs on this approximate KL (None: never)."""

    gae: bool = True
    """Generalised advantage estimation."""

    gae_lambda: float = 0.95
    """GAE λ."""

    eval_episodes: int = 5
    """Episodes of each agent's evaluation (policy_eval; internal steps)."""

    log_every: int = 2048
    """Env steps between two yielded diagnostics."""

    def __post_init__(self) -> None:
        for key in ("num_envs", "steps_per_iteration", "num_weight_candidates", "num_performance_buffer",
                    "performance_buffer_size", "num_minibatches", "update_epochs", "eval_episodes", "log_every"):
            if getattr(self, key) <= 0:
                raise ValueError(f"{key} must be positive")
        if self.warmup_iterations < 1 or self.evolutionary_iterations < 1:
            raise ValueError("warmup_iterations and evolutionary_iterations must be >= 1")
        if not 0.0 < self.delta_weight <= 1.0:
            raise ValueError("delta_weight must be in (0, 1]")
        if not self.net_arch or any(h <= 0 for h in self.net_arch):
            raise ValueError("net_arch must be a non-empty list of positive widths")


class _Tally(gym.Wrapper):
    """Counts the steps a sub-env takes (the adapter's view of the harness's count)."""

    def __init__(self, env: Any, owner: RefPGMORL) -> None:
        super().__init__(env)
        self._owner = owner

    def step(self, action: Any) -> Any:
        out = self.env.step(action)
        self._owner.steps += 1
        return out


class RefPGMORL:
    """morl-baselines' PGMORL population trained on morlbench's counted envs; see the module docstring."""

    Config: ClassVar[type] = Config
    action_kinds: ClassVar[frozenset[str]] = frozenset({"continuous"})
    #: the reference cannot save its state: a resumed run restarts from step 0 (the manifest says so).
    resumable: ClassVar[bool] = False

    @staticmethod
    def check_config(cfg: Config, reward_dim: int) -> None:
        """Refuse (before any compute: exit code 2) what the reference cannot run."""
        if reward_dim not in (2, 3):
            raise ValueError(f"ref-pgmorl: morl-baselines' PGMORL supports 2 or 3 objectives (its performance "
                             f"buffer), this env has {reward_dim}; use pgmorl")

    def __init__(self, cfg: Config, env: EnvHandle, *, seeds: SeedBundle, device: str = "cpu") -> None:
        require_reference(Config.name)
        quiet()
        try:
            self.check_config(cfg, env.info.reward_dim)
        except ValueError as err:
            raise ReferenceUnavailable(str(err)) from None
        import mo_gymnasium
        from morl_baselines.multi_policy.pgmorl import pgmorl as ref

        self.cfg = cfg
        self.handle = env
        self.info = info = env.info
        self.steps = 0
        seed = seed_globals(seeds)
        self._generate_weights = ref.generate_weights
        made = {"n": 0}

        def make(*_args: Any, **_kwargs: Any) -> Any:
            made["n"] += 1  # the first is PGMORL's probe env (never stepped), then the training sub-envs
            return env.make(internal=True) if made["n"] == 1 else _Tally(env.make(), self)

        # Only the two reference modules see the substitute (their ``mo_gym`` name), for the construction.
        from morl_baselines.single_policy.ser import mo_ppo

        substitute = types.SimpleNamespace(make=make, wrappers=mo_gymnasium.wrappers)
        modules = (ref, mo_ppo)
        saved = [m.mo_gym for m in modules]
        for m in modules:
            m.mo_gym = substitute
        try:
            with contextlib.redirect_stdout(io.StringIO()):
                self.agent = ref.PGMORL(
                    env_id=info.name, origin=np.zeros(info.reward_dim), num_envs=cfg.num_envs,
                    pop_size=len(ref.generate_weights(cfg.delta_weight, info.reward_dim)),
                    warmup_iterations=cfg.warmup_iterations, steps_per_iteration=cfg.steps_per_iteration,
                    evolutionary_iterations=cfg.evolutionary_iterations,
                    num_weight_candidates=cfg.num_weight_candidates,
                    num_performance_buffer=cfg.num_performance_buffer,
                    performance_buffer_size=cfg.performance_buffer_size, delta_weight=cfg.delta_weight,
                    sparsity_coef=cfg.sparsity_coef, gamma=cfg.gamma, seed=seed, log=False,
                    net_arch=list(cfg.net_arch), num_minibatches=cfg.num_minibatches,
                    update_epochs=cfg.update_epochs, learning_rate=cfg.learning_rate, clip_coef=cfg.clip_coef,
                    ent_coef=cfg.ent_coef, vf_coef=cfg.vf_coef, clip_vloss=cfg.clip_vloss,
                    max_grad_norm=cfg.max_grad_norm, norm_adv=cfg.norm_adv, target_kl=cfg.target_kl, gae=cfg.gae,
                    gae_lambda=cfg.gae_lambda, device=device,
                )
        finally:
            for m, original in zip(modules, saved, strict=True):
                m.mo_gym = original
        self.agent.global_step = 0
        self.steps = 0  # the sub-envs' construction resets are not steps
        self.eval_env = env.make(internal=True)
        self.eval_env.reset(seed=seeds.int("ref-eval-env", bits=31))
        self.low = np.asarray(info.action_low, dtype=np.float32)
        self.high = np.asarray(info.action_high, dtype=np.float32)
        self.before = [np.zeros(info.reward_dim) for _ in self.agent.agents]
        self.phase = "init"  # init -> warmup -> (select -> evolve)*
        self.iteration = 0  # iterations of the phase done by every agent
        self.slot = 0  # the agent whose iteration runs
        self.t = 0  # vector steps of that iteration
        self.cut = False  # the last train call ended inside a vector step
        self.generation = 0
        self.updates = 0
        self.next_id = 0
        self._ids: dict[int, tuple[Any, int]] = {}  # id() of an archived agent -> (it, its policy id)
        self._obs: torch.Tensor | None = None
        self._done: torch.Tensor | None = None

    @property
    def warmup_steps(self) -> int:
        return 0

    # -- the reference's evaluation of every agent (internal steps) --------------------------
    def _evaluate_all(self, *, predict: bool) -> None:
        agent = self.agent
        evals = []
        with contextlib.redirect_stdout(io.StringIO()):
            for a in agent.agents:
                evals.append(np.asarray(a.policy_eval(self.eval_env, num_episodes=self.cfg.eval_episodes,
                                                      weights=a.np_weights, log=False)[3], dtype=np.float64))
        if self.phase == "init":  # the origin / HV reference point: the untrained population's minimum
            self.origin = np.min(np.stack(evals), axis=0)
            agent.population.origin = -self.origin
        for i, (a, value) in enumerate(zip(agent.agents, evals, strict=True)):
            agent.population.add(a, value)
            agent.archive.add(a, value)
            for ind in agent.archive.individuals:  # the entry keeps ind alive, so its id() is never reused
                self._ids.setdefault(id(ind), (ind, self.next_id))
            self.next_id += 1
            if predict:
                agent.predictor.add(a.weights.detach().cpu().numpy(), self.before[i], value)
            self.before[i] = value

    # -- training ----------------------------------------------------------------------------
    def _begin_iteration(self) -> None:
        a = self.agent.agents[self.slot]
        a.global_step = self.agent.global_step
        obs, _ = a.envs.reset(seed=a.seed)
        self._obs = torch.Tensor(obs).to(a.device)
        self._done = torch.zeros(a.num_envs).to(a.device)
        a.batch.ptr = 0
        self.t = 0

    def _vector_step(self, until_env_step: int) -> bool:
        """One vector step of the running iteration; False when the budget ended inside it."""
        a = self.agent.agents[self.slot]
        envs = a.envs
        stepping = np.flatnonzero(~envs._autoreset_envs)
        with torch.no_grad():
            action, logprob, _, value = a.networks.get_action_and_value(self._obs)
            value = value.view(a.num_envs, a.networks.reward_dim)
        left = until_env_step - self.steps
        if left < len(stepping):  # the first sub-envs take the last steps alone; the iteration is cut
            for i in stepping[:left]:
                envs.envs[i].step(action[i].cpu().numpy())
            self.cut = True
            return False
        a.global_step += a.num_envs
        next_obs, reward, terminated, _, _ = envs.step(action.cpu().numpy())
        reward = torch.tensor(reward).to(a.device).view(a.num_envs, a.networks.reward_dim)
        a.batch.add(self._obs, action, logprob, reward, self._done, value)
        self._obs, self._done = torch.Tensor(next_obs).to(a.device), torch.Tensor(terminated).to(a.device)
        self.t += 1
        return True

    def _end_iteration(self) -> None:
        a = self.agent.agents[self.slot]
        a.returns, a.advantages = a._MOPPO__compute_advantages(self._obs, self._done)
        a.update()
        self.updates += 1
        self.agent.global_step += self.cfg.steps_per_iteration * self.cfg.num_envs
        self.slot += 1
        self.t = 0
        if self.slot == len(self.agent.agents):
            self.slot = 0
            self.iteration += 1
            target = self.cfg.warmup_iterations if self.phase == "warmup" else self.cfg.evolutionary_iterations
            if self.iteration == target:
                self._evaluate_all(predict=True)
                self.phase, self.iteration = "select", 0

    def _diagnostics(self) -> dict[str, float]:
        return {"train/generation": float(self.generation), "train/updates": float(self.updates),
                "train/archive_size": float(len(self.agent.archive.individuals))}

    def train(self, until_env_step: int) -> Iterator[dict[str, float]]:
        cfg = self.cfg
        if self.phase == "init":
            self._evaluate_all(predict=False)
            self.phase = "warmup"
        while self.steps < until_env_step:
            if self.phase == "select":
                with contextlib.redirect_stdout(io.StringIO()):
                    self.agent._PGMORL__task_weight_selection(ref_point=self.origin)
                self.generation += 1
                self.phase = "evolve"
            if self.t == 0 or self.cut:
                self.cut = False
                self._begin_iteration()
            before = self.steps
            whole = self._vector_step(until_env_step)
            if whole and self.t == cfg.steps_per_iteration:
                self._end_iteration()
            if before // cfg.log_every != self.steps // cfg.log_every or self.steps == until_env_step:
                yield self._diagnostics()
            else:
                yield {}

    # -- protocol ----------------------------------------------------------------------------
    def _candidates(self) -> tuple[np.ndarray, list[Any], np.ndarray]:
        archive = self.agent.archive
        if archive.individuals:
            ids = np.asarray([self._ids[id(ind)][1] for ind in archive.individuals], dtype=np.int64)
            return ids, list(archive.individuals), np.asarray(archive.evaluations, dtype=np.float64)
        agents = self.agent.agents
        weights = np.stack([a.weights.detach().cpu().numpy() for a in agents]).astype(np.float64)
        return -1 - np.arange(len(agents)), list(agents), weights

    def policy_ids(self, prefs: np.ndarray) -> np.ndarray:
        """Id of the policy ``act`` uses for each preference row, ``(n,)`` int64."""
        ids, _, values = self._candidates()
        lam = np.asarray(prefs, dtype=np.float64).reshape(len(prefs), -1)
        return ids[np.argmax(lam @ values.T, axis=1)]

    def _normalise(self, obs: np.ndarray) -> np.ndarray:
        """The first training sub-env's observation wrappers, with their statistics frozen."""
        wrapper = self.agent.env.envs[0]
        chain = []
        while isinstance(wrapper, gym.Wrapper):
            chain.append(wrapper)
            wrapper = wrapper.env
        for w in reversed(chain):  # innermost first, as an observation passes them
            if isinstance(w, gym.wrappers.NormalizeObservation):
                update = w.update_running_mean
                w.update_running_mean = False
                try:
                    obs = w.observation(obs)
                finally:
                    w.update_running_mean = update
            elif isinstance(w, gym.wrappers.TransformObservation):
                obs = w.func(obs)
        return np.asarray(obs, dtype=np.float32)

    @torch.no_grad()
    def act(self, obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        """The mean action of the policy maximising λᵀv̂, per row; no random stream."""
        _ids, policies, values = self._candidates()
        lam = np.asarray(prefs, dtype=np.float64).reshape(len(prefs), -1)
        rows_of = np.argmax(lam @ values.T, axis=1)
        o = self._normalise(np.asarray(obs, dtype=np.float32).reshape(len(obs), -1))
        out = np.zeros((len(o), self.info.action_dim), dtype=np.float32)
        for k in np.unique(rows_of):
            rows = np.flatnonzero(rows_of == k)
            net = policies[int(k)].networks
            out[rows] = net.actor_mean(torch.as_tensor(o[rows])).cpu().numpy()
        return np.clip(out, self.low, self.high)

    def state_dict(self) -> dict[str, Any]:
        """Only the step count: the reference has no resumable state (see ``resumable``)."""
        return {"steps": self.steps, "resumable": False}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        raise RuntimeError(f"{Config.name} cannot resume from a checkpoint (morl-baselines cannot save its "
                           "state); the runner restarts it from step 0")
