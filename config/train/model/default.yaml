# exoadapt.model.network.NetworkConfig; window and horizon must match the dataset's.
window: 20
horizon: 1
latent_dim: 128
conv_channels: 8
kernel_size: 5
dilations: [1, 4]
mlp_hidden: [64, 64]
encoder_hidden: [64, 64]
beta: 0.001
output: residual       # residual: a correction to constant velocity; angle: the paper's network
residual_scale: 0.01   # normalised angle per unit of the MLP output, with output=residual
