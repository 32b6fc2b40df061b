"""OptiTrack Motive CSV reader: round trips through the fixture writer (quaternion and Euler
rotations, length units, markers), selection, the Y-up finding, and a failure ladder in which every
bad input names the file, the place and a fix."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import FIXTURES
from scipy.spatial.transform import Rotation

from mirrorkit.core.errors import InputError, SelectionError
from mirrorkit.core.stream import LogContents, Selection
from mirrorkit.io import detect_format, read_log

sys.path.insert(0, str(FIXTURES))
import writers_optitrack

RATE = 120.0


def _poses(n: int = 60, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    p = np.cumsum(rng.normal(0.0, 0.002, (n, 3)), axis=0) + np.array([0.1, 1.2, -0.3])
    rotvec = np.cumsum(rng.normal(0.0, 0.02, (n, 3)), axis=0)
    angle = np.linalg.norm(rotvec, axis=1, keepdims=True)
    q = np.hstack([np.cos(angle / 2), np.sinc(angle / (2 * np.pi)) / 2 * rotvec])
    return p, q


def _same_rotation(a: np.ndarray, b: np.ndarray) -> float:
    """Largest 1 − |a·b| of the normalised quaternions (0 for the same rotation, q or −q)."""
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    return float(np.max(1.0 - np.abs(np.einsum("ij,ij->i", a, b))))


def _write(tmp_path: Path, **kwargs: object) -> tuple[Path, np.ndarray, np.ndarray, np.ndarray]:
    p, q = _poses()
    valid = np.ones(len(p), dtype=bool)
    valid[20:24] = False
    bodies = {"Hand": (p, q, valid), "Wand": (p + 0.5, q, None)}
    path = writers_optitrack.write_motive_csv(tmp_path / "take.csv", bodies, rate_hz=RATE, **kwargs)  # type: ignore[arg-type]
    return path, p, q, valid


@pytest.mark.parametrize("rotation_type", ["Quaternion", "XYZ", "ZYX", "YZX"])
@pytest.mark.parametrize("units", ["Meters", "Millimeters", "Centimeters"])
def test_round_trip(tmp_path: Path, rotation_type: str, units: str) -> None:
    path, p, q, valid = _write(tmp_path, rotation_type=rotation_type, length_units=units, first_frame=240)
    assert detect_format(path) == "optitrack-csv"
    contents = read_log(path, Selection(subject="Hand"))
    s = contents.stream
    assert contents.format == s.source.format == "optitrack-motive-csv"
    assert [(x.name, x.type, x.samples) for x in contents.streams] == [
        ("Hand", "optitrack/rigid-body", 60),
        ("Wand", "optitrack/rigid-body", 60),
    ]
    np.testing.assert_array_equal(s.valid, valid)
    np.testing.assert_allclose(s.p[valid], p[valid], atol=1e-6 * (1e3 if units == "Meters" else 1.0))
    assert _same_rotation(s.q[valid], q[valid]) < 1e-10
    assert not s.p[~valid].any() and not s.q[~valid].any()
    # Exact times from the frame numbers: frame / 120 Hz, from frame 240 (2 s).
    assert s.t_ns[0] == 2_000_000_000 and s.t_ns[1] == 2_008_333_333 and s.t_ns[3] == 2_025_000_000
    assert s.source.declared_rate_hz == RATE
    codes = [f.code for f in contents.findings]
    assert "y_up" in codes
    assert ("euler_angles" in codes) == (rotation_type != "Quaternion")
    (y_up,) = [f for f in contents.findings if f.code == "y_up"]
    assert "--up y" in y_up.message


def test_the_committed_fixture_is_y_up() -> None:
    s = read_log(FIXTURES / "hand_motive.csv", Selection(subject="Hand")).stream
    # The hand reaches forward and lifts: in Motive's frame the height is Y, not Z.
    height = s.p[s.valid, 1]
    assert np.ptp(height) > 0.05 and abs(float(np.median(s.p[s.valid, 2]))) < abs(float(np.median(height)))


def test_markers_are_fitted_as_a_rigid_body(tmp_path: Path) -> None:
    p, q = _poses(80, seed=3)
    offsets = {
        "Hand:M1": [0.03, 0, 0],
        "Hand:M2": [0, 0.04, 0],
        "Hand:M3": [0, 0, 0.05],
        "Hand:M4": [0.02, 0.02, 0],
    }
    rot = Rotation.from_quat(q[:, [1, 2, 3, 0]])
    markers = {name: p + rot.apply(np.asarray(off, dtype=float)) for name, off in offsets.items()}
    markers["Hand:M4"][10:15] = np.nan
    path = writers_optitrack.write_motive_csv(
        tmp_path / "m.csv", {"Hand": (p, q, None)}, markers, length_units="Millimeters"
    )
    contents = read_log(path, Selection(markers=("M1", "M2", "M3", "M4")))
    s = contents.stream
    assert s.source.name == "Hand:M1,Hand:M2,Hand:M3,Hand:M4"
    assert s.valid.all()
    # The origin is the markers' centroid (in metres: the file is in millimetres).
    assert np.linalg.norm(s.p[0] - np.mean([markers[n][0] for n in offsets], axis=0)) < 1e-6
    # The fitted body turns with the rigid body of the file (same rotation, other axes).
    rel_fit = Rotation.from_quat(s.q[:, [1, 2, 3, 0]])
    turn_fit = (rel_fit[0].inv() * rel_fit).magnitude()
    turn_true = (rot[0].inv() * rot).magnitude()
    np.testing.assert_allclose(turn_fit, turn_true, atol=1e-6)
    assert [f.code for f in contents.findings if f.code == "marker_subset"] == ["marker_subset"]
    assert [x.type for x in contents.streams].count("optitrack/marker") == 4


def test_selection_and_listing(tmp_path: Path) -> None:
    path, *_ = _write(tmp_path)
    with pytest.raises(SelectionError) as err:
        read_log(path)
    assert "2 rigid bodies found: Hand, Wand; choose one with --subject" in str(err.value)
    assert err.value.candidates == ("Hand", "Wand")
    with pytest.raises(SelectionError, match="--subject Foot matches none of the rigid bodies: Hand, Wand"):
        read_log(path, Selection(subject="Foot"))
    with pytest.raises(SelectionError, match="--topic does not apply to an OptiTrack Motive CSV"):
        read_log(path, Selection(topic="/tf"))
    assert read_log(path, Selection(subject="Wand")).stream.source.name == "Wand"


def test_markers_only_asks_for_markers(tmp_path: Path) -> None:
    p, _ = _poses()
    body = {"Hand": (p, np.tile([1.0, 0, 0, 0], (len(p), 1)), None)}
    path = writers_optitrack.write_motive_csv(
        tmp_path / "m.csv", body, {"A": p, "B": p + 0.1, "C": p + np.array([0, 0.1, 0])}
    )
    text = path.read_text().replace("Rigid Body", "Bone Marker")  # no pose asset left
    path.write_text(text)
    with pytest.raises(SelectionError, match=r"markers only \(4 markers\).*--markers A,B,C"):
        read_log(path)


def test_tab_separated_export_is_read_and_reported(tmp_path: Path) -> None:
    path, p, _, valid = _write(tmp_path)
    path.write_text(path.read_text().replace(",", "\t"))
    contents = read_log(path, Selection(subject="Hand"))
    np.testing.assert_allclose(contents.stream.p[valid], p[valid], atol=1e-6)
    assert "tab_delimited" in [f.code for f in contents.findings]


def test_time_column_without_a_rate(tmp_path: Path) -> None:
    path, *_ = _write(tmp_path, settings={"Export Frame Rate": "", "Capture Frame Rate": ""})
    contents = read_log(path, Selection(subject="Hand"))
    assert contents.stream.t_ns[1] == 8_333_000  # the Time (Seconds) column has 6 decimals
    assert contents.stream.source.declared_rate_hz is None
    assert "time_column" in [f.code for f in contents.findings]


def test_a_frame_count_that_differs_from_the_settings_is_reported(tmp_path: Path) -> None:
    path, *_ = _write(tmp_path, settings={"Total Exported Frames": "1000"})
    (f,) = [f for f in read_log(path, Selection(subject="Hand")).findings if f.code == "frame_count"]
    assert "declare 1000 exported frames, the file holds 60" in f.message


# --- failure ladder --------------------------------------------------------------------------------


def _text(tmp_path: Path, **kwargs: object) -> str:
    path, *_ = _write(tmp_path, crlf=False, **kwargs)
    return path.read_text()


def _ladder(text: str) -> list[tuple[str, str, str, str]]:
    lines = text.split("\n")
    head = "\n".join(lines[:7]) + "\n"
    rows = lines[7:]
    data = "\n".join(rows)
    return [
        # (case, file text, words in the message, where)
        ("settings only", lines[0] + "\n", "no Type row", "line 2"),
        ("header only", head, "no data rows", "line 8"),
        ("no Name row", text.replace(lines[3] + "\n", ""), "no Name row", "line 5"),
        ("no labels row", text.replace(lines[6] + "\n", ""), "row of labels", "line 6"),
        ("furlongs", text.replace("Length Units,Meters", "Length Units,Furlongs"), "'Furlongs'", "line 1"),
        (
            "no rotation type",
            text.replace("Rotation Type,Quaternion,", "").replace(",W,", ",V,"),
            "no Rotation Type",
            "line 1",
        ),
        (
            "unknown rotation type",
            text.replace("Rotation Type,Quaternion", "Rotation Type,Rodrigues"),
            "'Rodrigues'",
            "line 1",
        ),
        (
            "rate of zero",
            text.replace("Export Frame Rate,120.000000", "Export Frame Rate,0"),
            "positive number",
            "line 1",
        ),
        (
            "non-numeric cell",
            head + data.replace("0.008333", "0.OO8333", 1),
            "not a number: '0.OO8333'",
            "line 9, column 2",
        ),
        ("short row", head + data.replace("\n", ",1\n", 1), "cells, the header", "line 8"),
        (
            "fractional frame",
            head + data.replace("1,0.008333", "1.5,0.008333", 1),
            "whole number",
            "line 9, column 1",
        ),
        ("cut inside the last row", text.rstrip("\n")[:-3], "ends inside a row", f"line {len(lines) - 1}"),
        ("missing W", text.replace(",W,", ",V,"), "no Rotation W column", "line 7"),
        ("not the settings row", "Format Versio\n" + text, "not a known log format", "1"),
    ]


def test_failure_ladder(tmp_path: Path) -> None:
    text = _text(tmp_path)
    for case, bad, words, where in _ladder(text):
        path = tmp_path / "bad.csv"
        path.write_text(bad)
        with pytest.raises(InputError) as info:
            read_log(path, Selection(subject="Hand"))
        err = info.value
        message = err.one_line()
        assert words in message, (case, message)
        assert err.where == where, (case, message)
        assert message.startswith(f"{path}:{where}: "), case
        assert err.hint, case


def test_ladder_every_truncation_is_read_or_refused(tmp_path: Path) -> None:
    """Cut a small valid file after every byte: it reads (cut after a whole row), or it is refused;
    a value cut short is never read."""
    p, q = _poses(3)
    data = writers_optitrack.write_motive_csv(tmp_path / "full.csv", {"Hand": (p, q, None)}).read_bytes()
    path = tmp_path / "cut.csv"
    outcomes = {"read": 0, "refused": 0}
    for cut in range(1, len(data)):
        path.write_bytes(data[:cut])
        try:
            contents = read_log(path)
        except InputError as exc:
            assert exc.path == str(path)
            outcomes["refused"] += 1
        else:
            assert isinstance(contents, LogContents)
            assert data[:cut].endswith(b"\r\n") or data[:cut].endswith(b"\r")
            n = len(contents.stream)
            np.testing.assert_allclose(contents.stream.p[:n], p[:n], atol=1e-6)
            outcomes["read"] += 1
    assert outcomes["read"] > 0 and outcomes["refused"] > 0


@pytest.mark.parametrize("cells", [1, 100], ids=["row by row", "a few rows"])
def test_rows_parsed_in_chunks_give_the_whole_table(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, cells: int
) -> None:
    import mirrorkit.io.csvtext as csvtext

    text = _text(tmp_path)
    lines = text.split("\n")
    cells_30 = lines[7 + 30].split(",")
    cells_30[2:9] = [""] * 7  # an occlusion: empty cells, one sample invalid
    holes = "\n".join([*lines[: 7 + 30], ",".join(cells_30), *lines[7 + 31 :]])
    cases = {"good": text, "holes": holes} | {case: bad for case, bad, _, _ in _ladder(text)}

    paths = {name: tmp_path / f"case{i}.csv" for i, name in enumerate(cases)}
    for name, path in paths.items():
        path.write_text(cases[name])

    def outcome(path: Path) -> object:
        try:
            contents = read_log(path, Selection(subject="Hand"))
        except InputError as exc:
            return exc.one_line()
        s = contents.stream
        return tuple(a.tobytes() for a in (s.t_ns, s.p, s.q, s.valid)), contents.findings, contents.streams

    whole = {name: outcome(path) for name, path in paths.items()}
    assert isinstance(whole["good"], tuple) and isinstance(whole["holes"], tuple)
    assert whole["good"][0] != whole["holes"][0]
    monkeypatch.setattr(csvtext, "CHUNK_CELLS", cells)
    for name, path in paths.items():
        assert outcome(path) == whole[name], name


@pytest.mark.parametrize("size", [1, 2, 7, 97, 4096])
def test_file_read_in_chunks_of_any_size_gives_the_whole_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, size: int
) -> None:
    """The file is read from disk CHUNK_BYTES at a time: chunks that end anywhere (inside a CR LF
    too) give the stream, findings and error line of one piece."""
    import mirrorkit.io.csvtext as csvtext

    text = _text(tmp_path)
    lines = text.split("\n")
    cases = {case: bad for case, bad, _, _ in _ladder(text)} | {
        "lf": text,
        "crlf": text.replace("\n", "\r\n"),
        "cr": text.replace("\n", "\r"),
        "mixed": "".join(line + ("\n", "\r\n", "\r")[k % 3] for k, line in enumerate(lines[:-1])),
        "blank lines after": text + "\n \n\n",
        "tabs": text.replace(",", "\t"),
        "latin-1 name": text.replace("Hand", "Händ"),
    }
    paths = {name: tmp_path / f"chunks{i}.csv" for i, name in enumerate(cases)}
    names = {path: "Händ" if "latin-1" in name else "Hand" for name, path in paths.items()}
    for name, path in paths.items():
        path.write_bytes(cases[name].encode("latin-1" if "latin-1" in name else "utf-8"))

    def outcome(path: Path) -> object:
        try:
            contents = read_log(path, Selection(subject=names[path]))
        except InputError as exc:
            return exc.one_line()
        s = contents.stream
        return tuple(a.tobytes() for a in (s.t_ns, s.p, s.q, s.valid)), contents.findings, contents.streams

    whole = {name: outcome(path) for name, path in paths.items()}
    assert all(path.stat().st_size < csvtext.CHUNK_BYTES for path in paths.values())  # one piece
    assert isinstance(whole["lf"], tuple)
    for name in ("crlf", "cr", "mixed"):
        assert whole[name] == whole["lf"], name
    assert isinstance(whole["tabs"], tuple) and whole["tabs"][1][0].code == "tab_delimited"
    latin1 = whole["latin-1 name"]
    assert isinstance(latin1, tuple) and "encoding" in {f.code for f in latin1[1]}
    monkeypatch.setattr(csvtext, "CHUNK_BYTES", size)
    for name, path in paths.items():
        assert outcome(path) == whole[name], name


def _with_solved_markers(tmp_path: Path) -> Path:
    """A take with the rigid body Hand, its three markers measured (type Marker) and the same three
    where the body puts them (type Rigid Body Marker), under the same names, as Motive writes them."""
    rng = np.random.default_rng(2)
    n = 40
    p, q = np.zeros((n, 3)), np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
    body = np.array([[0.0, 0.0, 0.0], [0.08, 0.0, 0.01], [0.02, 0.06, 0.0]])
    measured = {f"Hand:Marker{k + 1}": body[k] + 1e-4 * rng.normal(size=(n, 3)) for k in range(3)}
    path = writers_optitrack.write_motive_csv(
        tmp_path / "take.csv", {"Hand": (p, q, None)}, measured, crlf=False
    )
    lines = path.read_text().split("\n")
    rows = {line.split(",")[1]: i for i, line in enumerate(lines[:7]) if line.startswith(",")}
    kinds = next(i for i, line in enumerate(lines) if line.startswith(",,"))
    extra = {
        rows["Type"]: ["Rigid Body Marker"] * 9,
        rows["Name"]: [f"Hand:Marker{k // 3 + 1}" for k in range(9)],
    }
    extra[rows["ID"]] = ['"1"'] * 9
    extra[kinds], extra[kinds + 1] = ["Position"] * 9, ["X", "Y", "Z"] * 3
    for i, cells in extra.items():
        lines[i] += "," + ",".join(cells)
    for i in range(kinds + 2, len(lines)):
        if lines[i]:
            lines[i] += "," + ",".join(f"{x:.6f}" for x in body.reshape(-1))
    path.write_text("\n".join(lines))
    return path


def test_solved_and_measured_markers_are_told_apart(tmp_path: Path) -> None:
    """Motive names a rigid body's solved markers as its measured ones: listed under one name,
    ``--markers`` took one of the two without a word. The solved ones are listed as
    ``NAME [rigid body marker]`` and each name selects its own columns."""
    path = _with_solved_markers(tmp_path)
    contents = read_log(path)
    names = [i.name for i in contents.streams]
    assert names == ["Hand", *[f"Hand:Marker{k}" for k in (1, 2, 3)]] + [
        f"Hand:Marker{k} [rigid body marker]" for k in (1, 2, 3)
    ]
    assert len(set(names)) == len(names)
    measured = read_log(path, Selection(markers=("Marker1", "Marker2", "Marker3")))
    solved = read_log(
        path, Selection(markers=tuple(f"Hand:Marker{k} [rigid body marker]" for k in (1, 2, 3)))
    )
    # The solved markers sit exactly on the body: no residual; the measured ones carry their noise.
    assert measured.stream.source.name == "Hand:Marker1,Hand:Marker2,Hand:Marker3"
    assert not np.allclose(measured.stream.p, solved.stream.p, atol=1e-6)
    np.testing.assert_allclose(
        solved.stream.p,
        np.tile(np.mean(np.array([[0.0, 0.0, 0.0], [0.08, 0.0, 0.01], [0.02, 0.06, 0.0]]), axis=0), (40, 1)),
        atol=1e-9,
    )


@pytest.mark.parametrize("header_rows", [True, False])
def test_an_export_without_assets_is_not_cut_short(tmp_path: Path, header_rows: bool) -> None:
    """A whole Motive export of a take with no asset chosen holds frames and times only: say so,
    not "is the file cut short?"."""
    p, q = _poses(3)
    text = writers_optitrack.write_motive_csv(
        tmp_path / "full.csv", {"Hand": (p, q, None)}, crlf=False
    ).read_text()
    lines = text.split("\n")
    head = [lines[0], ""] + ([",Type", ",Name", ",ID", ","] if header_rows else [])
    rows = [",".join(line.split(",")[:2]) for line in lines if line[:1].isdigit()]
    path = tmp_path / "empty.csv"
    path.write_text("\n".join([*head, "Frame,Time (Seconds)", *rows, ""]))
    with pytest.raises(InputError) as info:
        read_log(path)
    assert "no rigid body, bone or marker: only frame numbers and times" in info.value.what
    assert "cut short" not in str(info.value)
