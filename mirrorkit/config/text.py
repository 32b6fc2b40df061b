"""The config keys as people read and write them: a value as TOML text, each key's default in words,
the options' help, the table of keys in docs/cli.md, and ``--set TABLE.KEY=VALUE`` parsed and
checked (an unknown key names the close ones)."""

from __future__ import annotations

import difflib
import tomllib
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

from mirrorkit.config import KEYS, Key, check_value, default
from mirrorkit.core.errors import ConfigError

if TYPE_CHECKING:
    pass


def value_text(value: Any) -> str:
    """A value as TOML writes it: ``true``, ``2``, ``1e-10``, ``[0, 0, 0]``, ``"panda"`` as ``panda``."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(value_text(v) for v in value) + "]"
    return str(value)


def default_text(table: str, key: str) -> str:
    """The default of a key in words, for the help and docs/cli.md."""
    if table == "limits":
        return "the robot's"
    value = default(table, key)
    return KEYS[table][key].unset if value is None else value_text(value)


def option_help(table: str, key: str, extra: str = "") -> str:
    """The help of the option that sets ``[table] key``: what it sets, its unit and its default,
    from :data:`KEYS` and the dataclass (never written twice)."""
    spec = KEYS[table][key]
    unit = f" [{spec.unit}]" if spec.unit else ""
    text = spec.help[:1].upper() + spec.help[1:] + unit + extra
    return f"{text} (default {default_text(table, key)}; [{table}] {key})."


def keys_markdown() -> str:
    """The table of every key (docs/cli.md, "Config keys"), made from :data:`KEYS` and the defaults."""
    lines = ["| table | key | type and range | default | what it sets |", "|---|---|---|---|---|"]
    for table, keys in KEYS.items():
        for key, spec in keys.items():
            lines.append(
                f"| `[{table}]` | `{key}` | {spec.describe()} | {default_text(table, key)} | {spec.help} |"
            )
    return "\n".join(lines) + "\n"


def _close_keys(name: str) -> list[str]:
    """The keys closest to ``name`` (``table.key``), the closest first: the same key in another
    table, then the nearest spellings of the whole name and of the key alone."""
    names = [f"{t}.{k}" for t, keys in KEYS.items() for k in keys]
    key = name.rpartition(".")[2]
    close = [n for n in names if n.rpartition(".")[2] == key]
    close += difflib.get_close_matches(name, names, n=4, cutoff=0.8)
    for near in difflib.get_close_matches(key, [n.rpartition(".")[2] for n in names], n=3, cutoff=0.75):
        close += [n for n in names if n.rpartition(".")[2] == near]
    return list(dict.fromkeys(close))[:5]


def _toml_value(text: str, spec: Key) -> Any:
    """The value of ``--set table.key=TEXT``, in TOML's syntax; a bare word for a name or a choice."""
    try:
        doc = tomllib.loads(f"v = {text}")
    except (tomllib.TOMLDecodeError, RecursionError):
        doc = None
    if doc is not None and list(doc) == ["v"]:
        return doc["v"]
    if any(k in {"text", "choice"} for k in spec.kind.split("|")):
        return text.strip()
    raise ConfigError(
        f"not a TOML value: {text!r}", hint=f'it is {spec.describe()}, e.g. 0.2, true, [1, 2, 3], "name"'
    )


def parse_set(items: Iterable[str], tables: Sequence[str] = tuple(KEYS)) -> dict[str, dict[str, Any]]:
    """The ``--set table.key=value`` settings of a command line as ``{table: {key: value}}``, each
    value in TOML syntax and checked against :data:`KEYS` (the last of two for one key wins).

    Args:
        items: The ``table.key=value`` texts.
        tables: The tables the command reads (``upsample`` reads only ``[upsample]``).

    Raises:
        ConfigError: not ``table.key=value``, an unknown key (the hint lists the close ones), a
            table the command does not read, or a value of the wrong type or out of range; its
            ``where`` is the ``table.key``.
    """
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        name, sep, text = item.partition("=")
        name = name.strip()
        table, dot, key = name.partition(".")
        if not sep or not dot:
            raise ConfigError(
                f"{item!r} is not table.key=value", where=name, hint="e.g. --set upsample.max_gap_s=0.2"
            )
        if key not in KEYS.get(table, {}):
            close = _close_keys(name)
            raise ConfigError(
                "unknown key",
                where=name,
                hint=("close ones: " + ", ".join(close))
                if close
                else "the keys are in docs/cli.md, Config keys",
            )
        if table not in tables:
            raise ConfigError(
                f"this command does not read [{table}]",
                where=name,
                hint="it reads " + ", ".join(f"[{t}]" for t in tables),
            )
        spec = KEYS[table][key]
        try:
            value = check_value(table, key, _toml_value(text, spec))
        except ConfigError as exc:
            raise ConfigError(exc.what, where=name, hint=exc.hint) from None
        out.setdefault(table, {})[key] = value
    return out
