"""Figures of a verification (``verify-limits --plots``, ``--html``) and of a batch summary, as SVG
text drawn with matplotlib (the ``plots`` extra, imported when first needed, Agg backend only).

- :func:`verify_figures`: six figures of one run (docs/report.md): the Cartesian speeds, the joint
  positions, velocities, accelerations and torques against their limits, and the pose errors
  against their thresholds. Every time axis shades the intervals in which a check fails; a strip
  on top of each figure names the check and the cause of each (:mod:`mirrorkit.verification.attribution`), and
  the joint a cause names is shaded darker in the per-joint figures.
- :func:`summary_figure`: one row per log, the worst margin of each check, failing logs first.
- :func:`envelope`: a long signal reduced to the minimum and maximum of each pixel column, in time
  order, so that a 1 ms spike in a 20-minute log is still drawn at its height.

Deterministic: the same run gives the same bytes (a fixed ``svg.hashsalt`` per figure, no date,
text kept as text rather than glyph outlines, a fixed layout).
"""

from __future__ import annotations

import importlib.util
import io
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from mirrorkit.core.errors import UsageError
from mirrorkit.reporting.spans import Span, failing_spans
from mirrorkit.verification import series

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from matplotlib.figure import Figure as MplFigure

    from mirrorkit.config import CheckParams
    from mirrorkit.results import VerifyRun, VerifySummary
    from mirrorkit.robot.model import Robot
    from mirrorkit.verification.series import Figured

FloatArray = npt.NDArray[np.float64]

#: How to install what the figures need.
PIP_COMMAND = "pip install 'mirrorkit[plots]'"
#: Columns of the min/max envelope over a figure's width (about two per point of the time axis).
ENVELOPE_COLUMNS = series.ENVELOPE_COLUMNS
#: The figures of a run: file name (in the ``--plots`` folder) and caption, in the report's order.
FIGURES = (
    ("cartesian.svg", "Cartesian speeds of the command against their limits"),
    ("joint_position.svg", "Joint positions within their limits"),
    ("joint_velocity.svg", "Joint velocities, executed and demanded, against their limits"),
    ("joint_acceleration.svg", "Joint accelerations, executed and demanded, against their limits"),
    ("joint_torque.svg", "Joint torques against the effort limits"),
    ("pose_error.svg", "Tracking error and IK residual against their thresholds"),
)

WIDTH_IN = 9.0
LEFT_IN, RIGHT_IN, TOP_IN, BOTTOM_IN = 0.85, 0.2, 0.45, 0.5
TITLE_IN = 0.22  # room above each axis for its title
STRIP_ROW_IN = 0.24
FAIL_COLOR = "#d62728"
LIMIT_COLOR = "#7f7f7f"
GRID_COLOR = "#e5e5e5"
DEMAND_COLOR = "#ff7f0e"
EXECUTED_COLOR = "#1f77b4"
RC: dict[str, Any] = {
    "svg.fonttype": "none",
    "font.family": "DejaVu Sans",
    "font.size": 7.5,
    "axes.titlesize": 8.0,
    "axes.titlelocation": "left",
    "axes.titley": 1.0,  # a fixed title position: no search for overlapping ticks
    "axes.titlepad": 3.0,
    "axes.linewidth": 0.6,
    "lines.linewidth": 0.8,
    "xtick.labelsize": 7.0,
    "ytick.labelsize": 7.0,
    "legend.fontsize": 6.5,
    "legend.frameon": False,
    "path.simplify": True,
}


def available() -> bool:
    """matplotlib is installed."""
    return importlib.util.find_spec("matplotlib") is not None


def require(option: str) -> None:
    """Stop before any work when the figures cannot be drawn.

    Raises:
        UsageError: matplotlib is not installed (exit 2), naming the option and the pip command.
    """
    if not available():
        raise UsageError(
            f"{option} needs matplotlib, which is not installed", hint=f"install it with: {PIP_COMMAND}"
        )


# ---------------------------------------------------------------------------------------------
# Signals


