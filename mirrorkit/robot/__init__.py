"""The arm: its Pinocchio model and limits, URDF/SRDF reading, the payload, inverse and forward dynamics.

Internal: the public API is `mirrorkit` itself (docs/api.md); modules here may change between releases.
"""
