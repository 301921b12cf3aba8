"""Every ablation switch of ``morl-fb`` and ``fb`` changes what it claims to change.

The losses of one gradient step are recomputed by hand from the networks as they were before the
step, on the batch and the z the algorithm's own ``update`` drew (captured with spies that pass
everything through). Marking every stored transition terminal makes the bootstrap vanish
(discount γ·(1 − done) = 0), so the measure, orthonormality and Q losses have closed forms in F, B,
z and r. Other tests check the z each sampler draws against a replica of its stream, PG-Explore
against its formula, and B's input.
"""

from __future__ import annotations

import copy
import dataclasses
import zlib

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from morlbench import configs, registry
from morlbench.core import fb
from morlbench.core.seeding import SeedBundle

from conftest import make_handle

TINY = {"start_steps": 50, "batch_size": 16, "z_dim": 8, "inference_size": 32, "hidden_dim": 16,
        "feature_dim": 8, "update_every": 2, "log_every": 50}
CONTINUOUS, DISCRETE = "mo-mountaincarcontinuous-v0", "dst"


def build(algo: str, env: str, overrides: dict | None = None, seed: int = 0):
    cls = registry.load(algo)
    base = {**TINY, "backward_hidden_dim": 16} if algo == "fb" else TINY
    cfg = configs.resolve(cls, algo, env, "smoke", {**base, **(overrides or {})})
    torch.manual_seed(SeedBundle(seed).int("torch-init"))
    return cls(cfg, make_handle(env), seeds=SeedBundle(seed), device="cpu")


def trained(algo: str, env: str, overrides: dict | None = None, steps: int = 80):
    a = build(algo, env, overrides)
    list(a.train(steps))
    assert a.updates > 0
    return a


def clone_gen(gen: torch.Generator) -> torch.Generator:
    out = torch.Generator()
    out.set_state(gen.get_state())
    return out


class Spy:
    """Records the arguments and result of every call of ``obj.name`` (then calls the original)."""

    def __init__(self, obj, name: str) -> None:
        self.calls: list[tuple[tuple, object]] = []
        real = getattr(obj, name)

        def wrapper(*args, **kwargs):
            out = real(*args, **kwargs)
            self.calls.append((args, out))
            return out

        setattr(obj, name, wrapper)


def one_update(a, *, all_terminal: bool = True):
    """One ``update()`` (by default with every stored transition terminal); returns the diagnostics,
    the batch, z, the λ behind z (morl-fb), the networks before the step, and the update stream as it
    was right after z was drawn (its next draws are the target-action noise)."""
    if all_terminal:
        a.memory.terminated[: len(a.memory)] = 1.0
    names = {"F": "forward_net", "B": "backward_net", "F_target": "forward_target", "B_target": "backward_target",
             "actor": "actor", "actor_target": "actor_target"}
    before = {k: copy.deepcopy(getattr(a, v, None)) for k, v in names.items()}
    batches = Spy(a.memory, "sample")
    z_name = "_batch_z" if a.cfg.name == "fb" else "_train_z"
    draws = Spy(a, z_name)
    gens = []
    real = getattr(a, z_name)
    setattr(a, z_name, lambda *args: (real(*args), gens.append(clone_gen(a.update_gen)))[0])
    diag = a.update()
    batch = batches.calls[-1][1].to_torch()
    (z_args, z), = draws.calls
    prefs = None if a.cfg.name == "fb" else torch.as_tensor(np.asarray(z_args[0]), dtype=torch.float32)
    return diag, batch, z, prefs, before, gens[0]


