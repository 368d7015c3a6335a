"""Training and ONNX export of the Nexus topology models (DESIGN.md sections 3-5).

Conventions mirror `nexus-core`: positions are quantized cell centres in
[-1, 1], vertices are in Morton order, spacetime embeddings are `[s, t]`
halves and the interval is the BCE logit (edge or face iff interval > 0).
"""
