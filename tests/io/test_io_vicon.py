"""VICON Nexus and Tracker CSV reader: round trips through the fixture writers, real exports, and a
failure ladder in which every bad input names the file, the place and a fix."""

from __future__ import annotations

import sys
from fractions import Fraction
from pathlib import Path

import numpy as np
import pytest
from conftest import FIXTURES, realdata
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from mirrorkit.core.errors import InputError, SelectionError
from mirrorkit.core.stream import LogContents, Selection
from mirrorkit.io import read_log, vicon_columns
from mirrorkit.io.vicon_columns import helical_to_quat

sys.path.insert(0, str(FIXTURES))
from writers_vicon import (
    quat_to_helical,
    write_nexus_markers_csv,
    write_nexus_segments_csv,
    write_tracker_csv,
)

HAND_MARKERS = ("STYLr", "INDEX", "LATH")


def _poses(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    p = rng.uniform(-1.5, 1.5, size=(n, 3))
    q = Rotation.random(n, random_state=seed).as_quat()[:, [3, 0, 1, 2]]
    valid = rng.random(n) > 0.2
    return p, q, valid


def _same_rotation(a: np.ndarray, b: np.ndarray, atol: float = 1e-7) -> bool:
    """q and −q are the same rotation."""
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    return bool(np.allclose(np.abs(np.sum(a * b, axis=1)), 1.0, atol=atol))


def _write(path: Path, text: str) -> Path:
    path.write_bytes(text.replace("\n", "\r\n").encode())
    return path


SEGMENTS_HEAD = "Segments\n100\n,,Hand:Hand,,,,,\nFrame,Sub Frame,RX,RY,RZ,TX,TY,TZ\n,,deg,deg,deg,mm,mm,mm\n"
ROWS = "1,0,0,0,90,100,200,300\n2,0,0,0,91,101,201,301\n3,0,0,0,92,102,202,302\n"


# --- round trips -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("bom", "crlf", "devices", "first_frame"),
    [(False, True, True, 1), (True, True, False, 1), (False, False, True, 1000), (True, False, False, 0)],
)
def test_segments_round_trip(tmp_path: Path, bom: bool, crlf: bool, devices: bool, first_frame: int) -> None:
    n = 200
    p, q, valid = _poses(n)
    path = write_nexus_segments_csv(
        tmp_path / "seg.csv",
        None,
        p,
        q,
        valid,
        first_frame=first_frame,
        with_devices_block=devices,
        bom=bom,
        crlf=crlf,
    )
    contents = read_log(path, Selection())
    s = contents.stream
    assert contents.format == "vicon-nexus-csv"
    assert [(i.name, i.type, i.samples) for i in contents.streams] == [("Hand:Hand", "vicon/segment", n)]
    assert s.source.format == "vicon-nexus-csv" and s.source.name == "Hand:Hand"
    assert s.source.declared_rate_hz == 100.0
    assert (s.t_ns == (np.arange(n) + first_frame - 1) * 10_000_000).all()
    assert (s.valid == valid).all()
    assert np.allclose(s.p[valid], p[valid], atol=1e-9)
    assert _same_rotation(s.q[valid], q[valid])
    assert (s.p[~valid] == 0).all() and (s.q[~valid] == 0).all()
    assert contents.findings == ()


@pytest.mark.parametrize(("length_unit", "angle_unit"), [("m", "rad"), ("cm", "deg"), ("mm", "rad")])
def test_units_row_is_honoured(tmp_path: Path, length_unit: str, angle_unit: str) -> None:
    p, q, _ = _poses(20, seed=1)
    path = write_nexus_segments_csv(
        tmp_path / "u.csv", None, p, q, None, length_unit=length_unit, angle_unit=angle_unit
    )
    s = read_log(path).stream
    assert np.allclose(s.p, p, atol=1e-6)
    assert _same_rotation(s.q, q, atol=1e-6)


@pytest.mark.parametrize("rotation_first", [True, False])
def test_tracker_round_trip(tmp_path: Path, rotation_first: bool) -> None:
    n = 150
    p, q, valid = _poses(n, seed=2)
    path = write_tracker_csv(
        tmp_path / "t.csv", None, p, q, valid, name="Wand", rotation_first=rotation_first
    )
    contents = read_log(path)
    s = contents.stream
    assert contents.format == "vicon-tracker-csv" and s.source.format == "vicon-tracker-csv"
    assert [(i.name, i.type) for i in contents.streams] == [("Wand:Wand", "vicon/object")]
    assert (s.t_ns == np.arange(n) * 10_000_000).all()
    assert (s.valid == valid).all()
    assert np.allclose(s.p[valid], p[valid], atol=1e-9)
    assert np.allclose(s.q[valid], q[valid], atol=1e-9)  # Tracker's quaternion passes through, same sign
    lost = [f for f in contents.findings if f.code == "tracking_lost"]
    assert lost and lost[0].count == int((~valid).sum())


