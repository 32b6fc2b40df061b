"""numba's on-disk cache, treated as a cache: a damaged entry is discarded and compiled again.

numba unpickles a kernel's index (``.nbi``) and machine code (``.nbc``) without a guard: a file cut
short by a full disk, or overwritten with anything else, raises ``UnpicklingError`` (or
``EOFError``, ...) in every later run. Importing this module (each kernel module does, before its
first ``@njit``) wraps numba's ``Cache.load_overload``: on such an error the kernel's index and data
files are removed, one line on stderr says so, and numba compiles the kernel and caches it anew.
"""

from __future__ import annotations

import pickle
import struct
import sys
from pathlib import Path
from typing import Any

from numba.core import caching

#: What unpickling a damaged cache file raises.
_DAMAGED: tuple[type[BaseException], ...] = (
    pickle.UnpicklingError,
    EOFError,
    ValueError,
    TypeError,
    AttributeError,
    ImportError,
    IndexError,
    KeyError,
    OverflowError,
    struct.error,
    MemoryError,
)


def _discard(cache: Any, exc: BaseException) -> None:
    """Remove the kernel's index and data files, and say so in one line."""
    files = getattr(cache, "_cache_file", None)
    index = Path(getattr(files, "_index_path", ""))
    removed = []
    if index.name:
        stem = index.name.removesuffix(".nbi")
        for path in [index, *index.parent.glob(f"{stem}.*.nbc")]:
            try:
                path.unlink()
                removed.append(path)
            except OSError:
                pass
    func = getattr(cache, "_py_func", None)
    name = f"{func.__module__}.{func.__qualname__}" if func is not None else "a kernel"
    print(
        f"mirrorkit: note: numba's cache of {name} is damaged ({type(exc).__name__}); "
        f"{'removed, ' if removed else ''}compiling it again ({index.parent if index.name else 'cache'})",
        file=sys.stderr,
    )


def _install() -> None:
    if getattr(caching.Cache.load_overload, "_mirrorkit", False):
        return
    original = caching.Cache.load_overload

    def load_overload(self: Any, sig: Any, target_context: Any) -> Any:
        try:
            return original(self, sig, target_context)
        except _DAMAGED as exc:
            _discard(self, exc)
            return None

    load_overload._mirrorkit = True  # type: ignore[attr-defined]
    caching.Cache.load_overload = load_overload  # type: ignore[method-assign]


_install()
