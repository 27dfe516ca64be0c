"""The dueling Q-network of the paper (Methods), one per run, as flat batched parameter tensors.

(x, y, z) -> 30 tanh -> two streams of 15 tanh -> V (1) and A (5); Q = V + A - mean(A).

Every run's parameters are one row of a (runs, N_PARAMS) tensor. The layers are views into it, the
backward pass is written out by hand and Adam updates the flat rows, so that one training step for
all runs costs a fixed, small number of tensor operations, whether there are 80 runs or one. The two
15-unit streams read the same hidden layer, so they are computed as one 30-unit layer; the output
layer is block-diagonal (V reads the first 15 units, A the last 15).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import torch

N_INPUT = 3
N_HIDDEN = 30
N_STREAM = 15
N_ACTIONS = 5
N_OUTPUT = 1 + N_ACTIONS

# (name, shape) of each parameter of one run, in the order of the flat row.
LAYOUT = (
    ("W1", (N_INPUT, N_HIDDEN)),
    ("b1", (N_HIDDEN,)),
    ("W2", (N_HIDDEN, 2 * N_STREAM)),
    ("b2", (2 * N_STREAM,)),
    ("W3", (2 * N_STREAM, N_OUTPUT)),
    ("b3", (N_OUTPUT,)),
)
N_PARAMS = sum(math.prod(shape) for _, shape in LAYOUT)
_FAN_IN = {"W1": N_INPUT, "b1": N_INPUT, "W2": N_HIDDEN, "b2": N_HIDDEN, "W3": N_STREAM, "b3": N_STREAM}


def _offsets() -> dict[str, tuple[int, int, tuple[int, ...]]]:
    out, start = {}, 0
    for name, shape in LAYOUT:
        size = math.prod(shape)
        out[name] = (start, start + size, shape)
        start += size
    return out


OFFSETS = _offsets()


def output_mask() -> torch.Tensor:
    """1 where the block-diagonal output layer has a weight: V from the V stream, A from the A stream."""
    mask = torch.zeros(2 * N_STREAM, N_OUTPUT)
    mask[:N_STREAM, 0] = 1.0
    mask[N_STREAM:, 1:] = 1.0
    return mask


_MASK = output_mask()


def dueling_combination() -> torch.Tensor:
    """The (6, 5) matrix that turns the output layer [V, A_1..A_5] into Q_i = V + A_i - mean(A)."""
    combine = torch.zeros(N_OUTPUT, N_ACTIONS)
    combine[0, :] = 1.0
    combine[1:, :] = torch.eye(N_ACTIONS) - 1.0 / N_ACTIONS
    return combine


_COMBINE = dueling_combination()
_COMBINE_T = _COMBINE.t().contiguous()


def views(flat: torch.Tensor) -> dict[str, torch.Tensor]:
    """The named layers of (runs, N_PARAMS) parameters, as views that share its storage."""
    runs = flat.shape[0]
    return {name: flat[:, a:b].view(runs, *shape) for name, (a, b, shape) in OFFSETS.items()}


class Layers(NamedTuple):
    """The layers of (runs, N_PARAMS) parameters as views shaped for the batched products.

    They share the flat tensor's storage, so they stay valid while it is updated in place: prepared
    once, they serve every training step after an episode. Biases are (runs, 1, width); W2_t and W3_t
    are the transposed weights that the backward pass multiplies by.
    """

    W1: torch.Tensor
    b1: torch.Tensor
    W2: torch.Tensor
    b2: torch.Tensor
    W3: torch.Tensor
    b3: torch.Tensor
    W2_t: torch.Tensor
    W3_t: torch.Tensor


def layers(flat: torch.Tensor) -> Layers:
    """The `Layers` views of (runs, N_PARAMS) parameters (or of their gradient)."""
    v = views(flat)
    return Layers(
        W1=v["W1"], b1=v["b1"].unsqueeze(1), W2=v["W2"], b2=v["b2"].unsqueeze(1), W3=v["W3"],
        b3=v["b3"].unsqueeze(1), W2_t=v["W2"].transpose(1, 2), W3_t=v["W3"].transpose(1, 2),
    )


def init_params(runs: int, generator: torch.Generator) -> torch.Tensor:
    """Fresh parameters, drawn as torch.nn.Linear draws them: U(-1/sqrt(fan_in), 1/sqrt(fan_in))."""
    flat = torch.empty(runs, N_PARAMS)
    for name, tensor in views(flat).items():
        bound = 1.0 / math.sqrt(_FAN_IN[name])
        tensor.uniform_(-bound, bound, generator=generator)
    views(flat)["W3"].mul_(_MASK)
    return flat


class Activations(NamedTuple):
    x: torch.Tensor
    h1: torch.Tensor
    h2: torch.Tensor

    def first(self, n: int) -> "Activations":
        """The activations of the first n inputs of each run."""
        return Activations(self.x[:, :n], self.h1[:, :n], self.h2[:, :n])


def forward(p: Layers, x: torch.Tensor) -> tuple[torch.Tensor, Activations]:
    """Q-values (runs, batch, 5) for inputs x (runs, batch, 3) and layers p, and what backward needs."""
    # bmm then add_ gives baddbmm's values bit for bit, and faster: baddbmm first copies the bias out.
    h1 = torch.bmm(x, p.W1).add_(p.b1).tanh_()
    h2 = torch.bmm(h1, p.W2).add_(p.b2).tanh_()
    out = torch.bmm(h2, p.W3).add_(p.b3)
    return torch.matmul(out, _COMBINE), Activations(x, h1, h2)


def backward(
    p: Layers, acts: Activations, grad_q: torch.Tensor, out: torch.Tensor, out_layers: Layers | None = None
) -> torch.Tensor:
    """The gradient (runs, N_PARAMS), written into `out`, of a loss whose gradient with respect to Q
    is grad_q (runs, batch, 5). `out_layers`: the `layers` of `out`, if the caller keeps them."""
    runs = grad_q.shape[0]
    # Small batches are bound by the number of operations, so the products write straight into the
    # views of `out`; for many runs bmm is slow into such strided views, and one cat gathers the pieces.
    into = out_layers if runs <= _DIRECT_GRADIENT_RUNS else None
    grad_out = torch.matmul(grad_q, _COMBINE_T)
    grad_w3 = torch.bmm(acts.h2.transpose(1, 2), grad_out, out=into and into.W3).mul_(_MASK)
    grad_h2 = torch.bmm(grad_out, p.W3_t).mul_(_tanh_derivative(acts.h2))
    grad_w2 = torch.bmm(acts.h1.transpose(1, 2), grad_h2, out=into and into.W2)
    grad_h1 = torch.bmm(grad_h2, p.W2_t).mul_(_tanh_derivative(acts.h1))
    grad_w1 = torch.bmm(acts.x.transpose(1, 2), grad_h1, out=into and into.W1)
    if into is not None:
        torch.sum(grad_h1, dim=1, keepdim=True, out=into.b1)
        torch.sum(grad_h2, dim=1, keepdim=True, out=into.b2)
        torch.sum(grad_out, dim=1, keepdim=True, out=into.b3)
        return out
    return torch.cat(
        [
            grad_w1.view(runs, -1),
            grad_h1.sum(dim=1),
            grad_w2.view(runs, -1),
            grad_h2.sum(dim=1),
            grad_w3.view(runs, -1),
            grad_out.sum(dim=1),
        ],
        dim=1,
        out=out,
    )


_DIRECT_GRADIENT_RUNS = 8
"""Up to this many runs, `backward` writes each layer's gradient straight into its view (measured)."""


