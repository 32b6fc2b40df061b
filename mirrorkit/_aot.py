"""Ahead-of-time builds of the up-sampler's kernel, loaded without numba.

Before numba runs a jitted function in a new process it imports itself (~0.16 s) and sets up its
compiler's target (~0.3 s), even when the machine code comes from its cache: half a second of every
``mirrorkit upsample``, which needs nothing else of numba. The set-up step
(``python -m mirrorkit.cli.warmup``) therefore also compiles :mod:`mirrorkit._upsample_kernel` with
numba's own ahead-of-time compiler (``numba.pycc``) into a small extension module, which loads in
a millisecond and needs neither numba nor llvmlite. It is the same numba compiler on the same
source, for the argument types the up-sampler passes (taken from the jitted functions' own typing of
example arguments), without fast-math, so the output is bit for bit that of the jitted kernel
(``tests/test_aot.py`` checks it on random and real logs).

The module's name carries a fingerprint of the kernel's sources (:data:`SOURCES`), numpy's version and
the interpreter's ABI: after any change to the kernel the old build is simply not found, and the
jitted kernel runs (correct, half a second slower) until the next set-up builds a new one. So
does a machine without a C compiler or Python headers (the build fails and says so), and any run
with ``MIRRORKIT_AOT=0``. The builds live in ``mirrorkit/_aot/`` (``MIRRORKIT_AOT_DIR`` overrides).

The compiled functions trust their arguments' types (numba's dispatcher checks them; an extension
module cannot): :class:`UpsampleKernel` checks every array's dtype, layout and size before a call
and raises ValueError on a mismatch, which is a bug of the caller.
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import shutil
import sys
import sysconfig
import tempfile
import warnings
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from mirrorkit import _upsample_layout as layout

#: The files whose text the compiled kernel depends on (in this package).
SOURCES = ("_upsample_kernel.py", "_upsample_layout.py")
#: The kernel's functions the up-sampler calls.
FUNCTIONS = ("advance", "take_inputs")
#: The extension modules' names begin so (then the fingerprint).
PREFIX = "_upsample_aot_"

_PACKAGE = Path(__file__).resolve().parent


def enabled() -> bool:
    """False when ``MIRRORKIT_AOT=0`` asks for the jitted kernel."""
    return os.environ.get("MIRRORKIT_AOT", "1") != "0"


def directory() -> Path:
    """Where the builds are: ``MIRRORKIT_AOT_DIR``, or ``mirrorkit/_aot/``."""
    return Path(os.environ.get("MIRRORKIT_AOT_DIR") or _PACKAGE / "_aot")


def fingerprint() -> str:
    """12 hex digits of SHA-256 over the kernel's sources, numpy's version and the ABI tag."""
    h = hashlib.sha256()
    for name in SOURCES:
        h.update(name.encode())
        h.update((_PACKAGE / name).read_bytes())
    h.update(np.__version__.encode())
    h.update(str(sysconfig.get_config_var("EXT_SUFFIX")).encode())
    return h.hexdigest()[:12]


def module_name() -> str:
    return PREFIX + fingerprint()


def _path(name: str) -> Path:
    return directory() / f"{name}{sysconfig.get_config_var('EXT_SUFFIX')}"


def load() -> UpsampleKernel | None:
    """The up-sampler's kernel built ahead of time for the current sources, or None (not built, built
    for other sources, or ``MIRRORKIT_AOT=0``)."""
    if not enabled():
        return None
    name = module_name()
    path = _path(name)
    if not path.is_file():
        return None
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        return None
    module = importlib.util.module_from_spec(spec)
    try:
        spec.loader.exec_module(module)
    except ImportError:  # built by another interpreter or for a library no longer there
        return None
    return UpsampleKernel(module)


def _examples() -> dict[str, tuple[Any, ...]]:
    """Arguments of the types the up-sampler passes (:class:`mirrorkit.upsample.Upsampler`)."""
    inputs = tuple(
        layout.Inputs(
            np.zeros(1, dtype=np.int64),
            np.zeros((1, 3)),
            np.zeros((1, 4)),
            np.zeros(1, dtype=np.bool_),
            np.zeros(1),
        )
    )
    out = tuple(
        layout.Output(
            np.zeros(1, dtype=np.int64),
            np.zeros((1, 3)),
            np.zeros((1, 4)),
            np.zeros((1, 3)),
            np.zeros((1, 3)),
            np.zeros((0, 3)),
            np.zeros((0, 4)),
        )
    )
    par, state, status = (
        np.zeros(1, layout.PARAMS),
        np.zeros(1, layout.STATE_FIELDS),
        np.zeros(1, dtype=np.int64),
    )
    return {
        "advance": (inputs, 1, False, par, state, out, status),
        "take_inputs": (inputs, par, state, status),
    }


def build(quiet: bool = False) -> Path | None:
    """Compile the kernel ahead of time for the current sources (numba and a C compiler needed) and
    remove the builds for older ones; the module's path, or None if it could not be built (why on
    stderr unless ``quiet``)."""
    target = directory()
    name = module_name()
    try:
        import numba
        from numba.core.errors import NumbaPendingDeprecationWarning

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NumbaPendingDeprecationWarning)
            from numba.pycc import CC

        from mirrorkit import _upsample_kernel as kernel

        target.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(prefix=".build-", dir=target) as tmp:
            cc = CC(name, source_module=kernel)
            cc.output_dir = tmp
            for function, args in _examples().items():
                dispatcher = getattr(kernel, function)
                types = tuple(numba.typeof(a) for a in args)
                dispatcher.compile(types)
                cc.export(function, dispatcher.overloads[types].signature)(dispatcher.py_func)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                cc.compile()
            built = Path(tmp) / _path(name).name
            os.replace(built, _path(name))
    except Exception as exc:  # noqa: BLE001  (no compiler, headers or numba.pycc: the jitted kernel serves)
        if not quiet:
            print(
                f"mirrorkit: the up-sampler's kernel was not built ahead of time ({exc}); "
                "the jitted kernel will be used",
                file=sys.stderr,
            )
        return None
    for old in target.glob(f"{PREFIX}*"):
        if old.name != _path(name).name:
            old.unlink(missing_ok=True)
    return _path(name)


def remove() -> None:
    """Remove every build (``make clean``)."""
    shutil.rmtree(directory(), ignore_errors=True)


class UpsampleKernel:
    """The compiled functions with the layout of :mod:`mirrorkit._upsample_kernel`, the same names,
    and a check of the arguments' types before each call."""

    def __init__(self, module: ModuleType) -> None:
        self.module = module
        for name in dir(layout):
            if not name.startswith("_"):
                setattr(self, name, getattr(layout, name))

    def advance(
        self,
        inputs: tuple[Any, ...],
        n_ticks: int,
        tail: bool,
        params: Any,
        state: Any,
        out: tuple[Any, ...],
        status: Any,
    ) -> tuple[int, bool]:
        inputs = _inputs(inputs, status)
        _check_records(params, state)
        _check_output(out, n_ticks, bool(params["keep"][0]))
        n, rested = self.module.advance(inputs, int(n_ticks), bool(tail), params, state, out, status)
        return int(n), bool(rested)

    def take_inputs(self, inputs: tuple[Any, ...], params: Any, state: Any, status: Any) -> None:
        inputs = _inputs(inputs, status)
        _check_records(params, state)
        self.module.take_inputs(inputs, params, state, status)


