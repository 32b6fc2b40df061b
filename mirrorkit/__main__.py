"""``python -m mirrorkit``: the command line (``mirrorkit --help``)."""

import importlib

if __name__ == "__main__":
    # The front end is installed as mirrorkit.cli from cli/ (setup.cfg's package_dir); mypy checks
    # it as the top-level package `cli`, so it is imported by name here.
    importlib.import_module("mirrorkit.cli.main").main()
