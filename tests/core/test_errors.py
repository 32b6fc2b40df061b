"""The error hierarchy (mirrorkit.core.errors): structured places, limit errors with their data, and the
one-line message built from them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from mirrorkit.core.errors import ConfigError, InputError, ModelError, NotWithinLimits, Place
from mirrorkit.core.stream import PoseStream, Source
from mirrorkit.io import read_log
from mirrorkit.upsampling.params import UpsampleParams
from mirrorkit.upsampling.upsampler import Upsampler


@pytest.mark.parametrize(
    ("place", "text"),
    [
        (Place(line=12), "line 12"),
        (Place(line=12, column=3), "line 12, column 3"),
        (Place(line=12, column=3, text="Hand:RX"), "line 12, column 3 (Hand:RX)"),
        (Place(sample=7), "sample 7"),
        (Place(text="/tf message 4"), "/tf message 4"),
    ],
)
def test_a_place_prints_as_the_message_names_it_and_parses_back(place: Place, text: str) -> None:
    assert str(place) == text
    assert Place.parse(text) == place


@pytest.mark.parametrize(
    "text", ["t = 1.5 s", "rate_hz", "byte 0", "line x", "line 3, sample 4", "sample 1 (a) (b", ""]
)
def test_any_other_place_is_kept_as_its_text(text: str) -> None:
    place = Place.parse(text)
    assert str(place) == text
    assert place == Place(text=text)


def test_an_error_holds_the_place_and_prints_it() -> None:
    exc = InputError("bad value", path="log.csv", where=Place(line=5, column=2), hint="fix it")
    assert (exc.place, exc.where) == (Place(line=5, column=2), "line 5, column 2")
    assert exc.one_line() == "log.csv:line 5, column 2: bad value; fix it"
    assert exc.to_json()["where"] == "line 5, column 2"
    # A place given as text is the same place.
    assert InputError("bad value", path="log.csv", where="line 5, column 2", hint="fix it").place == exc.place
    assert ConfigError("x must be given", where="x").place == Place(text="x")
    assert InputError("no file").place is None and InputError("no file").where is None


def test_a_limit_error_carries_the_joint_the_value_and_the_limit() -> None:
    exc = NotWithinLimits("outside", joint="panda_joint4", value=0.0, lower=-3.0718, upper=-0.0698)
    assert isinstance(exc, ModelError) and exc.exit_code == 3
    assert (exc.joint, exc.value, exc.lower, exc.upper, exc.limit) == (
        "panda_joint4",
        0.0,
        -3.0718,
        -0.0698,
        -0.0698,
    )
    below = NotWithinLimits("outside", joint="j", value=-4.0, lower=-3.0, upper=3.0)
    assert below.limit == -3.0
    assert below.one_line() == "outside"


def test_a_reader_error_places_its_line_and_column(tmp_path: Path) -> None:
    # A VICON Nexus CSV with a letter O in a number: row 7 of the file, column 7 (TY).
    head = "Segments\n100\n,,Hand:Hand,,,,,\nFrame,Sub Frame,RX,RY,RZ,TX,TY,TZ\n,,deg,deg,deg,mm,mm,mm\n"
    rows = "1,0,0,0,90,100,200,300\n2,0,0,0,91,101,2O1,301\n"
    path = tmp_path / "bad.csv"
    path.write_text(head + rows, encoding="utf-8")
    with pytest.raises(InputError) as info:
        read_log(path)
    assert info.value.place == Place(line=7, column=7, text="Hand:Hand TY")
    assert info.value.one_line().startswith(f"{path}:line 7, column 7 (Hand:Hand TY): not a number")


def test_a_stage_error_places_its_sample() -> None:
    stream = PoseStream.from_arrays(
        np.array([0, 10, 10], dtype=np.int64),
        np.zeros((3, 3)),
        np.tile([1.0, 0.0, 0.0, 0.0], (3, 1)),
        Source(path="hand.csv", format="test", name="Hand"),
    )
    with pytest.raises(InputError) as info:
        Upsampler(UpsampleParams()).feed(stream)
    assert info.value.place == Place(sample=2)
