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

__version__ = "0.1.0"

# Not typing's: the console script takes SIGINT once this package and mirrorkit.cli are imported,
# so they import nothing they do not need (typing alone is some 10 ms). mypy reads it as typing's.
TYPE_CHECKING = False
if TYPE_CHECKING:
    from typing import Any

    from mirrorkit.api import Result, inspect, load_config, render, upsample, verify
    from mirrorkit.checks import Check
    from mirrorkit.config import VerifyConfig
    from mirrorkit.errors import ConfigError, InputError, MirrorkitError, ModelError, OutputError
    from mirrorkit.pipeline import Inspection
    from mirrorkit.recording import RecordingInfo
    from mirrorkit.stream import Finding, Selection
    from mirrorkit.upsampling import UpsampleResult

#: Each public name and the module that defines it.
_HOME = {
    "load_config": "mirrorkit.api",
    "inspect": "mirrorkit.api",
    "upsample": "mirrorkit.api",
    "verify": "mirrorkit.api",
    "render": "mirrorkit.api",
    "Result": "mirrorkit.api",
    "Selection": "mirrorkit.stream",
    "Finding": "mirrorkit.stream",
    "Inspection": "mirrorkit.pipeline",
    "UpsampleResult": "mirrorkit.upsampling",
    "Check": "mirrorkit.checks",
    "VerifyConfig": "mirrorkit.config",
    "RecordingInfo": "mirrorkit.recording",
    "MirrorkitError": "mirrorkit.errors",
    "InputError": "mirrorkit.errors",
    "ConfigError": "mirrorkit.errors",
    "ModelError": "mirrorkit.errors",
    "OutputError": "mirrorkit.errors",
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