def test_markers_round_trip_fits_the_hand(tmp_path: Path) -> None:
    n = 300
    rng = np.random.default_rng(3)
    body = np.array([[0.0, 0.0, 0.0], [0.08, 0.0, 0.01], [0.02, 0.06, 0.0], [0.05, 0.03, 0.03]])
    rot = Rotation.random(n, random_state=4).as_matrix()
    t = rng.uniform(-1.0, 1.0, size=(n, 3))
    world = np.einsum("nij,mj->nmi", rot, body) + t[:, None, :]
    hidden = rng.random((n, 4)) < 0.15
    hidden[0] = False
    markers = {name: np.where(hidden[:, k, None], np.nan, world[:, k]) for k, name in enumerate("ABCD")}
    path = write_nexus_markers_csv(tmp_path / "m.csv", None, markers, 100, subject="Hand")
    contents = read_log(path, Selection(markers=("A", "Hand:B", "C", "D")))
    s = contents.stream
    assert s.source.name == "Hand:A,Hand:B,Hand:C,Hand:D"
    assert [i.type for i in contents.streams] == ["vicon/marker"] * 4
    assert (s.valid == ((~hidden).sum(axis=1) >= 3)).all()
    # Body frame: origin at the marker centroid, axes = world axes at the first complete frame.
    expect_p = np.einsum("nij,j->ni", rot, body.mean(axis=0)) + t
    assert np.allclose(s.p[s.valid], expect_p[s.valid], atol=2e-6)
    r_fit = Rotation.from_quat(s.q[s.valid][:, [1, 2, 3, 0]]).as_matrix()
    assert np.allclose(r_fit, (rot @ rot[0].T)[s.valid], atol=1e-4)
    subset = [f for f in contents.findings if f.code == "marker_subset"]
    assert subset and subset[0].count == int((s.valid & hidden.any(axis=1)).sum())
    assert not any(f.code == "rigid_fit_residual" for f in contents.findings)


def test_non_rigid_markers_are_reported(tmp_path: Path) -> None:
    n = 100
    k = np.arange(n)
    a = np.column_stack([k * 1e-3, np.zeros(n), np.zeros(n)])
    slide = np.sin(k / 5)[:, None] * [0.02, 0, 0]  # D slides 2 cm along x: not rigid
    offsets = np.array([[0.0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.05, 0.05, 0.05]])
    markers = {name: a + off for name, off in zip("ABCD", offsets, strict=True)}
    markers["D"] = markers["D"] + slide
    path = write_nexus_markers_csv(tmp_path / "m.csv", None, markers)
    contents = read_log(path, Selection(markers=("A", "B", "C", "D")))
    found = [f for f in contents.findings if f.code == "rigid_fit_residual"]
    assert found and found[0].details["rms_p95_m"] > 0.003
    assert "Hand:A, Hand:B, Hand:C, Hand:D" in found[0].message


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(
    rate=st.sampled_from(["100", "119.88", "250", "59.94", "1000", "33.333"]),
    first=st.integers(-5, 10**6),
)
def test_time_is_exact_from_frame_and_rate(tmp_path: Path, rate: str, first: int) -> None:
    frames = first + np.array([0, 1, 2, 5, 3])  # frames going backwards are read as they are
    rows = "".join(f"{f},0,0,0,0,1,2,3\n" for f in frames)
    path = _write(tmp_path / "r.csv", SEGMENTS_HEAD.replace("\n100\n", f"\n{rate}\n") + rows)
    s = read_log(path).stream
    r = Fraction(rate)
    expect = [round(Fraction(int(f) - 1) / r * 10**9) for f in frames]
    assert s.t_ns.tolist() == expect
    assert s.source.declared_rate_hz == float(r)


def test_sub_frames_count_at_the_block_rate(tmp_path: Path) -> None:
    rows = "1,0,0,0,0,1,2,3\n1,1,0,0,0,1,2,3\n2,0,0,0,0,1,2,3\n2,1,0,0,0,1,2,3\n"
    path = _write(tmp_path / "s.csv", SEGMENTS_HEAD.replace("\n100\n", "\n200\n") + rows)
    assert read_log(path).stream.t_ns.tolist() == [0, 5_000_000, 10_000_000, 15_000_000]


# --- rotations -------------------------------------------------------------------------------------


def test_helical_vector_conversion_is_exact() -> None:
    r = Rotation.random(300, random_state=5).as_rotvec()
    r = np.vstack([r, np.zeros((1, 3)), [[1e-12, 0, 0]], [[np.pi, 0, 0]]])
    q = helical_to_quat(r)
    expect = Rotation.from_rotvec(r).as_quat()[:, [3, 0, 1, 2]]
    assert np.allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    assert _same_rotation(q, expect, atol=1e-14)
    assert (q[-3] == [1.0, 0.0, 0.0, 0.0]).all()


