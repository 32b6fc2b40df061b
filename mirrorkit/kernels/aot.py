"""Ahead-of-time builds of the kernels ``upsample`` needs, loaded without numba: the up-sampler's
(:mod:`mirrorkit.kernels.upsample`) and the CSV formatter's (:mod:`mirrorkit.kernels.csv_rows`).

Before numba runs a jitted function in a new process it imports itself (~0.16 s) and sets up its
compiler's target (~0.3 s), even when the machine code comes from its cache: half a second of every
``mirrorkit upsample``, which needs nothing else of numba. The set-up step
(``python -m mirrorkit.cli.warmup``) therefore also compiles these kernels with numba's own
ahead-of-time compiler (``numba.pycc``) into small extension modules, which load in a millisecond
and need neither numba nor llvmlite. It is the same numba compiler on the same source, for the
argument types the callers pass (taken from the jitted functions' own typing of example
arguments), without fast-math, so the output is bit for bit that of the jitted kernel
(``tests/test_aot.py`` checks it on random and real logs, and random values).

Each module's name carries a fingerprint of its kernel's sources (:attr:`Spec.sources`), numpy's
version and the interpreter's ABI: after any change to a kernel its old build is simply not found,
and the jitted kernel runs (correct, half a second slower) until the next set-up builds a new one.
So does a machine without a C compiler or Python headers (the build fails and says so), and any run
with ``MIRRORKIT_AOT=0``. The builds live in ``mirrorkit/kernels/_aot/`` (``MIRRORKIT_AOT_DIR`` overrides).

A build is loaded only when its bytes have the SHA-256 recorded beside it when it was built
(``<module>.so.sha256``): a truncated, replaced or bit-flipped module would otherwise be mapped
into the process (ImportError, SIGBUS or SIGSEGV). Any other file is not loaded; one line says so
and the jitted kernel serves until ``python -m mirrorkit.kernels.aot`` builds it again.

The compiled functions trust their arguments' types (numba's dispatcher checks them; an extension
module cannot): :class:`UpsampleKernel` and :class:`CsvKernel` check every array's dtype, layout
and size before a call and raise ValueError on a mismatch, which is a bug of the caller.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib.util
import os
import sys
import sysconfig
import tempfile
import warnings
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import ModuleType
from typing import Any

import numpy as np

from mirrorkit.kernels import csv_layout as _csv_layout
from mirrorkit.kernels import upsample_layout as layout

_PACKAGE = Path(__file__).resolve().parent


@dataclass(frozen=True)
class Spec:
    """A kernel to build ahead of time.

    Attributes:
        name: Its short name (the module is ``_<name>_aot_<fingerprint>``).
        module: The numba module, imported to build.
        sources: The files (in this package) whose text the compiled code depends on.
        examples: Arguments of the types the callers pass, per exported function.
        what: How the messages name it.
    """

    name: str
    module: str
    sources: tuple[str, ...]
    examples: Callable[[], dict[str, tuple[Any, ...]]]
    what: str

    @property
    def prefix(self) -> str:
        return f"_{self.name}_aot_"


def _upsample_examples() -> dict[str, tuple[Any, ...]]:
    """Arguments of the types the up-sampler passes (:class:`mirrorkit.upsampling.upsampler.Upsampler`)."""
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


def _csv_examples() -> dict[str, tuple[Any, ...]]:
    """Arguments of the types :func:`mirrorkit.io.csv_format.csv_rows` passes."""
    t, v = np.zeros(1, dtype=np.int64), np.zeros((1, 2))
    n, e, status = np.zeros(2, dtype=np.int64), np.zeros(2, dtype=np.int64), np.zeros(2, dtype=np.int8)
    table = np.zeros(2 * _csv_layout.POW_RANGE + 1)
    return {
        "digits": (v, table, table, n, e, status),
        "render": (t, v, n, e, status, np.zeros(64, dtype=np.uint8)),
    }


UPSAMPLE = Spec(
    "upsample",
    "mirrorkit.kernels.upsample",
    ("upsample.py", "upsample_layout.py"),
    _upsample_examples,
    "the up-sampler's kernel",
)
CSV = Spec(
    "csv",
    "mirrorkit.kernels.csv_rows",
    ("csv_rows.py", "csv_layout.py"),
    _csv_examples,
    "the CSV formatter's kernel",
)
SPECS = (UPSAMPLE, CSV)


def enabled() -> bool:
    """False when ``MIRRORKIT_AOT=0`` asks for the jitted kernels."""
    return os.environ.get("MIRRORKIT_AOT", "1") != "0"


def directory() -> Path:
    """Where the builds are: ``MIRRORKIT_AOT_DIR``, or ``mirrorkit/kernels/_aot/``."""
    return Path(os.environ.get("MIRRORKIT_AOT_DIR") or _PACKAGE / "_aot")


def fingerprint(spec: Spec) -> str:
    """12 hex digits of SHA-256 over the kernel's sources, numpy's version and the ABI tag."""
    h = hashlib.sha256()
    for name in spec.sources:
        h.update(name.encode())
        h.update((_PACKAGE / name).read_bytes())
    h.update(np.__version__.encode())
    h.update(str(sysconfig.get_config_var("EXT_SUFFIX")).encode())
    return h.hexdigest()[:12]


def module_name(spec: Spec) -> str:
    return spec.prefix + fingerprint(spec)


def path(spec: Spec) -> Path:
    """Where the build of the current sources is (or would be)."""
    return directory() / f"{module_name(spec)}{sysconfig.get_config_var('EXT_SUFFIX')}"


def hash_path(spec: Spec) -> Path:
    """Where the SHA-256 of the build, recorded when it was built, is."""
    file = path(spec)
    return file.with_name(file.name + ".sha256")


def verified(spec: Spec) -> bool | None:
    """Whether the build of the current sources has the hash recorded for it; None if not built."""
    file = path(spec)
    try:
        data = file.read_bytes()
    except OSError:
        return None
    try:
        recorded = hash_path(spec).read_text(encoding="ascii").strip()
    except (OSError, UnicodeDecodeError):
        return False
    return hashlib.sha256(data).hexdigest() == recorded


def _load(spec: Spec) -> ModuleType | None:
    """The built module for the current sources, or None (not built, built for other sources, not
    the bytes that were built, or ``MIRRORKIT_AOT=0``)."""
    if not enabled():
        return None
    ok = verified(spec)
    if ok is None:
        return None
    if not ok:
        _note(spec, "does not have the SHA-256 recorded when it was built (damaged or replaced)")
        return None
    found = importlib.util.spec_from_file_location(module_name(spec), path(spec))
    if found is None or found.loader is None:
        return None
    try:
        module = importlib.util.module_from_spec(found)  # dlopen: a library no longer there fails here
        found.loader.exec_module(module)
    except ImportError as exc:  # built by another interpreter or for a library no longer there
        _note(spec, f"cannot be loaded ({exc})")
        return None
    return module


_NOTED: set[str] = set()


def _note(spec: Spec, what: str) -> None:
    """One line, once per process, on a build that is not used."""
    if spec.name in _NOTED:
        return
    _NOTED.add(spec.name)
    print(
        f"mirrorkit: note: the ahead-of-time build of {spec.what} ({path(spec)}) {what}; the jitted "
        "kernel is used (`python -m mirrorkit.kernels.aot` builds it again)",
        file=sys.stderr,
    )


def load() -> UpsampleKernel | None:
    """The up-sampler's kernel built ahead of time for the current sources, or None."""
    module = _load(UPSAMPLE)
    return None if module is None else UpsampleKernel(module)