def _array(a: Any, dtype: Any, ndim: int, what: str, cols: int | None = None, written: bool = False) -> None:
    if not (
        isinstance(a, np.ndarray)
        and a.dtype == dtype
        and a.ndim == ndim
        and a.flags.c_contiguous
        and a.flags.aligned
        and (a.flags.writeable or not written)
        and (cols is None or a.shape[1] == cols)
    ):
        shape = getattr(a, "shape", None)
        got = f"{type(a).__name__} {getattr(a, 'dtype', '')} {shape}"
        raise ValueError(
            f"kernel argument {what}: want a C-contiguous {dtype} array of {ndim} dimensions, got {got}"
        )


def _inputs(inputs: tuple[Any, ...], status: Any) -> tuple[Any, ...]:
    """The inputs, C-contiguous (a strided view is copied: the jitted kernel would have compiled a
    variant for it, with the same values), after a check of their types."""
    if len(inputs) != 5:
        raise ValueError(f"kernel inputs: want 5 arrays, got {len(inputs)}")
    inputs = tuple(np.ascontiguousarray(a) if isinstance(a, np.ndarray) else a for a in inputs)
    n = len(inputs[0])
    for a, dtype, ndim, what, cols in (
        (inputs[0], np.int64, 1, "t_ns", None),
        (inputs[1], np.float64, 2, "p", 3),
        (inputs[2], np.float64, 2, "q", 4),
        (inputs[3], np.bool_, 1, "changed", None),
        (inputs[4], np.float64, 1, "period", None),
        (status, np.int64, 1, "status", None),
    ):
        _array(a, dtype, ndim, what, cols, written=what == "status")
        if len(a) != n:
            raise ValueError(f"kernel argument {what}: {len(a)} rows, want {n}")
    return inputs


def _check_records(params: Any, state: Any) -> None:
    for a, dtype, what in ((params, layout.PARAMS, "params"), (state, layout.STATE_FIELDS, "state")):
        if not (
            isinstance(a, np.ndarray)
            and a.dtype == dtype
            and a.shape == (1,)
            and a.flags.c_contiguous
            and a.flags.writeable
        ):
            raise ValueError(f"kernel argument {what}: want one record of the kernel's layout")


def _check_output(out: tuple[Any, ...], n_ticks: int, keep: bool) -> None:
    if len(out) != 7:
        raise ValueError(f"kernel output: want 7 arrays, got {len(out)}")
    m = len(out[0])
    if n_ticks > m:
        raise ValueError(f"kernel output: {m} rows for {n_ticks} ticks")
    for a, dtype, ndim, what, cols, rows in (
        (out[0], np.int64, 1, "t_ns", None, m),
        (out[1], np.float64, 2, "p", 3, m),
        (out[2], np.float64, 2, "q", 4, m),
        (out[3], np.float64, 2, "v", 3, m),
        (out[4], np.float64, 2, "w", 3, m),
        (out[5], np.float64, 2, "p_stage1", 3, m if keep else None),
        (out[6], np.float64, 2, "q_stage1", 4, m if keep else None),
    ):
        _array(a, dtype, ndim, f"out.{what}", cols, written=True)
        if rows is not None and len(a) < rows:
            raise ValueError(f"kernel output {what}: {len(a)} rows, want {rows}")


def main() -> None:
    """``python -m mirrorkit._aot``: build the kernel unless the current sources' build exists."""
    import time

    began = time.perf_counter()
    if _path(module_name()).is_file():
        return
    path = build()
    if path is not None:
        took = time.perf_counter() - began
        message = f"mirrorkit: the up-sampler's kernel built ahead of time in {took:.1f} s: {path}"
        print(message, file=sys.stderr)


if __name__ == "__main__":
    main()
