"""The prediction network: shapes, the KL term, the residual dilated convolutions and
their reach, the set encoder, seeded initialisation, and a weights-only state round trip."""

from __future__ import annotations

import pytest
import torch
from torch.distributions import Normal, kl_divergence

from exoadapt.model.network import (
    NetworkConfig,
    TaskNetwork,
    causal_convolution,
    kl_to_standard_normal,
    parameter_count,
    pointwise,
    task_loss,
)

# The paper's form; the residual one has its own test.
SMALL = NetworkConfig(
    window=8, latent_dim=4, conv_channels=3, kernel_size=3, dilations=(1, 3), mlp_hidden=(8,),
    encoder_hidden=(8,), output="angle",
)  # fmt: skip


def network(config: NetworkConfig = SMALL, seed: int = 0) -> TaskNetwork:
    return TaskNetwork(config, torch.Generator().manual_seed(seed))


def windows(n: int, config: NetworkConfig = SMALL, seed: int = 1):
    generator = torch.Generator().manual_seed(seed)
    return (
        torch.randn(n, config.window, 2, generator=generator),
        torch.randn(n, generator=generator),
    )


def test_default_network_shapes_and_size():
    config = NetworkConfig()
    net = network(config)
    x, _ = windows(7, config)
    support_x, support_y = windows(32, config, seed=2)
    output = net(x, support_x, support_y)
    assert output.prediction.shape == (7,)
    assert output.mean.shape == output.logvar.shape == (128,)
    assert config.window == 20 and config.horizon == 1 and config.latent_dim == 128
    assert parameter_count(net) == 46_649  # the number the module docstring gives
    assert parameter_count(net.encoder) == 23_488
    assert all(p.dtype == torch.float32 for p in net.parameters())
    assert not list(net.buffers())  # no normalisation statistics anywhere


def test_predictor_takes_one_z_per_task_or_per_window():
    net = network()
    x, _ = windows(5)
    z = torch.randn(SMALL.latent_dim)
    one = net.predictor(x, z)
    each = net.predictor(x, z.expand(5, -1))
    torch.testing.assert_close(one, each, rtol=0, atol=1e-6)


def test_kl_of_a_standard_normal_posterior_is_zero_and_matches_torch():
    zeros = torch.zeros(128)
    assert float(kl_to_standard_normal(zeros, zeros)) == 0.0
    mean, logvar = torch.randn(2, 128, generator=torch.Generator().manual_seed(3))
    expected = kl_divergence(Normal(mean, (0.5 * logvar).exp()), Normal(0.0, 1.0)).sum()
    torch.testing.assert_close(kl_to_standard_normal(mean, logvar), expected)
    assert float(kl_to_standard_normal(mean, logvar)) > 0


def test_loss_is_mse_plus_beta_kl():
    net = network(NetworkConfig(**{**SMALL.__dict__, "beta": 0.25}))
    x, y = windows(6)
    support_x, support_y = windows(9, seed=4)
    output = net(x, support_x, support_y)
    parts = task_loss(output, y, 0.25)
    torch.testing.assert_close(parts.mse, ((output.prediction - y) ** 2).mean())
    torch.testing.assert_close(parts.kl, kl_to_standard_normal(output.mean, output.logvar))
    torch.testing.assert_close(parts.total, parts.mse + 0.25 * parts.kl)


def test_residual_connections_carry_the_input_past_zeroed_convolutions():
    net = network()
    predictor = net.predictor
    with torch.no_grad():
        for conv in (predictor.conv_1, predictor.conv_2):
            conv.weight.zero_()
            conv.bias.zero_()
    x, _ = windows(4)
    # relu(conv(.)) is 0, so h1 = skip(x) and h2 = h1: the residual paths alone.
    skip = predictor.skip(x.transpose(1, 2))
    torch.testing.assert_close(predictor.features(x), skip)
    z = torch.randn(SMALL.latent_dim)
    hidden = predictor.join_h(skip.flatten(1)) + predictor.join_z(z)
    expected = predictor.head(torch.relu(hidden)).squeeze(1)
    torch.testing.assert_close(predictor(x, z), expected)