def test_helical_flip_near_180_degrees_is_the_same_rotation(tmp_path: Path) -> None:
    # A rotation about z going through 180°: Nexus writes 179.9° about +z, then 179.9° about -z
    # for 180.1°. The reader converts faithfully; q jumps to about -q, the same rotation.
    axis = np.array([0.0, 0.6, 0.8])
    angles = np.deg2rad([179.8, 179.9, 180.1, 180.2])
    q_true = np.column_stack([np.cos(angles / 2), np.sin(angles / 2)[:, None] * axis])
    r = quat_to_helical(q_true)
    assert np.dot(r[1], r[2]) < 0  # the written helical vector flips
    path = write_nexus_segments_csv(tmp_path / "flip.csv", None, np.zeros((4, 3)), q_true, None)
    q = read_log(path).stream.q
    assert _same_rotation(q, q_true, atol=1e-12)
    assert np.dot(q[1], q[2]) < -0.99  # hemisphere jump left for mirrorkit.prepare.clean


# --- blocks and selection --------------------------------------------------------------------------


JOINTS_AND_MODEL = (
    "Joints\n100\n,,Hand:Wrist,,,,,,Hand:Elbow,,\nFrame,Sub Frame,RX,RY,RZ,TX,TY,TZ,RX,RY,RZ\n"
    ",,deg,deg,deg,mm,mm,mm,deg,deg,deg\n1,0,1,2,3,4,5,6,7,8,9\n2,0,1,2,3,4,5,6,7,8,9\n"
    ",,,,,,,,,,\n"
    "Model Outputs\n100\n,,Hand:ElbowAngles,,\nFrame,Sub Frame,X,Y,Z\n,,deg,deg,deg\n1,0,1,2,3\n2,0,1,2,3\n"
)


def test_joints_and_model_outputs(tmp_path: Path) -> None:
    path = _write(tmp_path / "j.csv", JOINTS_AND_MODEL)
    contents = read_log(path)
    assert [(i.name, i.type) for i in contents.streams] == [
        ("Hand:Wrist", "vicon/joint"),
        ("Hand:Elbow", "vicon/joint-angles"),
    ]
    s = contents.stream  # the one pose-like stream is chosen
    assert s.source.name == "Hand:Wrist"
    assert np.allclose(s.p[0], [0.004, 0.005, 0.006])
    with pytest.raises(SelectionError, match="joint with angles only") as info:
        read_log(path, Selection(subject="Elbow"))
    assert info.value.candidates == ("Hand:Wrist",)


def test_devices_block_is_walked_past(tmp_path: Path) -> None:
    p, q, _ = _poses(30, seed=6)
    path = write_nexus_segments_csv(tmp_path / "d.csv", None, p, q, None, with_devices_block=True)
    data = path.read_bytes()
    assert data.startswith(b"Devices,") and b"\r\n300," in data
    s = read_log(path).stream
    assert len(s) == 30 and s.source.declared_rate_hz == 100.0


def _two_segments(tmp_path: Path) -> Path:
    p, q, _ = _poses(10, seed=7)
    extra = {"Other:Hand": (p + 1.0, q, None), "Hand:Finger": (p + 2.0, q, None)}
    return write_nexus_segments_csv(tmp_path / "two.csv", None, p, q, None, extra_segments=extra)


def test_subject_matching(tmp_path: Path) -> None:
    path = _two_segments(tmp_path)
    assert read_log(path, Selection(subject="Hand:Hand")).stream.source.name == "Hand:Hand"
    assert read_log(path, Selection(subject="Finger")).stream.source.name == "Hand:Finger"
    assert read_log(path, Selection(subject="Other")).stream.source.name == "Other:Hand"
    with pytest.raises(
        SelectionError, match=r"--subject Hand matches several subjects: Hand:Hand, Other:Hand"
    ):
        read_log(path, Selection(subject="Hand"))
    with pytest.raises(SelectionError, match="matches none of the subjects") as info:
        read_log(path, Selection(subject="Foot"))
    assert info.value.candidates == ("Hand:Hand", "Other:Hand", "Hand:Finger")


def test_topic_does_not_apply(tmp_path: Path) -> None:
    path = _write(tmp_path / "s.csv", SEGMENTS_HEAD + ROWS)
    with pytest.raises(SelectionError, match="--topic does not apply"):
        read_log(path, Selection(topic="/pose"))


