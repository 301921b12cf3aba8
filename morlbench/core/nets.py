"""Network builders shared by every algorithm."""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from typing import Any

import torch
from torch import nn


def orthogonal_init_(module: nn.Module, gain: float = 1.0) -> nn.Module:
    """Orthogonal weights (``gain``) and zero biases on every Linear of ``module``, in place."""
    for m in module.modules():
        if isinstance(m, nn.Linear):
            nn.init.orthogonal_(m.weight, gain=gain)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
    return module


def xavier_normal_init_(module: nn.Module) -> nn.Module:
    """Xavier-normal weights and zero biases on every Linear of ``module``, in place (PD-MORL's init)."""
    for m in module.modules():
        if isinstance(m, nn.Linear):
            nn.init.xavier_normal_(m.weight)
            if m.bias is not None:
                nn.init.zeros_(m.bias)
    return module


class SeededDropout(nn.Module):
    """Dropout whose masks come from an explicit ``torch.Generator`` (``generator``), so training
    with dropout stays reproducible and resumable; active only in training mode.

    The generator is attached after construction (:func:`set_dropout_generator`), so a network
    can be deep-copied (a target network) before the copies share one stream. Without a generator
    it falls back to ``F.dropout`` (the global RNG).
    """

    def __init__(self, p: float) -> None:
        super().__init__()
        if not 0.0 <= p < 1.0:
            raise ValueError(f"dropout probability must be in [0, 1), got {p}")
        self.p = float(p)
        self.generator: torch.Generator | None = None

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or self.p == 0.0:
            return x
        if self.generator is None:
            return nn.functional.dropout(x, self.p, training=True)
        out = x * (1.0 / (1.0 - self.p))
        out.view(-1)[self._dropped(out.numel(), out.device)] = 0.0
        return out

    def _dropped(self, n: int, device: torch.device) -> torch.Tensor:
        """Flat indices of the dropped entries: each of ``n`` independently with probability p,
        drawn as geometric gaps between successive drops (cost ∝ n·p, not n: at p = 0.01 about ten
        times cheaper than a uniform draw per entry)."""
        chunks: list[torch.Tensor] = []
        last = -1
        while last < n:
            size = int(1.5 * (n - last) * self.p) + 16
            gaps = torch.empty(size, dtype=torch.float64, device=device).geometric_(self.p, generator=self.generator)
            pos = last + gaps.cumsum(0).long()
            chunks.append(pos)
            last = int(pos[-1])
        pos = torch.cat(chunks)
        return pos[pos < n]

    def extra_repr(self) -> str:
        return f"p={self.p}"


def set_dropout_generator(module: nn.Module, generator: torch.Generator | None) -> nn.Module:
    """Give every :class:`SeededDropout` inside ``module`` the stream ``generator``."""
    for m in module.modules():
        if isinstance(m, SeededDropout):
            m.generator = generator
    return module


def mlp(
    in_dim: int,
    hidden: Sequence[int],
    out_dim: int | None,
    *,
    activation: Callable[[], nn.Module] = nn.ReLU,
    layernorm: bool = False,
    dropout: float = 0.0,
    out_activation: Callable[[], nn.Module] | None = None,
) -> nn.Sequential:
    """Linear → [Dropout] → [LayerNorm] → activation stacks, then an optional output Linear.

    Args:
        in_dim: input size.
        hidden: hidden widths, e.g. ``(256, 256)``.
        out_dim: output size; ``None`` ends after the last hidden activation.
        activation: hidden activation factory.
        layernorm: LayerNorm after each hidden Linear (and dropout), before the activation.
        dropout: probability of a :class:`SeededDropout` after each hidden Linear (0: none), the
            order of morl-baselines' ``mlp`` (Linear, Dropout, LayerNorm, activation).
        out_activation: optional activation after the output Linear.
    """
    layers: list[nn.Module] = []
    last = in_dim
    for width in hidden:
        layers.append(nn.Linear(last, width))
        if dropout > 0.0:
            layers.append(SeededDropout(dropout))
        if layernorm:
            layers.append(nn.LayerNorm(width))
        layers.append(activation())
        last = width
    if out_dim is not None:
        layers.append(nn.Linear(last, out_dim))
        if out_activation is not None:
            layers.append(out_activation())
    return nn.Sequential(*layers)


@torch.no_grad()
def soft_update_(target: nn.Module, source: nn.Module, tau: float) -> None:
    """Polyak update θ̄ ← (1 − τ)·θ̄ + τ·θ, in place."""
    for t, s in zip(target.parameters(), source.parameters(), strict=True):
        t.lerp_(s, tau)


@torch.no_grad()
def hard_update_(target: nn.Module, source: nn.Module) -> None:
    """Copy the parameters of ``source`` into ``target``."""
    target.load_state_dict(source.state_dict())


def module_states(modules: Mapping[str, Any]) -> dict[str, Any]:
    """``state_dict()`` of each named module or optimiser, for a checkpoint."""
    return {name: m.state_dict() for name, m in modules.items()}


def load_module_states(modules: Mapping[str, Any], states: Mapping[str, Any]) -> None:
    """Load :func:`module_states` output back, by name (every module in ``modules`` must be present)."""
    for name, m in modules.items():
        m.load_state_dict(states[name])


class RunningMeans:
    """Per-key running means of training diagnostics between two log points."""

    def __init__(self) -> None:
        self.sums: dict[str, float] = {}
        self.counts: dict[str, int] = {}

    def add(self, diag: dict[str, float]) -> None:
        for key, value in diag.items():
            self.sums[key] = self.sums.get(key, 0.0) + value
            self.counts[key] = self.counts.get(key, 0) + 1

    def pop(self) -> dict[str, float]:
        """The means since the last ``pop`` (or ``clear``); starts a new window."""
        out = {k: v / self.counts[k] for k, v in self.sums.items()}
        self.clear()
        return out

    def clear(self) -> None:
        self.sums, self.counts = {}, {}
