"""Whether numba's cache holds the kernels a command is about to run, so that a first run can say
that it compiles them once, and about how long that takes.

After ``pip install mirrorkit`` nothing has compiled the numba kernels: the first ``verify-limits``
or ``render`` compiles them (about 40 s on two cores, docs/performance.md), later runs load them from
numba's cache in about a second. ``make`` and ``mirrorkit warmup`` compile them ahead of the first
command. This module only looks: it asks each entry kernel's own numba cache whether it holds an
entry for this numba, these sources and this machine, without compiling or loading anything.
"""

from __future__ import annotations

import importlib
import pickle
from collections.abc import Iterable

#: The kernels whose compilation a command waits for: (module, function) of the entry points that
#: Python calls; the kernels they call are compiled and cached with them.
VERIFY = (
    ("mirrorkit.kernels.kinematics", "fk_batch"),
    ("mirrorkit.kernels.ik", "solve_trajectory"),
    ("mirrorkit.kernels.dynamics", "rollout"),
    ("mirrorkit.kernels.upsample", "advance"),
)
#: The up-sampler's and the CSV formatter's, for ``upsample``.
UPSAMPLE = (
    ("mirrorkit.kernels.upsample", "advance"),
    ("mirrorkit.kernels.csv_rows", "render"),
)

#: Whether a command's progress bar prints the first-run notice (``mirrorkit warmup`` says it once).
ANNOUNCE = True

#: About how long compiling each module's kernels takes [s] (CPU time: numba compiles on one core),
#: measured from an empty cache on the machine of docs/performance.md ("The first run").
COMPILE_S = {
    "mirrorkit.kernels.kinematics": 4.0,
    "mirrorkit.kernels.ik": 22.0,
    "mirrorkit.kernels.dynamics": 10.0,
    "mirrorkit.kernels.upsample": 8.0,
    "mirrorkit.kernels.csv_rows": 4.0,
}


def is_cached(module: str, function: str) -> bool:
    """Whether numba's cache of ``module.function`` holds a compiled entry for the running numba and
    the module's current source (a stale or foreign index counts as empty, as numba counts it).

    It reads the cache's index as numba itself does (``IndexDataCacheFile``); where that private
    layout is not what this numba has, it answers True: no notice rather than a wrong one.
    """
    dispatcher = getattr(importlib.import_module(module), function, None)
    cache_file = getattr(getattr(dispatcher, "_cache", None), "_cache_file", None)
    load_index = getattr(cache_file, "_load_index", None)
    if load_index is None:
        return True
    try:
        return bool(load_index())
    except (OSError, EOFError, ValueError, TypeError, pickle.UnpicklingError):
        return False  # an unreadable index: numba will compile again


def cold(kernels: Iterable[tuple[str, str]]) -> list[str]:
    """The modules among ``kernels`` that the first call will compile (numba's cache has none)."""
    found: list[str] = []
    for module, function in kernels:
        if module not in found and not is_cached(module, function):
            found.append(module)
    return found


def estimate_s(modules: Iterable[str]) -> float:
    """About how long compiling these modules' kernels takes [s]."""
    return sum(COMPILE_S.get(m, 5.0) for m in modules)


def notice(modules: list[str]) -> str:
    """The one line a first run prints before it compiles ``modules``' kernels."""
    seconds = estimate_s(modules)
    return (
        f"mirrorkit: first run here: compiling the numba kernels once ({len(modules)} modules, about "
        f"{max(10, 10 * round(seconds / 10)):.0f} s); later runs load them in about a second "
        "(`mirrorkit warmup` does this ahead of time)"
    )


def for_verify() -> tuple[tuple[str, str], ...]:
    """The kernels ``verify-limits`` and ``render`` run."""
    return VERIFY


def for_upsample(csv: bool) -> tuple[tuple[str, str], ...]:
    """The kernels ``upsample`` runs (``csv``: to a CSV file)."""
    return UPSAMPLE if csv else UPSAMPLE[:1]
