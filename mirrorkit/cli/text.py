"""Human-readable text for the commands' results (plain functions over the JSON-able dicts)."""

from __future__ import annotations

from typing import Any


def _num(value: float | None, unit: str, digits: int = 2) -> str:
    return "unknown" if value is None else f"{value:.{digits}f} {unit}"


def format_info(info: dict[str, Any]) -> str:
    """The text of ``mirrorkit info``: streams, then the selected stream's numbers and findings."""
    lines = [f"{info['file']}: {info['format']}", "streams:"]
    width = max((len(s["name"]) for s in info["streams"]), default=0)
    for s in info["streams"]:
        mark = "*" if s["name"] == info["selected"] else " "
        lines.append(f" {mark} {s['name']:<{width}}  {s['type']}  ({s['samples']} samples)")
    declared = info["declared_rate_hz"]
    messages = info.get("message_rate_hz")
    lines += [
        f"selected: {info['selected']}" + (f" (frame {info['frame']})" if info.get("frame") else ""),
        f"samples: {info['samples']} ({info['valid_samples']} valid), duration {info['duration_s']:.3f} s",
        (
            f"rate: {_num(info['rate_hz'], 'Hz')} of new poses estimated"
            if info["rate_hz"] is not None
            else "rate of new poses: not estimated (too few consecutive valid changes)"
        )
        + (f", samples at {_num(messages, 'Hz')}" if messages is not None else "")
        + ", "
        + ("none declared" if declared is None else f"{declared:g} Hz declared")
        + f", jitter {_num(info['jitter_ms'], 'ms', 3)}",
    ]
    gaps = info["gaps"]
    bunched = any(f["code"] == "implausible_rate" for f in info["findings"])
    if bunched:  # the rate and the gaps counted at it are not a tracker's (implausible_rate)
        lines[-1] += " — not a tracker's rate: the times are bunched (implausible_rate below)"
        gaps = []
        lines.append("gaps (no data): not counted, the times are bunched")
    else:
        lines.append(f"gaps (no data): {len(gaps)}" if gaps else "gaps (no data): none")
    for g in gaps[:10]:
        lines.append(f"  {g['start_s']:.3f} s - {g['end_s']:.3f} s  ({g['missing']} missing)")
    if len(gaps) > 10:
        lines.append(f"  ... and {len(gaps) - 10} more (see --json)")
    held, holds = info.get("held_samples", 0), info.get("holds", [])
    if not held:
        lines.append("held (the pose repeats): none")
    else:
        lines.append(
            f"held (the pose repeats): {held} sample{'' if held == 1 else 's'}"
            + (
                f", {len(holds)} {'stretch' if len(holds) == 1 else 'stretches'} at rest or held"
                if holds
                else ", none for long (a log faster than its data)"
            )
        )
    for h in holds[:10]:
        lines.append(f"  {h['start_s']:.3f} s - {h['end_s']:.3f} s  ({h['samples']} repeated samples)")
    if len(holds) > 10:
        lines.append(f"  ... and {len(holds) - 10} more (see --json)")
    findings = info["findings"]
    lines.append("findings:" if findings else "findings: none")
    for f in findings:
        lines.append(f"  {f['code']}: {f['message']}")
    return "\n".join(lines)
