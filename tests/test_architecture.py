"""The layout of the package (issue 20): the module table of docs/architecture.md is the one the
docstrings give, every module has a docstring, and no module outside the kernels is over 800 lines.
The layer contract itself is checked by ``make lint`` (import-linter, ``.importlinter``)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MAX_LINES = 800


def test_the_module_table_is_generated_from_the_docstrings() -> None:
    done = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "architecture.py"), "--check"], capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr


def test_every_module_says_what_it_does_and_none_outside_the_kernels_is_long() -> None:
    long = []
    for path in sorted((ROOT / "mirrorkit").rglob("*.py")):
        text = path.read_text()
        assert ast.get_docstring(ast.parse(text)), f"{path.relative_to(ROOT)} has no docstring"
        lines = len(text.splitlines())
        if lines > MAX_LINES and path.parent.name != "kernels":
            long.append(f"{path.relative_to(ROOT)}: {lines} lines")
    assert not long, long
