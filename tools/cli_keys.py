"""Write the table of config keys into docs/cli.md ("Config keys") from ``mirrorkit.config.KEYS``:
``python tools/cli_keys.py`` (``--check``: exit 1 if it differs). tests/config/test_config.py checks it."""

from __future__ import annotations

import sys
from pathlib import Path

from mirrorkit.config.text import keys_markdown

DOC = Path(__file__).resolve().parent.parent / "docs" / "cli.md"
START = "<!-- generated from mirrorkit/config KEYS"
END = "<!-- end of the generated table -->"


def rewritten(text: str) -> str:
    """``text`` (docs/cli.md) with the table between the markers made anew."""
    head, _, rest = text.partition(START)
    marker, _, rest = rest.partition("\n")
    _, _, tail = rest.partition(END)
    return f"{head}{START}{marker}\n{keys_markdown()}{END}{tail}"


def main(argv: list[str]) -> int:
    text = DOC.read_text(encoding="utf-8")
    new = rewritten(text)
    if "--check" in argv:
        return 0 if new == text else 1
    DOC.write_text(new, encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