def _targets(a, batch, x, z, prefs, before, gen):
    """(target_M (N, N), next_Q (N,)) from the target networks, written out."""
    cfg, info = a.cfg, a.info
    next_obs = batch.next_obs.float()
    with torch.no_grad():
        if info.discrete:
            tf_all = before["F_target"](next_obs, z)  # (2, N, d_z, |A|)
            q_k = (tf_all * z[None, :, :, None]).sum(2)  # (2, N, |A|)
            q = torch.minimum(q_k[0], q_k[1])
            if getattr(cfg, "discrete_target", "boltzmann") == "boltzmann":  # F̄ averaged under softmax(q / T)
                pi = torch.softmax(q / cfg.boltzmann_temp, dim=-1)
            else:  # greedy: both heads read at a′ = argmax_a min_k F̄_kᵀz
                pi = F.one_hot(q.argmax(-1), info.action_dim).float()
            target_f = (tf_all * pi[None, :, None, :]).sum(-1)  # (2, N, d_z)
            next_q = (pi * q).sum(-1)
        else:  # target action: μ(s′, z) + clip(σ·ε), clamped inside the bounds
            if cfg.name == "morl-fb":
                actor, std, clip = before["actor_target"], cfg.target_std, cfg.target_clip
            else:  # fb: no target actor; the online actor with the behaviour σ
                actor, std, clip = before["actor"], cfg.expl_std, cfg.std_clip
            mu = actor(next_obs, z)
            eps = (std * torch.randn(mu.shape, generator=gen)).clamp(-clip, clip)
            low, high = torch.as_tensor(info.action_low), torch.as_tensor(info.action_high)
            a_next = torch.minimum(torch.maximum(mu + eps, low + 1e-6), high - 1e-6)
            target_f = before["F_target"](next_obs, a_next, z)
            next_q = torch.minimum(*(target_f * z).sum(-1))
        bt = before["B_target"](x, prefs) if (info.discrete and cfg.name == "morl-fb") else before["B_target"](x)
        target_m = torch.minimum(target_f[0] @ bt.T, target_f[1] @ bt.T)
    return target_m, next_q


def hand_losses(a, batch, z, prefs, before, gen) -> dict[str, float]:
    """Measure, orthonormality and Q losses of one gradient step, written out."""
    cfg, info = a.cfg, a.info
    obs, act = batch.obs.float(), batch.action
    n = obs.shape[0]
    sa = getattr(cfg, "backward_input", "s") == "sa"
    if sa:
        a_in = F.one_hot(act, info.action_dim).float() if info.discrete else act
        x = torch.cat([obs, a_in], dim=-1)
    else:
        x = batch.next_obs.float()
    with torch.no_grad():
        if info.discrete:
            f_all = before["F"](obs, z)  # (2, N, d_z, |A|)
            f = torch.stack([f_all[k, torch.arange(n), :, act] for k in range(2)])
        else:
            f = before["F"](obs, act, z)  # (2, N, d_z)
        b = before["B"](x, prefs) if (info.discrete and cfg.name == "morl-fb") else before["B"](x)
    discount = cfg.gamma * (1.0 - batch.terminated.float())
    if bool((discount == 0).all()):  # all terminal: no bootstrap at all
        target_m, next_q = torch.zeros(n, n), torch.zeros(n)
    else:
        target_m, next_q = _targets(a, batch, x, z, prefs, before, gen)
    off = ~torch.eye(n, dtype=torch.bool)
    m = f @ b.T  # (2, N, N)
    residual = m - discount[:, None] * target_m  # row i's target is discounted by γ(1 − done_i)
    out = {
        "train/loss_offdiag": 0.5 * sum(residual[k][off].pow(2).mean() for k in range(2)).item(),
        "train/loss_diag": -sum(m[k].diagonal().mean() for k in range(2)).item(),
    }
    out["train/loss_measure"] = out["train/loss_offdiag"] + out["train/loss_diag"]
    gram = b @ b.T
    out["train/loss_ortho"] = (gram[off].pow(2).mean() - 2 * gram.diagonal().mean()).item()
    q = (f * z).sum(-1)  # (2, N)
    if cfg.q_loss == "reward":
        r, lam = batch.reward.double(), prefs.double()
        if cfg.scalarization == "linear":
            target = (r * lam).sum(-1)
        else:
            ref = torch.as_tensor(cfg.tch_ref or (0.0,) * r.shape[1], dtype=torch.float64)
            target = cfg.tch_mu * torch.log(torch.exp(lam * (r - ref) / cfg.tch_mu).sum(-1))
    elif cfg.q_loss == "pseudo":
        # B's covariance is often near-singular on these tiny batches: the pseudo-inverse must use the
        # same float32 cut-off as the code (torch's default), so it is taken with the same call.
        inv = torch.linalg.pinv(b.T @ b / n, hermitian=True)
        target = ((b @ inv) * z).sum(-1).double()
    if cfg.q_loss != "none":
        sq = (q.double() - target - (discount * next_q).double()).pow(2)
        out["train/loss_q"] = cfg.q_loss_coef * (sq.sum() if cfg.name == "morl-fb" else sq.mean(-1).sum()).item()
    ortho_coef = getattr(cfg, "ortho_coef", 1.0)
    measure_on = getattr(cfg, "measure_loss", True)
    out["train/loss_fb"] = (ortho_coef * out["train/loss_ortho"] + (out["train/loss_measure"] if measure_on else 0.0)
                            + out.get("train/loss_q", 0.0))
    return out


