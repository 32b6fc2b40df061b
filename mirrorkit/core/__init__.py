"""The base every stage stands on: the error types and their exit codes, the pose stream and findings,
quaternions, stop signals, the published limit profiles, process helpers.

Internal: the public API is `mirrorkit` itself (docs/api.md); modules here may change between releases.
"""
