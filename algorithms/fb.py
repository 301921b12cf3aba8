"""``fb``: vanilla Forward-Backward (Touati, Rapin, Ollivier, "Does zero-shot RL exist?", ICLR 2023),
run as the MORL-FB paper ran its FB baseline: the official agents of
github.com/facebookresearch/controllable_agent, ``url_benchmark/agent/fb_ddpg.py`` (continuous) and
``discrete_fb.py`` (discrete), with their defaults at HEAD (commit 5a9950b).

Reward-free training. Rollouts: z = √d_z·normalise(N(0, I)), drawn at every reset and every
``update_z_every`` env steps; actions from the actor with TruncatedNormal σ = ``expl_std``
(discrete: ε-greedy on min_k F_kᵀz); uniform random actions during warm-up. Every
``update_every`` env steps after warm-up one gradient step on a batch with a *different z per
row*: Gaussian on the sphere, and with probability ``mix_ratio`` per row √d_z·normalise(B(s_perm))
for batch observations s in random order. F and B minimise the measure loss (twin heads, min
target) plus ``ortho_coef``× the orthonormality loss and, when ``q_loss = "pseudo"``, the
pseudo-reward Q loss r̃ = B(s′)ᵀ(BᵀB/N)⁻¹z (mean-reduced, coefficient ``q_loss_coef``). Continuous
actor side (DDPG-style): no target actor; the target action is the online actor's sample with
σ = ``expl_std`` clipped at ``std_clip``; the actor maximises min_k F_k(s, a, z)ᵀz on a noisy sample
(same σ and clip) every gradient step; F̄ and B̄ soft-update every gradient step. Discrete: no actor;
the target reads both F̄ heads at the greedy next action a′ = argmax_a min_k F̄_k(s′, a, z)ᵀz
(``discrete_target = "greedy"``).

Discrete target: ``discrete_fb.py`` writes ``boltzmann = True`` and ``temp = 100`` in its config
class, but without type annotations, so in that dataclass subclass they are plain class attributes,
not fields: every config instance keeps the inherited field ``boltzmann = False`` and the agent runs
the greedy branch. The greedy target is therefore the default; ``--set discrete_target=boltzmann``
gives the Boltzmann target the code appears to intend (F̄ averaged under softmax(min_k F̄_kᵀz / T),
T = ``boltzmann_temp`` = 100).

Test time (``act``): z_λ = √d_z·normalise(mean_i (λᵀr_i)·B(s′_i)) over ``inference_size``
transitions drawn uniformly from the replay buffer, once per λ per evaluation, cached by the λ's
bytes; the sample depends only on (run seed, evaluation seed, λ).

``q_loss`` default: "none", as in ``fb_ddpg.py`` at HEAD (5a9950b and b2d340b: ``q_loss=False``,
coefficient 0.01). The MORL-FB paper says its FB baseline ran the official code and states no FB
hyperparameters; only the older commit 1dbc838 (z_dim 100, B width 256) enables the Q loss. Nothing points to
the paper having changed the HEAD default, so the HEAD values are kept; ``--set q_loss=pseudo`` gives
the 1dbc838 behaviour (with the HEAD widths).

Deviations from controllable_agent, with reasons:
- Buffer: ``buffer_size`` transitions (FIFO) instead of 5000 episodes (5M DMC transitions), to bound
  memory on Humanoid-sized observations; the paper budgets (≤ 3M steps) mostly fit anyway.
- Episode discount: γ(1 − terminated) per transition (MO-Gymnasium envs terminate; DMC never does).
- Action scaling: μ = centre + half-range·tanh(·) to the env's bounds; controllable_agent assumes
  [−1, 1] (identical on every env here except Humanoid, whose bounds are ±0.4).
- Warm-up: ``start_steps`` (``num_seed_frames`` 4000) also requires ``batch_size`` transitions in the
  buffer before the first update, so small-budget presets stay well defined.
- Pseudo reward uses the pseudo-inverse of BᵀB/N (``discrete_fb.py``; ``fb_ddpg.py`` uses the
  inverse, identical when invertible).
- All randomness from the run seed's streams (controllable_agent seeds the global RNGs); target
  networks are copies of the online nets at init, as controllable_agent does.
- Evaluation, logging and checkpoints belong to the harness.
- ``record_z`` (off by default): a uniform reservoir sample of the z used in training (rollout z and
  every batch row's z, with their env step; ``morlbench.core.zrecord``), from a stream of its own so
  training is unchanged, handed to the harness by ``artifacts()`` with the test-time z of a few
  probe λ (the MORL-FB paper's t-SNE of z; it records every z, a sample keeps t-SNE tractable).

Zero-shot cross-objective transfer (``set_reward_relabel``; the MORL-FB paper runs FB as the baseline of
its Hopper2d → Hopper3d / Hopper4d experiment): the test-time z_λ above, for a λ of the target objective
space, with each sampled transition's reward relabelled into the target space by the env-side relabelling
(morlbench.envs.relabel). FB trains reward-free, so nothing else changes.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np
import torch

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
from morlbench.core.zrecord import ROLLOUT, UPDATE, WARMUP, ZReservoir, z_artifact


@dataclass(frozen=True, slots=True, kw_only=True)
class Config:
    """FB hyperparameters: ``FBDDPGAgentConfig`` at controllable_agent HEAD (discrete: ``discrete_fb.py``)."""

    name: ClassVar[str] = "fb"

    z_dim: int = 50
    """Latent size d_z (HEAD 50; 1dbc838 100; the MORL-FB paper does not say which it ran)."""
    mix_ratio: float = 0.5
    """Fraction of batch rows whose z is √d_z·normalise(B(s)) of a permuted batch observation."""
    update_z_every: int = 300
    """Env steps between two Gaussian z during rollouts (also resampled at every reset)."""
    inference_size: int = 5120
    """Replay transitions behind a test-time z_λ (num_inference_steps)."""

    start_steps: int = 4000
    """Warm-up env steps with uniform random actions and no updates (num_seed_frames)."""
    update_every: int = 2
    """Env steps per gradient step (update_every_steps)."""
    batch_size: int = 1024
    """Transitions per gradient step."""
    buffer_size: int = 1_000_000
    """Replay capacity in transitions."""
    hidden_dim: int = 1024
    """Hidden width of F and the actor."""
    feature_dim: int = 512
    """Preprocessing feature width (continuous F and actor)."""
    backward_hidden_dim: int = 526
    """Hidden width of B."""

    lr: float = 1e-4
    """Adam learning rate (F+B in one Adam, actor in another)."""
    tau: float = 0.01
    """Polyak coefficient of F̄ and B̄ (fb_target_tau)."""
    gamma: float = 0.99
    """Discount of the measure and Q losses."""
    ortho_coef: float = 1.0
    """Coefficient of the orthonormality loss."""
    q_loss: Literal["none", "pseudo"] = "none"
    """Auxiliary Q loss on FB's pseudo reward B(s′)ᵀ(BᵀB/N)⁻¹z (HEAD default: off; module docstring)."""
    q_loss_coef: float = 0.01
    """Coefficient of the (mean-reduced, twin) pseudo-reward Q loss."""

    expl_std: float = 0.2
    """Continuous: σ of behaviour, target and actor-loss samples (stddev_schedule)."""
    std_clip: float = 0.3
    """Continuous: clip of the target and actor-loss noise (stddev_clip)."""
    epsilon: float = 0.2
    """Discrete: ε of the ε-greedy behaviour (expl_eps)."""
    discrete_target: Literal["greedy", "boltzmann"] = "greedy"
    """Discrete: next action of the F̄ target, "greedy" a′ = argmax_a min_k F̄_k(s′, a, z)ᵀz (what
    discrete_fb.py runs) or "boltzmann" (F̄ averaged under softmax(min_k F̄_kᵀz / boltzmann_temp))."""
    boltzmann_temp: float = 100.0
    """Discrete, discrete_target = "boltzmann": softmax temperature (discrete_fb.py's unused temp = 100)."""
    record_z: int = 0
    """z vectors of training kept as a uniform reservoir sample for the run's artifacts/z.npz (0: off)."""
    log_every: int = 500
    """Env steps between yielded diagnostics."""

    def __post_init__(self) -> None:
        for key in ("z_dim", "update_z_every", "inference_size", "update_every", "buffer_size", "hidden_dim",
                    "feature_dim", "backward_hidden_dim", "log_every", "lr", "boltzmann_temp"):
            if getattr(self, key) <= 0:
                raise ValueError(f"{key} must be positive, got {getattr(self, key)}")
        for key in ("start_steps", "ortho_coef", "q_loss_coef", "expl_std", "std_clip", "record_z"):
            if getattr(self, key) < 0:
                raise ValueError(f"{key} must be >= 0, got {getattr(self, key)}")
        if self.batch_size < 2:
            raise ValueError("batch_size must be at least 2 (the measure loss needs off-diagonal pairs)")
        for key in ("mix_ratio", "epsilon"):
            if not 0.0 <= getattr(self, key) <= 1.0:
                raise ValueError(f"{key} must be in [0, 1], got {getattr(self, key)}")
        if not 0.0 < self.tau <= 1.0:
            raise ValueError(f"tau must be in (0, 1], got {self.tau}")
        if not 0.0 < self.gamma <= 1.0:
            raise ValueError(f"gamma must be in (0, 1], got {self.gamma}")


