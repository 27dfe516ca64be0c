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


def forward(p: dict[str, torch.Tensor], x: torch.Tensor) -> tuple[torch.Tensor, Activations]:
    """Q-values (runs, batch, 5) for inputs x (runs, batch, 3) and layers p (`views`), and what backward needs."""
    h1 = torch.baddbmm(p["b1"].unsqueeze(1), x, p["W1"]).tanh_()
    h2 = torch.baddbmm(p["b2"].unsqueeze(1), h1, p["W2"]).tanh_()
    out = torch.baddbmm(p["b3"].unsqueeze(1), h2, p["W3"])
    return torch.matmul(out, _COMBINE), Activations(x, h1, h2)


def backward(p: dict[str, torch.Tensor], acts: Activations, grad_q: torch.Tensor) -> torch.Tensor:
    """Gradient (runs, N_PARAMS) of a loss whose gradient with respect to Q is grad_q (runs, batch, 5)."""
    grad_out = torch.matmul(grad_q, _COMBINE_T)
    grad_w3 = torch.bmm(acts.h2.transpose(1, 2), grad_out).mul_(_MASK)
    grad_h2 = torch.bmm(grad_out, p["W3"].transpose(1, 2)).mul_(1.0 - acts.h2 * acts.h2)
    grad_w2 = torch.bmm(acts.h1.transpose(1, 2), grad_h2)
    grad_h1 = torch.bmm(grad_h2, p["W2"].transpose(1, 2)).mul_(1.0 - acts.h1 * acts.h1)
    grad_w1 = torch.bmm(acts.x.transpose(1, 2), grad_h1)
    runs = grad_q.shape[0]
    return torch.cat(
        [
            grad_w1.reshape(runs, -1),
            grad_h1.sum(dim=1),
            grad_w2.reshape(runs, -1),
            grad_h2.sum(dim=1),
            grad_w3.reshape(runs, -1),
            grad_out.sum(dim=1),
        ],
        dim=1,
    )


class Adam:
    """torch.optim.Adam's update (default betas and eps) applied row by row to flat parameters."""

    def __init__(self, learning_rate: float, beta1: float = 0.9, beta2: float = 0.999, eps: float = 1e-8):
        self.learning_rate, self.beta1, self.beta2, self.eps = learning_rate, beta1, beta2, eps

    @staticmethod
    def init_state(runs: int) -> dict[str, torch.Tensor]:
        return {
            "exp_avg": torch.zeros(runs, N_PARAMS),
            "exp_avg_sq": torch.zeros(runs, N_PARAMS),
            "step": torch.zeros(runs),
        }

    def step(
        self, flat: torch.Tensor, grad: torch.Tensor, state: dict[str, torch.Tensor], shared_step: int | None = None
    ) -> None:
        """Update `flat` and `state` in place. `shared_step`: every run's new step count, when they share it."""
        state["step"] += 1
        state["exp_avg"].mul_(self.beta1).add_(grad, alpha=1 - self.beta1)
        state["exp_avg_sq"].mul_(self.beta2).addcmul_(grad, grad, value=1 - self.beta2)
        steps = state["step"]
        if shared_step is not None:
            # Runs trained together share their step count: the bias corrections are plain numbers.
            t = float(shared_step)
            bias_correction1 = 1 - self.beta1**t
            bias_correction2_sqrt = (1 - self.beta2**t) ** 0.5
            denom = state["exp_avg_sq"].sqrt().div_(bias_correction2_sqrt).add_(self.eps)
            flat.addcdiv_(state["exp_avg"], denom, value=-self.learning_rate / bias_correction1)
            return
        step = steps.unsqueeze(1)
        bias_correction1 = 1 - self.beta1**step
        bias_correction2_sqrt = (1 - self.beta2**step).sqrt_()
        denom = (state["exp_avg_sq"].sqrt() / bias_correction2_sqrt).add_(self.eps)
        flat.addcdiv_(state["exp_avg"], denom * (bias_correction1 / self.learning_rate), value=-1.0)
