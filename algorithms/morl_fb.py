"""``morl-fb``: Forward-Backward MORL (Chen, Hung, Wu, Hong, Hsieh, "A Reward-Free Viewpoint on
Multi-Objective RL", ICLR 2026), continuous (MuJoCo) and discrete (DST, Fruit Tree).

Source: the official code, github.com/rl-bandits-lab/MORL-FB. Continuous = ``continuous/main.py@2b024ab3``
+ ``mo_agent.py@1b4a1632`` + ``module.py@aba74bcb``; discrete = ``discrete/*@1b552822``. Networks and
losses live in :mod:`morlbench.core.fb` (shared with ``fb``).

Continuous, per env step: act with the episode's z (TruncatedNormal σ = ``expl_std`` around
μ(s, z); uniform random actions during warm-up), store (s, a, r, s′, terminated, λ) in ``memory`` and,
when not terminated, in ``z_memory``; every ``update_every`` steps after warm-up one gradient step:
a fresh λ′ and z′ = PG-Explore(λ′) shared by the whole batch; measure + orthonormality + Q loss
(target λ′ᵀr + γ(1−done)·min_k F̄_kᵀz′) on F and B; every ``policy_delay``-th step the actor step
on −min_k F_kᵀz′ and the soft updates of F̄, B̄, π̄. z per episode: Gaussian on the √d_z sphere
during warm-up, PG-Explore(λ) afterwards (one z for the whole episode).

Discrete: B(s′, λ), twin F heads over actions, Boltzmann target (``boltzmann_temp``), ε-greedy
behaviour, each transition stored with its behaviour λ plus ``relabels`` fresh λ (her), a z per
batch row from that row's stored λ, one Adam over F+B, soft updates every gradient step.

PG-Explore(λ) (``preference_guided_exploration``): z = √d_z·normalise((1/n_s)·Σ_i f_λ(r_i)·B(x_i))
over ``inference_size`` transitions drawn uniformly from ``z_memory`` (continuous: non-terminal
transitions only) or ``memory`` (discrete, as the official code; DST's treasures are terminal).

Test time (``act``): z_λ inferred from the same buffer, once per λ per evaluation and cached by the
λ's bytes. Continuous: transitions drawn with probability softmax(cos(λ_stored, λ)) when
``eval_cosine_weighting`` (official ``test.py``). Discrete: the official test recomputes z per
episode from a uniform sample; the batched ``act`` sees (obs, λ) rows and cannot tell the episodes
of one λ apart, so one z per λ serves its episodes (as the continuous test does). The inference
sample of λ depends only on (run seed, evaluation seed, λ), not on the order λs arrive in. The
buffers are part of ``state_dict``, so a finished run can be re-evaluated.

Deviations from the official code, with reasons:
- Bugs of the official release not reproduced: the agent seeds every RNG with 0 whatever the run
  seed (here every random stream derives from the run seed); the target nets start random instead
  of as copies of the online nets (here copies, as controllable_agent does); the discrete batched
  PG-Explore (``preference_guided_exploration_batch``) tiles the next states with ``repeat`` where
  ``repeat_interleave`` was needed, so rewards and B(s′) of different transitions are paired (here
  every reward is paired with its own transition's B, ``core.fb.infer_z_per_pref``); discrete
  training episodes all reset with one constant seed (here seeds from the run's env-reset stream).
  Measured at the cpu preset, 200k steps, one seed each: the misaligned z trains worse (DST seed 1
  UT 2.03 vs 2.77, Fruit Tree seed 0 4.18 vs 4.29).
- Discrete measure loss: the off-diagonal target is masked by (1 − done), as in the continuous
  code; the discrete code omits the mask and so bootstraps the successor measure through terminal
  states, whose F no transition ever trains. Measured (DST seed 0, cpu preset, 200k steps): UT 5.24
  with the mask, 3.28 without; with both official choices (no mask, misaligned z) DST seeds 0 / 2 / 3
  reach −3.52 / −4.24 / 3.49 against 5.24 / 5.77 / 4.10.
- F and B share one Adam. Adam is per-parameter, so this is the same update as the continuous
  code's two Adams with one learning rate (and what the discrete code does).
- Actor bounds: μ = centre + half-range·tanh(·) per action dimension (= high·tanh(·) for the
  symmetric bounds of every env here); the code uses the scalar ``action_space.high[0]``.
- ``backward_input = "sa"``: B(s, a) of the transition itself, with the measure counted from the
  current step (Touati & Ollivier 2021): the diagonal pairs F(s_i, a_i) with B(s_i, a_i) and z is
  inferred from B(s_i, a_i)·f_λ(r_i). The paper's diagonal term needs a_{t+1}, which a stored
  transition does not hold; no official code exists for this variant.
- ``z_sampling = "gaussian"`` (the "w/o PG-Explore" ablation): every z, per episode and per
  gradient step, is √d_z·normalise(N(0, I)); λ′ is still drawn and used by the Q loss.
- ``reward_noise_std``: N(0, σ²) noise on the rewards stored (and so learnt from), drawn from the
  run's "reward-noise" stream; the env's returns are untouched.
- ``train_prefs = "constrained"`` also applies to the discrete relabels (the official relabeller
  always draws Dirichlet; the discrete code has no constrained option).
- The ``cpu`` preset (``morl_fb.toml``) shrinks widths, batch and update frequency to fit a CPU and
  sets ``q_loss_coef`` = paper batch / cpu batch: the Q loss is summed over the batch, the measure
  loss averaged, so this keeps the paper's balance between the two at the smaller batch.
- ``pg_explore_bf16`` (off unless a preset or ``--set`` turns it on): the training-time PG-Explore
  runs B under bfloat16 autocast, which CPUs with AMX / AVX512-BF16 execute ~2× faster. On a DST
  checkpoint the z it gives differs from float32 by 1% (median relative norm), against 12.5% between
  two float32 inference samples of the same λ, so it changes z far less than the sampling the method
  already does. Gradient steps and test-time inference stay float32.
- Zero-shot cross-objective transfer (``set_reward_relabel``, the paper's Hopper2d → Hopper3d /
  Hopper4d experiment): test-time z_λ for a λ of the target objective space is inferred by the same
  rule from the same buffer, with each sampled transition's reward relabelled into the target space
  by the env-side relabelling (morlbench.envs.relabel). The sample is drawn uniformly: the stored
  training λ live in the source space, so their cosine with a target λ is undefined. The official
  release's transfer path (``reward2to3`` / ``reward2to4``) fails when called and reads the torso
  angle instead of the height; it is not reproduced. Continuous only: the discrete B takes λ as input.
- ``record_z`` (off by default): a uniform reservoir sample of the z used in training (episode z
  and each gradient step's z, with their env step; ``morlbench.core.zrecord``), drawn from a stream
  of its own so training is unchanged, handed to the harness by ``artifacts()`` for the paper's
  t-SNE figures, with the test-time z of a few probe λ. The paper records every z; a sample keeps
  the file small and t-SNE tractable.
- Evaluation, checkpoints and logging belong to the harness (algorithms never evaluate or log
  themselves; docs/protocol.md); the official
  training-time evaluations on fixed preference grids are not part of the algorithm.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
import torch
import torch.nn.functional as F

from morlbench.core.buffers import ReplayBuffer, Transitions
from morlbench.core.fb import (
    Actor,
    BackwardMap,
    DiscreteForwardMap,
    ForwardMap,
    Scalarization,
    TestTimeZ,
    actor_loss,
    adam,
    boltzmann_target,
    copy_frozen,
    cosine_weighted_indices,
    frozen,
    greedy_q,
    infer_z_per_pref,
    measure_loss,
    orthonormality_loss,
    pseudo_reward,
    q_loss,
    sphere_gaussian_z,
    twin_min,
)
from morlbench.core.nets import RunningMeans, load_module_states, module_states, soft_update_
from morlbench.core.protocol import EnvHandle
from morlbench.core.seeding import SeedBundle, generator_states, restore_generators
from morlbench.core.weights import constrained_set, dirichlet, sample_from_set
from morlbench.core.zrecord import ROLLOUT, UPDATE, WARMUP, ZReservoir, z_artifact


@dataclass(frozen=True, slots=True, kw_only=True)
class Config:
    """MORL-FB hyperparameters. Defaults: the paper's table (``tab:hyperparameters``) for the
    continuous variant; the discrete paper values (``discrete/main.py``) are in ``morl_fb.toml``
    ``[env.dst]`` / ``[env.fruit-tree*]``."""

    name: ClassVar[str] = "morl-fb"

    z_dim: int = 300
    """Latent size d_z. 300 = paper table and main.py@2b024ab3. The published Hopper3d numbers
    (UT 2.36, HV 1.15 ×10¹¹) equal the z_dim = 150 row of tab:ablation_z_dim (300 gives 2.01 /
    0.97), so they were most likely produced with the older z_dim 150 config: --set z_dim=150."""
    z_sampling: Literal["preference-guided", "gaussian"] = "preference-guided"
    """z after warm-up: PG-Explore(λ) or √d_z·normalise(N(0, I)) (the "w/o PG-Explore" ablation)."""
    inference_size: int = 5120
    """n_s, transitions per PG-Explore / test-time inference (the paper's "interface batch size")."""
    train_prefs: Literal["uniform", "constrained"] = "uniform"
    """Training λ: Dirichlet(1) or uniform over {e_1, …, e_d, 1/d} (the paper's small Λ_train)."""
    scalarization: Literal["linear", "tchebycheff"] = "linear"
    """f_λ(r) replacing λᵀr in PG-Explore, the Q loss and test-time inference."""
    tch_mu: float = 0.1
    """μ of the smooth Tchebycheff scalarisation."""
    tch_ref: tuple[float, ...] = ()
    """r_ref of the smooth Tchebycheff scalarisation; empty = zeros (paper: [2, 0] on HalfCheetah2d)."""

    start_steps: int = 10_000
    """Warm-up env steps: uniform random actions and Gaussian z, no updates."""
    update_every: int = 1
    """Env steps per gradient step ("steps per update")."""
    batch_size: int = 1024
    """Transitions per gradient step."""
    buffer_size: int = 1_000_000
    """Capacity of each replay buffer (rows; discrete rows include the relabelled copies)."""
    hidden_dim: int = 1024
    """Hidden width of F, B and the actor."""
    feature_dim: int = 512
    """Preprocessing feature width (continuous F and actor branches)."""
    preprocess_layernorm: bool = True
    """LayerNorm after each branch's second Linear (module.py@aba74bcb); false = controllable_agent."""
    backward_input: Literal["s", "sa"] = "s"
    """B(s′) as the released code, or B(s, a) (paper App. "state-action rewards"; module docstring)."""

    lr: float = 1e-4
    """Adam learning rate of F, B and the actor."""
    tau: float = 0.01
    """Polyak coefficient of the target networks."""
    gamma: float = 0.99
    """Discount of the measure and Q losses."""
    policy_delay: int = 10
    """Continuous: actor step and target updates every this many gradient steps (discrete: every step)."""
    q_loss: Literal["reward", "pseudo", "none"] = "reward"
    """Auxiliary Q loss target: f_λ(r) (MORL-FB), FB's pseudo reward B(s′)ᵀ(BᵀB/N)⁻¹z, or none."""
    q_loss_coef: float = 1.0
    """Coefficient of the (sum-reduced, twin) Q loss."""
    measure_loss: bool = True
    """Include the measure loss (false = the "w/o measure loss" ablation)."""
    reward_noise_std: float = 0.0
    """σ of Gaussian noise added to the stored rewards (stochastic-reward experiment)."""

    expl_std: float = 0.1
    """Continuous: σ of the behaviour TruncatedNormal."""
    target_std: float = 0.2
    """Continuous: σ of the target-policy smoothing noise."""
    target_clip: float = 0.5
    """Continuous: clip of the target-policy smoothing noise."""
    epsilon: float = 0.35
    """Discrete: ε of the ε-greedy behaviour after warm-up."""
    boltzmann_temp: float = 0.1
    """Discrete: temperature of the Boltzmann policy in the target."""
    relabels: int = 3
    """Discrete: extra copies of each transition with fresh training λ (her)."""

    pg_explore_bf16: bool = False
    """Training-time PG-Explore evaluates B under bfloat16 autocast (the weighted sum and the
    normalisation stay float32); test-time inference and every gradient step stay float32."""

    eval_cosine_weighting: bool = True
    """Test-time inference sample drawn ∝ exp(cos(λ_stored, λ)) (official test.py); false = uniform."""
    record_z: int = 0
    """z vectors of training kept as a uniform reservoir sample for the run's artifacts/z.npz (0: off)."""
    log_every: int = 500
    """Env steps between yielded diagnostics."""

    def __post_init__(self) -> None:
        positive = ("z_dim", "inference_size", "update_every", "batch_size", "buffer_size", "hidden_dim",
                    "feature_dim", "policy_delay", "log_every")
        for key in positive:
            if getattr(self, key) <= 0:
                raise ValueError(f"{key} must be positive, got {getattr(self, key)}")
        for key in ("start_steps", "relabels", "record_z"):
            if getattr(self, key) < 0:
                raise ValueError(f"{key} must be >= 0, got {getattr(self, key)}")
        for key in ("lr", "tch_mu", "boltzmann_temp"):
            if getattr(self, key) <= 0:
                raise ValueError(f"{key} must be positive, got {getattr(self, key)}")
        for key in ("q_loss_coef", "reward_noise_std", "expl_std", "target_std", "target_clip"):
            if getattr(self, key) < 0:
                raise ValueError(f"{key} must be >= 0, got {getattr(self, key)}")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"tau must be in (0, 1], got {self.tau}")
        if not 0.0 < self.gamma <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {self.gamma}")
        if not 0.0 <= self.epsilon <= 1.0:
            raise ValueError(f"epsilon must be in [0, 1], got {self.epsilon}")
        if self.batch_size < 2:
            raise ValueError("batch_size must be at least 2 (the measure loss needs off-diagonal pairs)")


