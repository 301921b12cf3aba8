"""Forward-backward (FB) representations: the networks, losses and z inference shared by ``fb`` and
``morl-fb`` (code two algorithms need lives in ``morlbench.core``).

Conventions (the official MORL-FB code, github.com/rl-bandits-lab/MORL-FB, and controllable_agent's
FB agents). ``F(s, a, z) ∈ ℝ^{d_z}`` has twin heads and is
returned stacked, shape ``(2, N, d_z)`` (discrete: ``(2, N, d_z, |A|)``); ``B(x) ∈ ℝ^{d_z}`` is
normalised so every row has norm √d_z; ``M_k = F_k·Bᵀ`` approximates the successor measure and
``Q_k = F_kᵀz``. A shared ``z`` may be passed as one row ``(1, d_z)``: the first layer that sees it
then computes its contribution once instead of once per batch row (same result).

Twin heads are computed as one wide matmul followed by batched matmuls (:class:`TwinMLP`); the
first layer of every network is a :class:`SplitLinear` that takes the concatenated inputs as
separate tensors. Both are exact re-expressions of the official ``nn.Linear`` stacks, initialised
the same way (orthogonal weights, gain 1, zero biases; LayerNorm default).

Losses are small pure functions of tensors so tests can call them on hand-made batches.
"""

from __future__ import annotations

import contextlib
import copy
import itertools
import math
import zlib
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from morlbench.core.nets import orthogonal_init_
from morlbench.core.seeding import SeedBundle

# ----------------------------------------------------------------------------- network blocks


class SplitLinear(nn.Module):
    """``Linear(concat(x_1, …, x_k))`` without building the concatenation.

    One weight ``(out, Σ in_i)`` initialised orthogonally as a whole (like the official
    ``nn.Linear`` on the concatenation). Inputs broadcast over leading dimensions, so a shared
    ``z`` of shape ``(1, d_z)`` costs one row.
    """

    def __init__(self, in_dims: Sequence[int], out_dim: int) -> None:
        super().__init__()
        self.in_dims = tuple(int(d) for d in in_dims)
        self.weight = nn.Parameter(torch.empty(out_dim, sum(self.in_dims)))
        self.bias = nn.Parameter(torch.zeros(out_dim))
        nn.init.orthogonal_(self.weight)

    def forward(self, *xs: torch.Tensor) -> torch.Tensor:
        if len(xs) != len(self.in_dims):
            raise ValueError(f"expected {len(self.in_dims)} inputs, got {len(xs)}")
        out = None
        start = 0
        for x, width in zip(xs, self.in_dims, strict=True):
            w = self.weight[:, start : start + width]
            start += width
            out = F.linear(x, w, self.bias) if out is None else out + F.linear(x, w)
        assert out is not None
        return out


class TwinMLP(nn.Module):
    """Two MLPs of the same shape on the same input (twin heads F1, F2), ReLU between layers.

    The first layer of both heads is one ``(N, in) @ (in, 2·out)`` matmul; later layers are
    batched matmuls. Each head's weight is initialised orthogonally on its own, exactly as two
    separate ``nn.Linear`` stacks would be.

    Args:
        dims: ``(in, hidden…, out)``.
    """

    def __init__(self, dims: Sequence[int]) -> None:
        super().__init__()
        dims = [int(d) for d in dims]
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for d_in, d_out in itertools.pairwise(dims):
            w = torch.empty(2, d_out, d_in)
            for k in range(2):
                nn.init.orthogonal_(w[k])
            self.weights.append(nn.Parameter(w))
            self.biases.append(nn.Parameter(torch.zeros(2, d_out)))

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        """``(N, in)`` -> ``(2, N, out)``."""
        w0, b0 = self.weights[0], self.biases[0]
        out = F.linear(h, w0.reshape(-1, w0.shape[-1]), b0.reshape(-1))
        x = out.reshape(h.shape[0], 2, -1).transpose(0, 1)
        for w, b in zip(list(self.weights)[1:], list(self.biases)[1:], strict=True):
            x = torch.baddbmm(b.unsqueeze(1), torch.relu(x), w.transpose(1, 2))
        return x


