"""mirrorkit's command line (Click), installed as the ``mirrorkit`` command (``mirrorkit.cli.main:main``)."""
