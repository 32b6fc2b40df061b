"""Figures (``--plots``, ``--html``, the batch summary grid): every SVG parsed, its axes titles and
shaded failing intervals found where the report puts them, the bytes the same run after run, the
min/max envelope checked against an obvious loop."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import FIXTURES

from mirrorkit.cli.main import cli
from mirrorkit.core import quat
from mirrorkit.io.outputs import write_trajectory
from mirrorkit.reporting import plots, summary_figure
from mirrorkit.reporting import spans as spans_module
from mirrorkit.robot.model import load_robot

SVG = "{http://www.w3.org/2000/svg}"
XHTML = "{http://www.w3.org/1999/xhtml}"
DT = 1e-3


# ---------------------------------------------------------------------------------------------
# The envelope


def _envelope_by_loop(t: np.ndarray, y: np.ndarray, columns: int) -> tuple[np.ndarray, np.ndarray]:
    """The obvious version: block by block, the minimum and the maximum, the earlier one first."""
    k = -(-t.size // columns)
    ts, ys = [], []
    for a in range(0, t.size, k):
        block = y[a : a + k]
        lo, hi = int(np.nanargmin(block)), int(np.nanargmax(block))
        for i in sorted((lo, hi)):
            ts.append(t[a + i])
            ys.append(block[i])
    return np.array(ts), np.array(ys)


def test_envelope_matches_the_loop_and_keeps_a_1_ms_spike_of_20_minutes() -> None:
    rng = np.random.default_rng(3)
    n = 20 * 60 * 1000 + 7  # 20 minutes at 1 kHz, not a multiple of the columns
    t = np.arange(n) * DT
    y = np.cumsum(rng.normal(size=n)) * 1e-3
    spike = 654_321
    y[spike] = 50.0  # one sample, 1 ms
    et, ey = plots.envelope(t, y, columns=1200)
    assert ey.size <= 2 * 1200 + 2
    assert ey.max() == 50.0 and et[np.argmax(ey)] == t[spike]
    lt, ly = _envelope_by_loop(t, y, 1200)
    np.testing.assert_array_equal(et, lt)
    np.testing.assert_array_equal(ey, ly)
    # Per joint (2-D) the same as each column alone; NaN ignored, short signals as they are.
    y2 = np.column_stack([y, -y])
    y2[1000:1500, 1] = np.nan
    t2, v2 = plots.envelope(t, y2, columns=1200)
    for j in range(2):
        rt, rv = _envelope_by_loop(t, y2[:, j], 1200)
        np.testing.assert_array_equal(t2[:, j], rt)
        np.testing.assert_array_equal(v2[:, j], rv)
    short = np.arange(100.0)
    assert plots.envelope(short, short, columns=1200)[1] is short


# ---------------------------------------------------------------------------------------------
# A failing command: a wrist turn faster than joint 7 can follow (as in test_verify)


def _command(path: Path, p: np.ndarray, q: np.ndarray) -> Path:
    n = p.shape[0]
    v = np.vstack([np.zeros((1, 3)), np.diff(p, axis=0) / DT])
    rel = quat.multiply(q[1:], quat.conjugate(q[:-1]))
    rel[rel[:, 0] < 0] *= -1
    angle = 2 * np.arctan2(np.linalg.norm(rel[:, 1:], axis=1), rel[:, 0])
    axis = rel[:, 1:] / np.maximum(np.linalg.norm(rel[:, 1:], axis=1), 1e-300)[:, None]
    w = np.vstack([np.zeros((1, 3)), axis * (angle / DT)[:, None]])
    traj = SimpleNamespace(t_ns=np.arange(n, dtype=np.int64) * 1_000_000, p=p, q=q, v=v, w=w)
    write_trajectory(path, traj, {})
    return path


@pytest.fixture(scope="module")
def failing(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("plots")
    panda = load_robot("panda")
    p0, q0 = panda.home_pose()
    t = np.arange(1500) * DT
    angle = 1.2 * (1 - np.cos(2 * np.pi * np.minimum(t, 1.0))) / 2  # peak 3.77 rad/s about the tool z
    r0 = quat.normalize(q0)
    tool_z = quat.multiply(quat.multiply(r0, np.array([0.0, 0, 0, 1])), quat.conjugate(r0))[1:]
    turn = np.column_stack([np.cos(angle / 2), np.sin(angle / 2)[:, None] * tool_z[None, :]])
    cmd = _command(d / "fast.csv", np.tile(p0, (t.size, 1)), quat.multiply(turn, np.tile(q0, (t.size, 1))))
    args = [
        "verify-limits",
        str(cmd),
        "--omega-max",
        "5",
        "--set",
        "upsample.alpha_max_rad_s2=50",
        "--quiet",
        "--no-advice",
    ]
    out = {"cmd": cmd, "dir": d, "args": args}  # type: ignore[dict-item]
    outputs = {"--report": "r.json", "--markdown": "r.md", "--plots": "figures", "--html": "r.html"}
    result = CliRunner().invoke(cli, [*args, *(x for k, v in outputs.items() for x in (k, str(d / v)))])
    assert result.exit_code == 1, result.stderr
    return out  # type: ignore[return-value]


def _svg(path: Path) -> ET.Element:
    root = ET.parse(path).getroot()
    assert root.tag == f"{SVG}svg"
    return root


def _group(root: ET.Element, gid: str) -> ET.Element:
    found = [g for g in root.iter(f"{SVG}g") if g.get("id") == gid]
    assert len(found) == 1, f"{gid}: {len(found)} groups"
    return found[0]


def _texts(element: ET.Element) -> list[str]:
    return ["".join(t.itertext()) for t in element.iter(f"{SVG}text")]


def _x_extents(element: ET.Element, axis: int = 0) -> list[tuple[float, float]]:
    """The horizontal (``axis`` 1: vertical) extent of each path under an element, in SVG points."""
    out = []
    for path in element.iter(f"{SVG}path"):
        numbers = [float(x) for x in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", path.get("d", ""))]
        xs = numbers[axis::2]
        out.append((min(xs), max(xs)))
    return out


def _report(failing: dict[str, Path]) -> dict:
    return json.loads((failing["dir"] / "r.json").read_text())


def test_every_figure_is_svg_with_its_axes_titles(failing: dict[str, Path]) -> None:
    report = _report(failing)
    joints = report["robot"]["joints"]
    expected_rows = {
        "cartesian.svg": ["cartesian_angular_velocity", "cartesian_linear_velocity"],
        "joint_position.svg": joints,
        "joint_velocity.svg": joints,
        "joint_acceleration.svg": joints,
        "joint_torque.svg": joints,
        "pose_error.svg": ["position_error", "orientation_error"],
    }
    titles = {
        "cartesian.svg": ["|ω| of the tool (max ", "|v| of the tool (max "],
        "pose_error.svg": ["position error (IK residual max ", "orientation error (IK residual max "],
    }
    assert sorted(p.name for p in (failing["dir"] / "figures").iterdir()) == sorted(expected_rows)
    for name, caption in plots.FIGURES:
        root = _svg(failing["dir"] / "figures" / name)
        assert any(caption in t for t in _texts(root)), name
        for k, row in enumerate(expected_rows[name]):
            axes = _group(root, f"axes-{row}")
            texts = _texts(axes)
            want = titles.get(name, [f"{row}: "] * len(expected_rows[name]))[k]
            assert any(t.startswith(want) for t in texts), (name, row, texts[:3])
        strip = _group(root, "strip")
        assert "failing checks: when, and what bounded the arm" in _texts(strip)
    velocity = _texts(_group(_svg(failing["dir"] / "figures" / "joint_velocity.svg"), "axes-panda_joint7"))
    demand = next(
        d for d in _check(report, "joint_velocity")["details"]["demand"] if d["joint"] == "panda_joint7"
    )
    assert any(f"= {demand['ratio']:.2f}× the limit" in t for t in velocity)


def _check(report: dict, check_id: str) -> dict:
    return next(c for c in report["checks"] if c["id"] == check_id)


def test_failing_intervals_are_shaded_where_the_report_puts_them(failing: dict[str, Path]) -> None:
    report = _report(failing)
    duration = report["summary"]["command_duration_s"]
    failed = [c for c in report["checks"] if not c["passed"]]
    residual = _check(report, "ik_residual")
    assert residual in failed and residual["details"]["intervals"]
    for name, _ in plots.FIGURES:
        root = _svg(failing["dir"] / "figures" / name)
        axes_ids = [g.get("id") for g in root.iter(f"{SVG}g") if (g.get("id") or "").startswith("axes-")]
        axes_ids = [a for a in axes_ids if not a.endswith("-frame")]
        assert axes_ids
        for gid in axes_ids:
            axes = _group(root, gid)
            (x0, x1) = _x_extents(_group(axes, f"{gid}-frame"))[0]
            shaded = _x_extents(_group(axes, f"fail-ik_residual-{gid.removeprefix('axes-')}"))
            intervals = residual["details"]["intervals"]
            assert len(shaded) == len(intervals)
            for (a, b), iv in zip(shaded, intervals, strict=True):
                assert a == pytest.approx(x0 + iv["start_s"] / duration * (x1 - x0), abs=0.6)
                assert b == pytest.approx(x0 + iv["end_s"] / duration * (x1 - x0), abs=0.6)
        # The strip names the first cause of each interval.
        strip_text = " ".join(_texts(_group(root, "strip")))
        first = residual["details"]["intervals"][0]["causes"][0]
        assert f"{first['joint']} {first['limit']} limit" in strip_text
    # Where the cause is joint 7's velocity limit, that joint's velocity axis says so, darker.
    vel = _svg(failing["dir"] / "figures" / "joint_velocity.svg")
    assert " velocity limit" in _texts(_group(vel, "axes-panda_joint7"))
    assert " velocity limit" not in _texts(_group(vel, "axes-panda_joint2"))


def test_markdown_links_the_figures_and_html_holds_them_inline(failing: dict[str, Path]) -> None:
    d = failing["dir"]
    md = (d / "r.md").read_text()
    links = re.findall(r"!\[([^\]]*)\]\(([^)]+)\)", md)
    assert [caption for caption, _ in links] == [caption for _, caption in plots.FIGURES]
    for _, link in links:
        assert not Path(link).is_absolute() and (d / link).is_file()
    page = ET.parse(d / "r.html").getroot()  # the page is well-formed XML: XHTML with SVG inside
    svgs = list(page.iter(f"{SVG}svg"))
    assert len(svgs) == len(plots.FIGURES)
    assert not list(page.iter(f"{XHTML}img"))
    assert "FAILED" in "".join(next(page.iter(f"{XHTML}h1")).itertext())
    headers = ["".join(h.itertext()) for h in page.iter(f"{XHTML}th")]
    assert headers[:3] == ["check", "result", "worst value"]
    # Self-contained: every reference is to something inside the page.
    refs = [v for e in page.iter() for k, v in e.attrib.items() if k.endswith(("href", "src", "resource"))]
    assert refs and all(v.startswith("#") for v in refs if "dcmitype" not in v)


def test_figures_are_the_same_bytes_run_after_run(failing: dict[str, Path]) -> None:
    d = failing["dir"]
    again = d / "again"
    result = CliRunner().invoke(cli, [*failing["args"], "--plots", str(again)])  # type: ignore[list-item]
    assert result.exit_code == 1, result.stderr
    for name, _ in plots.FIGURES:
        assert (again / name).read_bytes() == (d / "figures" / name).read_bytes(), name
    assert b"<dc:date>" not in (again / "cartesian.svg").read_bytes()


def test_the_summary_figure_is_the_same_bytes_in_another_process() -> None:
    # Another process with another string hash seed: nothing may depend on set or hash order.
    # And importing the modules imports no matplotlib: that waits for the first figure.
    code = (
        "import json, sys, pathlib; from mirrorkit.reporting import plots, report, summary_figure\n"
        "print('matplotlib' in sys.modules)\n"
        "paths = sorted(pathlib.Path(sys.argv[1]).glob('*.report.json'))\n"
        "sys.stdout.write(summary_figure.summary_figure([json.loads(p.read_text()) for p in paths]))\n"
    )
    env = {**os.environ, "PYTHONHASHSEED": "12345"}
    out = subprocess.run(
        [sys.executable, "-c", code, str(FIXTURES / "golden")],
        capture_output=True,
        text=True,
        env=env,
        check=True,
    )
    reports = [json.loads(p.read_text()) for p in sorted((FIXTURES / "golden").glob("*.report.json"))]
    imported, svg = out.stdout.split("\n", 1)
    assert imported == "False"
    assert svg == summary_figure.summary_figure(reports)


def test_existing_figures_are_refused_and_a_file_is_no_folder(failing: dict[str, Path]) -> None:
    d = failing["dir"]
    result = CliRunner().invoke(cli, [*failing["args"], "--plots", str(d / "figures")])  # type: ignore[list-item]
    assert result.exit_code == 3 and "output exists" in result.stderr and "--force" in result.stderr
    result = CliRunner().invoke(cli, [*failing["args"], "--plots", str(d / "r.json")])  # type: ignore[list-item]
    assert result.exit_code == 3 and "not a folder" in result.stderr


def test_without_matplotlib_plots_and_html_exit_2_with_the_pip_command(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    log = str(FIXTURES / "hand_nexus.csv")
    # In a process where matplotlib cannot be imported at all ...
    code = (
        "import sys; sys.modules['matplotlib'] = None\nfrom mirrorkit.cli.main import cli; cli(sys.argv[1:])"
    )
    target = tmp_path / "figs"
    args = [
        "verify-limits",
        log,
        "--subject",
        "Hand",
        "--plots",
        str(target),
        "--report",
        str(tmp_path / "r.json"),
    ]
    out = subprocess.run([sys.executable, "-c", code, *args], capture_output=True, text=True)
    assert out.returncode == 2, out.stderr
    assert out.stderr.strip() == (
        "mirrorkit: error: --plots needs matplotlib, which is not installed; "
        "install it with: pip install 'mirrorkit[plots]'"
    )
    assert list(tmp_path.iterdir()) == []  # stopped before any work
    # ... and --html the same (here told that it is missing).
    monkeypatch.setattr(plots, "available", lambda: False)
    result = CliRunner().invoke(
        cli, ["verify-limits", log, "--subject", "Hand", "--html", str(tmp_path / "r.html")]
    )
    assert result.exit_code == 2
    assert "--html needs matplotlib" in result.stderr and "pip install 'mirrorkit[plots]'" in result.stderr
    assert list(tmp_path.iterdir()) == []


# ---------------------------------------------------------------------------------------------
# The batch summary grid


def test_summary_figure_one_row_per_log_failing_first(failing: dict[str, Path]) -> None:
    reports = [json.loads(p.read_text()) for p in sorted((FIXTURES / "golden").glob("*.report.json"))]
    reports.append(_report(failing))
    order = summary_figure.summary_order(reports)
    verdicts = [reports[i]["passed"] for i in order]
    assert verdicts == sorted(verdicts) and not verdicts[0]  # failing logs first
    svg = summary_figure.summary_figure(reports)
    assert svg == summary_figure.summary_figure(list(reversed(reports)))  # the order is the figure's own
    root = ET.fromstring(svg)
    axes = _group(root, "axes-summary")
    texts = _texts(axes)
    labels = [t for t in texts if t.endswith(("  pass", "  FAIL"))]
    assert labels == [
        f"{reports[i]['input']['file']}  {'pass' if reports[i]['passed'] else 'FAIL'}" for i in order
    ]
    columns = [t.split(" (")[0] for t in texts if " (" in t]  # the column names: "id (unit)"
    assert [t for t in columns if t in {c["id"] for c in reports[0]["checks"]}] == [
        c["id"] for c in reports[0]["checks"]
    ]
    # The cell of the failing IK residual says how far beyond the limit it went.
    row = order.index(len(reports) - 1)
    residual = _check(reports[-1], "ik_residual")
    cell = _group(axes, f"cell-{row}-ik_residual")
    assert _texts(cell) == [f"{1 - residual['margin']:.3g}×"]
    assert ET.fromstring(summary_figure.summary_figure(reports[:1])).tag == f"{SVG}svg"


def _cell_fill(root: ET.Element, cell: ET.Element) -> str:
    """The fill of the grid's rectangle under a cell's text."""
    text = next(cell.iter(f"{SVG}text"))
    x, y = float(text.get("x", "nan")), float(text.get("y", "nan")) - 4.0  # the baseline, a bit up
    for path in _group(root, "QuadMesh_1").iter(f"{SVG}path"):
        xs_ys = [float(v) for v in re.findall(r"-?\d+(?:\.\d+)?", path.get("d", ""))]
        xs, ys = xs_ys[0::2], xs_ys[1::2]
        if min(xs) <= x <= max(xs) and min(ys) <= y <= max(ys):
            return re.search(r"fill: (#[0-9a-f]{6})", path.get("style", "")).group(1)  # type: ignore[union-attr]
    raise AssertionError(f"no cell under {x}, {y}")


def test_summary_grid_reads_in_the_reports_convention_with_units_a_key_and_text_of_10_px(
    failing: dict[str, Path],
) -> None:
    """One margin convention (report.md's: the share of the limit left), the unit of each column,
    a colour key, a cell at its limit that reads as at the limit (orange, ``at limit``), and no
    text under 10 px."""
    import copy

    from mirrorkit import batch
    from mirrorkit.reporting.report import report_markdown

    reports = [json.loads(p.read_text()) for p in sorted((FIXTURES / "golden").glob("*.report.json"))][:3]
    reports.append(_report(failing))
    at_limit = copy.deepcopy(reports[0])
    at_limit["input"]["file"] = "at_limit.csv"
    velocity = _check(at_limit, "joint_velocity")
    velocity["value"], velocity["margin"] = velocity["limit"], 0.0
    reports.append(at_limit)
    names = [f"log{i}" for i in range(len(reports))]
    root = ET.fromstring(summary_figure.summary_figure(reports, names))
    sizes = [float(m) for m in re.findall(r"font-size: ([\d.]+)px", ET.tostring(root, encoding="unicode"))]
    assert sizes and min(sizes) >= 10.0
    axes = _group(root, "axes-summary")
    columns = [t for t in _texts(axes) if t.endswith(")") and " (" in t]
    units = {t.split(" (")[0]: t.split(" (")[1][:-1] for t in columns}
    assert units["joint_position"] == "rad" and units["input_coverage"] == "pp"
    assert {u for k, u in units.items() if k not in ("joint_position", "input_coverage")} == {"%"}
    key = _texts(_group(root, "axes-summary-key"))
    assert "at limit" in key and "100 % left" in key and any("share of the limit left" in t for t in key)
    order = summary_figure.summary_order(reports, names)
    row = order.index(len(reports) - 1)
    cell = _group(axes, f"cell-{row}-joint_velocity")
    assert _texts(cell) == ["at limit"]
    red, green, blue = (int(_cell_fill(root, cell)[i : i + 2], 16) for i in (1, 3, 5))
    assert red > green > blue and green / red < 0.75  # orange, not the pale yellow of room left
    # Every within-limit cell, the summary row and the report's margin column say the same number:
    # the share of the limit left, recomputed here from the value and the limit.
    report = reports[3]
    row = order.index(3)
    texts = batch.row_from_report("r", "r", report).worst_margins
    md = report_markdown(report)
    for c in report["checks"]:
        if c["kind"] != "max" or c["value"] is None or not c["limit"] or c["value"] > c["limit"]:
            continue
        left = 100 * (1 - c["value"] / c["limit"])
        if left >= 0.5:
            assert _texts(_group(axes, f"cell-{row}-{c['id']}")) == [f"{left:.0f}"], c["id"]
        if c.get("held_by_motion"):  # the report says that the motion holds it (issue 22), not a margin
            row_md = next(line for line in md.splitlines() if line.startswith(f"| `{c['id']}` |"))
            assert "held by the motion" in row_md, c["id"]
            continue
        assert f"| {left:.1f} % |" in md, c["id"]
        for text in texts:
            if text.startswith(c["id"] + " margin"):
                assert f"margin {left:.1f} %" in text


def test_html_of_the_markdown_mirrorkit_writes() -> None:
    from mirrorkit.reporting.markdown_html import markdown_html

    text = "\n".join(
        [
            "# mirrorkit verify-limits: FAILED",
            "",
            "Input `a.csv` is **bad** & <odd>.",
            "",
            "| check | result |",
            "|---|---|",
            "| `ik_residual` | **FAIL** |",
            "| a \\| b | pass |",
            "",
            "## Advice",
            "",
            "- `--scale`: the largest scale that passes is about 0.47.",
            "",
            "  ```sh",
            "  mirrorkit verify-limits a.csv --scale 0.47",
            "  ```",
            "",
            "![a figure](fig.svg)",
            "",
        ]
    )
    svg = '<?xml version="1.0"?>\n<svg xmlns="http://www.w3.org/2000/svg"><text>hi</text></svg>\n'
    page = ET.fromstring(markdown_html(text, "t", {"fig.svg": svg}))
    body = next(page.iter(f"{XHTML}body"))
    assert [e.tag.removeprefix(XHTML) for e in body] == ["h1", "p", "table", "h2", "ul", "figure"]
    p = body[1]
    assert "".join(p.itertext()) == "Input a.csv is bad & <odd>."
    assert [e.tag.removeprefix(XHTML) for e in p] == ["code", "strong"]
    cells = [["".join(td.itertext()) for td in tr] for tr in body[2].iter(f"{XHTML}tr")]
    assert cells == [["check", "result"], ["ik_residual", "FAIL"], ["a | b", "pass"]]
    (item,) = body[4]  # the command line's code block belongs to its list item
    assert "".join(item.find(f"{XHTML}pre").itertext()) == "mirrorkit verify-limits a.csv --scale 0.47\n"
    assert [e.tag for e in body[5]] == [f"{SVG}svg"]
    img = ET.fromstring(markdown_html("![a figure](fig.svg)\n", "t"))
    assert [e.attrib for e in img.iter(f"{XHTML}img")] == [{"src": "fig.svg", "alt": "a figure"}]


def test_html_of_markdown_reads_as_commonmark() -> None:
    """The page shows the Markdown as any CommonMark viewer shows the ``.md`` file: emphasis,
    backslash escapes, entities, a paragraph's lines joined; a figure's path with a space, as a URL
    (as the report writes it), is the file given."""
    from mirrorkit.reporting.markdown_html import markdown_html

    text = "A *new* log\nnamed `x_1.csv` \\*not emphasis\\* &amp; \\<b>.\n\n![fig](my%20fig.svg)\n"
    svg = '<svg xmlns="http://www.w3.org/2000/svg"><text>hi</text></svg>'
    page = ET.fromstring(markdown_html(text, "t", {"my fig.svg": svg}))
    p = next(page.iter(f"{XHTML}p"))
    assert "".join(p.itertext()) == "A new log\nnamed x_1.csv *not emphasis* & <b>."
    assert [e.tag.removeprefix(XHTML) for e in p] == ["em", "code"]
    assert [e.tag for e in next(page.iter(f"{XHTML}figure"))] == [f"{SVG}svg"]
    from mirrorkit.reporting.report import _figures_markdown

    assert _figures_markdown([("A", "my log.figures/a.svg")])[-1] == "![A](my%20log.figures/a.svg)"


@pytest.mark.parametrize("seed", range(4))
def test_strip_labels_cover_neither_each_other_nor_another_bar(seed: int) -> None:
    """The labels of the failing-interval strip, measured as matplotlib draws them: none overlaps
    another label or a bar it does not belong to, and each stays within the axis. Randomised
    intervals of two checks over 20 s, with long labels."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    rng = np.random.default_rng(seed)
    spans = []
    for check in ("torque_rate", "ik_residual"):
        starts = np.sort(rng.uniform(0.0, 19.0, 4))
        for k, a in enumerate(starts):
            b = a + float(rng.choice([0.001, 0.05, 0.4, 2.0]))
            note = "panda_joint4 velocity limit; singularity (81 %)" if k % 2 else "beyond the arm's reach"
            spans.append(
                spans_module.Span(check, k, round(float(a), 3), round(min(float(b), 20.0), 3), (), note)
            )
    rows = list(dict.fromkeys(s.check for s in spans))
    with plots.figure_style("strip-test"):
        fig = Figure(figsize=(plots.WIDTH_IN, 1.5))
        FigureCanvasAgg(fig)
        width = 1.0 - (plots.LEFT_IN + plots.RIGHT_IN) / plots.WIDTH_IN
        ax = fig.add_axes((plots.LEFT_IN / plots.WIDTH_IN, 0.2, width, 0.6))
        ax.set_xlim(0.0, 20.0)
        plots._strip(ax, spans, rows, (0.0, 20.0))
        renderer = fig.canvas.get_renderer()
        frame = ax.get_window_extent(renderer)
        labels = [t.get_window_extent(renderer) for t in ax.texts]
        bars = [(c, c.get_window_extent(renderer)) for c in ax.collections]
    assert labels
    for i, a in enumerate(labels):
        assert frame.x0 - 0.5 <= a.x0 and a.x1 <= frame.x1 + 0.5
        for b in labels[i + 1 :]:
            assert not a.overlaps(b), (a, b)
        # A label overlaps only its own bar (drawn inside it, in white) or none.
        covered = [bar for _, bar in bars if a.overlaps(bar) and a.y0 < bar.y1 and bar.y0 < a.y1]
        assert len(covered) <= 1


def test_the_strip_has_a_bar_at_the_worst_violation_however_short() -> None:
    """A torque rate beyond its limit in twelve long stretches and, worst of all, one sample of
    1 ms: only the longest ten stretches are drawn, and the one of the worst sample as well."""
    from mirrorkit.verification import checks, series

    robot = load_robot("panda")
    lim = robot.limits
    t_ns = np.arange(20_000, dtype=np.int64) * 1_000_000  # 20 s at 1 kHz
    n = robot.nq
    tau = np.zeros((t_ns.size, n))
    rate = np.zeros(t_ns.size)
    for k in range(12):  # 12 stretches of 0.3 s at 1.5x the torque-rate limit of joint 1
        rate[1000 + 1500 * k : 1300 + 1500 * k] = 1.5 * lim.dtau_max[0]
    spike = 19_500
    rate[spike] = 40.0 * lim.dtau_max[0]
    tau[:, 0] = np.cumsum(rate) * 1e-3
    derivative = checks.derivative(t_ns, tau)
    worst = int(np.argmax(np.abs(derivative[:, 0]) / lim.dtau_max[0]))
    assert worst == spike
    check = {"id": "torque_rate", "passed": False, "t_ns": int(t_ns[spike]), "limit": float(lim.dtau_max[0])}
    # The samples beyond and the worst-sample score as the verdict takes them from its check.
    ratio = checks.Bound("torque_rate", "N*m/s", lim.dtau_max).add(t_ns, derivative)
    assert ratio is not None
    beyond, score = ratio > 1.0 + checks.REL_TOL, ratio.max(axis=1)
    # Kept as a streamed run keeps it: in pieces that split the stretches.
    kept = series.BeyondStream()
    for a in range(0, t_ns.size, 777):
        kept.add(t_ns[a : a + 777], beyond[a : a + 777], score[a : a + 777])
    figured = series.Figured(int(t_ns.size), 0, 19.999, {}, {"torque_rate": kept.result()})
    spans = spans_module.failing_spans(figured, robot, {"checks": [check]})
    assert len(spans) == 10
    assert any(s.start_s <= 19.5 <= s.end_s for s in spans), [(s.start_s, s.end_s) for s in spans]
    assert spans[-1].causes[0]["joint"] == robot.joint_names[0]


def test_the_demanded_curve_stays_on_its_axis(failing: dict[str, Path], tmp_path: Path) -> None:
    """The demand can be many times the limit (here with tight joint velocity and acceleration
    limits); its curve is drawn within its axis, along the edge where the demand is beyond it, and
    the axis then says how far it goes."""
    config = tmp_path / "tight.toml"
    config.write_text("[limits]\ndq_max = 0.1\nddq_max = 1.0\n")
    tight = ["--config", str(config), "--report", str(tmp_path / "r.json")]
    result = CliRunner().invoke(cli, [*failing["args"], *tight, "--plots", str(tmp_path / "figures")])
    assert result.exit_code == 1, result.stderr
    report = json.loads((tmp_path / "r.json").read_text())
    beyond = 0
    for name, check in (
        ("joint_velocity.svg", "joint_velocity"),
        ("joint_acceleration.svg", "joint_acceleration"),
    ):
        root = _svg(tmp_path / "figures" / name)
        demand = {d["joint"]: d for d in _check(report, check)["details"]["demand"]}
        for j, joint in enumerate(demand):
            axes = _group(root, f"axes-{joint}")
            (top, bottom) = _x_extents(_group(axes, f"axes-{joint}-frame"), 1)[0]
            path = _group(axes, f"demanded-{j}").find(f"{SVG}path")
            assert path is not None
            if path.get("d", "").split() == ["M", "0", "0"]:  # no sample where it counts
                continue
            (lo, hi) = _x_extents(_group(axes, f"demanded-{j}"), 1)[0]
            assert top - 0.5 <= lo and hi <= bottom + 0.5, (name, joint)
            said = any(t.startswith("demanded beyond the axis") for t in _texts(axes))
            assert said == (demand[joint]["ratio"] > 3.3 * 1.0001), (name, joint, demand[joint]["ratio"])
            beyond += said
    assert beyond > 0  # the fixture demands more than the axis shows somewhere


@pytest.mark.slow
@pytest.mark.parametrize(
    ("log", "subject", "torque_limits"),
    [("hand_nexus.csv", "Hand", True), ("hand_foxglove.mcap", None, False)],
)
def test_a_streamed_run_draws_the_figures_of_the_run_in_memory(
    tmp_path: Path, log: str, subject: str | None, torque_limits: bool
) -> None:
    """The figures drawn from what a streamed run kept (decimated as it went) are the bytes of
    those drawn from the whole run's arrays, whatever the pieces; so are the ones ``verify-limits
    --plots`` writes. The logs fail: singularity spans (no intervals in the report), and with
    ``ik.torque_limits`` off the torque rate's."""
    import dataclasses

    import mirrorkit
    from mirrorkit import pipeline
    from mirrorkit.core.stream import Selection
    from mirrorkit.reporting.report import build_report

    config = mirrorkit.load_config(None)
    config = dataclasses.replace(config, ik=dataclasses.replace(config.ik, torque_limits=torque_limits))
    selection = Selection(subject=subject)
    whole = pipeline.verify(FIXTURES / log, selection, config)
    assert not whole.passed
    want = plots.verify_figures(whole, build_report(whole))
    for chunk in (None, 37, 500):
        streamed = pipeline.verify_streamed(
            FIXTURES / log, selection, config, figures=True, chunk_samples=chunk
        )
        report = build_report(streamed)
        assert report == build_report(whole)
        assert plots.verify_figures(streamed, report) == want, chunk
    args = ["verify-limits", str(FIXTURES / log), "--plots", str(tmp_path / "figs"), "--no-advice"]
    args += ["--subject", subject] if subject else []
    args += [] if torque_limits else ["--set", "ik.torque_limits=false"]
    result = CliRunner().invoke(cli, args)
    assert result.exit_code == 1, result.stderr
    for name, _, svg in want:
        assert (tmp_path / "figs" / name).read_text() == svg, name
