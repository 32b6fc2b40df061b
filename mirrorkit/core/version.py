"""mirrorkit's version: the one copy (``mirrorkit.__version__``, the files it writes, ``--version``)."""

VERSION = "0.1.0"
