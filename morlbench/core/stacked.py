"""Many MLPs of one architecture, evaluated together in one batched call per layer.

A :class:`StackedMLP` holds ``N`` slots of the Linear weights of networks built by
:func:`morlbench.core.nets.mlp` (Linear → elementwise activation stacks, no LayerNorm or dropout)
as stacked tensors, and evaluates the first ``count`` slots on one input with one matrix product
per layer instead of ``count`` separate forward passes. The stacked weights are copies: loading
a network into a slot detaches it, so gradients flow to the **input** only (a frozen network, as
an actor step through critics needs) and never to the loaded networks.

Q-Pensieve's actor step evaluates the current twin critic and every critic snapshot at every
preference of its preference set, (1 + snapshots)·set_size·twins networks per step, with one
:meth:`StackedMLP.forward` (``benchmarks/q_pensieve_actor.py`` measures it against the loop).

Shapes: ``N`` slots, ``R`` input rows, ``in`` / ``out`` the input and output widths.
"""

from __future__ import annotations

from collections.abc import Iterable

import torch
from torch import nn

#: activations that act elementwise and hold no parameters, so they apply to stacked tensors as is.
ELEMENTWISE = (nn.ReLU, nn.Tanh, nn.ELU, nn.LeakyReLU, nn.SiLU, nn.GELU, nn.Sigmoid, nn.Mish, nn.Identity)


def _layers(template: nn.Sequential) -> list[tuple[nn.Linear, list[nn.Module]]]:
    """The template as ``[(Linear, [activations after it]), ...]``; anything else is refused."""
    out: list[tuple[nn.Linear, list[nn.Module]]] = []
    for module in template:
        if isinstance(module, nn.Linear):
            out.append((module, []))
        elif isinstance(module, ELEMENTWISE) and out:
            out[-1][1].append(module)
        else:
            raise ValueError(
                f"StackedMLP takes Linear / elementwise-activation stacks starting with a Linear, "
                f"not {type(module).__name__}"
            )
    if not out:
        raise ValueError("StackedMLP needs at least one Linear layer")
    return out


class StackedMLP:
    """``n`` slots for networks shaped like ``template``, evaluated together.

    Args:
        template: an ``nn.Sequential`` of Linear layers and elementwise activations (its weights are
            not used, only its shapes and activations).
        n: number of slots.
    """

    def __init__(self, template: nn.Sequential, n: int) -> None:
        if n < 1:
            raise ValueError("StackedMLP needs at least one slot")
        layers = _layers(template)
        ref = layers[0][0].weight
        self.n = int(n)
        self.activations = [acts for _, acts in layers]
        #: per layer ``(n, in, out)``: slot ``i`` holds ``W_iᵀ`` so that ``x @ weight[i] = W_i x``.
        self.weight = [torch.zeros(n, lin.in_features, lin.out_features, dtype=ref.dtype, device=ref.device)
                       for lin, _ in layers]
        #: per layer ``(n, 1, out)``.
        self.bias = [torch.zeros(n, 1, lin.out_features, dtype=ref.dtype, device=ref.device) for lin, _ in layers]
        self.has_bias = [lin.bias is not None for lin, _ in layers]

    @property
    def in_features(self) -> int:
        return self.weight[0].shape[1]

    @torch.no_grad()
    def load_(self, slot: int, net: nn.Sequential) -> None:
        """Copy the parameters of ``net`` (same architecture as the template) into ``slot``."""
        if not 0 <= slot < self.n:
            raise IndexError(f"slot {slot} out of range for {self.n} slots")
        layers = _layers(net)
        if len(layers) != len(self.weight):
            raise ValueError(f"expected {len(self.weight)} Linear layers, got {len(layers)}")
        for i, (lin, _) in enumerate(layers):
            self.weight[i][slot].copy_(lin.weight.T)
            if lin.bias is not None:
                self.bias[i][slot, 0].copy_(lin.bias)

    def load_many_(self, start: int, nets: Iterable[nn.Sequential]) -> int:
        """Load ``nets`` into consecutive slots from ``start``; returns the slot after the last one."""
        slot = start
        for net in nets:
            self.load_(slot, net)
            slot += 1
        return slot

    def forward(self, x: torch.Tensor, count: int | None = None) -> torch.Tensor:
        """Outputs of the first ``count`` slots (all by default).

        Args:
            x: ``(R, in)``, the same input for every slot, or ``(count, R, in)``, one per slot.
            count: number of leading slots to evaluate.

        Returns:
            ``(count, R, out)``; differentiable with respect to ``x`` only.
        """
        count = self.n if count is None else int(count)
        if not 1 <= count <= self.n:
            raise ValueError(f"count must be in [1, {self.n}], got {count}")
        h = x
        for i, acts in enumerate(self.activations):
            w, b = self.weight[i][:count], self.bias[i][:count]
            if h.dim() == 2:  # shared input: one (R, in) @ (in, count·out) product
                width = w.shape[2]
                flat = w.permute(1, 0, 2).reshape(w.shape[1], count * width)
                h = (h @ flat).reshape(h.shape[0], count, width).transpose(0, 1)
                if self.has_bias[i]:
                    h = h + b
            elif self.has_bias[i]:
                h = torch.baddbmm(b, h, w)
            else:
                h = torch.bmm(h, w)
            for act in acts:
                h = act(h)
        return h

    __call__ = forward