MORL_FB_LOSS_SWITCHES = [
    {},
    {"q_loss": "pseudo"},
    {"q_loss": "none"},
    {"measure_loss": False},
    {"measure_loss": False, "q_loss": "none"},
    {"backward_input": "sa"},
    {"q_loss_coef": 0.25},
    {"scalarization": "tchebycheff", "tch_mu": 0.5, "tch_ref": [1.0, -1.0]},
    {"z_sampling": "gaussian"},
    {"z_dim": 4},
]


def _ids(o: dict) -> str:
    return ",".join(f"{k}={v}" for k, v in o.items()) or "default"


@pytest.mark.parametrize("overrides", MORL_FB_LOSS_SWITCHES, ids=_ids)
@pytest.mark.parametrize("env", [DISCRETE, CONTINUOUS])
def test_morl_fb_losses_by_hand(env, overrides):
    a = trained("morl-fb", env, overrides)
    diag, batch, z, prefs, before, gen = one_update(a)
    expected = hand_losses(a, batch, z, prefs, before, gen)
    assert ("train/loss_q" in diag) == (a.cfg.q_loss != "none")
    for key, value in expected.items():
        assert diag[key] == pytest.approx(value, rel=2e-4, abs=2e-4), key
    assert z.shape[-1] == a.cfg.z_dim
    if a.info.discrete:  # one z per batch row, from that row's stored λ
        assert z.shape == (a.cfg.batch_size, a.cfg.z_dim)
        torch.testing.assert_close(prefs, batch.pref)
    else:  # one λ′ and one z for the whole batch
        assert z.shape == (1, a.cfg.z_dim) and prefs.shape == (1, a.info.reward_dim)


@pytest.mark.parametrize(("algo", "env", "overrides"), [
    *[(algo, env, o) for algo in ("morl-fb", "fb") for env in (DISCRETE, CONTINUOUS)
      for o in ({}, {"q_loss": "pseudo"})],
    ("fb", DISCRETE, {"discrete_target": "boltzmann"}),
], ids=lambda v: _ids(v) if isinstance(v, dict) else v)
def test_bootstrapped_losses_by_hand(algo, env, overrides):
    """Non-terminal rows bootstrap from the target networks: twin-min successor measure and Q, with the
    target action (continuous) or the Boltzmann policy (discrete)."""
    a = trained(algo, env, overrides)
    a.memory.terminated[: len(a.memory) : 2] = 1.0  # a mix of terminal and non-terminal rows
    diag, batch, z, prefs, before, gen = one_update(a, all_terminal=False)
    assert 0 < int(batch.terminated.sum()) < len(batch.terminated)
    expected = hand_losses(a, batch, z, prefs, before, gen)
    for key, value in expected.items():
        assert diag[key] == pytest.approx(value, rel=2e-4, abs=2e-4), key


@pytest.mark.parametrize("env", [DISCRETE, CONTINUOUS])
def test_morl_fb_without_measure_loss_f_learns_only_from_the_q_loss(env):
    """measure_loss = false and q_loss = none: nothing trains F (B still learns orthonormality)."""
    a = build("morl-fb", env, {"measure_loss": False, "q_loss": "none"})
    f0, b0 = copy.deepcopy(a.forward_net.state_dict()), copy.deepcopy(a.backward_net.state_dict())
    list(a.train(80))
    assert a.updates > 0
    assert all(torch.equal(v, a.forward_net.state_dict()[k]) for k, v in f0.items())
    assert not all(torch.equal(v, a.backward_net.state_dict()[k]) for k, v in b0.items())
    with_measure = build("morl-fb", env, {"q_loss": "none"})
    list(with_measure.train(80))
    assert not all(torch.equal(v, with_measure.forward_net.state_dict()[k]) for k, v in f0.items())


