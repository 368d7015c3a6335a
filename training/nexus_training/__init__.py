"""Training and ONNX export of the Nexus models (DESIGN.md sections 3-5).

Conventions mirror `nexus-core`: positions are quantized cell centres in
[-1, 1], vertices are in Morton order, spacetime embeddings are `[s, t]`
halves and the interval is the BCE logit (edge or face iff interval > 0).

Layout: shared modules (`config`, `data`, `geometry`, `losses`, `models/`,
`run`: the training loop and its plumbing, `bundle`: what every export
writes) and one subpackage per stage, each with its `train` and `export`
entry points: `latent/` (topology autoencoder and denoiser), `vertex/`
(vertex teacher and student), `predictor/` (topology predictor).
"""