def envelope(t: FloatArray, y: FloatArray, columns: int = ENVELOPE_COLUMNS) -> tuple[FloatArray, FloatArray]:
    """The minimum and the maximum of each of ``columns`` blocks of samples, in time order.

    Drawn as one line, this covers every value a column of pixels would show: no peak is lost to
    decimation. NaN samples are ignored; a block of NaN only stays NaN (a break in the line).

    Args:
        t: (M,) sample times [s].
        y: (M,) or (M, n) values.
        columns: Number of blocks; signals of at most ``2 * columns`` samples are returned as they are.

    Returns:
        Times and values, (2B,) or (2B, n) for B blocks (times per column when y is 2-D).
    """
    m = t.shape[0]
    if m <= 2 * columns:
        return (t, y) if y.ndim == 1 else (np.repeat(t[:, None], y.shape[1], axis=1), y)
    whole = series.EnvelopeStream(m, columns)  # the streamed run's envelope, in one piece
    whole.add(t, y.reshape(m, -1))
    times, values = whole.result()
    return (times[:, 0], values[:, 0]) if y.ndim == 1 else (times, values)


# ---------------------------------------------------------------------------------------------
# Drawing


@contextmanager
def figure_style(salt: str) -> Iterator[Any]:
    """matplotlib, on Agg, with the project's style and a fixed SVG hash salt (one per figure, so
    that the ids of figures inlined in one page differ)."""
    import matplotlib

    matplotlib.use("Agg")
    settings: Any = {**RC, "svg.hashsalt": f"mirrorkit-{salt}"}
    with matplotlib.rc_context(settings):
        yield matplotlib


def svg_text(fig: MplFigure) -> str:
    """The figure as SVG text, without a date (the same figure gives the same bytes)."""
    buf = io.StringIO()
    fig.savefig(buf, format="svg", metadata={"Date": None})
    return buf.getvalue()


@dataclass
class _Row:
    """One time axis: its id, title, y label, and a function that draws into it."""

    gid: str
    title: str
    ylabel: str
    height_in: float
    draw: Any
    joint: str | None = None


class _Canvas:
    """A figure laid out for a column of time axes under the strip of failing intervals, reused
    for every figure of that layout (the four per-joint figures): making axes and their ticks is
    most of matplotlib's time, so each figure adds its artists, is saved, and takes them away."""

    def __init__(self, sig: _Signals, heights: tuple[float, ...]) -> None:
        from matplotlib.figure import Figure
        from matplotlib.ticker import FixedLocator, MaxNLocator, NullLocator

        spans = sig.spans
        strip_checks = list(dict.fromkeys(s.check for s in spans))
        strip_in = STRIP_ROW_IN * len(strip_checks) + TITLE_IN if spans else 0.0
        self.height = height = TOP_IN + BOTTOM_IN + strip_in + sum(h + TITLE_IN for h in heights)
        self.fig = fig = Figure(figsize=(WIDTH_IN, height))
        duration = sig.figured.duration_s if sig.figured.samples else 1.0
        self.xlim = xlim = (0.0, duration or 1.0)
        width = 1.0 - (LEFT_IN + RIGHT_IN) / WIDTH_IN
        top = height - TOP_IN
        # One set of time ticks: labelled on the last axis, a light vertical grid on the others
        # (cheaper than ticks on every axis).
        t_ticks = [x for x in MaxNLocator(nbins=10).tick_values(*xlim) if xlim[0] <= x <= xlim[1]]
        self.axes: list[Axes] = []
        for k, h in enumerate(((STRIP_ROW_IN * len(strip_checks),) if spans else ()) + heights):
            top -= TITLE_IN
            ax = fig.add_axes((LEFT_IN / WIDTH_IN, (top - h) / height, width, h / height))
            top -= h
            ax.set_xlim(*xlim)
            ax.xaxis.set_major_locator(NullLocator())
            if spans and k == 0:
                ax.set_gid("strip")
                _strip(ax, spans, strip_checks, xlim)
            else:
                ax.yaxis.set_label_coords(-0.06, 0.5)  # fixed: no measuring of the tick labels
                ax.yaxis.set_major_locator(MaxNLocator(nbins=3))
                ax.yaxis.grid(True, color=GRID_COLOR, linewidth=0.5)
                ax.vlines(t_ticks, 0, 1, transform=ax.get_xaxis_transform(), color=GRID_COLOR, linewidth=0.5)
                self.axes.append(ax)
        self.axes[-1].xaxis.set_major_locator(FixedLocator(t_ticks))
        self.axes[-1].set_xlabel("t [s] from the first command sample")

    def render(self, sig: _Signals, name: str, title: str, rows: list[_Row], limit_word: str | None) -> str:
        """Draw ``rows`` into the axes, return the SVG and leave the canvas as it was."""
        fig = self.fig
        heading = fig.suptitle(
            f"{title} — {sig.report['input']['file']}",
            x=LEFT_IN / WIDTH_IN,
            y=1.0 - 0.12 / self.height,
            ha="left",
            va="top",
            fontsize=9,
            fontweight="bold",
        )
        min_width = (self.xlim[1] - self.xlim[0]) / ENVELOPE_COLUMNS
        kept = [(len(ax.lines), len(ax.collections), len(ax.texts), len(ax.patches)) for ax in self.axes]
        for ax, row in zip(self.axes, rows, strict=True):
            ax.set_yscale("linear")
            ax.set_gid(f"axes-{row.gid}")
            ax.patch.set_gid(f"axes-{row.gid}-frame")
            ax.set_title(row.title)
            ax.set_ylabel(row.ylabel)
            row.draw(ax)
            _shade(ax, row, sig.spans, min_width, limit_word)
        with figure_style(name):
            svg = svg_text(fig)
        for ax, (n_lines, n_coll, n_texts, n_patches) in zip(self.axes, kept, strict=True):
            for group, n in (
                (ax.lines, n_lines),
                (ax.collections, n_coll),
                (ax.texts, n_texts),
                (ax.patches, n_patches),
            ):
                for artist in list(group)[n:]:
                    artist.remove()
            if ax.legend_ is not None:
                ax.legend_.remove()
        heading.set_text("")
        return svg