def _tanh_derivative(h: torch.Tensor) -> torch.Tensor:
    """1 - h^2, the derivative of tanh where it took the value h."""
    return torch.rsub(h * h, 1.0)  # as `1.0 - h * h`, without Tensor.__rsub__'s Python wrapper


class Adam:
    """torch.optim.Adam's update (default betas and eps) of flat parameters whose rows share a step count.

    The rows are the runs of one batch, which always train together, so one fused kernel (the one
    behind `torch.optim.Adam(fused=True)`) updates them all: the bias corrections of every row are
    those of the shared step count.
    """

    def __init__(self, learning_rate: float, beta1: float = 0.9, beta2: float = 0.999, eps: float = 1e-8):
        self.learning_rate, self.beta1, self.beta2, self.eps = learning_rate, beta1, beta2, eps

    @staticmethod
    def init_state(runs: int) -> dict[str, torch.Tensor]:
        return {
            "exp_avg": torch.zeros(runs, N_PARAMS),
            "exp_avg_sq": torch.zeros(runs, N_PARAMS),
            "step": torch.zeros(runs),
        }

    def step(self, flat: torch.Tensor, grad: torch.Tensor, state: dict[str, torch.Tensor], step: torch.Tensor) -> None:
        """Update `flat` and the moments in `state` in place; `step` is the new shared step count (a 0-d tensor).

        The caller counts the steps (`state["step"]` per row, `step` for the kernel), so that a run of
        many steps touches the per-row counts once."""
        torch._fused_adam_(
            [flat], [grad], [state["exp_avg"]], [state["exp_avg_sq"]], [], [step],
            lr=self.learning_rate, beta1=self.beta1, beta2=self.beta2, weight_decay=0.0, eps=self.eps,
            amsgrad=False, maximize=False,
        )
