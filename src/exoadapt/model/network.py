"""The prediction network of Ma et al. (DESIGN section 1.4): a task encoder to a Gaussian
latent z, and a dilated-convolution predictor of the elbow angle conditioned on z.

Inputs are the dataset's windows (``exoadapt.dataset.windows``): ``x`` is (N, window, 2),
normalised (q, dq), oldest sample first; the target is the normalised angle ``horizon``
samples after the window's last sample (one step by default, as in the paper).

Task encoder. It reads a task's support set as a set of examples: each support window
flattened together with its target, ``(2 * window + 1,)``, goes through an MLP; the
features are averaged over the set and a linear layer gives the mean and log-variance of
``q(z | support)``, ``latent_dim`` each (128 in the paper). The average makes the encoder
independent of how many windows it reads (a meta-batch's fixed ``support_windows``, or every
window of a deployment demonstration) and batches over tasks with fixed shapes. It sees
only support data, never a query target.

Predictor. The window, as 2 channels by ``window`` time steps, goes through two dilated 1-D
convolutions, each with a residual connection:

    h1 = relu(conv_1(x)) + skip(x)      (skip: 1x1 convolution, 2 -> channels)
    h2 = relu(conv_2(h1)) + h1

The convolutions are causal (padded on the past side only), so the output at the last time
step sees ``receptive_field = 1 + (kernel - 1) * sum(dilations)`` samples back: with the
default kernel 5 and dilations (1, 4) that is 21, so it covers the whole 20-sample window,
every offset 0..20 without gaps (the second dilation, 4, is within the first layer's span
of 5 samples).
``h2`` is flattened (channels x window), concatenated with z, and an MLP gives the angle
(``output="angle"``, the paper's network).

``output="residual"`` keeps that whole network but reads its MLP's output ``f`` as a
small correction to the constant-velocity forecast:

    q_next = 2 q_last - q_prev + residual_scale * f(x, z)

(``q_last - q_prev`` is exactly dq_last / rate in normalised units, the dataset's dq
being the backward difference, so no constant of the data enters the network.) The MLP's
last layer starts at zero, so an untrained network is the constant-velocity baseline and
training learns what it misses (acceleration, the task's shape). The loss then measures
errors in ``residual_scale`` units (``error_scale``): at 100 Hz one-step errors are ~1e-3
of the angle's spread, and measured in the angle's own unit their squares (~1e-6) would
be drowned by the KL term and give the inner loop's plain gradient steps almost nothing
to move on. (A learned linear forecast from the whole window was tried first: its
curvature on fast tasks, |dq| up to 13 standard deviations, made alpha = 0.01 diverge.)
(Flattened, the MLP sees every time step anyway; the receptive field says how much of the
window one convolutional feature summarises.)

z is the reparameterised sample ``mean + exp(logvar / 2) * noise`` when noise is given
(training: the caller draws the noise, so that one generator controls every random
number), and the mean when it is not (evaluation and deployment).

Loss per task: ``MSE(prediction, target) + beta * KL(q(z | support) || N(0, I))``, the KL
summed over the latent dimensions. No normalisation layers, so no running statistics
leak between tasks.

Default size: 46,649 parameters, encoder 23,488 (of which the 64 -> 256 head 16,640) and
predictor 23,161 (convolutions 440, MLP 22,721); ``parameter_count`` counts them. The
sizes are small on purpose: one prediction takes about 0.1 ms and a second-order meta-step
over 16 tasks about 0.13 s on one CPU thread (``benchmarks/bench_maml.py``).
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from itertools import pairwise
from typing import NamedTuple

import torch
from torch import nn
from torch.nn import functional as F

from exoadapt.dataset.windows import WindowSpec

FEATURES = 2  # (q, dq) per sample
OUTPUTS = ("angle", "residual")


@dataclass(frozen=True)
class NetworkConfig:
    """Sizes of the network and the loss weight of its KL term."""

    window: int = 20  # samples per input window (dT + 1): 200 ms at 100 Hz
    horizon: int = 1  # the target lies this many samples after the window (paper: 1)
    latent_dim: int = 128  # z, as in the paper; 0: no task encoder (an ablation)
    conv_channels: int = 8
    kernel_size: int = 5
    dilations: tuple[int, int] = (1, 4)  # the two convolutions
    mlp_hidden: tuple[int, ...] = (64, 64)  # predictor MLP after [h2 flattened, z]
    encoder_hidden: tuple[int, ...] = (64, 64)  # per-example MLP of the task encoder
    beta: float = 1e-3  # weight of the KL term
    # What the MLP's output means (see the module docstring): "angle", the paper's network,
    # or "residual", a correction of residual_scale per unit to a linear forecast.
    output: str = "residual"
    residual_scale: float = 0.01  # normalised angle per unit of MLP output ("residual")

    def __post_init__(self) -> None:
        sizes = {
            "window": self.window,
            "horizon": self.horizon,
            "conv_channels": self.conv_channels,
            "kernel_size": self.kernel_size,
        }
        for name, value in sizes.items():
            if value < 1:
                raise ValueError(f"network.{name} must be at least 1, got {value}")
        if self.latent_dim < 0:
            raise ValueError(f"network.latent_dim must be at least 0, got {self.latent_dim}")
        if len(self.dilations) != 2 or min(self.dilations) < 1:
            raise ValueError(f"network.dilations must be two values >= 1, got {self.dilations}")
        if not self.encoder_hidden:
            raise ValueError("network.encoder_hidden needs at least one layer")
        if min((*self.mlp_hidden, *self.encoder_hidden)) < 1:
            raise ValueError("network hidden sizes must be at least 1")
        if not (math.isfinite(self.beta) and self.beta >= 0):
            raise ValueError(f"network.beta must be finite and non-negative, got {self.beta}")
        if self.output == "residual" and self.window < 2:
            raise ValueError("network.output=residual needs a window of at least 2 samples")
        if self.output not in OUTPUTS:
            raise ValueError(f"network.output must be one of {OUTPUTS}, got {self.output!r}")
        if not (math.isfinite(self.residual_scale) and self.residual_scale > 0):
            raise ValueError(f"network.residual_scale must be positive, got {self.residual_scale}")

    @property
    def error_scale(self) -> float:
        """The unit the loss measures errors in: the MLP's own for "residual" (so that its
        gradients are of order one however small the corrections), 1 for "angle"."""
        return self.residual_scale if self.output == "residual" else 1.0

    @property
    def receptive_field(self) -> int:
        """Samples the last time step of the second convolution sees (itself included)."""
        return 1 + (self.kernel_size - 1) * sum(self.dilations)

    @property
    def window_spec(self) -> WindowSpec:
        """The windows this network reads and predicts from."""
        return WindowSpec(self.window, self.horizon)


class TaskOutput(NamedTuple):
    prediction: torch.Tensor  # (N,) normalised angle
    mean: torch.Tensor  # (latent_dim,) of q(z | support)
    logvar: torch.Tensor  # (latent_dim,)


class LossParts(NamedTuple):
    total: torch.Tensor  # MSE + beta * KL
    mse: torch.Tensor
    kl: torch.Tensor


def _mlp(sizes: list[int]) -> nn.Sequential:
    """Linear layers with ReLU between them (none after the last)."""
    layers: list[nn.Module] = []
    for i, (fan_in, fan_out) in enumerate(pairwise(sizes)):
        if i:
            layers.append(nn.ReLU())
        layers.append(nn.Linear(fan_in, fan_out))
    return nn.Sequential(*layers)


class TaskEncoder(nn.Module):
    """Support set -> (mean, logvar) of q(z | support). With ``latent_dim`` 0 there is no
    encoder (no layers, an empty z): the ablation of a network that reads no support set
    and adapts by its weights alone."""

    def __init__(self, config: NetworkConfig) -> None:
        super().__init__()
        self.latent_dim = config.latent_dim
        if not self.latent_dim:
            return
        example = FEATURES * config.window + 1  # a window and its target
        self.example = _mlp([example, *config.encoder_hidden])
        self.head = nn.Linear(config.encoder_hidden[-1], 2 * config.latent_dim)

    def forward(
        self, support_x: torch.Tensor, support_y: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        if not self.latent_dim:
            empty = support_x.new_zeros(0)
            return empty, empty
        examples = torch.cat([support_x.flatten(1), support_y.unsqueeze(1)], dim=1)
        # ReLU before pooling: the set feature is a mean of non-linear per-example features.
        pooled = F.relu(self.example(examples)).mean(dim=0)
        mean, logvar = self.head(pooled).chunk(2)
        return mean, logvar


def causal_convolution(conv: nn.Conv1d, h: torch.Tensor, pad: int) -> torch.Tensor:
    """``conv`` over ``h`` (N, time, channels in), padded by ``pad`` on the past side:
    (N, time, channels out). Computed channels last as one matrix product of the K
    dilated shifts of ``h`` side by side with the kernel: the same function as
    ``conv(F.pad(h.transpose(1, 2), (pad, 0)))`` transposed, in another order of
    floating-point sums. Why this form: the convolutions are tiny (2 and 8 channels), and as
    library convolutions, grouped per task under vmap and differentiated twice by MAML,
    they took about half of a meta-step's time (``benchmarks/bench_maml.py`` compares)."""
    weight = conv.weight  # (out, in, K)
    out_channels, in_channels, kernel = weight.shape
    dilation, length = conv.dilation[0], h.shape[1]
    padded = F.pad(h, (0, 0, pad, 0))
    shifts = torch.cat(
        [padded[:, k * dilation : k * dilation + length] for k in range(kernel)], dim=-1
    )  # (N, time, K * in): tap k's inputs in columns k * in .. (k + 1) * in
    taps = weight.permute(2, 1, 0).reshape(kernel * in_channels, out_channels)
    return torch.matmul(shifts, taps) + conv.bias


