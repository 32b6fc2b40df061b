"""Make the figures of docs/algorithm.md from the up-sampler itself, with matplotlib (the ``plots``
extra) in mirrorkit's figure style (``mirrorkit.reporting.plots``: Agg, deterministic SVG).

- ``docs/figures/comparison.svg`` — the paper's comparison (its Figs. 3–5) on a 25 Hz test signal,
  one row per method: ``filter`` (stage 2 on the raw signal), ``slerp`` (stage 1 only) and
  ``filtered-slerp``; left the four quaternion components against the raw targets, right the
  angular velocity against ω_max.
- ``docs/figures/tradeoff.svg`` — delay against smoothness (largest angular acceleration, RMS jerk)
  of the critically damped filter for natural frequencies a = √(K/τ) from 5 to 80 rad/s, on the
  project's reach-and-grasp hand motion (fixtures/motion.py) at 10, 30 and 100 Hz. The same numbers
  are printed as a Markdown table.

Run from the project root: ``make figures`` (or ``.venv/bin/python tools/plot_comparison.py``).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))
sys.path.insert(0, str(ROOT / "fixtures"))

from motion import reach_and_grasp  # noqa: E402  (fixtures/motion.py)
from reference_upsample import SOURCE, paper_signal  # noqa: E402  (tests/reference_upsample.py)

from mirrorkit.core.stream import PoseStream  # noqa: E402
from mirrorkit.reporting.plots import figure_style, svg_text  # noqa: E402
from mirrorkit.upsampling.params import UpsampleParams  # noqa: E402
from mirrorkit.upsampling.upsampler import upsample  # noqa: E402

FIGURES = ROOT / "docs" / "figures"
NATURAL_FREQUENCIES = (5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 40.0, 60.0, 80.0)
COMPONENTS = (("w", "#7f7f7f"), ("x", "#d62728"), ("y", "#2ca02c"), ("z", "#1f77b4"))
TITLES = {
    "filter": "filter: stage 2 on the raw 25 Hz signal (paper Fig. 3)",
    "slerp": "slerp: stage 1 only (paper Fig. 4)",
    "filtered-slerp": "filtered-slerp: both stages (paper Fig. 5)",
}


def comparison(path: Path) -> None:
    """The paper's Figs. 3–5: the three methods on one 25 Hz signal."""
    s = paper_signal(25.0, 4.0)
    w_max = UpsampleParams().omega_max_rad_s
    t_in = (s.t_ns - s.t_ns[0]) * 1e-9
    results = {m: upsample(s, UpsampleParams(method=m), keep_stage1=True) for m in TITLES}
    span = max((r.trajectory.t_ns[-1] - r.trajectory.t_ns[0]) * 1e-9 for r in results.values())
    with figure_style("comparison"):
        from matplotlib.figure import Figure

        fig = Figure(figsize=(11.0, 8.4), layout="constrained")
        axes = fig.subplots(3, 2, sharex=True)
        for row, (method, title) in enumerate(TITLES.items()):
            res = results[method]
            tr = res.trajectory
            assert tr.q_slerp is not None
            t = (tr.t_ns - tr.t_ns[0]) * 1e-9
            # The raw targets in the output's hemisphere, for a readable component plot.
            sign = np.sign(np.einsum("ij,j->i", s.q, tr.q[0]))[:, None]
            comp = axes[row, 0]
            comp.set_gid(f"axes-{method}-quaternion")
            comp.set_title(title)
            for k, (name, color) in enumerate(COMPONENTS):
                comp.plot(t, tr.q[:, k], color=color, linewidth=1.0, label=f"q_{name} output")
                comp.plot(t_in, (s.q * sign)[:, k], "o", color=color, markersize=2.2, alpha=0.7)
                if method == "filtered-slerp":
                    comp.plot(t, tr.q_slerp[:, k], color=color, linewidth=0.6, linestyle=(0, (3, 2)))
            comp.plot([], [], "o", color="black", markersize=2.2, label="raw targets (25 Hz)")
            if method == "filtered-slerp":
                comp.plot(
                    [], [], color="black", linewidth=0.6, linestyle=(0, (3, 2)), label="stage 1 (SLERP)"
                )
            comp.set_ylabel("quaternion")
            comp.set_ylim(-0.6, 1.05)
            speed = axes[row, 1]
            speed.set_gid(f"axes-{method}-omega")
            peak, accel = res.stats.max_omega_rad_s, res.stats.max_alpha_rad_s2
            speed.set_title(f"ω: max |ω| {peak:.2f} rad/s, max |Δω|/dt {accel:.0f} rad/s²")
            for k, (name, color) in enumerate(COMPONENTS[1:]):
                speed.plot(t, tr.w[:, k], color=color, linewidth=0.7, label=f"ω_{name} (world)")
            speed.plot(t, np.linalg.norm(tr.w, axis=1), color="black", linewidth=1.1, label="|ω|")
            speed.axhline(w_max, color="#7f7f7f", linestyle=(0, (6, 4)), label=f"ω_max {w_max:g} rad/s")
            speed.set_ylabel("ω [rad/s]")
        for ax, where in zip(axes[-1], ("left", "right"), strict=True):
            ax.set_xlabel("t [s]")
            ax.set_xlim(0.0, span)
            fig.legend(*ax.get_legend_handles_labels(), loc=f"outside lower {where}", ncol=4)
        path.write_text(svg_text(fig))


