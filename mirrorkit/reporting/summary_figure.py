"""The figure of a verify-limits batch (``summary.svg``): one row per log, the worst margin of each
check, failing logs first (:func:`summary_figure`)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

from mirrorkit.reporting.plots import FAIL_COLOR, figure_style, svg_text

if TYPE_CHECKING:
    pass


FloatArray = npt.NDArray[np.float64]


#: The batch grid's text size [pt]; in the SVG a point is a pixel (72 per inch), at least 10 px.
SUMMARY_FONT_PT = 10.0


#: The grid's colours along the margin (the share of the limit left, clipped to [-1, 1]): dark red
#: at twice the limit and beyond, red beyond it, orange at it, yellow close to it, green far from it.
MARGIN_COLOURS = (
    (-1.0, "#67001f"),
    (-1e-3, "#d6604d"),
    (0.0, "#f4a05a"),
    (0.2, "#fee08b"),
    (1.0, "#1a9850"),
)


#: A margin below this (half a percent, which would print as 0) reads ``at limit``: 0 % would look
#: like room.
AT_LIMIT = 0.005


def _column_unit(c: dict[str, Any]) -> str:
    """The unit of a check's column in the grid: ``%`` of the limit left, or for the checks of a
    least value the distance above it in the check's own unit (``rad``, ``pp``)."""
    if c["kind"] != "min":
        return "%"
    unit = c["unit"].split()[0] if c["unit"] else ""
    return "pp" if unit == "%" else unit


def _cell_text(c: dict[str, Any]) -> str:
    """A check's worst margin in report.md's convention (the share of the limit left), in its
    column's unit: ``73``, ``at limit``, ``2.69×`` beyond the limit; for the checks of a least value
    the distance above it (``0.316``) or below it (``−0.02``)."""
    if c["value"] is None or c["limit"] is None or c["margin"] is None:
        return "—"
    if c["kind"] == "min":
        above = float(c["value"]) - float(c["limit"])
        return "at limit" if abs(c["margin"]) < AT_LIMIT else f"{above:+.3g}".replace("-", "−")
    margin = c["margin"]
    if not np.isfinite(float(c["value"])):
        return "rank lost"
    if margin < 0:
        return f"{1 - margin:.3g}×"
    return "at limit" if margin < AT_LIMIT else f"{100 * margin:.0f}"


def summary_order(reports: Sequence[dict[str, Any] | None], names: Sequence[str] | None = None) -> list[int]:
    """Indices of the reports, failing logs first (a log without a report, an error, among them),
    then each group by its worst margin (closest to or furthest beyond a limit first), then by name
    (``names``, else the report's file name)."""
    labels = _names(reports, names)

    def worst(r: dict[str, Any] | None) -> float:
        checks = r.get("checks", []) if r is not None else []
        return min((c["margin"] for c in checks if c.get("margin") is not None), default=np.inf)

    return sorted(
        range(len(reports)),
        key=lambda i: (bool((reports[i] or {}).get("passed")), worst(reports[i]), labels[i]),
    )


def _names(reports: Sequence[dict[str, Any] | None], names: Sequence[str] | None) -> list[str]:
    if names is not None:
        if len(names) != len(reports):
            raise ValueError(f"{len(names)} names for {len(reports)} reports")
        return list(names)
    if any(r is None for r in reports):
        raise ValueError("a log without a report needs its name in names")
    return [r["input"]["file"] for r in reports if r is not None]


