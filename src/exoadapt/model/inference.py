"""The predictor network at fixed parameters and a fixed z, in numpy: one window in, the
next normalised angle out, for the control loop.

The loop runs the adapted predictor once every 10 ms on a single window. At that size a
framework's per-call overhead is the whole cost: TorchScript takes about 0.07 ms a window
when warm, and several times that inside the loop, whose other work between predictions
leaves the caches cold. The same function as about twenty numpy operations on arrays of
at most 64 x 160 takes 0.03 ms warm. ``FrozenPredictor`` copies the weights once, folds the
z branch of the first MLP layer into a bias (z is fixed once adapted), and turns each
dilated causal convolution, with the skip beside the first, into one matrix product over
a gathered window. ``exoadapt.model.network.Predictor`` defines the function; a test holds
the two equal.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np
import torch
from numpy.typing import NDArray

from exoadapt.model.network import Predictor


def _array(tensor: torch.Tensor) -> NDArray[np.float64]:
    return tensor.detach().to(torch.float64).cpu().numpy().copy()


class _CausalConvolution:
    """``Conv1d`` of a left-zero-padded (channels, window) input as ``W @ gathered + b``;
    ``skip`` (a 1x1 convolution of the same input) rides along as extra output rows."""

    def __init__(
        self,
        weight: torch.Tensor,
        bias: torch.Tensor,
        dilation: int,
        window: int,
        skip: tuple[torch.Tensor, torch.Tensor] | None = None,
    ) -> None:
        out_channels, in_channels, kernel = weight.shape
        rows, biases = [_array(weight).reshape(out_channels, in_channels * kernel)], [_array(bias)]
        if skip is not None:
            # The last tap reads the current sample (offset 0, the causal padding's point),
            # which is all a 1x1 convolution reads.
            skip_rows = np.zeros((skip[0].shape[0], in_channels, kernel))
            skip_rows[:, :, -1] = _array(skip[0])[:, :, 0]
            rows.append(skip_rows.reshape(len(skip_rows), in_channels * kernel))
            biases.append(_array(skip[1]))
        self.weight = np.concatenate(rows)
        self.bias = np.concatenate(biases)[:, None]
        self.out_channels = out_channels
        pad = (kernel - 1) * dilation
        # Column t of tap j reads input t + j d - pad; before the start it reads the zero
        # column at index ``window`` of the padded buffer.
        taps = np.arange(window)[None, :] + dilation * np.arange(kernel)[:, None] - pad
        self.index = np.where(taps >= 0, taps, window)
        self.padded = np.zeros((in_channels, window + 1))
        self.in_channels, self.kernel, self.window = in_channels, kernel, window

    def __call__(self, h: NDArray[np.float64]) -> NDArray[np.float64]:
        """(out_channels [+ skip channels], window); not re-entrant (one buffer)."""
        self.padded[:, : self.window] = h
        gathered = self.padded[:, self.index].reshape(self.in_channels * self.kernel, self.window)
        return self.weight @ gathered + self.bias


class FrozenPredictor:
    """``network`` (a ``Predictor``) at ``params`` (its own names, no ``predictor.`` prefix)
    and latent ``z`` (latent_dim,), as a function of one window (window, 2) -> the
    normalised next angle, in float64. One caller at a time (it reuses its buffers)."""

    def __init__(
        self, network: Predictor, params: Mapping[str, torch.Tensor], z: torch.Tensor
    ) -> None:
        window = network.join_h.in_features // network.conv_1.out_channels
        self.window = window
        self.conv_1 = _CausalConvolution(
            params["conv_1.weight"],
            params["conv_1.bias"],
            network.dilations[0],
            window,
            skip=(params["skip.weight"], params["skip.bias"]),
        )
        self.conv_2 = _CausalConvolution(
            params["conv_2.weight"], params["conv_2.bias"], network.dilations[1], window
        )
        self.join_h = _array(params["join_h.weight"])
        # W_z z + b, once: z does not change after adaptation.
        self.join_bias = _array(params["join_z.weight"]) @ _array(z) + _array(params["join_z.bias"])
        self.head = [
            (_array(params[f"head.{index}.weight"]), _array(params[f"head.{index}.bias"]))
            for index, layer in enumerate(network.head)
            if isinstance(layer, torch.nn.Linear)
        ]
        self.residual = network.residual
        self.residual_scale = float(network.residual_scale)

    def __call__(self, x: NDArray[np.floating]) -> float:
        if x.shape != (self.window, 2):
            raise ValueError(f"a window is ({self.window}, 2), got {x.shape}")
        h0 = np.asarray(x, dtype=np.float64).T
        convolved = self.conv_1(h0)  # the convolution's rows, then the skip's
        channels = self.conv_1.out_channels
        h1 = np.maximum(convolved[:channels], 0.0) + convolved[channels:]
        h2 = np.maximum(self.conv_2(h1), 0.0) + h1
        joined = self.join_h @ h2.reshape(-1) + self.join_bias
        for weight, bias in self.head:  # ReLU before each later layer, as Predictor.head
            joined = weight @ np.maximum(joined, 0.0) + bias
        out = float(joined[0])
        if not self.residual:
            return out
        return float(2 * h0[0, -1] - h0[0, -2] + self.residual_scale * out)