def pointwise(conv: nn.Conv1d, h: torch.Tensor) -> torch.Tensor:
    """A 1x1 ``conv`` over ``h`` (N, time, channels in), channels last."""
    return torch.matmul(h, conv.weight[:, :, 0].t()) + conv.bias


class Predictor(nn.Module):
    """Window (N, window, 2) and z (latent_dim,) or (N, latent_dim) -> angle (N,)."""

    def __init__(self, config: NetworkConfig) -> None:
        super().__init__()
        channels, kernel = config.conv_channels, config.kernel_size
        self.pads = tuple((kernel - 1) * d for d in config.dilations)
        self.dilations = config.dilations
        self.conv_1 = nn.Conv1d(FEATURES, channels, kernel, dilation=config.dilations[0])
        self.skip = nn.Conv1d(FEATURES, channels, 1)
        self.conv_2 = nn.Conv1d(channels, channels, kernel, dilation=config.dilations[1])
        # The MLP's first layer on [h2 flattened, z] is W [h; z] + b = W_h h + (W_z z + b):
        # held as its two column blocks, so that W_z z is computed once per task, not once
        # per window (the same function and parameter count as one Linear on the concat).
        sizes = [*config.mlp_hidden, 1]
        self.join_h = nn.Linear(channels * config.window, sizes[0], bias=False)
        self.join_z = nn.Linear(config.latent_dim, sizes[0])
        self.head = _mlp(sizes)  # the rest of the MLP (empty without hidden layers)
        self.residual = config.output == "residual"
        self.residual_scale = config.residual_scale

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """h2, (N, channels, window): the residual dilated convolutions of the window."""
        h1 = F.relu(causal_convolution(self.conv_1, x, self.pads[0])) + pointwise(self.skip, x)
        h2 = F.relu(causal_convolution(self.conv_2, h1, self.pads[1])) + h1
        return h2.transpose(1, 2)

    def forward(self, x: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        joined = self.join_h(self.features(x).flatten(1)) + self.join_z(z)
        if len(self.head):
            joined = self.head(F.relu(joined))
        out = joined.squeeze(1)
        if not self.residual:
            return out
        return 2 * x[:, -1, 0] - x[:, -2, 0] + self.residual_scale * out


class TaskNetwork(nn.Module):
    """Encoder and predictor; ``forward`` is one task: predict ``x`` given the support set."""

    def __init__(self, config: NetworkConfig, generator: torch.Generator | None = None) -> None:
        super().__init__()
        self.config = config
        # Built on the meta device, so that the layers' own initialisation draws nothing
        # from the global generator; ``initialise`` then fills the weights from ours.
        with torch.device("meta"), warnings.catch_warnings():
            # Without a task encoder the joining layer's z block is (hidden, 0): nothing
            # to initialise, which torch warns of.
            warnings.filterwarnings("ignore", "Initializing zero-element tensors")
            self.encoder = TaskEncoder(config)
            self.predictor = Predictor(config)
        self.to_empty(device="cpu")
        initialise(self, generator)

    def forward(
        self,
        x: torch.Tensor,
        support_x: torch.Tensor,
        support_y: torch.Tensor,
        noise: torch.Tensor | None = None,
    ) -> TaskOutput:
        mean, logvar = self.encoder(support_x, support_y)
        z = mean if noise is None else mean + torch.exp(0.5 * logvar) * noise
        return TaskOutput(self.predictor(x, z), mean, logvar)


def initialise(module: nn.Module, generator: torch.Generator | None) -> None:
    """PyTorch's default scheme (weights and biases uniform in +-1/sqrt(fan_in)), drawn
    from ``generator`` so that a seed alone fixes the initial weights."""
    fan_ins: dict[nn.Module, int] = {}
    for predictor in (m for m in module.modules() if isinstance(m, Predictor)):
        # The two blocks of the joining layer are one layer on [h2, z]: one fan-in.
        fan_in = predictor.join_h.in_features + predictor.join_z.in_features
        fan_ins[predictor.join_h] = fan_ins[predictor.join_z] = fan_in
    with torch.no_grad():
        for layer in module.modules():
            if isinstance(layer, nn.Linear | nn.Conv1d):
                bound = 1.0 / math.sqrt(fan_ins.get(layer, layer.weight[0].numel()))
                layer.weight.uniform_(-bound, bound, generator=generator)
                if layer.bias is not None:
                    layer.bias.uniform_(-bound, bound, generator=generator)
        for predictor in (m for m in module.modules() if isinstance(m, Predictor)):
            if predictor.residual:
                # Start as constant velocity: the correction's last layer at zero (the
                # hidden layers keep their random weights, so it learns from there).
                last = predictor.head[-1] if len(predictor.head) else predictor.join_z
                last.weight.zero_()
                last.bias.zero_()
                if last is predictor.join_z:
                    predictor.join_h.weight.zero_()


def kl_to_standard_normal(mean: torch.Tensor, logvar: torch.Tensor) -> torch.Tensor:
    """KL(N(mean, exp(logvar)) || N(0, I)), summed over the last dimension."""
    return 0.5 * torch.sum(mean.square() + logvar.exp() - 1.0 - logvar, dim=-1)


def task_loss(
    output: TaskOutput, target: torch.Tensor, beta: float, error_scale: float = 1.0
) -> LossParts:
    """``mse`` on the normalised angle; ``total`` = mse / error_scale^2 + beta KL (the
    network's ``config.error_scale``: the errors in the unit the network corrects in)."""
    mse = torch.mean((output.prediction - target).square())
    kl = kl_to_standard_normal(output.mean, output.logvar)
    return LossParts(mse / error_scale**2 + beta * kl, mse, kl)


def parameter_count(module: nn.Module) -> int:
    return sum(p.numel() for p in module.parameters())
