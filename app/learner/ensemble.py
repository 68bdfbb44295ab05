"""The sparc learner's ensemble: ``members`` small MLPs batched with ``torch.baddbmm``."""

from __future__ import annotations

import math

import torch

from app.domain import N_ACTIONS
from app.learner.inputs import N_INPUTS


class Ensemble:
    """``members`` ReLU MLPs ``inputs``-``hidden``-3 (3 inputs, 4 with an age), stored as batched
    views of one flat tensor.

    The layouts are the ones ``torch.baddbmm`` wants, so no pass needs a transpose of the
    weights: ``w1 (K, inputs, H)``, ``b1 (K, 1, H)``, ``w2 (K, H, 3)``, ``b2 (K, 1, 3)``.
    """

    def __init__(self, members: int, hidden: int, inputs: int = N_INPUTS) -> None:
        self.members, self.hidden, self.inputs = members, hidden, inputs
        k, h = members, hidden
        self.shapes = {
            "w1": (k, inputs, h),
            "b1": (k, 1, h),
            "w2": (k, h, N_ACTIONS),
            "b2": (k, 1, N_ACTIONS),
        }
        self.flat = torch.zeros(sum(math.prod(s) for s in self.shapes.values()))
        self.grad = torch.zeros_like(self.flat)
        self.params = self.views(self.flat)
        self.grads = self.views(self.grad)
        self.w2t = self.params["w2"].transpose(1, 2)  # a view: it follows the in-place updates
        self.m = torch.zeros_like(self.flat)
        """Adam's first moments (PyTorch's ``exp_avg``)."""
        self.v = torch.zeros_like(self.flat)
        """Adam's second moments (PyTorch's ``exp_avg_sq``)."""
        self.steps = 0
        """Adam steps taken (PyTorch's ``step``)."""

    def views(self, flat: torch.Tensor) -> dict[str, torch.Tensor]:
        views, start = {}, 0
        for name, shape in self.shapes.items():
            size = math.prod(shape)
            views[name] = flat[start : start + size].view(shape)
            start += size
        return views

    def initialise(self, scale: float, generator: torch.Generator) -> None:
        """Uniform in ``±scale / sqrt(fan_in)``, weights and biases, from ``generator``, as for
        three inputs: the weights of any further input start at 0 (so, until it is given, the
        networks are those of three inputs, draw for draw)."""
        fan_in = {"w1": N_INPUTS, "b1": N_INPUTS, "w2": self.hidden, "b2": self.hidden}
        for name, view in self.params.items():
            bound = scale / math.sqrt(fan_in[name])
            if name == "w1":
                drawn = torch.empty((self.members, N_INPUTS, self.hidden)).uniform_(
                    -bound, bound, generator=generator
                )
                view.zero_()[:, :N_INPUTS] = drawn
            else:
                view.uniform_(-bound, bound, generator=generator)

    def shrink(self, factor: float) -> None:
        """Weights of both layers and the hidden biases times ``factor``, the output biases times
        its square: every logit is scaled by ``factor ** 2``, so the proposals stay and the
        confidence falls, and the boundaries move as fast as a fresh network's."""
        for name in ("w1", "b1", "w2"):
            self.params[name].mul_(factor)
        self.params["b2"].mul_(factor * factor)

    def logits(self, x: torch.Tensor) -> torch.Tensor:
        """Every member's logits: ``x (K, B, n)``, or one input ``(n,)``, to ``(K, B, 3)``; inputs
        past the first ``n`` are taken as 0."""
        p = self.params
        x = x.expand(self.members, 1, x.shape[0]) if x.dim() == 1 else x
        h = torch.relu(torch.baddbmm(p["b1"], x, self._w1(x.shape[-1])))
        return torch.baddbmm(p["b2"], h, p["w2"])

    def _w1(self, width: int) -> torch.Tensor:
        """The first layer's weights of the first ``width`` inputs (the others are taken as 0)."""
        w1 = self.params["w1"]
        return w1 if width == self.inputs else w1[:, :width]

    def backward(self, x: torch.Tensor, onehot: torch.Tensor) -> None:
        """Gradients of the cross-entropy summed over members and minibatch, into ``self.grad``.

        ``x (K, B, n)`` and ``onehot (K, B, 3)`` are each member's minibatch (inputs past the
        first ``n`` taken as 0). (A sum, not a
        mean: Adam's steps do not depend on the gradients' scale, and it saves an operation.)
        """
        p, g = self.params, self.grads
        width = x.shape[-1]
        h = torch.relu(torch.baddbmm(p["b1"], x, self._w1(width)))  # (K, B, H)
        logits = torch.baddbmm(p["b2"], h, p["w2"])  # (K, B, 3)
        dlogits = torch.softmax(logits, dim=2).sub_(onehot)
        torch.bmm(h.transpose(1, 2), dlogits, out=g["w2"])
        torch.sum(dlogits, dim=1, keepdim=True, out=g["b2"])
        # ReLU's derivative: h >= 0, so sign(h) is the 0/1 mask of the active nodes (a float
        # product: as cheap as aten's threshold_backward here, and a boolean mask is not).
        dz1 = torch.bmm(dlogits, self.w2t).mul_(torch.sign(h))
        if width == self.inputs:
            torch.bmm(x.transpose(1, 2), dz1, out=g["w1"])
        else:  # the missing inputs are 0: so are their weights' gradients
            g["w1"][:, width:].zero_()
            g["w1"][:, :width].copy_(torch.bmm(x.transpose(1, 2), dz1))
        torch.sum(dz1, dim=1, keepdim=True, out=g["b1"])

    def adam_step(self, lr: float, beta1: float, beta2: float, eps: float) -> None:
        """One Adam step on every member from ``self.grad``: PyTorch's formulation (no weight
        decay, no amsgrad) in public tensor ops (``tests/learner/test_sparc.py`` checks it
        against ``torch.optim.Adam``)."""
        self.steps += 1
        t = self.steps
        self.m.lerp_(self.grad, 1.0 - beta1)
        self.v.mul_(beta2).addcmul_(self.grad, self.grad, value=1.0 - beta2)
        correction2 = math.sqrt(1.0 - beta2**t)
        denominator = self.v.sqrt().div_(correction2).add_(eps)
        self.flat.addcdiv_(self.m, denominator, value=-lr / (1.0 - beta1**t))
