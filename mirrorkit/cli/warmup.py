"""Build numba's cache of mirrorkit's compiled kernels: ``mirrorkit warmup`` (or ``python -m
mirrorkit.cli.warmup``).

The set-up step of ``make demo`` and ``make test`` runs this once, so that a new user's first command
loads the kernels (about a second) instead of compiling them (about 40 s of one core). After a plain
``pip install`` a user, or a cluster image, runs ``mirrorkit warmup`` once for the same effect. It runs
the real commands in this process on a small generated log, so every kernel is compiled for exactly
the argument types the commands use: ``upsample`` to CSV, NPZ and MCAP, and ``verify-limits`` with
the joints CSV and ``--place auto`` (its preview solves its poses in a kernel of its own). The cache
lands where numba keeps it: beside the modules, in ``NUMBA_CACHE_DIR`` if set, or in numba's
user-wide cache (``$XDG_CACHE_HOME/numba``, ``~/.cache/numba`` by default) when the package folder
is read-only (docs/performance.md). With matplotlib installed (the ``plots`` extra) the figures'
kernel is compiled too.
"""

from __future__ import annotations

import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

#: The generated log: a hand moving for this long [s] at this rate [Hz].
DURATION_S = 3.0
RATE_HZ = 100


def write_log(path: Path) -> None:
    """A small MCAP log of a moving hand (ROS 2 PoseStamped on /mirrorkit/pose)."""
    import numpy as np

    from mirrorkit.io.outputs import write_trajectory

    n = int(DURATION_S * RATE_HZ)
    t = np.arange(n, dtype=np.float64) / RATE_HZ
    angle = 0.3 * np.sin(t)
    p = np.column_stack([0.05 * np.sin(t), 0.03 * np.cos(t), 0.02 * t])
    q = np.column_stack([np.cos(angle / 2), np.zeros(n), np.sin(angle / 2), np.zeros(n)])
    zeros = np.zeros((n, 3))
    stamps = 1_700_000_000_000_000_000 + np.arange(n, dtype=np.int64) * (1_000_000_000 // RATE_HZ)
    write_trajectory(path, SimpleNamespace(t_ns=stamps, p=p, q=q, v=zeros, w=zeros), {})


def main() -> None:
    """Compile every kernel the commands run into numba's cache."""
    import importlib.util

    from mirrorkit.kernels import jit_cache as _jit_cache

    from .main import cli

    cold = _jit_cache.cold(_jit_cache.VERIFY + _jit_cache.UPSAMPLE)
    if cold:
        seconds = max(10, 10 * round(_jit_cache.estimate_s(cold) / 10))
        print(
            f"mirrorkit: compiling the numba kernels once (about {seconds} s) ...",
            file=sys.stderr,
            flush=True,
        )
    _jit_cache.ANNOUNCE = False  # the commands below say nothing of it again
    began = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="mirrorkit-warmup-") as tmp:
        d = Path(tmp)
        log = d / "hand.mcap"
        write_log(log)
        commands = [
            ["upsample", str(log), "-o", str(d / f"out{s}"), "--quiet"] for s in (".csv", ".npz", ".mcap")
        ]
        commands.append(
            [
                "verify-limits",
                str(log),
                "--quiet",
                "--report",
                str(d / "r.json"),
                "--joints-out",
                str(d / "j.csv"),
                "--place",
                "auto",
            ]
            + (["--plots", str(d / "figures")] if importlib.util.find_spec("matplotlib") else [])
        )
        for args in commands:
            try:
                cli.main(args, prog_name="mirrorkit", standalone_mode=False)
            except SystemExit as exc:  # verify-limits exits 1 when a check fails: fine here
                if exc.code not in (0, 1, None):
                    raise
    print(f"mirrorkit: compiled kernels ready in {time.perf_counter() - began:.1f} s", file=sys.stderr)


if __name__ == "__main__":
    main()