@pytest.mark.parametrize("config", [SMALL, NetworkConfig()], ids=["small", "default"])
def test_dilated_convolutions_are_causal_and_the_last_step_sees_the_whole_window(config):
    assert config.receptive_field >= config.window
    net = network(config)
    x, _ = windows(1, config)
    jacobian = torch.autograd.functional.jacobian(
        lambda window: net.predictor.features(window)[0], x
    )[:, :, 0]  # (channels, window_out, window_in, 2)
    reach = jacobian.abs().sum(dim=(0, 3))  # (time out, time in)
    assert torch.all(reach[-1] > 0)  # the last output reads every sample of the window
    # Causal: no output depends on a later sample.
    assert torch.all(torch.triu(reach, diagonal=1) == 0)


@pytest.mark.parametrize("config", [SMALL, NetworkConfig()], ids=["small", "default"])
def test_the_matrix_product_convolutions_are_the_library_convolutions(config):
    """The channels-last products compute what nn.Conv1d does on the padded window (values
    and every gradient), up to the order of the floating-point sums. In double precision:
    a weight's gradient sums hundreds of products, and in single precision the two orders of
    summation can differ by more than float32's default tolerance."""
    predictor = network(config).predictor.double()
    x, _ = windows(16, config)
    x = x.double().requires_grad_(True)
    channels_first = x.transpose(1, 2)

    def library(conv, h, pad):
        return conv(torch.nn.functional.pad(h, (pad, 0)))

    ours_1 = causal_convolution(predictor.conv_1, x, predictor.pads[0])
    theirs_1 = library(predictor.conv_1, channels_first, predictor.pads[0])
    torch.testing.assert_close(ours_1.transpose(1, 2), theirs_1)
    torch.testing.assert_close(
        pointwise(predictor.skip, x).transpose(1, 2), predictor.skip(channels_first)
    )
    h1 = torch.relu(theirs_1) + predictor.skip(channels_first)
    theirs = torch.relu(library(predictor.conv_2, h1, predictor.pads[1])) + h1
    ours = predictor.features(x)
    torch.testing.assert_close(ours, theirs)
    weights = torch.randn_like(ours)
    inputs = [x, *predictor.parameters()]
    ours_grads = torch.autograd.grad((ours * weights).sum(), inputs, allow_unused=True)
    theirs_grads = torch.autograd.grad((theirs * weights).sum(), inputs, allow_unused=True)
    for mine, reference in zip(ours_grads, theirs_grads, strict=True):
        if reference is None:  # the MLP's parameters: outside the features
            assert mine is None
            continue
        torch.testing.assert_close(mine, reference)


def test_default_receptive_field_is_21_samples():
    assert NetworkConfig().receptive_field == 21
    assert NetworkConfig().window_spec.span == 21


def test_encoder_reads_a_set():
    net = network()
    support_x, support_y = windows(10, seed=5)
    mean, logvar = net.encoder(support_x, support_y)
    order = torch.randperm(10, generator=torch.Generator().manual_seed(0))
    torch.testing.assert_close(net.encoder(support_x[order], support_y[order]), (mean, logvar))
    twice = net.encoder(support_x.repeat(2, 1, 1), support_y.repeat(2))
    torch.testing.assert_close(twice, (mean, logvar))  # the mean, not the sum, of examples
    other = net.encoder(support_x, support_y + 1.0)
    assert not torch.allclose(other[0], mean)  # the targets are read too


def test_noise_gives_the_reparameterised_sample_and_none_the_mean():
    net = network()
    x, _ = windows(3)
    support_x, support_y = windows(6, seed=6)
    noise = torch.randn(SMALL.latent_dim, generator=torch.Generator().manual_seed(7))
    mean, logvar = net.encoder(support_x, support_y)
    at_mean = net(x, support_x, support_y)
    sampled = net(x, support_x, support_y, noise)
    torch.testing.assert_close(at_mean.prediction, net.predictor(x, mean))
    z = mean + (0.5 * logvar).exp() * noise
    torch.testing.assert_close(sampled.prediction, net.predictor(x, z))