def load_csv() -> CsvKernel | None:
    """The CSV formatter's kernel built ahead of time for the current sources, or None."""
    module = _load(CSV)
    return None if module is None else CsvKernel(module)


@contextlib.contextmanager
def _temporary_files_in(folder: str) -> Iterator[None]:
    """Every temporary file of the block in ``folder`` (removed with it): numba.pycc's check of the
    C compiler leaves its ``temp.c``/``temp.o`` folders in the system's temporary folder."""
    previous = tempfile.tempdir
    tempfile.tempdir = folder
    try:
        yield
    finally:
        tempfile.tempdir = previous


def build(spec: Spec = UPSAMPLE, quiet: bool = False) -> Path | None:
    """Compile a kernel ahead of time for the current sources (numba and a C compiler needed) and
    remove its builds for older ones; the module's path, or None if it could not be built (why on
    stderr unless ``quiet``)."""
    import importlib

    target, name, out = directory(), module_name(spec), path(spec)
    try:
        import numba
        from numba.core.errors import NumbaPendingDeprecationWarning

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NumbaPendingDeprecationWarning)
            from numba.pycc import CC

        kernel = importlib.import_module(spec.module)
        target.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryDirectory(prefix=".build-", dir=target) as tmp, _temporary_files_in(tmp):
            cc = CC(name, source_module=kernel)
            cc.output_dir = tmp
            for function, args in spec.examples().items():
                dispatcher = getattr(kernel, function)
                types = tuple(numba.typeof(a) for a in args)
                dispatcher.compile(types)
                cc.export(function, dispatcher.overloads[types].signature)(dispatcher.py_func)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                cc.compile()
            built = Path(tmp) / out.name
            record = Path(tmp) / hash_path(spec).name
            record.write_text(hashlib.sha256(built.read_bytes()).hexdigest() + "\n", encoding="ascii")
            os.replace(built, out)
            os.replace(record, hash_path(spec))
    except Exception as exc:  # noqa: BLE001  (no compiler, headers or numba.pycc: the jitted kernel serves)
        if not quiet:
            print(
                f"mirrorkit: {spec.what} was not built ahead of time ({exc}); the jitted kernel will be used",
                file=sys.stderr,
            )
        return None
    for old in target.glob(f"{spec.prefix}*"):
        if old.name not in (out.name, hash_path(spec).name):
            old.unlink(missing_ok=True)
    return out


