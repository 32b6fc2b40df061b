"""What a damaged file lets escape from the libraries the binary readers use, and its message.

A truncated or corrupt bag or MCAP file does not always raise the library's own error: a length
read past the end raises ``struct.error`` or ``EOFError``, a corrupt compressed chunk lz4's
``RuntimeError``, an offset beyond int64 ``OverflowError``. Each reader catches :data:`DAMAGE` plus
its library's own errors and turns them into one :class:`~mirrorkit.core.errors.InputError` line with
:func:`error` (or :func:`message`).
"""

from __future__ import annotations

import re
import struct
from pathlib import Path

from mirrorkit.core.errors import InputError, Place

#: What every binary reader treats as a damaged file (besides its library's own errors).
DAMAGE: tuple[type[BaseException], ...] = (
    struct.error,
    EOFError,
    ValueError,
    KeyError,
    IndexError,
    OSError,
    RuntimeError,  # lz4 on a corrupt frame or chunk
    OverflowError,  # offsets and times beyond int64
)


def message(exc: BaseException) -> str:
    """The library's message for one line: without the tuple repr rosbags wraps inner messages in,
    without a final full stop, or the exception's type when it has no message."""
    text = re.sub(r"\('(.*?)\.?',\)", r"\1", str(exc))
    return text.rstrip(".") or type(exc).__name__


def error(
    what: str, exc: BaseException, *, path: str | Path, where: Place | str | None, hint: str
) -> InputError:
    """The one-line error ``<path>:<where>: <what>: <the library's message>; <hint>``."""
    return InputError(f"{what}: {message(exc)}", path=path, where=where, hint=hint)
