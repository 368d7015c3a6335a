"""Networks: shared layers, the topology autoencoder and the topology denoiser."""