class MORLFB:
    """MORL-FB; see the module docstring."""

    Config: ClassVar[type] = Config
    action_kinds: ClassVar[frozenset[str]] = frozenset({"discrete", "continuous"})

    def __init__(self, cfg: Config, env: EnvHandle, *, seeds: SeedBundle, device: str = "cpu") -> None:
        info = env.info
        d = info.reward_dim
        if cfg.tch_ref and len(cfg.tch_ref) != d:
            raise ValueError(f"tch_ref has {len(cfg.tch_ref)} values for {d} objectives")
        self.cfg, self.info, self.seeds = cfg, info, seeds
        self.device = torch.device(device)
        self.discrete = info.discrete
        self.scal = Scalarization(cfg.scalarization, cfg.tch_mu, cfg.tch_ref)
        self.pref_set = constrained_set(d) if cfg.train_prefs == "constrained" else None
        self.env = env.make()

        self.reset_rng = seeds.numpy("env")
        self.act_rng = seeds.numpy("explore")
        self.pref_rng = seeds.numpy("prefs")
        self.infer_rng = seeds.numpy("z-inference")
        self.noise_rng = seeds.numpy("reward-noise")
        self.act_gen = seeds.torch("explore", device=self.device)
        self.update_gen = seeds.torch("update", device=self.device)

        action_shape = () if self.discrete else (info.action_dim,)
        action_dtype = np.int64 if self.discrete else np.float32
        self.memory = ReplayBuffer(cfg.buffer_size, info.obs_shape, action_shape, d, seeds.numpy("buffer"),
                                   pref_dim=d, action_dtype=action_dtype)
        self.z_memory = None if self.discrete else ReplayBuffer(
            cfg.buffer_size, info.obs_shape, action_shape, d, self.infer_rng, pref_dim=d)

        obs_dim, n_act, z_dim, hid = info.obs_dim, info.action_dim, cfg.z_dim, cfg.hidden_dim
        x_dim = obs_dim + (n_act if cfg.backward_input == "sa" else 0)
        self.actor: Actor | None = None
        if self.discrete:
            self.forward_net: torch.nn.Module = DiscreteForwardMap(obs_dim, z_dim, n_act, hid, arch="morl-fb")
            self.backward_net = BackwardMap((x_dim, d), z_dim, hid, arch="discrete")
        else:
            ln = cfg.preprocess_layernorm
            self.forward_net = ForwardMap(obs_dim, n_act, z_dim, hid, cfg.feature_dim, layernorm=ln)
            self.backward_net = BackwardMap((x_dim,), z_dim, hid, arch="fb")
            self.actor = Actor(obs_dim, z_dim, n_act, hid, cfg.feature_dim, info.action_low, info.action_high,
                               layernorm=ln).to(self.device)
        self.forward_net.to(self.device)
        self.backward_net.to(self.device)
        self.forward_target = copy_frozen(self.forward_net)
        self.backward_target = copy_frozen(self.backward_net)
        self.actor_target = None if self.actor is None else copy_frozen(self.actor)
        params = [*self.forward_net.parameters(), *self.backward_net.parameters()]
        self.fb_opt = adam(params, cfg.lr)
        self.actor_opt = None if self.actor is None else adam(list(self.actor.parameters()), cfg.lr)

        self.steps = 0
        self.episodes = 0
        self.updates = 0
        self.obs: np.ndarray | None = None
        self.pref: np.ndarray | None = None
        self.z: torch.Tensor | None = None
        self._means = RunningMeans()
        self._test_z = TestTimeZ(seeds, cfg.z_dim, self.device)
        self._zrec = ZReservoir(cfg.record_z, cfg.z_dim, seeds.numpy("z-record"))
        self._relabel: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None = None

    # ------------------------------------------------------------------------- sampling helpers
    def _train_prefs(self, n: int) -> np.ndarray:
        d = self.info.reward_dim
        if self.pref_set is None:
            return dirichlet(self.pref_rng, d, n).astype(np.float32)
        return sample_from_set(self.pref_rng, self.pref_set, n).astype(np.float32)

    @property
    def _inference_buffer(self) -> ReplayBuffer:
        return self.memory if self.z_memory is None else self.z_memory

    def _b_input(self, t: Transitions) -> torch.Tensor:
        """The backward input of a torch batch: s′, or s‖a (one-hot a for discrete actions)."""
        if self.cfg.backward_input == "s":
            return t.next_obs.reshape(len(t.next_obs), -1)
        a = F.one_hot(t.action, self.info.action_dim).float() if self.discrete else t.action
        return torch.cat([t.obs.reshape(len(t.obs), -1), a], dim=-1)

    def _infer(self, prefs: np.ndarray, idx: np.ndarray, *, bf16: bool = False, relabel: bool = False) -> torch.Tensor:
        """z per row of ``prefs`` from the inference-buffer transitions at ``idx`` (online B); with
        ``relabel`` and a transfer relabelling set, from their rewards relabelled into the target space."""
        t = self._inference_buffer.get(idx)
        if relabel and self._relabel is not None:
            t = t._replace(reward=np.asarray(self._relabel(t.obs, t.action, t.reward, t.next_obs), dtype=np.float32))
        t = t.to_torch(self.device)
        p = torch.as_tensor(prefs, dtype=torch.float32, device=self.device)
        backward: Any = self.backward_net
        if bf16:
            def backward(*args: torch.Tensor) -> torch.Tensor:
                with torch.autocast(self.device.type, dtype=torch.bfloat16):
                    return self.backward_net(*args).float()
        return infer_z_per_pref(backward, self._b_input(t), t.reward, p, self.scal, pref_input=self.discrete)

    def _pg_explore(self, prefs: np.ndarray) -> torch.Tensor:
        """PG-Explore, one z per row of ``prefs`` (``(m, d)`` -> ``(m, d_z)``), uniform sample."""
        buf = self._inference_buffer
        if len(buf) == 0:
            return sphere_gaussian_z(len(prefs), self.cfg.z_dim, self.update_gen, self.device)
        idx = self.infer_rng.integers(0, len(buf), size=self.cfg.inference_size)
        return self._infer(prefs, idx, bf16=self.cfg.pg_explore_bf16)

    # ------------------------------------------------------------------------- acting
    def _begin_episode(self) -> None:
        self.obs, _ = self.env.reset(seed=int(self.reset_rng.integers(2**31)))
        self.pref = self._train_prefs(1)[0]
        if self.steps < self.cfg.start_steps or self.cfg.z_sampling == "gaussian":
            self.z = sphere_gaussian_z(1, self.cfg.z_dim, self.act_gen, self.device)
        else:
            with torch.no_grad():
                self.z = self._pg_explore(self.pref[None])
        self._zrec.add(self.z, self.steps, WARMUP if self.steps < self.cfg.start_steps else ROLLOUT)

    @torch.no_grad()
    def _behaviour_action(self) -> Any:
        info = self.info
        if self.steps < self.cfg.start_steps:
            if self.discrete:
                return int(self.act_rng.integers(info.action_dim))
            return self.act_rng.uniform(info.action_low, info.action_high).astype(np.float32)
        obs = torch.as_tensor(np.asarray(self.obs, dtype=np.float32).reshape(1, -1), device=self.device)
        if self.discrete:
            if self.act_rng.random() < self.cfg.epsilon:
                return int(self.act_rng.integers(info.action_dim))
            return int(greedy_q(self.forward_net(obs, self.z), self.z).argmax(-1)[0])
        assert self.actor is not None
        action = self.actor.sample(self.actor(obs, self.z), self.cfg.expl_std, self.act_gen)
        return np.clip(action[0].cpu().numpy(), info.action_low, info.action_high)

    def _store(self, action: Any, reward: np.ndarray, next_obs: np.ndarray, terminated: bool) -> None:
        r = np.asarray(reward, dtype=np.float32)
        if self.cfg.reward_noise_std > 0:
            r = r + self.noise_rng.normal(0.0, self.cfg.reward_noise_std, size=r.shape).astype(np.float32)
        if self.discrete:
            prefs = np.concatenate([self.pref[None], self._train_prefs(self.cfg.relabels)])
            k = len(prefs)
            self.memory.add(np.repeat(self.obs[None], k, 0), np.full(k, action), np.repeat(r[None], k, 0),
                            np.repeat(np.asarray(next_obs)[None], k, 0), np.full(k, float(terminated)), prefs)
            return
        self.memory.add(self.obs, action, r, next_obs, terminated, self.pref)
        if not terminated:
            assert self.z_memory is not None
            self.z_memory.add(self.obs, action, r, next_obs, terminated, self.pref)

    # ------------------------------------------------------------------------- training
    @property
    def warmup_steps(self) -> int:
        """Env steps before the first update (the harness labels them warm-up)."""
        return int(self.cfg.start_steps)

    def train(self, until_env_step: int) -> Iterator[dict[str, float]]:
        cfg = self.cfg
        self._test_z.clear()
        while self.steps < until_env_step:
            if self.obs is None:
                self._begin_episode()
            action = self._behaviour_action()
            next_obs, reward, terminated, truncated, _ = self.env.step(action)
            self.steps += 1
            self._store(action, reward, next_obs, terminated)
            self.obs = next_obs
            if terminated or truncated:
                self.obs = None
                self.episodes += 1
            if (self.steps >= cfg.start_steps and len(self.memory) > cfg.batch_size
                    and self.steps % cfg.update_every == 0):
                self._means.add(self.update())
            if self.steps % cfg.log_every == 0 or self.steps == until_env_step:
                yield self._diagnostics()
            else:
                yield {}  # a safe point: the harness may stop here within one update

    def update(self) -> dict[str, float]:
        """One gradient step on a batch from ``memory``; returns its losses."""
        batch = self.memory.sample(self.cfg.batch_size).to_torch(self.device)
        diag = self._update_discrete(batch) if self.discrete else self._update_continuous(batch)
        self.updates += 1
        return diag

    def _train_z(self, prefs: np.ndarray) -> torch.Tensor:
        if self.cfg.z_sampling == "gaussian":
            z = sphere_gaussian_z(len(prefs), self.cfg.z_dim, self.update_gen, self.device)
        else:
            z = self._pg_explore(prefs)
        self._zrec.add(z, self.steps, UPDATE)
        return z

    def _fb_step(self, f_sa: torch.Tensor, b: torch.Tensor, target_m: torch.Tensor, next_q: torch.Tensor,
                 z: torch.Tensor, prefs: torch.Tensor, batch: Transitions) -> dict[str, float]:
        """Measure + orthonormality + Q loss on online F (``(2, N, d_z)``) and B, one Adam step."""
        cfg = self.cfg
        discount = cfg.gamma * (1.0 - batch.terminated)
        loss_m, offdiag, diag = measure_loss(f_sa, b, target_m, discount)
        loss_o = orthonormality_loss(b)
        total = loss_o + loss_m if cfg.measure_loss else loss_o
        out = {"train/loss_measure": loss_m.item(), "train/loss_offdiag": offdiag.item(),
               "train/loss_diag": diag.item(), "train/loss_ortho": loss_o.item()}
        if cfg.q_loss != "none":
            with torch.no_grad():
                reward = self.scal(batch.reward, prefs) if cfg.q_loss == "reward" else pseudo_reward(b, z)
                target = reward + discount * next_q
            q = (f_sa * z).sum(-1)
            loss_q = cfg.q_loss_coef * q_loss(q, target, "sum")
            total = total + loss_q
            out["train/loss_q"] = loss_q.item()
            out["train/q"] = q.mean().item()
        self.fb_opt.zero_grad(set_to_none=True)
        total.backward()
        self.fb_opt.step()
        out["train/loss_fb"] = total.item()
        return out

    def _update_continuous(self, batch: Transitions) -> dict[str, float]:
        cfg = self.cfg
        pref = self._train_prefs(1)
        with torch.no_grad():
            z = self._train_z(pref)  # (1, d_z), shared by the batch
        out = self._continuous_fb_step(batch, z, torch.as_tensor(pref, device=self.device))
        if self.updates % cfg.policy_delay == 0:
            out["train/loss_actor"] = self._actor_step(batch, z)
            soft_update_(self.forward_target, self.forward_net, cfg.tau)
            soft_update_(self.backward_target, self.backward_net, cfg.tau)
            soft_update_(self.actor_target, self.actor, cfg.tau)
        return out

    def _continuous_fb_step(self, batch: Transitions, z: torch.Tensor, prefs: torch.Tensor) -> dict[str, float]:
        cfg = self.cfg
        assert self.actor_target is not None
        with torch.no_grad():
            x = self._b_input(batch)
            mu_next = self.actor_target(batch.next_obs, z)
            a_next = self.actor_target.sample(mu_next, cfg.target_std, self.update_gen, clip=cfg.target_clip)
            target_f = self.forward_target(batch.next_obs, a_next, z)
            target_m = twin_min(target_f @ self.backward_target(x).T)
            next_q = twin_min((target_f * z).sum(-1))
        f_sa = self.forward_net(batch.obs, batch.action, z)
        return self._fb_step(f_sa, self.backward_net(x), target_m, next_q, z, prefs, batch)

    def _actor_step(self, batch: Transitions, z: torch.Tensor) -> float:
        """Actor step on −min_k F_k(s, μ(s, z), z)ᵀz; F's parameters take no gradient."""
        assert self.actor is not None and self.actor_opt is not None
        with frozen(self.forward_net):
            q = (self.forward_net(batch.obs, self.actor(batch.obs, z), z) * z).sum(-1)
            loss = actor_loss(q)
        self.actor_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.actor_opt.step()
        return loss.item()

    def _update_discrete(self, batch: Transitions) -> dict[str, float]:
        cfg = self.cfg
        prefs = batch.pref
        n = len(prefs)
        with torch.no_grad():
            z = self._train_z(prefs.cpu().numpy())  # (N, d_z), one per row from its stored λ
            x = self._b_input(batch)
            target_f, next_q = boltzmann_target(self.forward_target(batch.next_obs, z), z, cfg.boltzmann_temp)
            target_m = twin_min(target_f @ self.backward_target(x, prefs).T)
        f_all = self.forward_net(batch.obs, z)  # (2, N, d_z, |A|)
        idx = batch.action.view(1, n, 1, 1).expand(2, n, cfg.z_dim, 1)
        f_sa = f_all.gather(3, idx).squeeze(3)
        out = self._fb_step(f_sa, self.backward_net(x, prefs), target_m, next_q, z, prefs, batch)
        soft_update_(self.forward_target, self.forward_net, cfg.tau)
        soft_update_(self.backward_target, self.backward_net, cfg.tau)
        return out

    def _diagnostics(self) -> dict[str, float]:
        out = {"train/episodes": float(self.episodes), "train/updates": float(self.updates)}
        out.update(self._means.pop())
        return out

    # ------------------------------------------------------------------------- evaluation
    def begin_evaluation(self, seed: int) -> None:
        """Reseed test-time z inference and drop cached z (called by the harness per evaluation)."""
        self._test_z.begin(seed)

    def _eval_z(self, rng: np.random.Generator, pref: np.ndarray) -> torch.Tensor | None:
        buf = self._inference_buffer
        if len(buf) == 0:
            return None
        n = self.cfg.inference_size
        cosine = self.cfg.eval_cosine_weighting and self._relabel is None  # stored λ are source-space λ
        idx = (cosine_weighted_indices(rng, buf.pref[: len(buf)], pref, n) if cosine
               else rng.integers(0, len(buf), size=n))
        return self._infer(pref[None], idx, relabel=True)[0]

    def set_reward_relabel(
        self, relabel: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None, reward_dim: int
    ) -> None:
        """Zero-shot transfer: infer test-time z for ``reward_dim``-objective λ from buffer transitions
        whose rewards are ``relabel(obs, action, reward, next_obs)`` (``None``: back to the stored rewards).

        Only test-time inference changes; training and its PG-Explore keep the stored rewards.

        Raises:
            ValueError: the discrete variant with another number of objectives (its B takes λ), or a
                Tchebycheff reference point of the source dimension.
        """
        if relabel is not None and reward_dim != self.info.reward_dim:
            if self.discrete:
                raise ValueError("discrete morl-fb cannot transfer to another number of objectives: its B takes λ")
            if self.cfg.tch_ref:
                raise ValueError(f"tch_ref has {len(self.cfg.tch_ref)} values; the target has {reward_dim} objectives")
        self._relabel = relabel
        self._test_z.clear()

    @torch.no_grad()
    def act(self, obs: np.ndarray, prefs: np.ndarray) -> np.ndarray:
        obs_t = torch.as_tensor(np.ascontiguousarray(obs, dtype=np.float32).reshape(len(obs), -1), device=self.device)
        z = self._test_z.rows(prefs, self._eval_z)
        if self.discrete:
            return greedy_q(self.forward_net(obs_t, z), z).argmax(-1).cpu().numpy()
        assert self.actor is not None
        return np.clip(self.actor(obs_t, z).cpu().numpy(), self.info.action_low, self.info.action_high)

    def artifacts(self) -> dict[str, dict[str, np.ndarray]]:
        """``{"z": …}`` with the recorded training z and the probe λ's test-time z (``record_z`` > 0)."""
        return z_artifact(self._zrec, self._eval_z, self.info.reward_dim, self.seeds, self.steps)

    # ------------------------------------------------------------------------- checkpointing
    def _modules(self) -> dict[str, Any]:
        mods = {"forward": self.forward_net, "backward": self.backward_net, "forward_target": self.forward_target,
                "backward_target": self.backward_target, "fb_opt": self.fb_opt}
        if self.actor is not None:
            mods.update(actor=self.actor, actor_target=self.actor_target, actor_opt=self.actor_opt)
        return mods

    def state_dict(self) -> dict[str, Any]:
        return {
            "steps": self.steps,
            "episodes": self.episodes,
            "updates": self.updates,
            "obs": None if self.obs is None else np.asarray(self.obs),
            "pref": self.pref,
            "z": None if self.z is None else self.z.cpu(),
            "env": self.env.get_state(),
            "nets": module_states(self._modules()),
            "memory": self.memory.state_dict(),
            "z_memory": None if self.z_memory is None else self.z_memory.state_dict(),
            "rngs": generator_states(self, ("reset_rng", "act_rng", "pref_rng", "infer_rng", "noise_rng")),
            "gens": generator_states(self, ("act_gen", "update_gen")),
            **({"z_record": self._zrec.state_dict()} if self._zrec.on else {}),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.steps, self.episodes, self.updates = int(state["steps"]), int(state["episodes"]), int(state["updates"])
        self.obs = state["obs"]
        self.pref = state["pref"]
        self.z = None if state["z"] is None else state["z"].to(self.device)
        self.env.set_state(state["env"])
        load_module_states(self._modules(), state["nets"])
        self.memory.load_state_dict(state["memory"])
        if self.z_memory is not None:
            self.z_memory.load_state_dict(state["z_memory"])
        restore_generators(self, state["rngs"])
        restore_generators(self, state["gens"])
        if self._zrec.on:
            self._zrec.load_state_dict(state["z_record"])
        self._means.clear()
        self._test_z.clear()
