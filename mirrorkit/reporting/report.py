"""The verification report of ``verify-limits``: JSON (docs/formats.md) and Markdown, and the summary text.

Deterministic: the same input and parameters give the same bytes (keys sorted, numbers rounded to
9 significant digits, only the input's file name — no absolute paths, no clock).
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any
from urllib.parse import quote

import numpy as np

from mirrorkit.reporting.markdown_html import markdown_html
from mirrorkit.robot.payload import Payload
from mirrorkit.verification import attribution
from mirrorkit.verification.checks import round_for_report

if TYPE_CHECKING:
    from mirrorkit.results import Advice, VerifyRun, VerifySummary

SCHEMA = "mirrorkit.report/1"


def build_report(run: VerifyRun | VerifySummary, advice: Advice | None = None) -> dict[str, Any]:
    """The report as a JSON-able dict; with the advice of a failing run under ``advice``."""
    ins = run.inspection.to_json()
    span = run.command
    summary: dict[str, Any] = {
        "command_samples": span.samples,
        "command_duration_s": round_for_report((span.t_end_ns - span.t0_ns) * 1e-9)
        if span.t0_ns is not None and span.t_end_ns is not None
        else 0.0,
        "t0_ns": span.t0_ns,
        "tracking_lag_s": round_for_report(run.lag_s),
        "torque_saturated_samples": int(run.torque_saturated_samples),
    }
    if run.upsampled is not None:
        stats = run.upsampled.stats.to_json()
        summary.update(
            {
                k: (round_for_report(v) if isinstance(v, float) else v)
                for k, v in stats.items()
                if not isinstance(v, (list, dict))
            }
        )
    report = {
        "schema": SCHEMA,
        "passed": run.passed,
        "input": {
            "file": ins["file"],
            "format": ins["format"],
            "stream": ins["selected"],
            "frame": ins["frame"],
            "samples": ins["samples"],
            "valid_samples": ins["valid_samples"],
            "duration_s": ins["duration_s"],
            "upsampled": run.upsampled is not None,
        },
        "rate": {
            "rate_hz": ins["rate_hz"],
            "message_rate_hz": ins["message_rate_hz"],
            "declared_rate_hz": ins["declared_rate_hz"],
            "jitter_ms": ins["jitter_ms"],
            "held_samples": ins["held_samples"],
            "gaps": ins["gaps"],
            "holds": ins["holds"],
        },
        "config": run.config.to_json(),
        "robot": _rounded(run.robot.to_json()),
        "summary": summary,
        "checks": [c.to_json() for c in run.checks],
        "findings": [f.to_json() for f in run.findings],
    }
    part = checked_part(run)
    if part is not None:
        report["part"] = part
    if advice is not None:
        report["advice"] = advice.to_json()
    return report


def checked_part(run: VerifyRun | VerifySummary) -> dict[str, Any] | None:
    """The part of the log checked, when ``max_duration_s`` left some of it out (None when the
    whole log was checked): ``checked_s`` and ``log_duration_s`` (from the first valid sample)
    [s], ``asked`` (given on the command line, not only by the config file) and ``text``, the
    words the verdict carries (``on the first 0.5 s of 5.8 s``)."""
    cut_s = run.config.upsample.max_duration_s
    s = run.inspection.stream
    if cut_s is None or not s.valid.any():
        return None
    # As upsample.first_part cuts: the samples within cut_s of the first valid one.
    span_ns = int(s.t_ns[-1]) - int(s.t_ns[np.argmax(s.valid)])
    if span_ns <= round(cut_s * 1e9):
        return None
    log_s = span_ns * 1e-9
    return {
        "checked_s": round_for_report(cut_s),
        "log_duration_s": round_for_report(log_s),
        "asked": run.config.part_asked,
        "text": f"on the first {cut_s:.3g} s of {log_s:.3g} s",
    }


def verdict_text(report: dict[str, Any]) -> str:
    """``PASSED`` or ``FAILED``, with the part of the log checked when it is not all of it
    (``PASSED on the first 0.5 s of 5.8 s``)."""
    verdict = "PASSED" if report["passed"] else "FAILED"
    part = report.get("part")
    return verdict if part is None else f"{verdict} {part['text']}"


def _rounded(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _rounded(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_rounded(v) for v in value]
    if isinstance(value, float):
        return round_for_report(value)
    return value


def report_json(report: dict[str, Any]) -> str:
    """The report file's text (sorted keys, two-space indent, final newline). A non-finite number
    (the condition number at an exact singularity) is written as the string ``"inf"``/``"nan"``, as
    the config echo writes them, so the file is always plain JSON."""
    return json.dumps(_finite(report), indent=2, sort_keys=True, allow_nan=False) + "\n"


def _finite(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    if isinstance(value, float) and not np.isfinite(value):
        return str(value)
    return value


def _count(n: int, noun: str) -> str:
    """``1 sample``, ``2 samples``."""
    return f"{n} {noun}{'' if n == 1 else 's'}"


def _fmt(x: float | None, unit: str = "") -> str:
    if x is None:
        return "—"
    if not np.isfinite(x):
        return "∞ (singular)" if x > 0 else "not a number"
    if unit == "mm" and abs(x) >= 1000.0:  # a residual of metres reads in metres
        x, unit = x / 1000.0, "m"
    unit = unit.replace("*", "·")  # N·m, as the advice writes it
    text = f"{x:.4g}"
    return f"{text} {unit}".strip()


def margin_text(c: dict[str, Any]) -> str:
    """The margin as a person reads it: the share of the limit left, or how far beyond it; for a
    limit the joint motion enforces, that it holds it and how long the arm ran there."""
    value, limit = c["value"], c["limit"]
    if value is None or limit is None:
        return "—"
    if c.get("held_by_motion"):
        at = c["details"]["at_limit"]
        if at["samples"]:
            return f"held by the motion: at the limit {_share(at['share'])} of the time"
        return "held by the motion: never at the limit"
    if c["kind"] == "min":  # a quantity that must stay at least the limit
        unit = c["unit"].split()[0]
        unit = "percentage points" if unit == "%" else unit
        if c.get("passed") and value < limit:  # within the comparison's tolerance: at the limit
            value = limit
        side = "above" if value >= limit else "below"
        return f"{abs(value - limit):.4g} {unit} {side} the minimum"
    if limit == 0:
        return "—"
    if not np.isfinite(value):
        # The condition number at an exact singularity: the Jacobian has lost rank.
        return "beyond any limit (rank lost)" if value > 0 else "—"
    ratio = value / limit
    if c.get("passed"):  # beyond the limit by less than the comparison's tolerance: at it
        ratio = min(ratio, 1.0)
    return f"{100 * (1 - ratio):.1f} %" if ratio <= 1.0 else f"{ratio:.3g}× the limit"


def _home(robot: dict[str, Any]) -> str:
    """The home in force and how it was chosen, e.g. ``(0, -0.785, ...) rad: the SRDF state ...``."""
    values = ", ".join(f"{x:.3g}" for x in robot["home"])
    return f"({values}): {robot.get('home_from') or 'as given'}"


def _share(percent: float) -> str:
    """A share of the duration: ``0 %``, ``< 0.1 %``, ``3.2 %``."""
    if percent == 0.0:
        return "0 %"
    return "< 0.1 %" if percent < 0.1 else f"{percent:.1f} %"


def _held_markdown(checks: list[dict[str, Any]]) -> list[str]:
    """Where the arm ran at the limits the joint motion enforces, and which joints."""
    held = [c for c in checks if c.get("held_by_motion") and c["details"]["at_limit"]["samples"]]
    if not held:
        return []
    lines = [
        "",
        "## Held by the motion",
        "",
        "The joint motion keeps these limits on every sample by construction: these checks cannot "
        "fail. Where the command asked for more, the arm ran at the limit, and fell behind or stayed "
        "short there (`ik_residual` and the findings say by how much). The longest stretches:",
        "",
        "| check | at the limit | from | to | joints |",
        "|---|---|---|---|---|",
    ]
    for c in held:
        at = c["details"]["at_limit"]
        first = True
        for iv in at["intervals"]:
            share = f"{_share(at['share'])} ({at['stretches']} stretches)" if first else ""
            lines.append(
                f"| {'`' + c['id'] + '`' if first else ''} | {share} | {iv['start_s']:.3f} s | "
                f"{iv['end_s']:.3f} s | {', '.join(iv['joints'])} |"
            )
            first = False
    return lines


def _t(t_ns: int | None, t0: int | None) -> str:
    """A report time as seconds from the first command sample, or a dash."""
    return "—" if t_ns is None or t0 is None else f"{(t_ns - t0) * 1e-9:.3f} s"


def _payload_text(payload: dict[str, Any] | None) -> str:
    """What the tool carries, in words: ``no payload``, or ``payload 1 kg at (…) m …``."""
    if payload is None:
        return "no payload"
    x, y, z = payload["com_m"]
    return "payload " + Payload(payload["mass_kg"], (x, y, z), payload["inertia_kg_m2"]).describe()


def report_markdown(report: dict[str, Any], figures: Sequence[tuple[str, str]] = ()) -> str:
    """The report as Markdown: verdict, checks table, figures, findings, parameters in force.

    Args:
        report: :func:`build_report`'s dict.
        figures: (caption, path relative to the Markdown file) of each figure (``--plots``).
    """
    inp = report["input"]
    t0 = report["summary"]["t0_ns"]
    failing = [c for c in report["checks"] if not c["passed"]]
    lines = [
        f"# mirrorkit verify-limits: {verdict_text(report)}",
        "",
        f"Input `{inp['file']}` ({inp['format']}, stream `{inp['stream']}`): {inp['samples']} samples "
        f"({inp['valid_samples']} valid), {inp['duration_s']:.3f} s, estimated rate "
        f"{_fmt(report['rate']['rate_hz'], 'Hz')}. Robot `{report['robot']['name']}` "
        f"(tool `{report['robot']['ee_frame']}`, limits `{report['robot']['limits']['profile']}`, "
        f"{_payload_text(report['robot'].get('payload'))}; home {_home(report['robot'])}). "
        f"Command: {report['summary']['command_samples']} samples over "
        f"{report['summary']['command_duration_s']:.3f} s.",
        "",
    ]
    massless = report["robot"].get("massless_links") or []
    if massless:
        lines += [
            f"Links moved by the arm without mass (no `<inertial>`, or mass 0, in the URDF): "
            f"{', '.join(f'`{link}`' for link in massless)}; the torques leave them out.",
            "",
        ]
    if failing:
        lines += [
            f"{len(failing)} of {len(report['checks'])} checks failed: "
            + ", ".join(f"`{c['id']}`" for c in failing)
            + ".",
            "",
        ]
    else:
        lines += [f"All {len(report['checks'])} checks passed.", ""]
    lines += [
        "| check | result | worst value | limit | margin | worst time | joint | violating samples "
        "| first violation |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for c in report["checks"]:
        result = "pass" if c["passed"] else "**FAIL**"
        if c.get("warn"):
            result += " (warn)"
        first = _t(c["first_violation_t_ns"], t0)
        lines.append(
            f"| `{c['id']}` | {result} | {_fmt(c['value'], c['unit'])} | {_fmt(c['limit'], c['unit'])} | "
            f"{margin_text(c)} | {_t(c['t_ns'], t0)} | {c['joint'] or '—'} | {c['violations']} | {first} |"
        )
    lines += _why_markdown(report["checks"])
    lines += _held_markdown(report["checks"])
    lines += _demand_markdown(report["checks"])
    lines += _figures_markdown(figures)
    lines += ["", "## Findings", ""]
    if report["findings"]:
        for f in report["findings"]:
            at = (
                f" (at {(f['t_ns'] - t0) * 1e-9:.3f} s)"
                if f.get("t_ns") is not None and t0 is not None
                else ""
            )
            lines.append(f"- `{f['code']}`{at}: {f['message']}")
    else:
        lines.append("None.")
    lines += advice_markdown(report.get("advice"))
    lines += [
        "",
        "## Parameters",
        "",
        "```json",
        json.dumps(report["config"], indent=2, sort_keys=True),
        "```",
        "",
    ]
    return "\n".join(lines)


def _figures_markdown(figures: Sequence[tuple[str, str]]) -> list[str]:
    """The figures, each under its caption (docs/report.md explains them); a path as a URL (a log
    named ``my log.csv`` has its figures in ``my%20log.figures/``)."""
    if not figures:
        return []
    lines = ["", "## Figures", "", "Shaded: the intervals in which a check fails (docs/report.md)."]
    for caption, path in figures:
        lines += ["", f"### {caption}", "", f"![{caption}]({quote(path)})"]
    return lines


def _why_markdown(checks: list[dict[str, Any]]) -> list[str]:
    """The failing intervals of the checks that carry them, each with what bounded the arm."""
    lines: list[str] = []
    for c in checks:
        found = (c.get("details") or {}).get("intervals")
        if c["passed"] or not found:
            continue
        if not lines:
            lines += ["", "## Why it fails", ""]
        lines += [
            f"`{c['id']}` is beyond its limit in these intervals (the longest {len(found)}):",
            "",
            "| from | to | for | worst | what bounded the arm |",
            "|---|---|---|---|---|",
        ]
        for iv in found:
            what = "; ".join(attribution.describe(x) for x in iv["causes"])
            lines.append(
                f"| {iv['start_s']:.3f} s | {iv['end_s']:.3f} s | {iv['duration_s']:.3f} s | "
                f"{_fmt(iv['worst'], c['unit'])} | {what} |"
            )
        lines.append("")
    return lines


def _demand_markdown(checks: list[dict[str, Any]]) -> list[str]:
    """Per joint, what following the command exactly would need, beside the limit."""
    by_id = {c["id"]: c for c in checks}
    vel = (by_id.get("joint_velocity", {}).get("details") or {}).get("demand")
    acc = (by_id.get("joint_acceleration", {}).get("details") or {}).get("demand")
    if not vel or not acc:
        return []
    lines = [
        "",
        "## What following the command would need",
        "",
        "The joint velocity and acceleration that the command's tool motion needs at the arm's "
        "configuration, where the target is within reach and not singular. Above 1× the arm "
        "cannot follow exactly there: it falls behind, within its limits.",
        "",
        "| joint | velocity needed | × limit | over the limit "
        "| acceleration needed | × limit | over the limit |",
        "|---|---|---|---|---|---|---|",
    ]
    for v, a in zip(vel, acc, strict=True):
        lines.append(
            f"| {v['joint']} | {_fmt(v['peak'], 'rad/s')} at {v['t_s']:.3f} s | {v['ratio']:.2f} | "
            f"{_spans(v['over_limit_s'])} | {_fmt(a['peak'], 'rad/s^2')} at {a['t_s']:.3f} s | "
            f"{a['ratio']:.2f} | {_spans(a['over_limit_s'])} |"
        )
    return lines


def _spans(spans: list[list[float]]) -> str:
    return ", ".join(f"{a:.2f}–{b:.2f} s" for a, b in spans[:3]) + (" …" if len(spans) > 3 else "") or "—"


def report_html(report: dict[str, Any], figures: Sequence[tuple[str, str, str]] = ()) -> str:
    """``--html``: one self-contained file, the Markdown report with its figures inline as SVG.

    Args:
        report: :func:`build_report`'s dict.
        figures: (file name, caption, SVG text) of each figure (``plots.verify_figures``).
    """
    text = report_markdown(report, [(caption, name) for name, caption, _ in figures])
    title = f"mirrorkit verify-limits: {verdict_text(report)} ({report['input']['file']})"
    return markdown_html(text, title, {name: svg for name, _, svg in figures})


#: Findings the summary repeats on stderr: they change what the command should be.
SUMMARY_FINDINGS = ("vertical_axis", "placement", "orientation_unused")


def summary_text(report: dict[str, Any], paths: dict[str, Path | None]) -> str:
    """The one-screen summary printed at the end of ``verify-limits``."""
    t0 = report["summary"]["t0_ns"]
    verdict = verdict_text(report)
    lines = [f"verify-limits: {verdict} ({report['input']['file']}, robot {report['robot']['name']})"]
    for c in report["checks"]:
        if c["passed"]:
            continue
        at = "" if c["t_ns"] is None or t0 is None else f" at {(c['t_ns'] - t0) * 1e-9:.3f} s"
        joint = f" ({c['joint']})" if c["joint"] else ""
        details = c.get("details") or {}
        op = "<" if c["kind"] == "min" else ">"
        what = details.get("problem") or f"{_fmt(c['value'], c['unit'])} {op} {_fmt(c['limit'], c['unit'])}"
        lines.append(f"  FAIL {c['id']}: {what}{joint}{at}, {_count(c['violations'], 'sample')}")
        for iv in (details.get("intervals") or [])[:3]:
            lines.append(
                f"    {iv['start_s']:.3f}–{iv['end_s']:.3f} s: "
                + "; ".join(attribution.describe(x) for x in iv["causes"])
            )
    passed = sum(c["passed"] for c in report["checks"])
    lines.append(
        f"  {passed}/{len(report['checks'])} checks passed, {_count(len(report['findings']), 'finding')}"
    )
    for name, path in paths.items():
        if path is not None:
            lines.append(f"  {name}: {path}")
    lines += [f"  {f['code']}: {f['message']}" for f in report["findings"] if f["code"] in SUMMARY_FINDINGS]
    robot = report["robot"]
    if (robot.get("home_from") or "").startswith("chosen"):
        values = ",".join(f"{x:.6g}" for x in robot["home"])
        lines.append(f"  home: {robot['home_from']}; to keep it: --home {values}")
    lines += advice_summary(report.get("advice"))
    return "\n".join(lines)


def advice_markdown(advice: dict[str, Any] | None) -> list[str]:
    """The ``## Advice`` section of a failing report: one item per searched setting."""
    if advice is None:
        return []
    lines = ["", "## Advice", ""]
    for s in advice["suggestions"]:
        checked = f" ({s['checked']})" if s.get("checked") else ""
        lines.append(f"- `{s['option']}`: {s['message']}{checked}.")
        if s["command"]:
            lines += ["", "  ```sh", f"  {s['command']}", "  ```"]
        if s.get("config") and s["passed"]:  # paste-ready only for a setting that passes
            lines += ["", "  ```toml", *(f"  {line}" for line in s["config"]), "  ```"]
    if advice["previews"] + advice["full_runs"]:
        lines += [
            "",
            f"Searched with {advice['previews']} preview runs at {advice['preview_rate_hz']} Hz and "
            f"{advice['full_runs']} runs at the full rate (of the whole log or of its stretches); each "
            "command above passed where it says it was checked.",
        ]
    return lines


def advice_summary(advice: dict[str, Any] | None) -> list[str]:
    """The advice on stderr: the passing commands, then why the other settings do not help."""
    if advice is None:
        return []
    if advice["previews"] + advice["full_runs"] == 0:
        return [f"advice: {s['message']}" for s in advice["suggestions"]]
    passing = [s for s in advice["suggestions"] if s["passed"]]
    lines = [f"advice: {len(passing)} of {len(advice['suggestions'])} searched settings pass"]
    for s in passing:
        checked = f" ({s['checked']})" if s.get("checked") else ""
        lines += [f"  {s['message']}{checked}:", f"    {s['command']}"]
    lines += [f"  {s['option']}: {s['message']}" for s in advice["suggestions"] if not s["passed"]]
    return lines
