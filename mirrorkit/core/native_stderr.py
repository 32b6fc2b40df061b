"""Native libraries (urdfdom inside Pinocchio, rerun's Rust core) print to file descriptor 2 on
their own; mirrorkit's rule is one line of its own on stderr. :func:`native_stderr` catches what
they print so that the caller can turn it into that line, or drop it."""

from __future__ import annotations

import contextlib
import os
import sys
import tempfile
from collections.abc import Iterator


@contextlib.contextmanager
def native_stderr() -> Iterator[list[str]]:
    """Redirect file descriptor 2 to a temporary file within the block.

    Yields:
        A list that holds the lines written to stderr in the block once it has ended.
    """
    lines: list[str] = []
    sys.stderr.flush()
    saved = os.dup(2)
    with tempfile.TemporaryFile() as caught:
        os.dup2(caught.fileno(), 2)
        try:
            yield lines
        finally:
            sys.stderr.flush()
            os.dup2(saved, 2)
            os.close(saved)
            caught.seek(0)
            lines.extend(caught.read().decode("utf-8", errors="replace").splitlines())
