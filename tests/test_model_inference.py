"""The numpy predictor of the control loop equals the network's predictor."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from exoadapt.meta.maml import predict
from exoadapt.model.inference import FrozenPredictor
from exoadapt.model.network import NetworkConfig, TaskNetwork, initialise

CONFIGS = {
    "default": NetworkConfig(),
    "angle output": NetworkConfig(output="angle"),
    "no hidden layers": NetworkConfig(mlp_hidden=(), latent_dim=4, dilations=(2, 3)),
    "three hidden layers, long kernel": NetworkConfig(
        window=12, kernel_size=7, conv_channels=3, mlp_hidden=(16, 8, 4)
    ),
}


@pytest.mark.parametrize("config", CONFIGS.values(), ids=CONFIGS.keys())
def test_the_frozen_predictor_equals_the_network(config):
    generator = torch.Generator().manual_seed(5)
    network = TaskNetwork(config)
    initialise(network, generator)
    # Biases too, so that a bias dropped or misplaced shows.
    params = {
        name: value.detach() + 0.1 * torch.randn(value.shape, generator=generator)
        for name, value in network.named_parameters()
    }
    z = torch.randn(config.latent_dim, generator=generator)
    own = {k.removeprefix("predictor."): v for k, v in params.items() if "predictor." in k}
    frozen = FrozenPredictor(network.predictor, own, z)
    windows = torch.randn(16, config.window, 2, generator=generator)
    with torch.no_grad():
        expected = predict(network, params, windows, z.expand(16, -1)).numpy()
    got = np.array([frozen(window.numpy()) for window in windows])
    np.testing.assert_allclose(got, expected, rtol=1e-5, atol=1e-5)
    assert len(set(got.round(6))) == len(got)  # the windows are told apart


def test_a_window_of_the_wrong_shape_is_refused():
    network = TaskNetwork(NetworkConfig(latent_dim=4))
    own = {
        k.removeprefix("predictor."): v for k, v in network.named_parameters() if "predictor." in k
    }
    frozen = FrozenPredictor(network.predictor, own, torch.zeros(4))
    with pytest.raises(ValueError, match=r"\(20, 2\)"):
        frozen(np.zeros((19, 2)))
