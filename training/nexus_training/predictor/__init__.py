"""The topology predictor: one pass from the vertices and the input point cloud to spacetime embeddings.

The paper's p(F | V, C) without the latent diffusion: local attention among nearby vertices, each vertex reading the
surface samples around it, trained directly on the balanced interval losses. Its cost is O(V k), so it trains on
meshes of thousands of vertices on a CPU.
"""
