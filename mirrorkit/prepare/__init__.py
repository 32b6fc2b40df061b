"""What happens to a log right after reading: cleaning (findings for every repaired sample), its rate and
timing, rigid-body fits to markers.

Internal: the public API is `mirrorkit` itself (docs/api.md); modules here may change between releases.
"""
