"""The filtered SLERP up-sampler (the paper's method): parameters, the causal chunkable `Upsampler`, the up-
sampled `Trajectory` and its statistics.

Internal: the public API is `mirrorkit` itself (docs/api.md); modules here may change between releases.
"""
