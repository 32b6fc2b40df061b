"""Many logs: finding them (folders, a manifest), one job per log, run here, in worker processes or on Dask,
and the batch summary.

Internal: the public API is `mirrorkit` itself (docs/api.md); modules here may change between releases.
"""