def _time_figure(sig: _Signals, name: str, title: str, rows: list[_Row], limit_word: str | None) -> str:
    """A column of time axes sharing t, under a strip of the failing intervals (see :class:`_Canvas`)."""
    heights = tuple(r.height_in for r in rows)
    with figure_style(name):
        if heights not in sig.canvases:
            sig.canvases[heights] = _Canvas(sig, heights)
        return sig.canvases[heights].render(sig, name, title, rows, limit_word)


def _shade(ax: Axes, row: _Row, spans: Sequence[Span], min_width: float, limit_word: str | None) -> None:
    """The failing intervals over a time axis: one collection per check (SVG group
    ``fail-<check>-<row>``, one rectangle per interval in time order); darker where the cause is
    this row's joint held at the figure's limit, with the limit named."""
    from matplotlib.collections import PolyCollection

    blend = ax.get_xaxis_transform()  # x in data [s], y in axes fractions
    for check in dict.fromkeys(s.check for s in spans):
        mine = [s for s in spans if s.check == check]
        boxes, alphas = [], []
        for s in mine:
            a, b = s.start_s, max(s.end_s, s.start_s + min_width)
            boxes.append([(a, 0.0), (b, 0.0), (b, 1.0), (a, 1.0)])
            held = row.joint is not None and s.joint_limit(row.joint) in _related(limit_word)
            alphas.append(0.32 if held else 0.1)
            if held:
                ax.text(
                    a,
                    0.97,
                    f" {s.joint_limit(row.joint or '')} limit",
                    transform=blend,
                    va="top",
                    fontsize=6.5,
                    color=FAIL_COLOR,
                    clip_on=True,
                )
        shade = PolyCollection(
            boxes, transform=blend, facecolors=FAIL_COLOR, alpha=None, linewidths=0, zorder=0
        )
        shade.set_alpha(alphas)
        shade.set_gid(f"fail-{check}-{row.gid}")
        ax.add_collection(shade, autolim=False)


def _related(limit_word: str | None) -> tuple[str, ...]:
    """The joint limits whose holding a figure shows (acceleration shows jerk as well)."""
    if limit_word is None:
        return ()
    return {"acceleration": ("acceleration", "jerk"), "torque": ("torque", "torque rate")}.get(
        limit_word, (limit_word,)
    )


