"""mirrorkit's command line (installed as ``mirrorkit.cli``)."""
