"""One error hierarchy for mirrorkit.

Every error that mirrorkit raises on purpose is a :class:`MirrorkitError`. The CLI turns one into a
single line on stderr, ``mirrorkit: error: <file>[:<where>]: <what>; <hint>``, and an exit code.
Anything else that escapes is a bug (exit 4).
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

# Characters that would break the one line (str.splitlines splits on them) or drive a terminal.
_CONTROL = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029]")


def _escape(match: re.Match[str]) -> str:
    return ascii(match.group())[1:-1]


class MirrorkitError(Exception):
    """Base of every deliberate mirrorkit error.

    Attributes:
        what: What went wrong, in one phrase.
        path: The file concerned, if any.
        where: The place inside it (line, topic, sample index, time), if known.
        hint: What would fix it, if known.
        candidates: What exists where the wrong thing was named (streams, frames), for callers.
    """

    exit_code = 4

    def __init__(
        self,
        what: str,
        *,
        path: str | Path | None = None,
        where: str | None = None,
        hint: str | None = None,
        candidates: Sequence[str] = (),
    ) -> None:
        self.what = what
        self.candidates = tuple(candidates)
        self.path = None if path is None else str(path)
        self.where = where
        self.hint = hint
        super().__init__(self.one_line())

    def to_json(self) -> dict[str, object]:
        """The error's fields for ``info --json``: ``file``, ``where``, ``what``, ``hint`` (None when
        unknown), ``candidates``, ``exit_code`` and ``message`` (the line printed on stderr)."""
        return {
            "file": self.path,
            "where": self.where,
            "what": self.what,
            "hint": self.hint,
            "candidates": list(self.candidates),
            "exit_code": self.exit_code,
            "message": self.one_line(),
        }

    def one_line(self) -> str:
        """The message as the CLI prints it, without the ``mirrorkit: error:`` prefix."""
        head = ""
        if self.path is not None:
            head = self.path + (f":{self.where}" if self.where else "") + ": "
        elif self.where:
            head = f"{self.where}: "
        tail = f"; {self.hint}" if self.hint else ""
        return _CONTROL.sub(_escape, f"{head}{self.what}{tail}".replace("\n", " "))


class InputError(MirrorkitError):
    """The input log is unreadable, corrupt, empty or holds invalid values (exit 3)."""

    exit_code = 3


class SelectionError(InputError):
    """No stream, or more than one, matches the selection (exit 3); ``candidates`` lists them."""


class ConfigError(MirrorkitError):
    """A parameter is invalid (exit 3)."""

    exit_code = 3


class ModelError(MirrorkitError):
    """The robot model cannot be loaded or a frame does not exist (exit 3); ``candidates`` lists
    the names that exist."""

    exit_code = 3


class OutputError(MirrorkitError):
    """An output cannot be written, or exists and ``--force`` was not given (exit 3)."""

    exit_code = 3


class UsageError(MirrorkitError):
    """The options contradict each other (two outputs share a path), or the command asks for
    something this installation cannot do, e.g. figures without matplotlib (exit 2); the hint says
    what to do."""

    exit_code = 2


class Interrupted(BaseException):
    """A signal (SIGINT, SIGTERM, SIGHUP) stopped the run; exit ``128 + signum``.

    A ``BaseException``, like ``KeyboardInterrupt``, so that no ``except`` meant for errors swallows it
    and every ``finally`` on the way out (temporary outputs) runs.

    Attributes:
        signum: The signal's number.
    """

    def __init__(self, signum: int) -> None:
        import signal

        self.signum = signum
        self.name = signal.Signals(signum).name
        super().__init__(f"interrupted by {self.name}")

    @property
    def exit_code(self) -> int:
        return 128 + self.signum