def tradeoff(path: Path) -> str:
    """Delay against smoothness for critically damped filters; returns the Markdown table."""
    rates = (10.0, 30.0, 100.0)
    colors = {10.0: "#1f77b4", 30.0: "black", 100.0: "#d62728"}
    table = {a: [f"{a:g}"] for a in NATURAL_FREQUENCIES}
    curves = {}
    for rate in rates:
        t_ns, p, q = reach_and_grasp(rate, noise=True)
        s = PoseStream.from_arrays(t_ns, p, q, SOURCE)
        rows = []
        for a in NATURAL_FREQUENCIES:
            res = upsample(s, UpsampleParams(K=a * a, tau=1.0, D=2.0 * a))
            jerks = np.diff(res.trajectory.w, n=2, axis=0) / 1e-3**2
            rows.append(
                (res.stats.delay_s, res.stats.max_alpha_rad_s2, float(np.sqrt(np.mean(jerks**2) * 3)))
            )
            table[a].append("{:.0f} ms, {:.1f}, {:.0f}".format(1e3 * rows[-1][0], *rows[-1][1:]))
        curves[rate] = [np.array(c) for c in zip(*rows, strict=True)]
    with figure_style("tradeoff"):
        from matplotlib.figure import Figure

        fig = Figure(figsize=(11.0, 3.6), layout="constrained")
        accel, jerk = fig.subplots(1, 2)
        accel.set_title("delay against smoothness (reach-and-grasp hand motion)")
        accel.set_ylabel("max |α| [rad/s²]")
        jerk.set_title("delay against jerk")
        jerk.set_ylabel("RMS angular jerk [rad/s³]")
        for rate in rates:
            d, al, jk = curves[rate]
            accel.plot(d, al, "o-", color=colors[rate], markersize=3, label=f"{rate:g} Hz input")
            jerk.plot(d, jk, "o-", color=colors[rate], markersize=3, label=f"{rate:g} Hz input")
            if rate == 30.0:
                for x, y, a in zip(d, al, NATURAL_FREQUENCIES, strict=True):
                    accel.annotate(
                        f"a={a:g}", (x, y), xytext=(4, 3), textcoords="offset points", fontsize=6.5
                    )
        for ax in (accel, jerk):
            ax.set_xlabel("delay [s]")
            ax.grid(True, color="#e5e5e5", linewidth=0.5)
            ax.legend(loc="upper right")
        path.write_text(svg_text(fig))
    head = "| a = √(K/τ) [rad/s] | " + " | ".join(f"{r:g} Hz: delay, max α [rad/s²], RMS jerk" for r in rates)
    return "\n".join(
        [
            head + " |",
            "|---:" * (len(rates) + 1) + "|",
            *("| " + " | ".join(r) + " |" for r in table.values()),
        ]
    )


def main() -> None:
    FIGURES.mkdir(parents=True, exist_ok=True)
    comparison(FIGURES / "comparison.svg")
    print(tradeoff(FIGURES / "tradeoff.svg"))
    print(f"wrote {FIGURES / 'comparison.svg'} and {FIGURES / 'tradeoff.svg'}")


if __name__ == "__main__":
    main()
