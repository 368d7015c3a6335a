"""The latent topology path: the topology autoencoder and the topology denoiser trained in its latent space
(`train.py`), Euler sampling (`sample.py`), ONNX export into a bundle (`export.py`) and the way back from a
bundle's ONNX files to checkpoints (`import_bundle.py`)."""