def test_morl_fb_gaussian_z_per_gradient_step_and_per_episode():
    a = trained("morl-fb", CONTINUOUS, {"z_sampling": "gaussian"})
    a._pg_explore = lambda prefs: pytest.fail("z_sampling = gaussian never runs PG-Explore")
    expected = fb.sphere_gaussian_z(1, a.cfg.z_dim, clone_gen(a.update_gen))
    zs = Spy(a, "_continuous_fb_step")
    a.update()
    torch.testing.assert_close(zs.calls[0][0][1], expected)  # the z of the gradient step
    expected = fb.sphere_gaussian_z(1, a.cfg.z_dim, clone_gen(a.act_gen))
    a._begin_episode()  # after warm-up
    torch.testing.assert_close(a.z, expected)
    list(a.train(a.steps + 60))  # more episodes and updates: still no PG-Explore


def _manual_pg_explore(a, rng: np.random.Generator, pref: np.ndarray, backward=None) -> torch.Tensor:
    """z = √d_z·normalise((1/n)·Σ_i f_λ(r_i)·B(x_i)) over ``inference_size`` uniform draws."""
    backward = a.backward_net if backward is None else backward
    buf = a.z_memory if a.z_memory is not None else a.memory
    idx = rng.integers(0, len(buf), size=a.cfg.inference_size)
    r = torch.as_tensor(buf.reward[idx], dtype=torch.float64)
    lam = torch.as_tensor(pref, dtype=torch.float64)
    with torch.no_grad():
        if a.cfg.backward_input == "sa":
            act = torch.as_tensor(buf.action[idx])
            act = F.one_hot(act, a.info.action_dim).float() if a.info.discrete else act
            x = torch.cat([torch.as_tensor(buf.obs[idx]), act], dim=-1)
        else:
            x = torch.as_tensor(buf.next_obs[idx])
        b = backward(x, torch.as_tensor(pref).expand(len(idx), -1)) if a.info.discrete else backward(x)
    if a.cfg.scalarization == "linear":
        w = r @ lam
    else:
        ref = torch.as_tensor(a.cfg.tch_ref or (0.0,) * r.shape[1], dtype=torch.float64)
        w = a.cfg.tch_mu * torch.log(torch.exp(lam * (r - ref) / a.cfg.tch_mu).sum(-1))
    mean = (w[:, None] * b.double()).mean(0)
    return (np.sqrt(a.cfg.z_dim) * mean / mean.norm()).float()


@pytest.mark.parametrize("overrides", [{}, {"scalarization": "tchebycheff", "tch_mu": 0.5, "tch_ref": [1.0, -1.0]},
                                       {"backward_input": "sa"}], ids=_ids)
@pytest.mark.parametrize("env", [DISCRETE, CONTINUOUS])
def test_morl_fb_pg_explore_by_hand_in_episodes_and_updates(env, overrides):
    a = trained("morl-fb", env, overrides)
    # per episode: z = PG-Explore(λ of the episode), from the inference stream
    rng = copy.deepcopy(a.infer_rng)
    a._begin_episode()
    torch.testing.assert_close(a.z[0], _manual_pg_explore(a, rng, a.pref), rtol=1e-4, atol=1e-5)
    # per gradient step: z = PG-Explore(λ′) (continuous: one λ′; discrete: each row's stored λ)
    rng, backward = copy.deepcopy(a.infer_rng), copy.deepcopy(a.backward_net)  # z is drawn before the step
    zs = Spy(a, "_train_z")
    a.update()
    (prefs,), z = zs.calls[0]
    if a.info.discrete:
        # one inference sample for all rows: check a few rows against the formula on that sample
        for row in (0, 5):
            torch.testing.assert_close(z[row], _manual_pg_explore(a, copy.deepcopy(rng), prefs[row], backward),
                                       rtol=1e-4, atol=1e-5)
    else:
        torch.testing.assert_close(z[0], _manual_pg_explore(a, rng, prefs[0], backward), rtol=1e-4, atol=1e-5)