def test_tracker_variants(tmp_path: Path) -> None:
    helical = (
        "Objects\n100\n,,Global Angle Wand:Wand,,,Global Translation Wand:Wand,,\n"
        "Frame,Sub Frame,RX,RY,RZ,TX,TY,TZ\n,,rad,rad,rad,mm,mm,mm\n1,0,0,0,1.5,1,2,3\n2,0,0,0,0,0,0,0\n"
    )
    contents = read_log(_write(tmp_path / "h.csv", helical))
    assert contents.stream.valid.tolist() == [True, False]
    assert _same_rotation(contents.stream.q[:1], np.array([[np.cos(0.75), 0, 0, np.sin(0.75)]]))
    euler = helical.replace("Global Angle Wand", "Global Angle (Euler XYZ) Wand")
    with pytest.raises(InputError, match=r"Global Angle \(Euler XYZ\)") as info:
        read_log(_write(tmp_path / "e.csv", euler))
    assert "Quaternion" in (info.value.hint or "") and info.value.where == "line 3"


def test_empty_length_unit_is_taken_as_mm_and_reported(tmp_path: Path) -> None:
    path = _write(
        tmp_path / "s.csv", SEGMENTS_HEAD.replace(",,deg,deg,deg,mm,mm,mm", ",,deg,deg,deg,,,") + ROWS
    )
    contents = read_log(path)
    assert np.allclose(contents.stream.p[0], [0.1, 0.2, 0.3])
    assert [f.code for f in contents.findings] == ["assumed_unit"]


def test_nan_and_empty_cells_make_samples_invalid(tmp_path: Path) -> None:
    rows = (
        "1,0,0,0,90,100,200,300\n2,0,0,0,NaN,101,201,301\n3,0,0,0,92,,202,302\n4,0,0,0,1,inf,1,1\n"
        "5,0,0,0,1,1,1\n"
    )
    contents = read_log(_write(tmp_path / "n.csv", SEGMENTS_HEAD + rows))
    s = contents.stream
    assert s.valid.tolist() == [True, False, False, False, False]
    assert np.isfinite(s.p).all() and np.isfinite(s.q).all()
    assert (s.p[1:] == 0).all() and (s.q[1:] == 0).all()
    codes = {f.code: f for f in contents.findings}
    assert codes["non_finite_cells"].count == 2 and "line 7" in codes["non_finite_cells"].message
    assert codes["short_rows"].count == 1


# --- real exports ----------------------------------------------------------------------------------


def _obvious_visible(path: Path, names: tuple[str, ...]) -> np.ndarray:
    """The slow obvious reading: which frames show all of ``names`` (by the group row)."""
    lines = path.read_text().splitlines()
    groups = lines[2].split(",")
    cols = [groups.index(f"Daphnee:{n}") for n in names]
    rows = [ln.split(",") for ln in lines[5:] if ln.strip(",")]
    return np.array([all(r[c] != "" and r[c + 1] != "" and r[c + 2] != "" for c in cols) for r in rows])


@pytest.mark.parametrize("names", [HAND_MARKERS, tuple(f"Daphnee:{m}" for m in HAND_MARKERS)])
def test_real_pyomeca_hand_markers(names: tuple[str, ...]) -> None:
    path = realdata("pyomeca_markers.csv")
    contents = read_log(path, Selection(markers=names))
    s = contents.stream
    assert len(contents.streams) == 51 and all(
        i.type == "vicon/marker" and i.samples == 580 for i in contents.streams
    )
    assert len(s) == 580 and s.source.declared_rate_hz == 100.0
    assert s.source.name == "Daphnee:STYLr,Daphnee:INDEX,Daphnee:LATH"
    assert (np.diff(s.t_ns) == 10_000_000).all() and s.t_ns[0] == 0
    assert s.valid.all()  # these three are never occluded
    assert (np.abs(s.p) < 3.0).all() and 0.3 < np.linalg.norm(s.p, axis=1).mean() < 2.0  # metres, a lab
    assert np.allclose(np.linalg.norm(s.q, axis=1), 1.0)
    # Skin markers across the wrist are not quite rigid: a few millimetres.
    residual = [f for f in contents.findings if f.code == "rigid_fit_residual"]
    assert residual and 0.003 < residual[0].details["rms_max_m"] < 0.01


def test_real_pyomeca_occlusion_gaps() -> None:
    path = realdata("pyomeca_markers.csv")
    names = ("STYLu", "LASTC", "MEDH")
    s = read_log(path, Selection(markers=names)).stream
    expect = _obvious_visible(path, names)
    assert (s.valid == expect).all()
    assert 0 < (~s.valid).sum() < 100
    # With a fourth, always-visible marker the gaps are bridged by three-marker fits.
    contents = read_log(path, Selection(markers=(*names, "STYLr")))
    assert contents.stream.valid.sum() > s.valid.sum()
    assert any(f.code == "marker_subset" for f in contents.findings)


def test_real_pyomeca_needs_markers() -> None:
    path = realdata("pyomeca_markers.csv")
    with pytest.raises(SelectionError, match="--markers A,B,C") as info:
        read_log(path)
    assert "Daphnee:ASISr" in str(info.value) and "and 39 more" in str(info.value)
    assert len(info.value.candidates) == 51


