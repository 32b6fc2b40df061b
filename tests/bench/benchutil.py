"""Helpers for the benchmarks: run them with ``make bench`` (``pytest -q -s tests/bench``), not part of
``make test``."""

from __future__ import annotations

import os
import subprocess
import time
from collections.abc import Callable
from pathlib import Path


def best_of(fn: Callable[[], object], repeat: int = 3) -> float:
    """Best wall-clock time of ``repeat`` calls [s]."""
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def report(name: str, **figures: float | str) -> None:
    """Print one benchmark line, easy to copy into docs/performance.md."""
    body = "  ".join(f"{k}={v:.4g}" if isinstance(v, float) else f"{k}={v}" for k, v in figures.items())
    print(f"\nBENCH {name}: {body}")


#: The code before the executable joint motion (issue 8): the side-by-side baseline.
BASELINE_COMMIT = "bb541e7"
ROOT = Path(__file__).resolve().parents[2]


def baseline_tree(commit: str = BASELINE_COMMIT) -> Path:
    """The library and CLI of ``commit``, extracted once (``git archive``) to ``out/baseline-<commit>``.

    Run it with ``PYTHONPATH=<that folder>`` (see :func:`baseline_env`): ``import mirrorkit`` then finds
    its ``mirrorkit/`` (for a commit before issue 20, a symlink ``mirrorkit/cli → ../cli`` gives
    ``mirrorkit.cli`` as setup.cfg's ``package_dir`` did then). Its numba kernels are cached in its
    own ``__pycache__`` folders.
    """
    tree = ROOT / "out" / f"baseline-{commit}"
    if not (tree / "mirrorkit" / "cli").exists():
        tree.mkdir(parents=True, exist_ok=True)
        # Before issue 20 the front end was a top-level cli/ folder; since, it is mirrorkit/cli/.
        top_cli = subprocess.run(["git", "-C", str(ROOT), "cat-file", "-e", f"{commit}:cli"]).returncode == 0
        paths = ["mirrorkit", "cli"] if top_cli else ["mirrorkit"]
        archive = subprocess.run(
            ["git", "-C", str(ROOT), "archive", commit, *paths], check=True, capture_output=True
        ).stdout
        subprocess.run(["tar", "-x", "-C", str(tree)], input=archive, check=True)
        if top_cli:
            (tree / "mirrorkit" / "cli").symlink_to(Path("..") / "cli")
    return tree


def baseline_env(tree: Path) -> dict[str, str]:
    """The environment that runs ``tree`` instead of the installed mirrorkit."""
    return {**os.environ, "PYTHONPATH": str(tree)}
