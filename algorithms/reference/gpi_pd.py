"""``ref-gpi-pd``: morl-baselines' GPI-PD (``morl_baselines/multi_policy/gpi_pd/gpi_pd.py``, class ``GPIPD``,
and ``gpi_pd_continuous_action.py``, class ``GPIPDContinuousAction``, release 1.3.0), driven under
morlbench's protocol: the reference for ``gpi-pd``. ``ref-gpi-ls`` (``gpi_ls.py``) is the same driver with
the switches that make these classes GPI-LS (``dyna = False``, and ``gpi_pd = False`` for discrete
actions: exactly what morl-baselines' ``GPILS`` / ``GPILSContinuousAction`` subclasses set).

How it is driven: the reference's ``train()`` runs a whole budget in one call, prints, evaluates, logs and
saves a checkpoint per iteration, so this adapter runs the body of that loop itself with the agent's own
pieces, one env step per yield:

- **Weight selection** (every ``timesteps_per_iter`` env steps, at the start): the weight support of the
  reference's ``LinearSupport`` (GPI-LS priority, no threshold) is set as the agent's support, and its
  ``next_weight(algo="gpi-ls", gpi_agent=agent, env=..., rep_eval=num_eval_episodes_for_front)`` picks the
  next weight w with the agent acting by GPI, as ``train()`` calls it. Those evaluation rollouts (the
  reference's nested loop: every corner is re-evaluated for every corner) run on an
  ``env.make(internal=True)`` env: ``internal_eval_steps``, outside the budget. The training set is
  M = support + ``get_corner_weights(top_k=4)`` + [w].
- **One iteration** as ``train_iteration`` runs it (``change_w_every_episode``): M deduplicated with the
  reference's ``unique_tol`` and set as the support, discrete PER priorities recomputed with its
  ``_reset_priorities(w)``, the env reset; then per step its warm-up (``action_space.sample()`` while
  ``global_step < learning_starts``), its training action (discrete ``_act``: ε-greedy GPI; continuous:
  ``policy(obs, w)`` with its exploration noise), its replay buffer's ``add``, with Dyna its ensemble's
  ``fit`` on the whole replay buffer every ``dynamics_train_freq`` steps and its ``_rollout_dynamics(w)``
  every ``dynamics_rollout_freq`` steps from ``dynamics_rollout_starts``, its ``update(w)``; after every
  episode a new behaviour weight ``random.choice`` of M.
- **After the iteration**: every weight of M is evaluated with the reference's ``policy_evaluation_mo``
  (``num_eval_episodes_for_front`` episodes, internal steps) and added to linear support with
  ``add_solution``, as ``train()`` does.

It stops at exactly ``until_env_step`` (the harness counts the steps; an iteration cut by the end of a
``train`` call continues on the next). The agent is built with ``log=False`` and wandb disabled; what it
and its linear support print is swallowed; it never evaluates for logging, saves or writes a file.

``act(obs, prefs)`` is the reference's ``eval(obs, w)``: discrete, GPI over the current support (its
Q-networks switched to evaluation mode, no dropout), row by row as it takes one observation; continuous,
π(obs, w) on the batch (``use_gpi`` off, the reference's default: GPI only selects weights). Before the
first support exists (the harness's step-0 evaluation), discrete ``act`` is ``eval`` with ``use_gpi``
off (greedy on the minimum of its Q-networks at λ), since GPI over an empty support is undefined.

Deviations from the reference's ``train()``, and why:

- **Exact budget, iterations until it ends**: the reference runs ``total_timesteps // timesteps_per_iter``
  whole iterations; here iterations continue until the harness's budget ends, the last one possibly cut.
  If linear support ever returned no weight (its queue empty: the reference stops training), training
  continues with the last training set.
- **No logging-only work**: the ``equally_spaced_weights`` front evaluations and the ``eval_freq``
  policy evaluations that ``train()`` runs only when logging are skipped (they never change training).
- **The behaviour weight drawn after each episode** is a uniform draw from M, as the reference's
  ``random.choice``, but from a generator of its own seeded from the run's seeds: the reference uses
  Python's global generator (shared with its batch-weight mixes), and algorithm code draws only from
  explicit generators. The distribution is the reference's; the exact stream differs.
- **Seeds**: Python's (the batch weight mixes of ``update``), NumPy's
  (prioritised sampling, the ensemble's holdout split and elites) and torch's (dropout, Gaussian noise,
  the ensemble's samples) global generators, the agent's ``seed`` (its ε-greedy draws), the action
  space's warm-up sampler and the first reset of the training and evaluation envs come from the run's
  seeds (the reference resets unseeded).
- **Resuming**: the reference's ``save()`` writes its networks and buffer to files of its own, not its
  linear support or generators, so the adapter has no resumable state: a resumed run restarts from
  step 0 and its manifest says so.

Refused before training (exit code 2): model-based runs (``dyna = true``) on envs without a termination
function in morl-baselines. Its ``ModelEnv`` picks one by a substring of the env id and raises
``NotImplementedError`` for the rest: Walker2d, Ant, Fruit Tree. morlbench's custom envs (hopper2d,
hopper4d, humanoid5d) are refused too: their ids would match the Hopper / Humanoid rules by substring,
rules written for other envs. On dst the reference has a rule, written for the float-state concave map
(it reads ``CONCAVE_MAP[int(10·s')]``); on morlbench's dst (integer coordinates, convex map) it calls
every imagined transition non-terminal. The adapter runs it as it is: that is the reference. (The rule
imports its map from ``mo_gymnasium.deep_sea_treasure``, a module mo-gymnasium has since moved to
``mo_gymnasium.envs.deep_sea_treasure``, so with the mo-gymnasium the extra installs the reference's first
DST model rollout raises ``ModuleNotFoundError``; the adapter binds the old module name to the moved module
so that the rule runs as written.)

Hyperparameters are morl-baselines' defaults (fields left ``None`` / empty take the class default of the
action kind) except where ``gpi-pd``'s preset sets a value the reference also has; then both use it
(``ref_gpi_pd.toml`` mirrors ``gpi_pd.toml``, names in brackets are ours): ``timesteps_per_iter``
(``steps_per_iteration``), ``num_eval_episodes_for_front`` (``eval_episodes``), ``learning_rate``
(``lr``), ``batch_size``, ``net_arch`` (``hidden``), ``buffer_size``, ``learning_starts``,
``gradient_updates``, ``target_net_update_freq`` (``target_update_every``), ``dynamics_net_arch``
(``dynamics_hidden``), ``dynamics_train_freq`` (``dynamics_train_every``), ``dynamics_rollout_starts``,
``dynamics_rollout_freq`` (``dynamics_rollout_every``), ``dynamics_rollout_batch_size``
(``dynamics_rollout_batch``), ``dynamics_rollout_len``, ``dynamics_buffer_size``,
``dynamics_uncertainty_threshold`` (``dynamics_max_uncertainty``; continuous ``dynamics_min_uncertainty``),
``real_ratio`` (continuous ``dynamics_real_ratio``). In the discrete reference one number,
``dynamics_rollout_starts``, is both the first model rollout and the step from which ``update`` makes
``gradient_updates`` updates instead of one (ours has ``single_update_until`` apart); the presets mirror
our ``dynamics_rollout_starts``. morlbench-only knobs have no counterpart: ``eval_max_steps``, ``top_k``
(fixed at 4 in the reference's ``train``), ``dynamics_fit_max_samples``, ``dynamics_max_epochs`` and the
other fit settings (the reference's ``fit`` runs with its defaults: whole buffer, up to 200 epochs).
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from random import Random
from typing import Any, ClassVar

import numpy as np
import torch

from morlbench.algorithms.reference._common import (
    ReferenceUnavailable,
    quiet,
    require_reference,
    seed_globals,
    silenced,
)
from morlbench.core.protocol import EnvHandle
from morlbench.core.seeding import SeedBundle

#: morlbench envs whose model-based runs the reference cannot do (see the module docstring).
NO_TERMINATION = frozenset({"walker2d", "ant3d", "fruit-tree", "fruit-tree5", "fruit-tree7"})
#: morlbench's own envs: the reference's termination rules were not written for them.
CUSTOM_ENVS = frozenset({"hopper2d", "hopper4d", "humanoid5d"})

#: class defaults of the reference per action kind, for the fields left None / empty
KIND_DEFAULTS: dict[str, dict[str, Any]] = {
    "discrete": {"net_arch": (256, 256, 256, 256), "buffer_size": 1_000_000, "min_priority": 0.01, "tau": 1.0,
                 "dynamics_net_arch": (256, 256, 256), "dynamics_rollout_len": 1, "dynamics_rollout_starts": 5000,
                 "dynamics_rollout_batch_size": 25_000, "dynamics_buffer_size": 100_000,
                 "dynamics_uncertainty_threshold": 1.5, "real_ratio": 0.5},
    "continuous": {"net_arch": (256, 256), "buffer_size": 400_000, "min_priority": 0.1, "tau": 0.005,
                   "dynamics_net_arch": (200, 200, 200, 200), "dynamics_rollout_len": 5,
                   "dynamics_rollout_starts": 1000, "dynamics_rollout_batch_size": 50_000,
                   "dynamics_buffer_size": 200_000, "dynamics_uncertainty_threshold": 2.0, "real_ratio": 0.1},
}


@dataclass(frozen=True, slots=True, kw_only=True)
class LSConfig:
    """The settings ``ref-gpi-ls`` and ``ref-gpi-pd`` share (reference names, reference defaults)."""

    timesteps_per_iter: int = 10_000
    """Env steps of one linear-support iteration (``train``'s argument)."""

    num_eval_episodes_for_front: int = 5
    """Episodes per weight of the corner and support evaluations (internal env steps)."""

    learning_rate: float = 3e-4
    """Adam learning rate of every network."""

    gamma: float = 0.99
    """Discount factor (also of the evaluations' vector returns)."""

    batch_size: int = 128
    """Minibatch size before the support-set repetition."""

    net_arch: tuple[int, ...] = ()
    """Hidden widths; empty: [256, 256, 256, 256] discrete, [256, 256] continuous."""

    buffer_size: int | None = None
    """Replay capacity; None: 1,000,000 discrete, 400,000 continuous."""

    learning_starts: int = 100
    """Uniform-random warm-up steps (updates start at this step)."""

    gradient_updates: int = 20
    """Gradient updates per env step."""

    per: bool = True
    """Prioritised replay."""

    per_alpha: float = 0.6
    """Priority exponent (``alpha_per`` discrete, ``alpha`` continuous)."""

    min_priority: float | None = None
    """Priority floor (discrete also the Huber threshold); None: 0.01 discrete, 0.1 continuous."""

    num_nets: int = 2
    """Q-networks (``num_nets`` discrete, ``num_q_nets`` continuous)."""

    tau: float | None = None
    """Target update coefficient; None: 1.0 discrete (hard copies), 0.005 continuous."""

    initial_epsilon: float = 0.01
    """Discrete: ε of the ε-greedy training action at the start."""

    final_epsilon: float = 0.01
    """Discrete: ε at the end of its decay."""

    epsilon_decay_steps: int | None = None
    """Discrete: steps of the linear ε decay (None: fixed ε)."""

    target_net_update_freq: int = 1000
    """Discrete: env steps between hard target copies (with tau = 1)."""

    max_grad_norm: float | None = None
    """Discrete: gradient-norm clip (None: none)."""

    drop_rate: float = 0.01
    """Discrete: dropout of the Q-networks' hidden layers (continuous: fixed at 0.01 in the reference)."""

    layer_norm: bool = True
    """Discrete: LayerNorm in the Q-networks (continuous: always on in the reference)."""

    dynamics_rollout_starts: int | None = None
    """Discrete: from this step ``update`` makes gradient_updates updates (one before), and with Dyna
    the model rollouts start; continuous: the first model rollout. None: 5000 discrete, 1000 continuous."""

    delay_policy_update: int = 2
    """Continuous: critic updates per actor update."""

    policy_noise: float = 0.2
    """Continuous: σ of the exploration and target smoothing noise."""

    noise_clip: float = 0.5
    """Continuous: clip of the target smoothing noise."""

    log_every: int = 1000
    """Env steps between two yielded diagnostics."""

    def __post_init__(self) -> None:
        for key in ("timesteps_per_iter", "num_eval_episodes_for_front", "batch_size", "gradient_updates",
                    "num_nets", "target_net_update_freq", "delay_policy_update", "log_every"):
            if getattr(self, key) <= 0:
                raise ValueError(f"{key} must be positive")
        if self.learning_starts < 0:
            raise ValueError("learning_starts must be >= 0")
        if any(h <= 0 for h in self.net_arch):
            raise ValueError("net_arch must hold positive widths")
        if self.buffer_size is not None and self.buffer_size <= 0:
            raise ValueError("buffer_size must be positive")
        if self.learning_rate <= 0 or not 0.0 <= self.gamma <= 1.0:
            raise ValueError("learning_rate must be positive and gamma in [0, 1]")

    def kind(self, key: str, kind: str) -> Any:
        """A field's value, or the reference's class default for the action kind when unset."""
        value = getattr(self, key)
        return KIND_DEFAULTS[kind][key] if value is None or value == () else value


@dataclass(frozen=True, slots=True, kw_only=True)
class Config(LSConfig):
    name: ClassVar[str] = "ref-gpi-pd"

    gpi_pd: bool = True
    """Discrete: GPI prioritisation (priorities from the GPI target); continuous: no counterpart."""

    dyna: bool = True
    """Dyna with the reference's probabilistic ensemble."""

    dynamics_net_arch: tuple[int, ...] = ()
    """Hidden widths of each ensemble member; empty: [256, 256, 256] discrete, [200, 200, 200, 200] continuous."""

    dynamics_ensemble_size: int = 5
    """Discrete: ensemble members (continuous: the ensemble's default 5)."""

    dynamics_num_elites: int = 2
    """Discrete: elites (continuous: the ensemble's default 2)."""

    dynamics_normalize_inputs: bool = False
    """Discrete: standardise the ensemble's inputs (continuous: always, the ensemble's default)."""

    dynamics_train_freq: int = 250
    """Env steps between two ensemble fits on the whole replay buffer."""

    dynamics_rollout_len: int | None = None
    """Steps of a model rollout; None: 1 discrete, 5 continuous."""

    dynamics_rollout_freq: int = 250
    """Env steps between two rounds of model rollouts."""

    dynamics_rollout_batch_size: int | None = None
    """Start states per round of rollouts; None: 25,000 discrete, 50,000 continuous."""

    dynamics_buffer_size: int | None = None
    """Model buffer capacity; None: 100,000 discrete, 200,000 continuous."""

    dynamics_uncertainty_threshold: float | None = None
    """Imagined transitions below this uncertainty are kept (continuous ``dynamics_min_uncertainty``);
    None: 1.5 discrete, 2.0 continuous."""

    real_ratio: float | None = None
    """Share of real rows in a minibatch once the model buffer fills (continuous ``dynamics_real_ratio``);
    None: 0.5 discrete, 0.1 continuous."""

    def __post_init__(self) -> None:
        LSConfig.__post_init__(self)
        for key in ("dynamics_ensemble_size", "dynamics_num_elites", "dynamics_train_freq", "dynamics_rollout_freq"):
            if getattr(self, key) <= 0:
                raise ValueError(f"{key} must be positive")
        if self.dynamics_num_elites > self.dynamics_ensemble_size:
            raise ValueError("dynamics_num_elites must be <= dynamics_ensemble_size")
        if any(h <= 0 for h in self.dynamics_net_arch):
            raise ValueError("dynamics_net_arch must hold positive widths")
        if self.real_ratio is not None and not 0.0 <= self.real_ratio <= 1.0:
            raise ValueError("real_ratio must be in [0, 1]")


def model_env_refusal(name: str, gym_id: str | None) -> str | None:
    """Why the reference's model-based mode cannot run on this env (None: it can)."""
    if name in NO_TERMINATION:
        return (f"ref-gpi-pd: morl-baselines' GPI-PD has no termination function for {name} (its ModelEnv "
                "raises NotImplementedError); use gpi-pd, or --set dyna=false")
    if name in CUSTOM_ENVS:
        return (f"ref-gpi-pd: {name} is one of morlbench's own envs, for which morl-baselines' GPI-PD has no "
                "termination function (its ModelEnv would apply another env's rule by name); use gpi-pd, or "
                "--set dyna=false")
    if gym_id is not None:
        try:
            from morl_baselines.common.model_based.utils import ModelEnv
        except ImportError:
            return None
        try:
            ModelEnv(None, gym_id)
        except NotImplementedError:
            return (f"ref-gpi-pd: morl-baselines' GPI-PD has no termination function for {gym_id}; use gpi-pd, "
                    "or --set dyna=false")
    return None


class RefGPIPD:
    """morl-baselines' GPI-PD agent trained step by step on morlbench's counted env; see the module docstring."""

    Config: ClassVar[type] = Config
    action_kinds: ClassVar[frozenset[str]] = frozenset({"discrete", "continuous"})
    #: the reference cannot save its state: a resumed run restarts from step 0 (the manifest says so).
    resumable: ClassVar[bool] = False

    @classmethod
    def check_env(cls, cfg: Any, name: str, gym_id: str | None = None) -> None:
        """Refuse (before any compute: exit code 2) an env the reference cannot run this config on."""
        if getattr(cfg, "dyna", False):
            why = model_env_refusal(name, gym_id)
            if why is not None:
                raise ValueError(why)

    def __init__(self, cfg: Any, env: EnvHandle, *, seeds: SeedBundle, device: str = "cpu") -> None:
        name = type(cfg).name
        require_reference(name)
        quiet()
        self.cfg = cfg
        self.handle = env
        self.info = info = env.info
        self.env = env.make()
        try:
            self.check_env(cfg, info.name, self.env.unwrapped.spec.id)
        except ValueError as err:
            raise ReferenceUnavailable(str(err)) from None
        from morl_baselines.common.evaluation import policy_evaluation_mo
        from morl_baselines.common.utils import unique_tol
        from morl_baselines.multi_policy.linear_support.linear_support import LinearSupport

        self._evaluate_mo = policy_evaluation_mo
        self._unique = unique_tol
        seed = seed_globals(seeds)
        self.kind = kind = "discrete" if info.discrete else "continuous"
        dyna = bool(getattr(cfg, "dyna", False))
        if dyna:
            _alias_dst_module()
        with silenced():
            self.agent = self._build(cfg, kind, dyna, seed, device)
        self.agent.global_step = 0
        self.agent.num_episodes = 0
        self.agent.set_weight_support([])
        self.agent.police_indices = []
        with silenced():
            self.ls = LinearSupport(num_objectives=info.reward_dim, epsilon=None)
        self.env.action_space.seed(seed)
        self._behaviour = Random(seeds.int("ref-behaviour-weight"))  # the reference: the global random.choice
        self._reset_seed: int | None = seed
        self.eval_env = env.make(internal=True)
        self.eval_env.reset(seed=seeds.int("ref-eval-env", bits=31))
        self.steps = 0
        self.iterations = 0
        self.phase = "select"  # select -> iterate -> (evaluate M) -> select ...
        self.t = 0  # env steps of the running iteration
        self.w: np.ndarray | None = None
        self.M: list[np.ndarray] = []
        self.support: list[np.ndarray] = []
        self.tensor_w: torch.Tensor | None = None
        self.obs: Any = None

    def _build(self, cfg: Any, kind: str, dyna: bool, seed: int, device: str) -> Any:
        from morl_baselines.multi_policy.gpi_pd.gpi_pd import GPIPD
        from morl_baselines.multi_policy.gpi_pd.gpi_pd_continuous_action import GPIPDContinuousAction

        common = dict(learning_rate=cfg.learning_rate, gamma=cfg.gamma, batch_size=cfg.batch_size,
                      net_arch=list(cfg.kind("net_arch", kind)), buffer_size=cfg.kind("buffer_size", kind),
                      learning_starts=cfg.learning_starts, gradient_updates=cfg.gradient_updates, per=cfg.per,
                      min_priority=cfg.kind("min_priority", kind), tau=cfg.kind("tau", kind),
                      dynamics_rollout_starts=cfg.kind("dynamics_rollout_starts", kind), dyna=dyna, log=False,
                      seed=seed, device=device)
        if dyna:
            common.update(dynamics_net_arch=list(cfg.kind("dynamics_net_arch", kind)),
                          dynamics_rollout_len=cfg.kind("dynamics_rollout_len", kind),
                          dynamics_rollout_freq=cfg.dynamics_rollout_freq,
                          dynamics_rollout_batch_size=cfg.kind("dynamics_rollout_batch_size", kind),
                          dynamics_buffer_size=cfg.kind("dynamics_buffer_size", kind))
        if kind == "discrete":
            extra: dict[str, Any] = {}
            if dyna:
                freq = int(cfg.dynamics_train_freq)
                extra = dict(dynamics_train_freq=lambda _step: freq,
                             dynamics_ensemble_size=cfg.dynamics_ensemble_size,
                             dynamics_num_elites=cfg.dynamics_num_elites,
                             dynamics_normalize_inputs=cfg.dynamics_normalize_inputs,
                             dynamics_uncertainty_threshold=cfg.kind("dynamics_uncertainty_threshold", kind),
                             real_ratio=cfg.kind("real_ratio", kind))
            return GPIPD(self.env, **common, **extra, gpi_pd=bool(getattr(cfg, "gpi_pd", False)),
                         num_nets=cfg.num_nets, alpha_per=cfg.per_alpha, initial_epsilon=cfg.initial_epsilon,
                         final_epsilon=cfg.final_epsilon, epsilon_decay_steps=cfg.epsilon_decay_steps,
                         target_net_update_freq=cfg.target_net_update_freq, max_grad_norm=cfg.max_grad_norm,
                         drop_rate=cfg.drop_rate, layer_norm=cfg.layer_norm)
        extra = {}
        if dyna:
            extra = dict(dynamics_train_freq=int(cfg.dynamics_train_freq),
                         dynamics_min_uncertainty=cfg.kind("dynamics_uncertainty_threshold", kind),
                         dynamics_real_ratio=cfg.kind("real_ratio", kind))
        return GPIPDContinuousAction(self.env, **common, **extra, num_q_nets=cfg.num_nets,
                                     delay_policy_update=cfg.delay_policy_update, policy_noise=cfg.policy_noise,
                                     noise_clip=cfg.noise_clip, alpha=cfg.per_alpha)

    @property
    def warmup_steps(self) -> int:
        return int(self.cfg.learning_starts)

    # -- the reference's linear support (internal steps) -------------------------------------
    def _select(self) -> None:
        agent, cfg = self.agent, self.cfg
        with silenced():
            agent.set_weight_support(self.ls.get_weight_support())
            use_gpi = agent.use_gpi
            agent.use_gpi = True
            try:
                w = self.ls.next_weight(algo="gpi-ls", gpi_agent=agent, env=self.eval_env,
                                        rep_eval=cfg.num_eval_episodes_for_front)
            finally:
                agent.use_gpi = use_gpi
        if w is not None:
            self.w = w
            self.M = self.ls.get_weight_support() + self.ls.get_corner_weights(top_k=4) + [w]
        # else: the queue is empty (never with GPI-LS's priorities); keep training on the last set
        self.iterations += 1
        self.support = self._unique(self.M)
        agent.set_weight_support(self.support)
        self.tensor_w = torch.tensor(self.w).float().to(agent.device)
        agent.police_indices = []
        if self.kind == "discrete" and agent.per and len(agent.replay_buffer) > 0:
            agent._reset_priorities(self.tensor_w)
        self.obs, _ = self.env.reset(seed=self._reset_seed)
        self._reset_seed = None  # the first reset seeds the env; later ones continue its RNG
        self.t = 0
        self.phase = "iterate"

    def _add_solutions(self) -> None:
        with silenced():
            for wcw in self.M:
                value = self._evaluate_mo(self.agent, self.eval_env, wcw, rep=self.cfg.num_eval_episodes_for_front)[3]
                self.ls.add_solution(value, wcw)
        self.phase = "select"

    # -- training ----------------------------------------------------------------------------
    def _fit_dynamics(self) -> None:
        agent = self.agent
        obs, actions, rewards, next_obs, _ = agent.replay_buffer.get_all_data()
        if self.kind == "discrete":
            inputs = np.zeros((len(obs), agent.action_dim))
            inputs[np.arange(len(obs)), actions.astype(int).reshape(-1)] = 1
        else:
            inputs = actions
        with silenced():
            agent.dynamics.fit(np.hstack((obs, inputs)), np.hstack((rewards, next_obs - obs)))

    def _step(self) -> None:
        agent = self.agent
        assert self.tensor_w is not None
        agent.global_step += 1
        if agent.global_step < agent.learning_starts:
            action = self.env.action_space.sample()
        elif self.kind == "discrete":
            action = agent._act(torch.as_tensor(self.obs).float().to(agent.device), self.tensor_w)
        else:
            with torch.no_grad():
                obs_t = torch.tensor(self.obs).float().to(agent.device)
                action = agent.policy(obs_t, self.tensor_w, noise=agent.policy_noise,
                                      noise_clip=agent.noise_clip).detach().cpu().numpy()
        next_obs, reward, terminated, truncated, _ = self.env.step(action)
        self.steps += 1
        self.t += 1
        agent.replay_buffer.add(self.obs, action, reward, next_obs, terminated)
        if agent.global_step >= agent.learning_starts:
            if agent.dyna:
                every = (agent.dynamics_train_freq(agent.global_step) if self.kind == "discrete"
                         else agent.dynamics_train_freq)
                if agent.global_step % every == 0:
                    self._fit_dynamics()
                if (agent.global_step >= agent.dynamics_rollout_starts
                        and agent.global_step % agent.dynamics_rollout_freq == 0):
                    agent._rollout_dynamics(self.tensor_w)
            agent.update(self.tensor_w)
        if terminated or truncated:
            self.obs, _ = self.env.reset()
            agent.num_episodes += 1
            weight = self._behaviour.choice(self.support)
            self.tensor_w = torch.tensor(weight).float().to(agent.device)
        else:
            self.obs = next_obs

    def _diagnostics(self) -> dict[str, float]:
        agent = self.agent
        out = {"train/iterations": float(self.iterations), "train/episodes": float(agent.num_episodes),
               "train/ccs_size": float(len(self.ls.ccs)), "train/support_size": float(len(self.support))}
        if self.kind == "discrete":
            out["train/epsilon"] = float(agent.epsilon)
        return out

    def train(self, until_env_step: int) -> Iterator[dict[str, float]]:
        cfg = self.cfg
        while self.steps < until_env_step:
            if self.phase == "select":
                self._select()
            self._step()
            if self.t == cfg.timesteps_per_iter:
                self._add_solutions()
            if self.steps % cfg.log_every == 0 or self.steps == until_env_step:
                yield self._diagnostics()
            else:
                yield {}

    # -- protocol ----------------------------------------------------------------------------
    def act(self, obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        """The reference's ``eval(obs, w)``: GPI over the support (discrete, row by row), π(s, w) (continuous)."""
        agent = self.agent
        o = np.asarray(obs, dtype=np.float32).reshape(len(obs), -1)
        w = np.asarray(prefs, dtype=np.float32).reshape(len(prefs), -1)
        if self.kind == "continuous":
            return np.asarray(agent.eval(o, w), dtype=np.float32).reshape(len(o), -1)
        use_gpi = agent.use_gpi
        if not agent.weight_support:
            agent.use_gpi = False  # no support yet: greedy at λ itself
        try:
            return np.array([int(agent.eval(o[i], w[i])) for i in range(len(o))], dtype=np.int64)
        finally:
            agent.use_gpi = use_gpi

    def state_dict(self) -> dict[str, Any]:
        """Only the step count: the reference has no resumable state (see ``resumable``)."""
        return {"steps": self.steps, "resumable": False}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        raise RuntimeError(f"{type(self.cfg).name} cannot resume from a checkpoint (morl-baselines cannot save "
                           "its state); the runner restarts it from step 0")



def _alias_dst_module() -> None:
    """Let the reference's DST termination rule import its map: it imports
    ``mo_gymnasium.deep_sea_treasure.deep_sea_treasure``, a module mo-gymnasium moved to
    ``mo_gymnasium.envs.deep_sea_treasure`` (1.0); the old name is bound to the moved module."""
    import sys

    from mo_gymnasium.envs import deep_sea_treasure as package
    from mo_gymnasium.envs.deep_sea_treasure import deep_sea_treasure as module

    sys.modules.setdefault("mo_gymnasium.deep_sea_treasure", package)
    sys.modules.setdefault("mo_gymnasium.deep_sea_treasure.deep_sea_treasure", module)