def test_real_muscle_synergies_devices_and_trajectories(tmp_path: Path) -> None:
    path = realdata("muscle_synergies_abridged_data.csv")
    with pytest.raises(SelectionError, match="marker trajectories only") as info:
        read_log(path)
    markers = ("Angelica:HV", "Angelica:CM_E", "Angelica:CL_E", "Angelica:ELAST_DP")
    # Only the markers with data are offered, and the message names those never seen (issue 23).
    assert info.value.candidates == ("Angelica:HV", "Angelica:CL_E")
    assert "2 markers never seen: Angelica:CM_E, Angelica:ELAST_DP" in info.value.what
    assert "a rigid body needs three markers with data, and only 2 markers have any" in str(info.value)
    # Only HV and CL_E hold data: CM_E and ELAST_DP are empty for the whole trial, so no three
    # markers of this file make a body, and the message says why.
    with pytest.raises(InputError, match="never visible: Angelica:CM_E") as err:
        read_log(path, Selection(markers=("HV", "CM_E", "CL_E")))
    assert err.value.where == "line 15" and path.name in str(err.value)
    # The same file with CM_E filled in (a copy in tmp_path): the 300 Hz Devices block with its sub
    # frames is walked past, and the 100 Hz Trajectories block gives two frames.
    lines = path.read_bytes().decode().split("\n")
    for k in (17, 18):
        cells = lines[k].split(",")
        cells[5:8] = ["250.5", "1100.25", "1700.75"]
        lines[k] = ",".join(cells)
    filled = tmp_path / "filled.csv"
    filled.write_bytes("\n".join(lines).encode())
    contents = read_log(filled, Selection(markers=("HV", "CM_E", "CL_E")))
    assert [(i.name, i.samples) for i in contents.streams] == [(m, 2) for m in markers]
    s = contents.stream
    assert s.t_ns.tolist() == [0, 10_000_000] and s.valid.all()
    assert s.source.declared_rate_hz == 100.0 and s.source.format == "vicon-nexus-csv"
    assert 0.5 < np.linalg.norm(s.p[0]) < 3.0


def test_latin1_names_are_read_and_reported(tmp_path: Path) -> None:
    path = tmp_path / "latin1.csv"
    path.write_bytes((SEGMENTS_HEAD.replace("Hand:Hand", "Daphnée:Main") + ROWS).encode("latin-1"))
    contents = read_log(path, Selection(subject="Main"))
    assert contents.stream.source.name == "Daphnée:Main"
    assert [f.code for f in contents.findings] == ["encoding"]


# --- the failure ladder ----------------------------------------------------------------------------

LADDER = [
    # (case, file text, selection, words in the message, where)
    ("header only", SEGMENTS_HEAD, None, "no data rows", "line 6"),
    ("incomplete header", "Segments\n100\n,,Hand:Hand\n", None, "incomplete header", "line 1"),
    ("garbage after the first line", "Segments\nhello, world\n" + ROWS, None, "rate row", "line 2"),
    ("rate of zero", SEGMENTS_HEAD.replace("\n100\n", "\n0\n") + ROWS, None, "positive number", "line 2"),
    (
        "furlongs",
        SEGMENTS_HEAD.replace("deg,mm,mm", "deg,furlongs,mm") + ROWS,
        None,
        "'furlongs'",
        "line 5, column 6",
    ),
    (
        "no angle unit",
        SEGMENTS_HEAD.replace(",,deg,", ",,,") + ROWS,
        None,
        "RX has no unit",
        "line 5, column 3",
    ),
    ("missing TX", SEGMENTS_HEAD.replace("RZ,TX,", "RZ,QX,") + ROWS, None, "no TX column", "line 4"),
    (
        "non-numeric cell",
        SEGMENTS_HEAD + ROWS.replace("201", "2O1"),
        None,
        "not a number: '2O1'",
        "line 7, column 7 (Hand:Hand TY)",
    ),
    (
        "frame not a number",
        SEGMENTS_HEAD + ROWS.replace("2,0,0", ",0,0"),
        None,
        "Frame must be",
        "line 7, column 1",
    ),
    (
        "fractional frame",
        SEGMENTS_HEAD + ROWS.replace("2,0,0", "2.5,0,0"),
        None,
        "whole number",
        "line 7, column 1",
    ),
    (
        "no Frame label",
        SEGMENTS_HEAD.replace("Frame,Sub", "Frm,Sub") + ROWS,
        None,
        "no Frame column",
        "line 4",
    ),
    (
        "value beyond the labels",
        SEGMENTS_HEAD + ROWS.replace("302", "302,7"),
        None,
        "without a label",
        "line 8, column 9",
    ),
    (
        "duplicate label",
        SEGMENTS_HEAD.replace("RY,RZ", "RY,RY") + ROWS,
        None,
        "two columns labelled RY",
        "line 4, column 5",
    ),
    ("bad second block", SEGMENTS_HEAD + ROWS + ",,,\nSegmentz\n", None, "expected a block name", "line 10"),
    ("unknown marker", None, Selection(markers=("A", "B", "Q")), "--markers Q is not a marker", "line 3"),
    ("two markers", None, Selection(markers=("A", "B")), "three or more different", None),
    ("same marker twice", None, Selection(markers=("A", "Hand:A", "B")), "same marker twice", None),
    ("no --markers", None, Selection(), "--markers A,B,C", None),
    ("empty marker", None, Selection(markers=("A", "B", "E")), "never visible: Hand:E", "line 3"),
    ("collinear markers", None, Selection(markers=("A", "B", "L")), "collinear", "line 3"),
    ("markers without Trajectories", SEGMENTS_HEAD + ROWS, Selection(markers=("A", "B", "C")), "none", None),
    ("angles only", JOINTS_AND_MODEL.replace("TX,TY,TZ", "XX,YY,ZZ"), None, "no subjects found", None),
    ("rate above 1 GHz", SEGMENTS_HEAD.replace("\n100\n", "\n1e12\n") + ROWS, None, "up to 1 GHz", "line 2"),
    (
        "time overflow",
        SEGMENTS_HEAD.replace("\n100\n", "\n0.001\n") + "9e15" + ROWS[1:],
        None,
        "more than 2^62 ns",
        "line 6",
    ),
]