def _strip(ax: Axes, spans: Sequence[Span], rows: list[str], xlim: tuple[float, float]) -> None:
    """The failing intervals as bars, one row per failing check, each labelled with its first cause
    where the label does not run into the one before it."""
    ax.set_title("failing checks: when, and what bounded the arm", color=FAIL_COLOR)
    ax.set_ylim(len(rows) - 0.5, -0.5)
    ax.set_yticks(range(len(rows)), rows)
    ax.tick_params(axis="y", length=0)
    min_width = (xlim[1] - xlim[0]) / ENVELOPE_COLUMNS
    # A label's width in data units: about 0.55 em per character of 6.5 pt over the axis' points.
    axis_pt = (WIDTH_IN - LEFT_IN - RIGHT_IN) * 72.0
    per_char = 0.55 * 6.5 / axis_pt * (xlim[1] - xlim[0])
    # (span, start, width [s]) of every interval
    bars = [(s, s.start_s, max(s.end_s - s.start_s, min_width)) for s in spans]
    taken: dict[str, list[tuple[float, float]]] = {r: [] for r in rows}
    for s, x, w in bars:
        ax.broken_barh(
            [(x, w)],
            (rows.index(s.check) - 0.35, 0.7),
            color=FAIL_COLOR,
            alpha=0.75,
            gid=f"strip-{s.check}-{s.index}",
        )
        taken[s.check].append((x, x + w))
    # Labels, longest interval first: inside the bar where it fits, else after it, else before it,
    # and only where they cover neither another bar nor another label of the row.
    for s, x, w in sorted(bars, key=lambda b: (-b[2], b[1])):
        text = f"{s.start_s:.2f}–{s.end_s:.2f} s: {s.label}"
        need = per_char * (len(text) + 2)
        others = [iv for iv in taken[s.check] if iv != (x, x + w)]
        for lo, ha, color in ((x, "left", "white"), (x + w, "left", "#333333"), (x, "right", "#333333")):
            box = (lo, lo + need) if ha == "left" else (lo - need, lo)
            inside = color == "white"
            fits = box[1] <= x + w if inside else xlim[0] <= box[0] and box[1] <= xlim[1]
            if fits and not any(box[0] < b and a < box[1] for a, b in others):
                ax.text(lo, rows.index(s.check), f" {text} ", va="center", ha=ha, fontsize=6.5, color=color)
                taken[s.check].append(box)
                break


@dataclass(frozen=True)
class _Envelope:
    """The :func:`envelope` of a (M,) or (M, n) signal, made once and drawn column by column; its
    extremes are the signal's own (an envelope keeps every minimum and maximum)."""

    t: FloatArray
    y: FloatArray

    def plot(self, ax: Axes, j: int = 0, **style: Any) -> None:
        ax.plot(self.t[:, j], self.y[:, j], **style)

    def peak(self, j: int = 0) -> float:
        """max |y| of column j (NaN ignored; 0 without samples)."""
        column = np.abs(self.y[:, j])
        return float(np.nanmax(column)) if np.isfinite(column).any() else 0.0

    def range(self, j: int = 0) -> tuple[float, float]:
        return float(np.nanmin(self.y[:, j])), float(np.nanmax(self.y[:, j]))


def _hlines(ax: Axes, levels: Sequence[float], label: str, color: str = LIMIT_COLOR) -> None:
    for k, level in enumerate(levels):
        ax.axhline(level, color=color, linestyle=(0, (5, 3)), linewidth=0.8, label=label if k == 0 else None)


def _cartesian(sig: _Signals) -> str:
    rows = []
    for cid, signal, unit, sym in (
        ("cartesian_angular_velocity", "angular_speed", "rad/s", "|ω|"),
        ("cartesian_linear_velocity", "linear_speed", "m/s", "|v|"),
    ):
        c = sig.check(cid)
        speed = sig.envelope(signal)

        def draw(ax: Axes, speed: _Envelope = speed, c: dict[str, Any] = c, sym: str = sym) -> None:
            speed.plot(ax, color=EXECUTED_COLOR, label=sym)
            if c["limit"] is not None:
                _hlines(ax, [c["limit"]], f"limit {c['limit']:g} {c['unit']}")
            ax.set_ylim(0.0, 1.1 * max(speed.peak(), c["limit"] or 0.0) or 1.0)
            ax.legend(loc="upper right", ncol=2)

        worst = f"max {c['value']:.3g} {unit}" if c["value"] is not None else "no samples"
        rows.append(_Row(cid, f"{sym} of the tool ({worst})", f"{sym} [{unit}]", 1.6, draw))
    return _time_figure(sig, "cartesian", FIGURES[0][1], rows, None)


def _joint_rows(sig: _Signals, draw_joint: Any, unit: str, title: Any) -> list[_Row]:
    names = sig.robot.joint_names
    return [
        _Row(
            f"{name}",
            title(j, name),
            f"[{unit}]",
            0.85,
            (lambda ax, j=j: draw_joint(ax, j)),
            joint=name,
        )
        for j, name in enumerate(names)
    ]