@pytest.mark.parametrize("env", [DISCRETE, CONTINUOUS])
def test_morl_fb_backward_input(env):
    """B sees s′ (the released code) or s‖a (one-hot a for discrete actions)."""
    for mode in ("s", "sa"):
        a = trained("morl-fb", env, {"backward_input": mode})
        seen: list[torch.Tensor] = []
        hook = a.backward_net.register_forward_pre_hook(
            lambda mod, args, seen=seen: seen.append(args[0].detach().clone()))
        batches = Spy(a.memory, "sample")
        a.update()
        hook.remove()
        t = batches.calls[0][1]
        if mode == "s":
            expected = torch.as_tensor(t.next_obs, dtype=torch.float32)
        else:
            act = torch.as_tensor(t.action)
            act = F.one_hot(act, a.info.action_dim).float() if a.info.discrete else act
            expected = torch.cat([torch.as_tensor(t.obs, dtype=torch.float32), act], dim=-1)
        width = a.info.obs_dim + (a.info.action_dim if mode == "sa" else 0)
        assert a.backward_net.__class__.__name__ == "BackwardMap"
        batch_inputs = [x for x in seen if x.shape == expected.shape]
        assert batch_inputs and all(x.shape[-1] == width for x in seen)
        assert any(torch.equal(x, expected) for x in batch_inputs)


@pytest.mark.parametrize("env", [DISCRETE, CONTINUOUS])
def test_morl_fb_reward_noise_is_in_the_stored_rewards_only(env):
    for std in (0.0, 0.5):
        a = build("morl-fb", env, {"reward_noise_std": std, "start_steps": 10**6})
        true = []
        real_step = a.env.step

        def step(action, real_step=real_step, true=true):
            out = real_step(action)
            true.append(np.array(out[1]))
            return out

        a.env.step = step
        list(a.train(200))
        stride = 1 + (a.cfg.relabels if a.info.discrete else 0)  # discrete rows: behaviour λ + relabels
        stored = a.memory.reward[: len(a.memory) : stride]
        noise = stored - np.asarray(true)
        if std == 0:
            assert np.array_equal(noise, np.zeros_like(noise))
        else:
            assert 0.4 < noise.std() < 0.6 and abs(noise.mean()) < 0.1


@pytest.mark.parametrize("env", [DISCRETE, CONTINUOUS])
def test_morl_fb_train_prefs(env):
    corners = {(1.0, 0.0), (0.0, 1.0), (0.5, 0.5)}
    a = build("morl-fb", env, {"train_prefs": "constrained", "start_steps": 10**6})
    list(a.train(120))
    stored = {tuple(map(float, p)) for p in a.memory.pref[: len(a.memory)]}
    if a.info.discrete:
        assert stored == corners  # behaviour λ and relabels alike
    else:
        assert stored <= corners  # one λ per episode
    assert {tuple(map(float, p)) for p in a._train_prefs(60)} == corners  # episodes' λ and every λ′
    u = build("morl-fb", env, {"start_steps": 10**6})
    list(u.train(120))
    p = np.concatenate([u.memory.pref[: len(u.memory)], u._train_prefs(60)])
    assert len(np.unique(p, axis=0)) > 50 and np.allclose(p.sum(1), 1.0, atol=1e-6) and (p > 0).all()


@pytest.mark.parametrize("env", [DISCRETE, CONTINUOUS])
def test_morl_fb_eval_cosine_weighting_draws_the_inference_sample(env):
    lam = np.array([[0.9, 0.1]], dtype=np.float32)
    for weighting in (True, False):
        a = trained("morl-fb", env, {"eval_cosine_weighting": weighting})
        buf = a.z_memory if a.z_memory is not None else a.memory
        infers = Spy(a, "_infer")
        a.begin_evaluation(3)
        a.act(np.zeros((1, *a.info.obs_shape), np.float32), lam)
        (_, idx), _ = infers.calls[0]
        rng = a.seeds.numpy("eval-z", 3, zlib.crc32(lam[0].tobytes()))
        n = a.cfg.inference_size
        expected = (fb.cosine_weighted_indices(rng, buf.pref[: len(buf)], lam[0], n) if weighting
                    else rng.integers(0, len(buf), size=n))
        np.testing.assert_array_equal(idx, expected)