MARKERS_TEXT = (
    "Trajectories\n100\n,,Hand:A,,,Hand:B,,,Hand:E,,,Hand:L,,\nFrame,Sub Frame,X,Y,Z,X,Y,Z,X,Y,Z,X,Y,Z\n"
    ",,mm,mm,mm,mm,mm,mm,mm,mm,mm,mm,mm,mm\n"
    "1,0,0,0,0,100,0,0,,,,200,0,0\n2,0,0,0,1,100,0,1,,,,200,0,1\n"
)


@pytest.mark.parametrize(("case", "text", "selection", "words", "where"), LADDER, ids=[c[0] for c in LADDER])
def test_failure_ladder(
    tmp_path: Path, case: str, text: str | None, selection: Selection | None, words: str, where: str | None
) -> None:
    path = _write(tmp_path / "bad.csv", MARKERS_TEXT if text is None else text)
    with pytest.raises(InputError) as info:
        read_log(path, selection)
    err = info.value
    message = err.one_line()
    assert words in message, case
    assert message.startswith(f"{path}:" if where else str(path))
    assert err.where == where
    if where:
        assert f"{path}:{where}: " in message
    assert err.hint, case


def test_ladder_empty_file(tmp_path: Path) -> None:
    path = tmp_path / "empty.csv"
    path.write_bytes(b"")
    with pytest.raises(InputError, match="file is empty") as info:
        read_log(path)
    assert info.value.path == str(path)


def test_ladder_random_bytes_behind_a_valid_first_line(tmp_path: Path) -> None:
    rng = np.random.default_rng(11)
    for k in range(20):
        path = tmp_path / f"noise{k}.csv"
        path.write_bytes(b"Segments\r\n" + rng.integers(0, 256, size=2000, dtype=np.uint8).tobytes())
        with pytest.raises(InputError) as info:
            read_log(path)
        assert info.value.path == str(path) and (info.value.where or "").startswith("line ")


def test_ladder_ambiguous_subject(tmp_path: Path) -> None:
    path = _two_segments(tmp_path)
    with pytest.raises(SelectionError, match="3 subjects found: Hand:Hand, Other:Hand, Hand:Finger") as info:
        read_log(path)
    assert str(path) in str(info.value) and "--subject" in (info.value.hint or "")


def test_ladder_every_truncation_is_read_or_refused(tmp_path: Path) -> None:
    """Cut a small valid file after every byte: either it reads, or it raises InputError."""
    p, q, valid = _poses(4, seed=9)
    data = write_nexus_segments_csv(
        tmp_path / "full.csv", None, p, q, valid, with_devices_block=True
    ).read_bytes()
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
            outcomes["read"] += 1
    assert outcomes["read"] > 0 and outcomes["refused"] > 0


@settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(position=st.integers(0, 10**6), byte=st.integers(0, 255))
def test_ladder_any_flipped_byte_is_read_or_refused(tmp_path: Path, position: int, byte: int) -> None:
    base = (SEGMENTS_HEAD + ROWS).replace("\n", "\r\n").encode()
    k = position % len(base)
    path = tmp_path / "flip.csv"
    path.write_bytes(base[:k] + bytes([byte]) + base[k + 1 :])
    try:
        read_log(path)
    except InputError as exc:
        assert exc.path == str(path)


# --- rows parsed in chunks: the table, findings and errors of the whole block ----------------------