def _joint_position(sig: _Signals) -> str:
    lim = sig.robot.limits
    q = sig.envelope("q")
    margin = sig.check("joint_position")["limit"] or 0.0

    continuous = [name in sig.robot.continuous_joints for name in sig.robot.joint_names]

    def draw(ax: Axes, j: int) -> None:
        if continuous[j]:  # no limit a hand reaches (±100 turns): the axis is the motion's
            q_lo, q_hi = q.range(j)
            q.plot(ax, j, color=EXECUTED_COLOR)
            ax.set_ylim(q_lo - max(0.08 * (q_hi - q_lo), 0.05), q_hi + max(0.08 * (q_hi - q_lo), 0.05))
            return
        lo, hi = float(lim.q_min[j]), float(lim.q_max[j])
        pad = 0.08 * (hi - lo)
        ax.axhspan(lo - pad, lo + margin, color=LIMIT_COLOR, alpha=0.25, linewidth=0)
        ax.axhspan(hi - margin, hi + pad, color=LIMIT_COLOR, alpha=0.25, linewidth=0)
        _hlines(ax, [lo, hi], "limits")
        q.plot(ax, j, color=EXECUTED_COLOR)
        ax.set_ylim(lo - pad, hi + pad)

    def title(j: int, name: str) -> str:
        lo, hi = float(lim.q_min[j]), float(lim.q_max[j])
        q_lo, q_hi = q.range(j)
        if continuous[j]:
            return f"{name}: continuous, {q_lo:.3g} … {q_hi:.3g} rad (no position limit)"
        dist = min(q_lo - lo, hi - q_hi)
        return f"{name}: range {lo:.3g} … {hi:.3g} rad, closest {dist:.3g} rad from a limit"

    return _time_figure(
        sig, "joint_position", FIGURES[1][1], _joint_rows(sig, draw, "rad", title), "position"
    )


def _joint_motion(sig: _Signals, which: str) -> str:
    lim = sig.robot.limits
    limits: FloatArray | None
    if which == "velocity":
        done, wanted, limits, unit = "dq", "dq_demand", lim.dq_max, "rad/s"
        name, caption = "joint_velocity", FIGURES[2][1]
    else:
        done, wanted, limits, unit = "ddq", "ddq_demand", lim.ddq_max, "rad/s²"
        name, caption = "joint_acceleration", FIGURES[3][1]
    # The demand counts where the target is within reach and not singular (as in the report).
    demanded = sig.envelope(wanted)
    executed = sig.envelope(done)
    demand = {d["joint"]: d for d in (sig.check(name).get("details") or {}).get("demand") or []}

    def draw(ax: Axes, j: int) -> None:
        top = executed.peak(j)
        if limits is not None:
            top = max(top, float(limits[j]), min(demanded.peak(j), 3.0 * float(limits[j])))
        edge = 1.1 * top or 1.0
        # A demand beyond the axis (more than 3x the limit) is drawn along its edge, and said so.
        ax.plot(
            demanded.t[:, j],
            np.clip(demanded.y[:, j], -edge, edge),
            color=DEMAND_COLOR,
            linewidth=0.7,
            label="demanded",
            gid=f"demanded-{j}",
        )
        if demanded.peak(j) > edge:
            ax.text(
                0.005,
                0.04,
                f"demanded beyond the axis, up to {demanded.peak(j):.3g} {unit}",
                transform=ax.transAxes,
                fontsize=6.5,
                color=DEMAND_COLOR,
            )
        executed.plot(ax, j, color=EXECUTED_COLOR, label="executed")
        if limits is not None:
            _hlines(ax, [-limits[j], limits[j]], f"limit ±{limits[j]:g} {unit}")
        ax.set_ylim(-edge, edge)
        if j == 0:
            ax.legend(loc="upper right", ncol=3)

    def title(j: int, joint: str) -> str:
        d = demand.get(joint)
        text = f"{joint}: executed peak {executed.peak(j):.3g} {unit}"
        if d is not None:
            text += f", demand peak {d['peak']:.3g} {unit} = {d['ratio']:.2f}× the limit"
        return text

    return _time_figure(sig, name, caption, _joint_rows(sig, draw, unit, title), which)