class FB:
    """Vanilla FB; see the module docstring."""

    Config: ClassVar[type] = Config
    action_kinds: ClassVar[frozenset[str]] = frozenset({"discrete", "continuous"})

    def __init__(self, cfg: Config, env: EnvHandle, *, seeds: SeedBundle, device: str = "cpu") -> None:
        info = env.info
        self.cfg, self.info, self.seeds = cfg, info, seeds
        self.device = torch.device(device)
        self.discrete = info.discrete
        self.env = env.make()
        self.reset_rng = seeds.numpy("env")
        self.act_rng = seeds.numpy("explore")
        self.act_gen = seeds.torch("explore", device=self.device)
        self.update_gen = seeds.torch("update", device=self.device)
        self.memory = ReplayBuffer(cfg.buffer_size, info.obs_shape, () if self.discrete else (info.action_dim,),
                                   info.reward_dim, seeds.numpy("buffer"),
                                   action_dtype=np.int64 if self.discrete else np.float32)
        obs_dim, n_act, z_dim = info.obs_dim, info.action_dim, cfg.z_dim
        self.actor: Actor | None = None
        if self.discrete:
            self.forward_net: torch.nn.Module = DiscreteForwardMap(obs_dim, z_dim, n_act, cfg.hidden_dim, arch="fb")
        else:
            self.forward_net = ForwardMap(obs_dim, n_act, z_dim, cfg.hidden_dim, cfg.feature_dim, layernorm=False)
            self.actor = Actor(obs_dim, z_dim, n_act, cfg.hidden_dim, cfg.feature_dim, info.action_low,
                               info.action_high, layernorm=False).to(self.device)
        self.backward_net = BackwardMap((obs_dim,), z_dim, cfg.backward_hidden_dim, arch="fb")
        self.forward_net.to(self.device)
        self.backward_net.to(self.device)
        self.forward_target = copy_frozen(self.forward_net)
        self.backward_target = copy_frozen(self.backward_net)
        params = [*self.forward_net.parameters(), *self.backward_net.parameters()]
        self.fb_opt = adam(params, cfg.lr)
        self.actor_opt = None if self.actor is None else adam(list(self.actor.parameters()), cfg.lr)

        self.steps = 0
        self.episodes = 0
        self.updates = 0
        self.obs: np.ndarray | None = None
        self.z: torch.Tensor | None = None
        self._means = RunningMeans()
        self._test_z = TestTimeZ(seeds, cfg.z_dim, self.device)
        self._zrec = ZReservoir(cfg.record_z, cfg.z_dim, seeds.numpy("z-record"))
        self._relabel: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None = None

    # ------------------------------------------------------------------------- acting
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

    @property
    def warmup_steps(self) -> int:
        """Env steps before the first update: ``start_steps``, and a batch in the buffer."""
        return int(max(self.cfg.start_steps, self.cfg.batch_size))

    def train(self, until_env_step: int) -> Iterator[dict[str, float]]:
        cfg = self.cfg
        self._test_z.clear()
        while self.steps < until_env_step:
            if self.obs is None:
                self.obs, _ = self.env.reset(seed=int(self.reset_rng.integers(2**31)))
                self.z = sphere_gaussian_z(1, cfg.z_dim, self.act_gen, self.device)
                self._zrec.add(self.z, self.steps, WARMUP if self.steps < cfg.start_steps else ROLLOUT)
            elif self.steps % cfg.update_z_every == 0:
                self.z = sphere_gaussian_z(1, cfg.z_dim, self.act_gen, self.device)
                self._zrec.add(self.z, self.steps, WARMUP if self.steps < cfg.start_steps else ROLLOUT)
            action = self._behaviour_action()
            next_obs, reward, terminated, truncated, _ = self.env.step(action)
            self.steps += 1
            self.memory.add(self.obs, action, reward, next_obs, terminated)
            self.obs = next_obs
            if terminated or truncated:
                self.obs = None
                self.episodes += 1
            if (self.steps >= cfg.start_steps and len(self.memory) >= cfg.batch_size
                    and self.steps % cfg.update_every == 0):
                self._means.add(self.update())
            if self.steps % cfg.log_every == 0 or self.steps == until_env_step:
                yield self._diagnostics()
            else:
                yield {}  # a safe point: the harness may stop here within one update

    # ------------------------------------------------------------------------- learning
    def _batch_z(self, obs: torch.Tensor) -> torch.Tensor:
        """A z per row: Gaussian on the sphere, ``mix_ratio`` of rows from B of permuted observations."""
        n = obs.shape[0]
        z = sphere_gaussian_z(n, self.cfg.z_dim, self.update_gen, self.device)
        perm = torch.randperm(n, generator=self.update_gen, device=self.device)
        mix = torch.rand(n, generator=self.update_gen, device=self.device) < self.cfg.mix_ratio
        if bool(mix.any()):
            with torch.no_grad():
                z[mix] = self.backward_net(obs[perm][mix])  # already √d_z-normalised
        self._zrec.add(z, self.steps, UPDATE)
        return z

    def update(self) -> dict[str, float]:
        """One gradient step (F, B, then the actor) on a batch from the buffer; returns its losses."""
        cfg = self.cfg
        batch = self.memory.sample(cfg.batch_size).to_torch(self.device)
        obs, next_obs = batch.obs.reshape(len(batch.obs), -1), batch.next_obs.reshape(len(batch.obs), -1)
        z = self._batch_z(obs)
        discount = cfg.gamma * (1.0 - batch.terminated)
        with torch.no_grad():
            if self.discrete:
                target_f, next_q = self._discrete_target(self.forward_target(next_obs, z), z)
            else:
                assert self.actor is not None
                a_next = self.actor.sample(self.actor(next_obs, z), cfg.expl_std, self.update_gen, clip=cfg.std_clip)
                target_f = self.forward_target(next_obs, a_next, z)
                next_q = twin_min((target_f * z).sum(-1))
            target_m = twin_min(target_f @ self.backward_target(next_obs).T)
        f_sa = self._forward_sa(obs, batch, z)
        b = self.backward_net(next_obs)
        loss_m, offdiag, diag = measure_loss(f_sa, b, target_m, discount)
        loss_o = orthonormality_loss(b)
        total = loss_m + cfg.ortho_coef * loss_o
        out = {"train/loss_measure": loss_m.item(), "train/loss_offdiag": offdiag.item(),
               "train/loss_diag": diag.item(), "train/loss_ortho": loss_o.item()}
        if cfg.q_loss == "pseudo":
            target = pseudo_reward(b, z) + discount * next_q
            loss_q = cfg.q_loss_coef * q_loss((f_sa * z).sum(-1), target, "mean")
            total = total + loss_q
            out["train/loss_q"] = loss_q.item()
        self.fb_opt.zero_grad(set_to_none=True)
        total.backward()
        self.fb_opt.step()
        out["train/loss_fb"] = total.item()
        if self.actor is not None:
            out["train/loss_actor"] = self._update_actor(obs, z)
        soft_update_(self.forward_target, self.forward_net, cfg.tau)
        soft_update_(self.backward_target, self.backward_net, cfg.tau)
        self.updates += 1
        return out

    def _discrete_target(self, target_f: torch.Tensor, z: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(F̄_k at the next action (2, N, d_z), next Q (N,))`` from ``(2, N, d_z, |A|)`` target F.

        Greedy (default): a′ = argmax_a min_k F̄_k(s′, a, z)ᵀz, both heads read at a′, next Q the
        maximum of that twin minimum. Boltzmann: :func:`boltzmann_target` at ``boltzmann_temp``.
        """
        if self.cfg.discrete_target == "boltzmann":
            return boltzmann_target(target_f, z, self.cfg.boltzmann_temp)
        q = greedy_q(target_f, z)  # (N, |A|)
        best, a_next = q.max(-1)
        idx = a_next.view(1, -1, 1, 1).expand(2, -1, target_f.shape[2], 1)
        return target_f.gather(3, idx).squeeze(3), best

    def _forward_sa(self, obs: torch.Tensor, batch: Transitions, z: torch.Tensor) -> torch.Tensor:
        if not self.discrete:
            return self.forward_net(obs, batch.action, z)
        n = obs.shape[0]
        idx = batch.action.view(1, n, 1, 1).expand(2, n, self.cfg.z_dim, 1)
        return self.forward_net(obs, z).gather(3, idx).squeeze(3)

    def _update_actor(self, obs: torch.Tensor, z: torch.Tensor) -> float:
        assert self.actor is not None and self.actor_opt is not None
        with frozen(self.forward_net):
            action = self.actor.sample(self.actor(obs, z), self.cfg.expl_std, self.update_gen, clip=self.cfg.std_clip)
            loss = actor_loss((self.forward_net(obs, action, z) * z).sum(-1))
        self.actor_opt.zero_grad(set_to_none=True)
        loss.backward()
        self.actor_opt.step()
        return loss.item()

    def _diagnostics(self) -> dict[str, float]:
        out = {"train/episodes": float(self.episodes), "train/updates": float(self.updates)}
        out.update(self._means.pop())
        return out

    # ------------------------------------------------------------------------- evaluation
    def begin_evaluation(self, seed: int) -> None:
        """Reseed test-time z inference and drop cached z (called by the harness per evaluation)."""
        self._test_z.begin(seed)

    def _eval_z(self, rng: np.random.Generator, pref: np.ndarray) -> torch.Tensor | None:
        if len(self.memory) == 0:
            return None
        t = self.memory.get(rng.integers(0, len(self.memory), size=self.cfg.inference_size))
        if self._relabel is not None:
            t = t._replace(reward=np.asarray(self._relabel(t.obs, t.action, t.reward, t.next_obs), dtype=np.float32))
        t = t.to_torch(self.device)
        p = torch.as_tensor(pref[None], device=self.device)
        return infer_z_per_pref(self.backward_net, t.next_obs.reshape(len(t.next_obs), -1), t.reward, p,
                                Scalarization(), pref_input=False)[0]

    def set_reward_relabel(
        self, relabel: Callable[[np.ndarray, np.ndarray, np.ndarray, np.ndarray], np.ndarray] | None, reward_dim: int
    ) -> None:
        """Zero-shot transfer: infer test-time z for ``reward_dim``-objective λ from buffer transitions
        whose rewards are ``relabel(obs, action, reward, next_obs)`` (``None``: back to the stored rewards)."""
        del reward_dim  # B takes no λ: any number of objectives works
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
            mods.update(actor=self.actor, actor_opt=self.actor_opt)
        return mods

    def state_dict(self) -> dict[str, Any]:
        return {
            "steps": self.steps,
            "episodes": self.episodes,
            "updates": self.updates,
            "obs": None if self.obs is None else np.asarray(self.obs),
            "z": None if self.z is None else self.z.cpu(),
            "env": self.env.get_state(),
            "nets": module_states(self._modules()),
            "memory": self.memory.state_dict(),
            "rngs": generator_states(self, ("reset_rng", "act_rng")),
            "gens": generator_states(self, ("act_gen", "update_gen")),
            **({"z_record": self._zrec.state_dict()} if self._zrec.on else {}),
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.steps, self.episodes, self.updates = int(state["steps"]), int(state["episodes"]), int(state["updates"])
        self.obs = state["obs"]
        self.z = None if state["z"] is None else state["z"].to(self.device)
        self.env.set_state(state["env"])
        load_module_states(self._modules(), state["nets"])
        self.memory.load_state_dict(state["memory"])
        restore_generators(self, state["rngs"])
        restore_generators(self, state["gens"])
        if self._zrec.on:
            self._zrec.load_state_dict(state["z_record"])
        self._means.clear()
        self._test_z.clear()