def test_residual_output_starts_as_constant_velocity_and_corrects_it():
    config = NetworkConfig(**{**SMALL.__dict__, "output": "residual", "residual_scale": 0.05})
    residual = network(config)
    x, y = windows(4)
    z = torch.randn(SMALL.latent_dim)
    cv = 2 * x[:, -1, 0] - x[:, -2, 0]
    # Untrained it is the constant-velocity forecast: the MLP's last layer is zero.
    torch.testing.assert_close(residual.predictor(x, z), cv)
    with torch.no_grad():
        for p in residual.predictor.parameters():
            p.uniform_(-0.3, 0.3, generator=torch.Generator().manual_seed(3))
    plain = network(SMALL).predictor
    plain.load_state_dict(residual.predictor.state_dict())
    torch.testing.assert_close(residual.predictor(x, z), cv + 0.05 * plain(x, z))
    # The loss measures errors in residual_scale units; mse stays in the angle's.
    output = residual(x, *windows(5, seed=9))
    parts = task_loss(output, y, SMALL.beta, config.error_scale)
    mse = torch.mean((output.prediction - y).square())
    torch.testing.assert_close(parts.mse, mse)
    torch.testing.assert_close(parts.total, mse / 0.05**2 + SMALL.beta * parts.kl)
    with pytest.raises(ValueError, match=r"network\.output"):
        NetworkConfig(output="velocity")


def test_initialisation_comes_from_the_generator_alone():
    state = torch.random.get_rng_state()
    first, again, other = network(seed=11), network(seed=11), network(seed=12)
    assert torch.equal(torch.random.get_rng_state(), state)  # the global generator untouched
    for name, value in first.state_dict().items():
        assert torch.equal(value, again.state_dict()[name])
    assert not torch.equal(first.predictor.conv_2.weight, other.predictor.conv_2.weight)
    # PyTorch's default bound for the joining layer: 1 / sqrt(fan-in of [h2, z]).
    fan_in = SMALL.conv_channels * SMALL.window + SMALL.latent_dim
    assert float(first.predictor.join_z.weight.detach().abs().max()) <= fan_in**-0.5


@pytest.mark.parametrize(
    "change",
    [{"dilations": (1,)}, {"dilations": (0, 2)}, {"window": 0}, {"beta": -1.0},
     {"encoder_hidden": ()}, {"mlp_hidden": (0,)}],
)  # fmt: skip
def test_config_refuses_bad_sizes(change):
    with pytest.raises(ValueError):
        NetworkConfig(**change)


def test_state_dict_round_trip_loads_with_weights_only(tmp_path):
    net = network()
    path = tmp_path / "state.pt"
    torch.save(net.state_dict(), path)
    restored = TaskNetwork(SMALL)  # other weights until loaded
    restored.load_state_dict(torch.load(path, weights_only=True))
    x, _ = windows(3)
    support_x, support_y = windows(5, seed=8)
    assert torch.equal(
        restored(x, support_x, support_y).prediction, net(x, support_x, support_y).prediction
    )


def test_without_a_task_encoder_z_is_empty_and_the_weights_carry_the_task():
    """``latent_dim=0`` (the no_task_encoder ablation): no encoder layers, an empty z, no
    KL, and the predictor's gradients as before."""
    config = NetworkConfig(latent_dim=0)
    net = TaskNetwork(config, torch.Generator().manual_seed(0))
    assert parameter_count(net.encoder) == 0
    assert parameter_count(net) == 46_649 - 23_488 - 64 * 128  # and join_z's z block
    x, support_x = torch.randn(6, config.window, 2), torch.randn(4, config.window, 2)
    output = net(x, support_x, torch.randn(4), noise=torch.randn(0))
    assert output.mean.shape == (0,) and output.prediction.shape == (6,)
    loss = task_loss(output, torch.randn(6), config.beta, config.error_scale)
    assert loss.kl.item() == 0.0
    loss.total.backward()
    assert all(p.grad is not None for p in net.predictor.parameters() if p.numel())
    with pytest.raises(ValueError, match="latent_dim must be at least 0"):
        NetworkConfig(latent_dim=-1)
