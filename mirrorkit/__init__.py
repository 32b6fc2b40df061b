"""mirrorkit: smooth, velocity-limited 1 kHz robot commands from low-rate hand-tracking logs.

The public API (docs/api.md)::

    import mirrorkit
    config = mirrorkit.load_config("fixtures/demo.toml")
    log = mirrorkit.inspect("fixtures/hand_nexus.csv", mirrorkit.Selection(subject="Hand"))
    result = mirrorkit.verify(log, config)
    result.passed, result.checks, result.to_json(), result.write_html("r.html")
    mirrorkit.render(result, "demo.rrd")

The names below load on first use, so that ``import mirrorkit`` (and ``mirrorkit --help``) stays
instant. Everything else is internal: the journey of a log is told in :mod:`mirrorkit.pipeline`.
"""

from __future__ import annotations

import importlib

from mirrorkit.core.version import VERSION as __version__

# Not typing's: the console script takes SIGINT once this package and mirrorkit.cli are imported,
# so they import nothing they do not need (typing alone is some 10 ms). mypy reads it as typing's.
TYPE_CHECKING = False
if TYPE_CHECKING:
    from typing import Any

    from mirrorkit.api import Result, inspect, load_config, render, upsample, verify
    from mirrorkit.config import VerifyConfig
    from mirrorkit.core.errors import ConfigError, InputError, MirrorkitError, ModelError, OutputError
    from mirrorkit.core.stream import Finding, Selection
    from mirrorkit.reporting.recording import RecordingInfo
    from mirrorkit.results import Inspection
    from mirrorkit.upsampling.trajectory import UpsampleResult
    from mirrorkit.verification.checks import Check

#: Each public name and the module that defines it.
_HOME = {
    "load_config": "mirrorkit.api",
    "inspect": "mirrorkit.api",
    "upsample": "mirrorkit.api",
    "verify": "mirrorkit.api",
    "render": "mirrorkit.api",
    "Result": "mirrorkit.api",
    "Selection": "mirrorkit.core.stream",
    "Finding": "mirrorkit.core.stream",
    "Inspection": "mirrorkit.pipeline",
    "UpsampleResult": "mirrorkit.upsampling.upsampler",
    "Check": "mirrorkit.verification.checks",
    "VerifyConfig": "mirrorkit.config",
    "RecordingInfo": "mirrorkit.reporting.recording",
    "MirrorkitError": "mirrorkit.core.errors",
    "InputError": "mirrorkit.core.errors",
    "ConfigError": "mirrorkit.core.errors",
    "ModelError": "mirrorkit.core.errors",
    "OutputError": "mirrorkit.core.errors",
}

__all__ = [
    "Check",
    "ConfigError",
    "Finding",
    "InputError",
    "Inspection",
    "MirrorkitError",
    "ModelError",
    "OutputError",
    "RecordingInfo",
    "Result",
    "Selection",
    "UpsampleResult",
    "VerifyConfig",
    "__version__",
    "inspect",
    "load_config",
    "render",
    "upsample",
    "verify",
]


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        raise AttributeError(f"module 'mirrorkit' has no attribute {name!r}")
    value = getattr(importlib.import_module(home), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
