"""``python -m mirrorkit``: the command line (``mirrorkit --help``)."""

import importlib

if __name__ == "__main__":
    # The front end is installed as mirrorkit.cli from cli/ (setup.cfg's package_dir); mypy checks
    # it as the top-level package `cli`, so it is imported by name here. Its main is the console
    # script's (a Ctrl-C while it loads is exit 130 and one line).
    importlib.import_module("mirrorkit.cli").main()
