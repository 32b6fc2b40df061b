"""One error hierarchy for mirrorkit.

Every error that mirrorkit raises on purpose is a :class:`MirrorkitError`. The CLI turns one into a
single line on stderr, ``mirrorkit: error: <file>[:<where>]: <what>; <hint>``, and an exit code.
Anything else that escapes is a bug (exit 4).
"""

from __future__ import annotations

import re
import signal
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

# Characters that would break the one line (str.splitlines splits on them) or drive a terminal.
_CONTROL = re.compile("[\x00-\x1f\x7f-\x9f\u2028\u2029]")


def _escape(match: re.Match[str]) -> str:
    return ascii(match.group())[1:-1]


@dataclass(frozen=True)
class Place:
    """Where in a file or a stream an error is: the line and column of a text file (from 1), the
    sample of a stream (from 0), each None where it does not apply. ``text`` names a place of
    another kind (a key, a topic and its message, a byte offset, a time), or, after a line and a
    column, what is there (the column's name).

    ``str(place)`` is the ``<where>`` of the one-line message: ``line 12, column 3 (Hand:RX)``,
    ``sample 7``, or the text.
    """

    line: int | None = None
    column: int | None = None
    sample: int | None = None
    text: str | None = None

    def __str__(self) -> str:
        numbered = [
            f"{name} {value}"
            for name, value in (("line", self.line), ("column", self.column), ("sample", self.sample))
            if value is not None
        ]
        head = ", ".join(numbered)
        if self.text is None:
            return head
        return f"{head} ({self.text})" if head else self.text

    @classmethod
    def parse(cls, where: str) -> Place:
        """The place a text names, for callers that still give one: ``line N``, ``line N, column M``
        (and `` (what)``), ``sample N``; any other text as ``text``. ``str()`` gives ``where`` back."""
        match = _PLACE.fullmatch(where)
        if match is not None:
            line, column, sample, text = match.groups()
            place = cls(
                line=None if line is None else int(line),
                column=None if column is None else int(column),
                sample=None if sample is None else int(sample),
                text=text,
            )
            if str(place) == where:
                return place
        return cls(text=where)


_PLACE = re.compile(r"(?:line (\d+)(?:, column (\d+))?|sample (\d+))(?: \((.*)\))?", re.DOTALL)


class MirrorkitError(Exception):
    """Base of every deliberate mirrorkit error.

    Attributes:
        what: What went wrong, in one phrase.
        path: The file concerned, if any.
        place: The place inside it (:class:`Place`: line, column, sample; or a topic, a key, a
            time), if known; ``where`` is its text.
        hint: What would fix it, if known.
        candidates: What exists where the wrong thing was named (streams, frames), for callers.
    """

    exit_code = 4

    def __init__(
        self,
        what: str,
        *,
        path: str | Path | None = None,
        where: Place | str | None = None,
        hint: str | None = None,
        candidates: Sequence[str] = (),
    ) -> None:
        self.what = what
        self.candidates = tuple(candidates)
        self.path = None if path is None else str(path)
        self.place = Place.parse(where) if isinstance(where, str) else where
        self.hint = hint
        super().__init__(self.one_line())

    @property
    def where(self) -> str | None:
        """The place as the one-line message prints it (None when unknown)."""
        return None if self.place is None else str(self.place)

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


class NotWithinLimits(ModelError):
    """A joint configuration outside the arm's limits (exit 3), carrying the first joint outside
    (as pink's ``NotWithinConfigurationLimits`` does).

    Attributes:
        joint: The joint's name. value: Its position [rad] (or [m], prismatic).
        lower, upper: Its limits, same unit.
    """

    def __init__(
        self,
        what: str,
        *,
        joint: str,
        value: float,
        lower: float,
        upper: float,
        path: str | Path | None = None,
        where: Place | str | None = None,
        hint: str | None = None,
    ) -> None:
        self.joint, self.value, self.lower, self.upper = joint, float(value), float(lower), float(upper)
        super().__init__(what, path=path, where=where, hint=hint)

    @property
    def limit(self) -> float:
        """The limit passed: ``lower`` below it, else ``upper``."""
        return self.lower if self.value < self.lower else self.upper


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
        self.signum = signum
        self.name = signal.Signals(signum).name
        super().__init__(f"interrupted by {self.name}")

    def __reduce__(self) -> tuple[type[Interrupted], tuple[int]]:
        return Interrupted, (self.signum,)  # pickled by its signal (a worker process's result)

    @property
    def exit_code(self) -> int:
        return 128 + self.signum
