"""The checks of every sample against the limits, the verdict of a run, and what bounded the arm where a
check fails.

Internal: the public API is `mirrorkit` itself (docs/api.md); modules here may change between releases.
"""