def _outcome(path: Path, selection: Selection | None = None) -> object:
    """Everything a read gives (the stream's bytes, findings, listing), or its error line."""
    try:
        contents = read_log(path, selection)
    except InputError as exc:
        return exc.one_line()
    s = contents.stream
    arrays = tuple(a.tobytes() for a in (s.t_ns, s.p, s.q, s.valid))
    return arrays, contents.findings, contents.streams


def _long_block(tmp_path: Path) -> dict[str, Path]:
    """A 1,000-frame Segments export, and copies with trouble deep inside it: NaN and empty cells,
    short and padded rows, a bad cell, a value beyond the labels."""
    p, q, valid = _poses(1000, seed=3)
    good = write_nexus_segments_csv(
        tmp_path / "good.csv", None, p, q, valid, with_devices_block=False, crlf=False
    )
    lines = good.read_text().split("\n")
    first = next(i for i, line in enumerate(lines) if line.startswith("1,"))

    def edited(name: str, edits: dict[int, str]) -> Path:
        out = list(lines)
        for k, row in edits.items():
            out[first + k] = row
        path = tmp_path / f"{name}.csv"
        path.write_text("\n".join(out))
        return path

    return {
        "good": good,
        "holes": edited(
            "holes",
            {
                600: "601,0,0,0,NaN,1,2,3",
                601: "602,0,0,0,1,,2,3",
                777: "778,0,0,0,1,inf,2,3",
                800: "801,0,1,2",
                900: "901,0,0,0,1,1,2,3,,,,",
            },
        ),
        "bad cell": edited("bad", {100: "101,0,0,0,1,1,2,3", 850: "851,0,0,0,1,2O1,2,3"}),
        "beyond the labels": edited("beyond", {700: "701,0,0,0,1,1,2,3,,9"}),
        "tabs": _write(tmp_path / "tabs.csv", (SEGMENTS_HEAD + ROWS * 40).replace(",", "\t")),
    }


@pytest.mark.parametrize("cells", [1, 20, 8 * 97], ids=["row by row", "2 rows", "97 rows"])
def test_rows_parsed_in_chunks_give_the_whole_block(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, cells: int
) -> None:

    cases = {name: (path, None) for name, path in _long_block(tmp_path).items()}
    for case, text, selection, _, _ in LADDER:
        cases[f"ladder {case}"] = (_write(tmp_path / f"{len(cases)}.csv", text or MARKERS_TEXT), selection)
    whole = {name: _outcome(path, sel) for name, (path, sel) in cases.items()}
    assert isinstance(whole["good"], tuple)
    bad = cases["bad cell"][0]
    assert whole["bad cell"] == (
        f"{bad}:line 856, column 6 (Hand:Hand TX): not a number: '2O1'; data cells hold numbers or nothing "
        "(an occlusion gap)"
    )
    codes = {f.code: f for f in whole["holes"][1]}  # type: ignore[index]
    assert codes["non_finite_cells"].count == 2 and codes["short_rows"].count == 1
    monkeypatch.setattr(vicon_columns, "CHUNK_CELLS", cells)
    for name, (path, selection) in cases.items():
        assert _outcome(path, selection) == whole[name], name


def _line_end_variants(tmp_path: Path) -> dict[str, tuple[Path, Selection | None]]:
    """The same two-block export with every kind of line end, a byte-order mark, Latin-1 names, tabs,
    blank lines and no final line break, as files."""
    text = "Devices\n1000\n,,Plate,\nFrame,Sub Frame,Fx\n,,N\n1,0,1\n1,1,2\n\n" + SEGMENTS_HEAD + ROWS * 30
    lines = text.split("\n")[:-1]
    variants = {
        "lf": text.encode(),
        "crlf": text.replace("\n", "\r\n").encode(),
        "cr": text.replace("\n", "\r").encode(),
        "mixed": "".join(line + ("\n", "\r\n", "\r")[k % 3] for k, line in enumerate(lines)).encode(),
        "bom, no final break": b"\xef\xbb\xbf" + text.rstrip("\n").encode(),
        "blank lines after": (text + "\n,,,\n\n \n").replace("\n", "\r\n").encode(),
        "latin-1": text.replace("Hand:Hand", "Daphnée:Main").replace("\n", "\r").encode("latin-1"),
        "utf-8 names": text.replace("Hand:Hand", "Daphnée:Main→").encode(),
        "tabs": text.replace(",", "\t").replace("\n", "\r\n").encode(),
        "bad cell at the end": (text.rstrip("\n") + "\r\n99,0,0,0,1,2O1,2,3\r\n").encode(),
        "cut inside a row": text.rstrip("\n")[:-3].encode(),
    }
    out: dict[str, tuple[Path, Selection | None]] = {}
    for name, data in variants.items():
        path = tmp_path / f"ends{len(out)}.csv"
        path.write_bytes(data)
        out[name] = (path, None)
    return out


