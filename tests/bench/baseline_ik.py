"""The previous IK on saved tool commands, in its own process: ``python baseline_ik.py IN.npz OUT.npz``
with ``PYTHONPATH`` at the baseline tree (``benchutil.baseline_tree``).

IN.npz holds, for each case i: ``robot_i`` (name), ``t_i`` (M,) [ns], ``p_i`` (M, 3) [m], ``w_i``
(M, 4) (w, x, y, z), ``q_init_i`` (n,) [rad] or empty (home), and ``repeat`` (how many timed solves).
OUT.npz: ``q_i`` (M, n) and ``seconds_i``, the best CPU time of a warm solve [s].
"""

from __future__ import annotations

import sys
import time

import numpy as np


def main(src: str, dst: str) -> None:
    import mirrorkit
    from mirrorkit.motion.ik import solve_ik
    from mirrorkit.robot.model import load_robot

    data = np.load(src)
    repeat = int(data["repeat"])
    robots: dict[str, object] = {}
    out: dict[str, np.ndarray] = {"mirrorkit_file": np.array(mirrorkit.__file__)}
    i = 0
    while f"t_{i}" in data:
        name = str(data[f"robot_{i}"])
        robot = robots.setdefault(name, load_robot(name))
        q_init = data[f"q_init_{i}"]
        args = (robot, data[f"t_{i}"], data[f"p_{i}"], data[f"w_{i}"])
        kwargs = {"q_init": q_init if q_init.size else None}
        jt = solve_ik(*args, **kwargs)  # type: ignore[arg-type]  # the first solve compiles or loads the kernels
        best = np.inf
        for _ in range(repeat):
            began = time.process_time()
            solve_ik(*args, **kwargs)  # type: ignore[arg-type]
            best = min(best, time.process_time() - began)
        out[f"q_{i}"] = jt.q
        out[f"seconds_{i}"] = np.array(best)
        i += 1
    np.savez(dst, **out)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
