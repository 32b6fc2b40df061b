"""``python copies_cli.py VARIANT mirrorkit-args...``: the ``mirrorkit`` command line, with one of
mirrorkit's own copies of a dependency swapped for the library's way of doing the same
(``tests/bench/test_bench_copies.py``):

- ``own``: mirrorkit as installed;
- ``mcap-writer``: MCAP files written by the ``mcap`` package's :class:`mcap.writer.Writer`, one
  ``add_message`` per message (the payloads still serialised in bulk with numpy), instead of
  :class:`mirrorkit.io.mcap_write.FixedSizeMcapWriter`;
- ``python-format``: CSV rows formatted by Python's ``%`` operator (``"%d,%.12g,..." % row``), the
  bytes the compiled formatter (:mod:`mirrorkit.io.csv_format`) reproduces.
"""

from __future__ import annotations

import sys
from typing import Any, BinaryIO

import numpy as np
import numpy.typing as npt


class LibraryMcapWriter:
    """The interface of ``FixedSizeMcapWriter`` on the ``mcap`` package's own Writer."""

    def __init__(self, stream: BinaryIO, **fields: Any) -> None:
        """The keyword arguments of ``FixedSizeMcapWriter`` (schema, channel, message size, header)."""
        from mcap.writer import CompressionType, Writer

        self._writer = Writer(stream, compression=CompressionType.ZSTD)
        self._writer.start(profile=fields.get("profile", "ros2"), library=fields.get("library", "mirrorkit"))
        schema = self._writer.register_schema(
            fields["schema_name"], fields["schema_encoding"], fields["schema_data"]
        )
        self._channel = self._writer.register_channel(fields["topic"], fields["message_encoding"], schema)
        self._sequence = 0

    def add(self, log_time_ns: npt.NDArray[np.int64], payloads: npt.NDArray[np.uint8]) -> None:
        add = self._writer.add_message
        channel = self._channel
        for t, row in zip(log_time_ns.tolist(), payloads, strict=True):
            add(channel, t, row.tobytes(), t, self._sequence)
            self._sequence += 1

    def add_metadata(self, name: str, data: dict[str, str]) -> None:
        self._writer.add_metadata(name, data)

    def finish(self) -> None:
        self._writer.finish()


def python_csv_rows(t_ns: npt.NDArray[np.int64], values: npt.NDArray[np.float64]) -> bytes:
    """The rows of :func:`mirrorkit.io.csv_format.csv_rows` by Python's own ``%.12g``."""
    fmt = "%d" + ",%.12g" * values.shape[1] + "\n"
    return "".join([fmt % (t, *row) for t, row in zip(t_ns.tolist(), values.tolist(), strict=True)]).encode()


def main(argv: list[str]) -> Any:
    variant, args = argv[0], argv[1:]
    if variant == "mcap-writer":
        from mirrorkit.io import mcap_write

        mcap_write.FixedSizeMcapWriter = LibraryMcapWriter  # type: ignore[misc,assignment]
    elif variant == "python-format":
        from mirrorkit.io import csv_format

        csv_format.csv_rows = python_csv_rows
    elif variant != "own":
        raise SystemExit(f"unknown variant {variant}")
    from mirrorkit.cli.main import main as cli_main

    sys.argv = ["mirrorkit", *args]
    return cli_main()


if __name__ == "__main__":
    main(sys.argv[1:])
