"""The compiled (numba) kernels and their numpy-only layouts: the up-sampler's loop, the CSV rows, forward
kinematics, the dynamics rollout, the IK, the joint-limit brake, the figure envelope; numba's cache and
the ahead-of-time build. They import nothing of mirrorkit but each other.

Internal: the public API is `mirrorkit` itself (docs/api.md); modules here may change between releases.
"""
