"""``python -m mirrorkit``: the command line (``mirrorkit --help``)."""

from mirrorkit.cli import main

if __name__ == "__main__":
    # The console script's own main: a Ctrl-C while the command line loads is exit 130 and one line.
    main()
