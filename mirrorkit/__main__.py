"""``python -m mirrorkit``: the command line (``mirrorkit --help``)."""

from mirrorkit.cli.main import main

if __name__ == "__main__":
    main()