class Branch(nn.Module):
    """A preprocessing branch: Linear(in, H) → LN → Tanh → Linear(H, F_d) → [LN(F_d)] → ReLU.

    ``layernorm`` adds the LayerNorm after the second Linear (``module.py@aba74bcb``); without it
    the branch is controllable_agent's ``mlp(in, H, "ntanh", F_d, "irelu")``.
    """

    def __init__(self, in_dims: Sequence[int], hidden: int, feature: int, *, layernorm: bool) -> None:
        super().__init__()
        self.inp = SplitLinear(in_dims, hidden)
        self.ln = nn.LayerNorm(hidden)
        self.out = nn.Linear(hidden, feature)
        self.ln_out: nn.Module = nn.LayerNorm(feature) if layernorm else nn.Identity()
        orthogonal_init_(self.out)

    def forward(self, *xs: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.ln_out(self.out(torch.tanh(self.ln(self.inp(*xs))))))


def to_sphere(x: torch.Tensor) -> torch.Tensor:
    """Rows rescaled to norm √d (``F.normalize`` then ×√d, as the official code)."""
    return math.sqrt(x.shape[-1]) * F.normalize(x, dim=-1)


class ForwardMap(nn.Module):
    """Continuous F(s, a, z): two preprocessing branches (s‖a and s‖z), concatenated, twin heads
    Linear(2F_d, H) → ReLU → Linear(H, d_z). No output normalisation (as the official code)."""

    def __init__(self, obs_dim: int, action_dim: int, z_dim: int, hidden: int, feature: int,
                 *, layernorm: bool) -> None:
        super().__init__()
        self.obs_action = Branch((obs_dim, action_dim), hidden, feature, layernorm=layernorm)
        self.obs_z = Branch((obs_dim, z_dim), hidden, feature, layernorm=layernorm)
        self.heads = TwinMLP((2 * feature, hidden, z_dim))

    def forward(self, obs: torch.Tensor, action: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """``(N, obs)``, ``(N, A)``, ``(N or 1, d_z)`` -> ``(2, N, d_z)``."""
        h = torch.cat([self.obs_action(obs, action), self.obs_z(obs, z)], dim=-1)
        return self.heads(h)


BackwardArch = Literal["fb", "discrete"]


class BackwardMap(nn.Module):
    """B(x) normalised to √d_z, x = s′ (optionally with a, or with λ in the discrete MORL-FB).

    ``arch="fb"``: Linear(in, H) → LN → Tanh → Linear(H, H) → ReLU → Linear(H, d_z)
    (controllable_agent, continuous MORL-FB). ``arch="discrete"``: Linear(in, H) → ReLU →
    Linear(H, H) → Tanh → Linear(H, H) → ReLU → Linear(H, d_z) (MORL-FB ``discrete/module.py``).

    Args:
        in_dims: sizes of the inputs, passed separately to ``forward`` (e.g. ``(obs, d)``).
    """

    def __init__(self, in_dims: Sequence[int], z_dim: int, hidden: int, *, arch: BackwardArch = "fb") -> None:
        super().__init__()
        self.inp = SplitLinear(in_dims, hidden)
        if arch == "fb":
            body: list[nn.Module] = [nn.LayerNorm(hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.ReLU()]
        elif arch == "discrete":
            body = [nn.ReLU(), nn.Linear(hidden, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.ReLU()]
        else:
            raise ValueError(f"unknown backward arch {arch!r}")
        self.body = nn.Sequential(*body, nn.Linear(hidden, z_dim))
        orthogonal_init_(self.body)

    def forward(self, *xs: torch.Tensor) -> torch.Tensor:
        return to_sphere(self.body(self.inp(*xs)))


ForwardArch = Literal["morl-fb", "fb"]


class DiscreteForwardMap(nn.Module):
    """Discrete F(s, z) over all actions, twin heads.

    ``arch="morl-fb"`` (``discrete/module.py``): Linear(obs+d_z, H) → ReLU → Linear → Tanh →
    Linear → ReLU, heads Linear(H, d_z·|A|). ``arch="fb"`` (controllable_agent ``discrete_fb.py``,
    preprocess False): Linear(obs+d_z, H) → LN → Tanh → Linear → ReLU → Linear → ReLU, heads
    Linear(H, H) → ReLU → Linear(H, d_z·|A|).
    """

    def __init__(self, obs_dim: int, z_dim: int, n_actions: int, hidden: int, *, arch: ForwardArch) -> None:
        super().__init__()
        self.z_dim, self.n_actions = z_dim, n_actions
        self.inp = SplitLinear((obs_dim, z_dim), hidden)
        if arch == "morl-fb":
            body: list[nn.Module] = [nn.ReLU(), nn.Linear(hidden, hidden), nn.Tanh(), nn.Linear(hidden, hidden)]
            heads: tuple[int, ...] = (hidden, z_dim * n_actions)
        elif arch == "fb":
            body = [nn.LayerNorm(hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, hidden)]
            heads = (hidden, hidden, z_dim * n_actions)
        else:
            raise ValueError(f"unknown forward arch {arch!r}")
        self.body = nn.Sequential(*body, nn.ReLU())
        orthogonal_init_(self.body)
        self.heads = TwinMLP(heads)

    def forward(self, obs: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """``(N, obs)``, ``(N or 1, d_z)`` -> ``(2, N, d_z, |A|)``."""
        out = self.heads(self.body(self.inp(obs, z)))
        return out.reshape(2, obs.shape[0], self.z_dim, self.n_actions)


class Actor(nn.Module):
    """Deterministic actor μ(s, z) ∈ [low, high]: branches s and s‖z, then Linear(2F_d, H) → ReLU
    → Linear(H, A), μ = centre + half-range·tanh(·) (= high·tanh(·) for symmetric bounds, as the
    official ``Actor``)."""

    def __init__(self, obs_dim: int, z_dim: int, action_dim: int, hidden: int, feature: int,
                 low: np.ndarray, high: np.ndarray, *, layernorm: bool) -> None:
        super().__init__()
        self.obs_net = Branch((obs_dim,), hidden, feature, layernorm=layernorm)
        self.obs_z = Branch((obs_dim, z_dim), hidden, feature, layernorm=layernorm)
        self.policy = nn.Sequential(nn.Linear(2 * feature, hidden), nn.ReLU(), nn.Linear(hidden, action_dim))
        orthogonal_init_(self.policy)
        low_t = torch.as_tensor(np.asarray(low, dtype=np.float32))
        high_t = torch.as_tensor(np.asarray(high, dtype=np.float32))
        self.register_buffer("low", low_t)
        self.register_buffer("high", high_t)
        self.register_buffer("centre", (high_t + low_t) / 2)
        self.register_buffer("half_range", (high_t - low_t) / 2)

    def forward(self, obs: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """μ, shape ``(N, A)``."""
        h = torch.cat([self.obs_net(obs), self.obs_z(obs, z)], dim=-1)
        return self.centre + self.half_range * torch.tanh(self.policy(h))

    def sample(self, mu: torch.Tensor, std: float, generator: torch.Generator,
               clip: float | None = None) -> torch.Tensor:
        """TruncatedNormal sample around ``mu`` (``utils.TruncatedNormal.sample``).

        ε = std·N(0, 1), clamped to ±clip when given; a = μ + ε clamped to
        [low + 1e-6, high − 1e-6] with a straight-through gradient to μ.
        """
        eps = std * torch.randn(mu.shape, generator=generator, device=mu.device, dtype=mu.dtype)
        if clip is not None:
            eps = eps.clamp(-clip, clip)
        x = mu + eps
        clamped = torch.maximum(torch.minimum(x, self.high - 1e-6), self.low + 1e-6)
        return x - x.detach() + clamped.detach()


def twin_min(x: torch.Tensor) -> torch.Tensor:
    """Element-wise minimum over the leading twin dimension, ``(2, …)`` -> ``(…)``."""
    return torch.minimum(x[0], x[1])


def copy_frozen(net: nn.Module) -> nn.Module:
    """A target network: a copy of ``net`` that takes no gradients (the official MORL-FB code starts its
    targets from fresh random weights instead; controllable_agent copies, as here)."""
    target = copy.deepcopy(net)
    target.requires_grad_(False)
    return target


def adam(params: Sequence[nn.Parameter], lr: float) -> torch.optim.Adam:
    """Adam with default betas and no weight decay, in its fused kernel (same update, one kernel
    for all parameters instead of several per parameter)."""
    return torch.optim.Adam(params, lr=lr, fused=True)


@contextlib.contextmanager
def frozen(module: nn.Module) -> Iterator[None]:
    """Within the block, ``module``'s parameters build no graph (gradients still flow to its inputs)."""
    params = [p for p in module.parameters() if p.requires_grad]
    for p in params:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p in params:
            p.requires_grad_(True)


# ----------------------------------------------------------------------------- losses


def measure_loss(f: torch.Tensor, b: torch.Tensor, target_m: torch.Tensor,
                 discount: torch.Tensor) -> tuple[torch.Tensor, ...]:
    """The FB measure loss, summed over the twin heads (the MORL-FB paper's measure loss × ½, as the code).

    With M_k = F_k·Bᵀ: Σ_k [ ½·mean_{i≠j}(M_k[i,j] − discount_i·target_M[i,j])² − mean_i M_k[i,i] ].
    The diagonal is computed row by row (F_k,i·B_i) rather than read off M, which keeps the backward
    pass free of N×N scatter buffers.

    Args:
        f: ``(2, N, d_z)`` online F_k(s_i, a_i, z_i).
        b: ``(N, d_z)`` online B(x_j).
        target_m: ``(N, N)`` min over the target heads of F̄_k(s′_i, a′_i, z_i)ᵀB̄(x_j) (no gradient).
        discount: ``(N,)`` γ·(1 − done_i), or γ where no done mask applies.

    Returns:
        ``(loss, offdiag, diag)``: the total and its two terms.
    """
    n = b.shape[0]
    diag_m = (f * b).sum(-1)  # (2, N)
    diff = f @ b.T - discount[:, None] * target_m
    diff_diag = diag_m - discount * torch.diagonal(target_m)
    off_sq = (diff.pow(2).sum(dim=(-2, -1)) - diff_diag.pow(2).sum(-1)) / (n * (n - 1))
    offdiag = 0.5 * off_sq.sum()
    diag = -diag_m.mean(-1).sum()
    return offdiag + diag, offdiag, diag


def orthonormality_loss(b: torch.Tensor) -> torch.Tensor:
    """mean_{i≠j}(B_iᵀB_j)² − 2·mean_i ‖B_i‖² (``eq:ortho_loss``; coefficient 1). ``b``: ``(N, d_z)``."""
    n = b.shape[0]
    sq_norms = b.pow(2).sum(-1)
    off_sq = ((b @ b.T).pow(2).sum() - sq_norms.pow(2).sum()) / (n * (n - 1))
    return off_sq - 2.0 * sq_norms.mean()


def pseudo_reward(B: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
    """FB's implicit reward r̃_i = B_iᵀ (BᵀB/N)⁻¹ z_i (``fb_ddpg.py``; no gradient).

    The pseudo-inverse (``discrete_fb.py``) equals the inverse (``fb_ddpg.py``) whenever the
    covariance is invertible and stays finite when it is not.

    Args:
        B: ``(N, d_z)``. z: ``(N or 1, d_z)``.
    """
    with torch.no_grad():
        cov = B.T @ B / B.shape[0]
        inv = torch.linalg.pinv(cov, hermitian=True)
        return ((B @ inv) * z).sum(-1)


def q_loss(Q: torch.Tensor, target: torch.Tensor, reduction: Literal["sum", "mean"]) -> torch.Tensor:
    """Σ_k reduce_i (Q_k,i − y_i)²: ``sum`` for MORL-FB (``F.mse_loss(reduction='sum')``), ``mean``
    for FB. ``Q``: ``(2, N)``; ``target``: ``(N,)``."""
    sq = (Q - target).pow(2)
    return sq.sum() if reduction == "sum" else sq.mean(-1).sum()


def actor_loss(Q: torch.Tensor) -> torch.Tensor:
    """−mean_i min_k Q_k,i (``eq:policy_loss`` on the twin minimum). ``Q``: ``(2, N)``."""
    return -torch.minimum(Q[0], Q[1]).mean()


def boltzmann_target(target_F: torch.Tensor, z: torch.Tensor, temp: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Discrete target under π = softmax(min_k F̄_kᵀz / temp) over actions.

    Args:
        target_F: ``(2, N, d_z, |A|)``. z: ``(N, d_z)``.

    Returns:
        ``(F̄_k averaged under π, shape (2, N, d_z); next_Q = Σ_a π_a min_k Q_k,a, shape (N,))``.
    """
    q_k = torch.einsum("knda,nd->kna", target_F, z)
    q = torch.minimum(q_k[0], q_k[1])
    pi = torch.softmax(q / temp, dim=-1)
    return torch.einsum("na,knda->knd", pi, target_F), (pi * q).sum(-1)


def greedy_q(forward: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
    """min_k F_kᵀz over actions, ``(N, |A|)``, from ``(2, N, d_z, |A|)`` and ``(N or 1, d_z)``."""
    q_k = torch.einsum("knda,nd->kna", forward, z.expand(forward.shape[1], -1))
    return torch.minimum(q_k[0], q_k[1])


# ----------------------------------------------------------------------------- z: sampling and inference


def sphere_gaussian_z(n: int, z_dim: int, generator: torch.Generator,
                      device: str | torch.device = "cpu") -> torch.Tensor:
    """``n`` draws of √d_z·normalise(N(0, I)) (``sample_z``), shape ``(n, d_z)``."""
    return to_sphere(torch.randn((n, z_dim), generator=generator, device=device))


@dataclass(frozen=True, slots=True)
class Scalarization:
    """f_λ(r), applied per transition wherever MORL-FB uses λᵀr (PG-Explore and the Q loss).

    ``linear``: λᵀr. ``tchebycheff``: μ·log Σ_i exp(λ_i(r_i − ref_i)/μ), the smooth Tchebycheff
    form exactly as the paper writes it (App. "Nonlinear Scalarization"; μ = 0.1, ref [2, 0] on
    HalfCheetah2d).
    """

    kind: Literal["linear", "tchebycheff"] = "linear"
    mu: float = 0.1
    ref: tuple[float, ...] = ()

    def __call__(self, rewards: torch.Tensor, prefs: torch.Tensor) -> torch.Tensor:
        """``rewards (…, d)``, ``prefs (…, d)`` broadcasting -> ``(…)``."""
        if self.kind == "linear":
            return (rewards * prefs).sum(-1)
        ref = torch.as_tensor(self.ref or (0.0,) * rewards.shape[-1], dtype=rewards.dtype, device=rewards.device)
        return self.mu * torch.logsumexp(prefs * (rewards - ref) / self.mu, dim=-1)


def infer_z(B: torch.Tensor, weights: torch.Tensor) -> torch.Tensor:
    """PG-Explore / test-time inference: z = √d_z·normalise(mean_i w_i·B_i).

    Args:
        B: ``(…, n, d_z)`` backward embeddings of the inference sample.
        weights: ``(…, n)`` scalarised rewards f_λ(r_i), row-aligned with ``B``.
    """
    return to_sphere(torch.einsum("...n,...nd->...d", weights, B) / B.shape[-2])


@torch.no_grad()
def infer_z_per_pref(
    backward: Callable[..., torch.Tensor],
    x: torch.Tensor,
    rewards: torch.Tensor,
    prefs: torch.Tensor,
    scalarize: Scalarization,
    *,
    pref_input: bool,
    max_rows: int = 1 << 22,
) -> torch.Tensor:
    """One z per preference row from one inference sample (PG-Explore, batched).

    z_m = √d_z·normalise((1/n)·Σ_i f_{λ_m}(r_i)·B(x_i[, λ_m])), every reward paired with its own
    transition's input (the official discrete batched version tiles the inputs with ``repeat`` where
    ``repeat_interleave`` was needed, and so pairs rewards with other transitions' B).

    When B takes λ, B(x_i, λ_m) is needed for every (m, i) pair; identical rows of ``x`` (frequent
    in grid worlds) are evaluated once and their weights summed, which is exact.

    Args:
        backward: B, called as ``backward(x)`` or ``backward(x, λ)``.
        x: ``(n, in)`` backward inputs of the inference sample (s′, or s‖a).
        rewards: ``(n, d)``.
        prefs: ``(m, d)``.
        pref_input: whether B takes λ.
        max_rows: chunk the (m, unique x) pairs so one chunk holds at most this many rows.

    Returns:
        ``(m, d_z)``.
    """
    n = x.shape[0]
    weights = scalarize(rewards.unsqueeze(0), prefs.unsqueeze(1))  # (m, n)
    if not pref_input:
        return infer_z(backward(x), weights)
    # numpy's row-unique sorts once; torch.unique(dim=0) compares row by row and is far slower on CPU.
    uniq_np, inverse_np = np.unique(x.cpu().numpy(), axis=0, return_inverse=True)
    uniq = torch.as_tensor(uniq_np, device=x.device)
    inverse = torch.as_tensor(inverse_np.reshape(-1), device=x.device)
    w_u = torch.zeros(prefs.shape[0], uniq.shape[0], dtype=weights.dtype, device=weights.device)
    w_u.index_add_(1, inverse, weights)
    # Inputs whose summed weight is zero for every preference contribute nothing: skipping them is
    # exact and halves the cost on Fruit Tree, whose rewards are zero except on entering a leaf.
    live = (w_u != 0).any(dim=0)
    live[0] |= not bool(live.any())  # all weights zero: one input keeps the shapes; z = 0 as before
    if not bool(live.all()):
        uniq, w_u = uniq[live], w_u[:, live]
    chunk = max(1, max_rows // max(1, uniq.shape[0]))
    out = []
    for start in range(0, prefs.shape[0], chunk):
        p = prefs[start : start + chunk]
        b = backward(uniq.unsqueeze(0), p.unsqueeze(1))  # (c, U, d_z) by broadcasting in SplitLinear
        out.append(to_sphere(torch.einsum("cu,cud->cd", w_u[start : start + chunk], b) / n))
    return torch.cat(out, dim=0)


def cosine_weights(stored_prefs: np.ndarray, pref: np.ndarray) -> np.ndarray:
    """softmax over the buffer of cos(λ_stored, λ_test) (official ``MOMemory.sample(eval=True)``).

    Args:
        stored_prefs: ``(n, d)`` preferences stored with the transitions.
        pref: ``(d,)`` test preference.

    Returns:
        ``(n,)`` probabilities.
    """
    p = np.asarray(stored_prefs, dtype=np.float64)
    q = np.asarray(pref, dtype=np.float64)
    cos = (p @ q) / np.maximum(np.linalg.norm(p, axis=1) * np.linalg.norm(q), 1e-12)
    w = np.exp(cos - cos.max())
    return w / w.sum()


def cosine_weighted_indices(rng: np.random.Generator, stored_prefs: np.ndarray, pref: np.ndarray,
                            n: int) -> np.ndarray:
    """``n`` buffer indices drawn with replacement with :func:`cosine_weights` probabilities
    (vectorised inverse-CDF sampling instead of the official per-transition Python loop)."""
    cdf = np.cumsum(cosine_weights(stored_prefs, pref))
    idx = np.searchsorted(cdf, rng.random(n) * cdf[-1], side="right")
    return np.minimum(idx, len(cdf) - 1)


__all__ = [
    "Actor",
    "BackwardMap",
    "Branch",
    "DiscreteForwardMap",
    "ForwardMap",
    "Scalarization",
    "SplitLinear",
    "TwinMLP",
    "actor_loss",
    "adam",
    "boltzmann_target",
    "copy_frozen",
    "cosine_weighted_indices",
    "cosine_weights",
    "frozen",
    "greedy_q",
    "infer_z",
    "infer_z_per_pref",
    "measure_loss",
    "orthonormality_loss",
    "pseudo_reward",
    "q_loss",
    "sphere_gaussian_z",
    "to_sphere",
    "twin_min",
]


class TestTimeZ:
    """Test-time z per preference for one evaluation, cached by the λ's bytes.

    Each λ's inference draws from its own stream ``("eval-z", evaluation seed, crc32(λ))``, so z_λ
    depends on (run seed, evaluation seed, λ) and not on the order the λs arrive in. ``infer(rng,
    λ)`` returns z (``(d_z,)``) or ``None`` when there is nothing to infer from (empty buffer), in
    which case z is a sphere Gaussian from the same stream. The cache must be dropped whenever the
    networks change (``clear``) and at every evaluation (``begin``).
    """

    def __init__(self, seeds: SeedBundle, z_dim: int, device: torch.device) -> None:
        self.seeds, self.z_dim, self.device = seeds, z_dim, device
        self.eval_seed = 0
        self._cache: dict[bytes, torch.Tensor] = {}

    def begin(self, seed: int) -> None:
        self.eval_seed = int(seed)
        self._cache.clear()

    def clear(self) -> None:
        self._cache.clear()

    def rows(self, prefs: np.ndarray,
             infer: Callable[[np.random.Generator, np.ndarray], torch.Tensor | None]) -> torch.Tensor:
        """z for every row of ``prefs`` (``(n, d)`` -> ``(n, d_z)``), one inference per distinct λ."""
        uniq, inverse = np.unique(np.asarray(prefs, dtype=np.float32), axis=0, return_inverse=True)
        z = torch.stack([self._one(p, infer) for p in uniq])
        return z[torch.as_tensor(inverse.reshape(-1), device=self.device)]

    def _one(self, pref: np.ndarray,
             infer: Callable[[np.random.Generator, np.ndarray], torch.Tensor | None]) -> torch.Tensor:
        key = pref.tobytes()
        if key not in self._cache:
            rng = self.seeds.numpy("eval-z", self.eval_seed, zlib.crc32(key))
            z = infer(rng, pref)
            if z is None:
                z = to_sphere(torch.as_tensor(rng.standard_normal(self.z_dim), dtype=torch.float32))
            self._cache[key] = z.to(self.device)
        return self._cache[key]