class UpsampleKernel:
    """The compiled functions with the layout of :mod:`mirrorkit.kernels.upsample`, the same names,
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


class CsvKernel:
    """The CSV formatter's compiled steps (:mod:`mirrorkit.kernels.csv_rows`), with a check of the
    arguments' types before each call."""

    def __init__(self, module: ModuleType) -> None:
        self.module = module

    def digits(self, values: Any, pow_hi: Any, pow_lo: Any, n_out: Any, e_out: Any, status: Any) -> int:
        values = np.ascontiguousarray(values)
        _array(values, np.float64, 2, "values")
        size = 2 * _csv_layout.POW_RANGE + 1
        for a, dtype, what, rows, written in (
            (pow_hi, np.float64, "pow_hi", size, False),
            (pow_lo, np.float64, "pow_lo", size, False),
            (n_out, np.int64, "n_out", values.size, True),
            (e_out, np.int64, "e_out", values.size, True),
            (status, np.int8, "status", values.size, True),
        ):
            _array(a, dtype, 1, what, written=written)
            if len(a) < rows:
                raise ValueError(f"kernel argument {what}: {len(a)} values, want {rows}")
        return int(self.module.digits(values, pow_hi, pow_lo, n_out, e_out, status))

    def render(self, t_ns: Any, values: Any, n: Any, e: Any, status: Any, buf: Any) -> int:
        t_ns, values = np.ascontiguousarray(t_ns), np.ascontiguousarray(values)
        _array(t_ns, np.int64, 1, "t_ns")
        _array(values, np.float64, 2, "values")
        rows, k = values.shape
        if len(t_ns) != rows:
            raise ValueError(f"kernel argument t_ns: {len(t_ns)} rows, want {rows}")
        for a, dtype, what in ((n, np.int64, "n"), (e, np.int64, "e"), (status, np.int8, "status")):
            _array(a, dtype, 1, what)
            if len(a) < values.size:
                raise ValueError(f"kernel argument {what}: {len(a)} values, want {values.size}")
        _array(buf, np.uint8, 1, "buf", written=True)
        longest = rows * (_csv_layout.MAX_INT_BYTES + 1 + k * (_csv_layout.MAX_VALUE_BYTES + 1))
        if len(buf) < longest:
            raise ValueError(f"kernel argument buf: {len(buf)} bytes, want {longest}")
        return int(self.module.render(t_ns, values, n, e, status, buf))


def main() -> None:
    """``python -m mirrorkit.kernels.aot``: build each kernel unless the current sources' build exists with
    the hash recorded for it."""
    import time

    for spec in SPECS:
        if verified(spec):
            continue
        began = time.perf_counter()
        built = build(spec)
        if built is not None:
            took = time.perf_counter() - began
            print(f"mirrorkit: {spec.what} built ahead of time in {took:.1f} s: {built}", file=sys.stderr)


if __name__ == "__main__":
    main()