def test_morl_fb_pg_explore_bf16_changes_training_z_only():
    a = trained("morl-fb", CONTINUOUS, {})
    lam = np.array([[0.3, 0.7]], dtype=np.float32)
    rng = copy.deepcopy(a.infer_rng)
    z32 = a._pg_explore(lam)
    a.cfg = dataclasses.replace(a.cfg, pg_explore_bf16=True)
    a.infer_rng = rng
    z16 = a._pg_explore(lam)
    assert not torch.equal(z16, z32)
    assert torch.nn.functional.cosine_similarity(z16, z32).item() > 0.98
    obs = np.zeros((2, *a.info.obs_shape), np.float32)
    a.begin_evaluation(1)
    act16 = a.act(obs, np.repeat(lam, 2, 0))
    a.cfg = dataclasses.replace(a.cfg, pg_explore_bf16=False)
    a.begin_evaluation(1)
    np.testing.assert_array_equal(a.act(obs, np.repeat(lam, 2, 0)), act16)  # test-time z stays float32


def test_morl_fb_preprocess_layernorm():
    on = build("morl-fb", CONTINUOUS, {"preprocess_layernorm": True})
    off = build("morl-fb", CONTINUOUS, {"preprocess_layernorm": False})
    for algo, layer in ((on, torch.nn.LayerNorm), (off, torch.nn.Identity)):
        branches = [m for net in (algo.forward_net, algo.actor) for m in net.modules() if isinstance(m, fb.Branch)]
        assert len(branches) == 4  # F: (s, a) and (s, z); actor: s and (s, z)
        assert all(isinstance(b.ln_out, layer) and isinstance(b.ln, torch.nn.LayerNorm) for b in branches)


# ---------------------------------------------------------------------------- fb


FB_LOSS_SWITCHES = [{}, {"q_loss": "pseudo"}, {"q_loss": "pseudo", "q_loss_coef": 0.5}, {"ortho_coef": 0.25},
                    {"mix_ratio": 0.0}, {"mix_ratio": 1.0}]


@pytest.mark.parametrize("overrides", FB_LOSS_SWITCHES, ids=_ids)
@pytest.mark.parametrize("env", [DISCRETE, CONTINUOUS])
def test_fb_losses_by_hand(env, overrides):
    a = trained("fb", env, overrides)
    diag, batch, z, _, before, gen = one_update(a)
    expected = hand_losses(a, batch, z, None, before, gen)
    assert ("train/loss_q" in diag) == (a.cfg.q_loss == "pseudo")
    for key, value in expected.items():
        assert diag[key] == pytest.approx(value, rel=2e-4, abs=2e-4), key


@pytest.mark.parametrize("ratio", [0.0, 0.5, 1.0])
def test_fb_batch_z_mixes_gaussian_and_backward_rows(ratio):
    a = trained("fb", CONTINUOUS, {"mix_ratio": ratio})
    obs = torch.as_tensor(a.memory.obs[:16])
    gen = clone_gen(a.update_gen)
    gauss = fb.sphere_gaussian_z(16, a.cfg.z_dim, gen)
    perm = torch.randperm(16, generator=gen)
    mix = torch.rand(16, generator=gen) < ratio
    z = a._batch_z(obs)
    with torch.no_grad():
        b_rows = a.backward_net(obs)  # B of the batch *observations*, already √d_z-normalised
    torch.testing.assert_close(z[~mix], gauss[~mix])
    torch.testing.assert_close(z[mix], b_rows[perm][mix])
    from_b = [bool(torch.isclose(b_rows, row).all(-1).any()) for row in z]
    assert sum(from_b) == int(mix.sum())
    if ratio == 0.0:
        assert not any(from_b)
    if ratio == 1.0:
        assert all(from_b)
    torch.testing.assert_close(z.norm(dim=1), torch.full((16,), np.sqrt(a.cfg.z_dim)))


def test_fb_rollout_z_is_resampled_at_resets_and_every_update_z_every_steps():
    a = build("fb", CONTINUOUS, {"update_z_every": 7, "start_steps": 10**6})
    seen = []
    real_step = a.env.step

    def step(action):
        seen.append((a.steps, a.z.clone()))
        return real_step(action)

    resets = []
    real_reset = a.env.reset

    def reset(**kw):
        resets.append(a.steps)
        return real_reset(**kw)

    a.env.step, a.env.reset = step, reset
    list(a.train(60))
    changed = [s for (s, z), (_, z_prev) in zip(seen[1:], seen[:-1], strict=True) if not torch.equal(z, z_prev)]
    expected = sorted({s for s in range(1, 60) if s % 7 == 0} | set(resets[1:]))
    assert changed == expected