def _joint_torque(sig: _Signals) -> str:
    tau = sig.envelope("tau")
    tau_max = sig.robot.limits.tau_max

    def draw(ax: Axes, j: int) -> None:
        tau.plot(ax, j, color=EXECUTED_COLOR)
        _hlines(ax, [-tau_max[j], tau_max[j]], "effort limit")
        ax.set_ylim(-1.1 * tau_max[j], 1.1 * tau_max[j])

    def title(j: int, name: str) -> str:
        peak = tau.peak(j)
        return f"{name}: peak {peak:.3g} N·m = {100 * peak / tau_max[j]:.0f} % of ±{tau_max[j]:g} N·m"

    return _time_figure(sig, "joint_torque", FIGURES[4][1], _joint_rows(sig, draw, "N·m", title), "torque")


def _pose_error(sig: _Signals) -> str:
    from matplotlib.ticker import FuncFormatter

    c = sig.thresholds
    rows = []
    for gid, label, unit, ik, tr, ik_lim, tr_lim in (
        (
            "position_error",
            "position error",
            "mm",
            "residual_mm",
            "tracking_mm",
            c.ik_residual_mm,
            c.tracking_error_mm,
        ),
        (
            "orientation_error",
            "orientation error",
            "deg",
            "residual_deg",
            "tracking_deg",
            c.ik_residual_deg,
            c.tracking_error_deg,
        ),
    ):
        ik_env, tr_env = sig.envelope(ik), sig.envelope(tr)

        def draw(
            ax: Axes,
            ik: _Envelope = ik_env,
            tr: _Envelope = tr_env,
            ik_lim: float = ik_lim,
            tr_lim: float = tr_lim,
            unit: str = unit,
        ) -> None:
            tr.plot(ax, color="#2ca02c", label="tracking error (simulated arm)")
            ik.plot(ax, color=EXECUTED_COLOR, label="IK residual")
            _hlines(ax, [tr_lim], f"tracking threshold {tr_lim:g} {unit}", color="#2ca02c")
            _hlines(ax, [ik_lim], f"IK threshold {ik_lim:g} {unit}", color=EXECUTED_COLOR)
            top = max(ik.peak(), tr.peak())
            if top > 20.0 * max(ik_lim, tr_lim):
                # Errors far beyond the thresholds: a symmetric log scale keeps both readable.
                ax.set_yscale("symlog", linthresh=min(ik_lim, tr_lim))
                ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
            ax.set_ylim(0.0, 1.15 * max(top, ik_lim, tr_lim))
            ax.legend(loc="upper right", ncol=2)

        worst = f"IK residual max {ik_env.peak():.3g} {unit}, tracking error max {tr_env.peak():.3g} {unit}"
        rows.append(_Row(gid, f"{label} ({worst})", f"[{unit}]", 1.6, draw))
    return _time_figure(sig, "pose_error", FIGURES[5][1], rows, None)


def verify_figures(run: VerifyRun | VerifySummary, report: dict[str, Any]) -> list[tuple[str, str, str]]:
    """The figures of a run, as (file name, caption, SVG text), in :data:`FIGURES` order.

    Args:
        run: A run that kept its figures' signals (``pipeline.verify``, or
            ``pipeline.verify_streamed(figures=True)``: the same bytes).
        report: ``report.build_report(run)`` (limits, verdicts, failing intervals and their causes).
    """
    if run.figured is None:
        raise ValueError("verify_figures: the run kept no figures (verify_streamed(..., figures=True))")
    sig = _Signals(
        run.robot, run.config.checks, run.figured, report, failing_spans(run.figured, run.robot, report)
    )
    svgs = (
        _cartesian(sig),
        _joint_position(sig),
        _joint_motion(sig, "velocity"),
        _joint_motion(sig, "acceleration"),
        _joint_torque(sig),
        _pose_error(sig),
    )
    return [(name, caption, svg) for (name, caption), svg in zip(FIGURES, svgs, strict=True)]


# ---------------------------------------------------------------------------------------------
# The batch


@dataclass(frozen=True)
class _Signals:
    """What the figures draw, from a run: the arm, the check thresholds, the signals kept
    (:class:`~mirrorkit.verification.series.Figured`), the report and the failing spans."""

    robot: Robot
    thresholds: CheckParams
    figured: Figured
    report: dict[str, Any]
    spans: tuple[Span, ...]
    canvases: dict[tuple[float, ...], _Canvas] = field(default_factory=dict)

    def envelope(self, name: str) -> _Envelope:
        return _Envelope(*self.figured.envelopes[name])

    def check(self, check_id: str) -> dict[str, Any]:
        return next(c for c in self.report["checks"] if c["id"] == check_id)