def summary_figure(reports: Sequence[dict[str, Any] | None], names: Sequence[str] | None = None) -> str:
    """A grid of the batch: one row per log (failing first), one column per check, each cell the
    check's worst margin (red beyond the limit, yellow close to it, green far from it).

    Args:
        reports: The logs' reports (``report.build_report``), in any order; None for a log that
            gave an error instead (its row is labelled ``error`` and has no cells).
        names: The row labels, one per report (a batch gives the logs' keys); default the
            reports' file names.

    Returns:
        SVG text.
    """
    order = summary_order(reports, names)
    labels = _names(reports, names)
    checks_of: list[list[dict[str, Any]]] = [r.get("checks", []) if r is not None else [] for r in reports]
    first = {c["id"]: c for checks in checks_of for c in reversed(checks)}
    ids = list(dict.fromkeys(c["id"] for checks in checks_of for c in checks))
    columns = [f"{i} ({_column_unit(first[i])})" for i in ids]
    pt = SUMMARY_FONT_PT
    char_in = 0.58 * pt / 72  # the width of a character of the labels [in]
    with figure_style("summary"):
        # the plots extra: imported when the figure is drawn
        from matplotlib.colors import LinearSegmentedColormap, Normalize
        from matplotlib.figure import Figure

        n_rows, n_cols = max(len(order), 1), max(len(ids), 1)
        cell_w, cell_h = 0.8, 0.32
        longest = max((len(name) for name in labels), default=0) + len("  error")
        # The column names run up to the right at 45° from their column's middle: room for them.
        tallest = 0.71 * char_in * max((len(c) for c in columns), default=0)
        left, top, key_h = max(2.4, 0.3 + char_in * longest), 0.7 + tallest, 1.25
        right = max(0.4, tallest - cell_w / 2 + 0.2)
        width, height = left + n_cols * cell_w + right, top + n_rows * cell_h + key_h
        fig = Figure(figsize=(width, height))
        ax = fig.add_axes((left / width, key_h / height, n_cols * cell_w / width, n_rows * cell_h / height))
        ax.set_gid("axes-summary")
        ax.set_facecolor("#e5e5e5")  # a check without a limit (informational): no colour
        margins = np.full((n_rows, n_cols), np.nan)
        for row, i in enumerate(order):
            for c in checks_of[i]:
                if c.get("margin") is not None and c["limit"] is not None:
                    margins[row, ids.index(c["id"])] = np.clip(c["margin"], -1.0, 1.0)
        norm = Normalize(vmin=-1.0, vmax=1.0)
        cmap = LinearSegmentedColormap.from_list(
            "mirrorkit-margin", [((x + 1.0) / 2.0, colour) for x, colour in MARGIN_COLOURS]
        )
        mesh = ax.pcolormesh(
            np.ma.masked_invalid(margins), cmap=cmap, norm=norm, edgecolors="white", linewidth=0.8
        )
        for row, i in enumerate(order):
            for c in checks_of[i]:
                col = ids.index(c["id"])
                dark = np.isfinite(margins[row, col]) and margins[row, col] < -0.5
                ax.text(
                    col + 0.5,
                    row + 0.5,
                    _cell_text(c),
                    ha="center",
                    va="center",
                    fontsize=pt,
                    color="white" if dark else "black",
                    fontweight="normal" if c["passed"] else "bold",
                    gid=f"cell-{row}-{c['id']}",
                )
        ax.set_xlim(0, n_cols)
        ax.set_ylim(n_rows, 0)
        ax.xaxis.tick_top()
        ax.set_xticks(np.arange(n_cols) + 0.5, columns, rotation=45, ha="left", fontsize=pt)
        ticks = [f"{labels[i]}  {_verdict(reports[i])}" for i in order]
        ax.set_yticks(np.arange(n_rows) + 0.5, ticks or [""], fontsize=pt)
        for tick, i in zip(ax.get_yticklabels(), order, strict=False):
            if not (reports[i] or {}).get("passed"):
                tick.set_color(FAIL_COLOR)
        ax.tick_params(length=0)
        for side in ax.spines.values():
            side.set_visible(False)
        # The colour key, under the grid.
        key_w = min(6.0, width - 0.6)
        cax = fig.add_axes((0.3 / width, 0.55 / height, key_w / width, 0.18 / height))
        cax.set_gid("axes-summary-key")
        bar = fig.colorbar(mesh, cax=cax, orientation="horizontal")
        bar.set_ticks([-1.0, -0.5, 0.0, 0.5, 1.0])
        bar.set_ticklabels(["≥2×", "1.5×", "at limit", "50 % left", "100 % left"], fontsize=pt)
        bar.outline.set_visible(False)
        cax.set_title(
            "margin: the share of the limit left (%; the report's margin), × the limit beyond it; "
            "rad, pp: above the minimum",
            fontsize=pt,
            loc="left",
        )
        fig.suptitle(
            f"Worst margin per check, {len(reports)} logs, failing first (bold: failing)",
            x=0.1 / width,
            y=1.0 - 0.1 / height,
            ha="left",
            va="top",
            fontsize=pt + 1,
            fontweight="bold",
        )
        return svg_text(fig)


def _verdict(report: dict[str, Any] | None) -> str:
    if report is None:
        return "error"
    return "pass" if report.get("passed") else "FAIL"