@pytest.mark.parametrize("size", [1, 2, 3, 7, 97, 4096])
def test_file_read_in_chunks_of_any_size_gives_the_whole_file(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, size: int
) -> None:
    """The file is read from disk CHUNK_BYTES at a time (cut after a line break, CR LF kept
    together): chunks that end anywhere give the stream, findings and error line of one piece."""
    import mirrorkit.io.csvtext as csvtext

    cases = {name: (path, None) for name, path in _long_block(tmp_path).items()}
    for case, text, selection, _, _ in LADDER:
        cases[f"ladder {case}"] = (_write(tmp_path / f"{len(cases)}.csv", text or MARKERS_TEXT), selection)
    cases |= _line_end_variants(tmp_path)
    whole = {name: _outcome(path, sel) for name, (path, sel) in cases.items()}
    assert all(path.stat().st_size < csvtext.CHUNK_BYTES for path, _ in cases.values())  # one piece
    for name in ("lf", "crlf", "cr", "mixed", "bom, no final break", "blank lines after"):
        assert whole[name] == whole["lf"], name
    assert isinstance(whole["latin-1"], tuple) and whole["latin-1"][1][0].code == "encoding"
    assert isinstance(whole["tabs"], tuple) and whole["tabs"][1][0].code == "tab_delimited"
    assert "line 104, column 6 (Hand:Hand TX): not a number: '2O1'" in str(whole["bad cell at the end"])
    monkeypatch.setattr(csvtext, "CHUNK_BYTES", size)
    for name, (path, selection) in cases.items():
        assert _outcome(path, selection) == whole[name], name


def test_a_file_that_changes_while_it_is_read_is_refused(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The reader reads the file more than once: a file written meanwhile is named, not misread."""
    import mirrorkit.io.vicon as vicon

    path = _write(tmp_path / "growing.csv", SEGMENTS_HEAD + ROWS * 10)
    scan = vicon._scan_blocks

    def scan_then_append(f: object) -> object:
        blocks = scan(f)  # type: ignore[arg-type]
        with path.open("ab") as fh:
            fh.write(b"31,0,0,0,90,100,200,300\r\n")
        return blocks

    monkeypatch.setattr(vicon, "_scan_blocks", scan_then_append)
    with pytest.raises(InputError) as exc:
        read_log(path)
    assert exc.value.one_line() == (
        f"{path}: the file changed while it was read; read it again once it is written completely"
    )


def test_real_pyomeca_rows_parsed_in_chunks(monkeypatch: pytest.MonkeyPatch) -> None:
    import mirrorkit.io.csvtext as csvtext

    path, selection = realdata("pyomeca_markers.csv"), Selection(markers=HAND_MARKERS)
    whole = _outcome(path, selection)
    assert isinstance(whole, tuple)
    monkeypatch.setattr(vicon_columns, "CHUNK_CELLS", 1000)  # 6 rows of 155 cells at a time
    assert _outcome(path, selection) == whole
    monkeypatch.setattr(csvtext, "CHUNK_BYTES", 997)  # the file read 997 bytes at a time
    assert _outcome(path, selection) == whole


@pytest.mark.parametrize("label", ["", "Count"])
def test_a_trajectory_count_column_is_no_marker(tmp_path: Path, label: str) -> None:
    """Nexus can put a ``Trajectory Count`` column before the markers: it is not listed (it was
    offered as a marker) and selecting markers still works."""
    rng = np.random.default_rng(1)
    body = np.array([[0.0, 0.0, 0.0], [0.08, 0.0, 0.01], [0.02, 0.06, 0.0]])
    markers = {name: body[k] + 0.001 * rng.normal(size=(50, 3)) for k, name in enumerate("ABC")}
    path = write_nexus_markers_csv(tmp_path / "m.csv", None, markers, 100, subject="Hand", crlf=False)
    lines = path.read_text().split("\n")
    at = next(i for i, line in enumerate(lines) if line.startswith("Frame,")) - 1  # the group row
    lines[at] = lines[at].replace(",,", ",,Trajectory Count,", 1)
    lines[at + 1] = lines[at + 1].replace("Frame,Sub Frame,", f"Frame,Sub Frame,{label},", 1)
    lines[at + 2] = ",," + lines[at + 2]
    for i in range(at + 3, len(lines)):
        if lines[i].strip():
            cells = lines[i].split(",")
            lines[i] = ",".join([*cells[:2], "3", *cells[2:]])
    path.write_text("\n".join(lines))
    with pytest.raises(SelectionError, match=r"marker trajectories only \(3 markers\)") as info:
        read_log(path)
    assert info.value.candidates == ("Hand:A", "Hand:B", "Hand:C")
    contents = read_log(path, Selection(markers=("A", "B", "C")))
    assert [i.name for i in contents.streams] == ["Hand:A", "Hand:B", "Hand:C"]
    assert contents.stream.valid.all()
    assert any(f.code == "not_a_marker" and "Trajectory Count" in f.message for f in contents.findings)
