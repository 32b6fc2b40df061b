"""What a run leaves for people: the JSON and Markdown report, the figures, the HTML page, the rerun
recording.

Internal: the public API is `mirrorkit` itself (docs/api.md); modules here may change between releases.
"""
