"""Choosing one stream among the candidates a reader found, the same way for every format."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TypeVar

from mirrorkit.core.errors import SelectionError

T = TypeVar("T")

#: An error line names at most this many candidates (a VICON export can hold hundreds of
#: markers); ``mirrorkit info`` lists them all, and the error's ``candidates`` hold them all.
LISTED = 20


def choose(
    candidates: Sequence[T],
    name_of: Callable[[T], str],
    *,
    path: str | Path,
    kind: str,
    option: str,
    matches: Callable[[T], bool] | None = None,
    wanted: str | None = None,
) -> T:
    """Return the one candidate that the selection names, or the only one if none is named.

    Args:
        candidates: Every pose-like stream of the file.
        name_of: How a candidate is named in messages (topic, ``parent->child``, subject).
        path: The file, for messages.
        kind: What the candidates are, plural (``"pose topics"``, ``"TF frames"``, ``"subjects"``).
        option: The CLI option that selects one, e.g. ``"--topic"``.
        matches: Predicate for the selection; None when the user named nothing.
        wanted: The user's words, for the message.

    Raises:
        SelectionError: none or several candidates match; the message lists them (the first
            :data:`LISTED`, and how many more ``mirrorkit info`` lists), ``candidates`` all.
    """
    names = [name_of(c) for c in candidates]
    listing = capped(names, path)
    if not candidates:
        raise SelectionError(f"no {kind} found", path=path, candidates=names, hint="is this the right file?")
    if matches is None:
        if len(candidates) == 1:
            return candidates[0]
        raise SelectionError(
            f"{len(candidates)} {kind} found: {listing}",
            path=path,
            candidates=names,
            hint=f"choose one with {option}",
        )
    chosen = [c for c in candidates if matches(c)]
    if len(chosen) == 1:
        return chosen[0]
    if not chosen:
        raise SelectionError(
            f"{option} {wanted} matches none of the {kind}: {listing}",
            path=path,
            candidates=names,
            hint=f"pass one of them to {option}",
        )
    chosen_names = capped([name_of(c) for c in chosen], path)
    raise SelectionError(
        f"{option} {wanted} matches several {kind}: {chosen_names}",
        path=path,
        candidates=names,
        hint="name it exactly",
    )


def capped(names: Sequence[str], path: str | Path) -> str:
    """``a, b, c``; past :data:`LISTED` names, the first of them and ``and N more (mirrorkit info
    FILE lists them all)``; ``none`` without any."""
    if not names:
        return "none"
    if len(names) <= LISTED:
        return ", ".join(names)
    more = len(names) - LISTED
    return ", ".join(names[:LISTED]) + f" and {more} more (mirrorkit info {Path(path).name} lists them all)"


def split_name(name: str) -> tuple[str, str]:
    """``"Subject:Part"`` → ``("Subject", "Part")``; a name without a colon is a part: ``("", name)``."""
    subject, sep, part = name.partition(":")
    return (subject, part) if sep else ("", name)


def part_matcher(wanted: str, names: Sequence[str]) -> Callable[[str], bool]:
    """How ``--subject wanted`` matches names like ``Subject:Part``: exactly, else by the part
    after the colon, else by the subject before it — the first of these that any of ``names``
    meets (exact, when none does)."""
    tiers: list[Callable[[str], bool]] = [
        lambda n: n == wanted,
        lambda n: split_name(n)[1] == wanted,
        lambda n: split_name(n)[0] == wanted,
    ]
    return next((t for t in tiers if any(t(n) for n in names)), tiers[0])
