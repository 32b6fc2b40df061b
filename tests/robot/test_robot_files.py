"""What a URDF or SRDF may hold and reference: urdfdom's complaints, encodings, entities, absurd
limits, and the mesh files a recording may copy (docs/reliability.md, "What a URDF may reference")."""

from __future__ import annotations

import json
import re
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from conftest import FIXTURES
from test_cli import assert_one_line_error, run

from mirrorkit.core.errors import ModelError
from mirrorkit.robot.files import example_robot_data_file
from mirrorkit.robot.model import load_robot

PANDA = example_robot_data_file("robots/panda_description/urdf/panda.urdf")
PANDA_SRDF = example_robot_data_file("robots/panda_description/srdf/panda.srdf")
LOG = FIXTURES / "hand_nexus.csv"
VERIFY = (
    "verify-limits",
    str(LOG),
    "--subject",
    "Hand",
    "--set",
    "robot.ee_frame=panda_hand_tcp",
    "--no-advice",
)


def _panda(tmp_path: Path, text: str | bytes, name: str = "panda.urdf") -> Path:
    path = tmp_path / name
    if isinstance(text, str):
        path.write_text(text, encoding="utf-8")
    else:
        path.write_bytes(text)
    return path


def _line_of(text: str, fragment: str) -> int:
    return text[: text.index(fragment)].count("\n") + 1


# ---------------------------------------------------------------------------------------------
# 1: a URDF that urdfdom reads only in part


def test_a_mass_with_a_decimal_comma_is_an_error_naming_the_element_and_its_line(tmp_path: Path) -> None:
    text = PANDA.read_text()
    bad = text.replace('mass value="3.228604"', 'mass value="3,228604"')
    assert bad != text
    urdf = _panda(tmp_path, bad)
    config = tmp_path / "limits.toml"
    config.write_text("[limits]\ntau_max = 50\n")
    # The same URDF with the point fails the torque check at 50 N·m (51.75 N·m); with the comma
    # urdfdom leaves panda_link3 without mass and the check passed (46.2 N·m): now it is refused.
    good = _panda(tmp_path, text, "good.urdf")
    code, _, err = run(*VERIFY, "--robot", str(good), "--config", str(config), "-q")
    assert code == 1, err
    code, _, err = run(*VERIFY, "--robot", str(urdf), "--config", str(config), "-q")
    line = _line_of(bad, 'mass value="3,228604"')
    assert_one_line_error(
        code, err, 3, f"{urdf}:line {line} (<mass> of link panda_link3)", "3,228604", "comma"
    )


@pytest.mark.parametrize(
    ("old", "new", "element"),
    [
        ('ixx="0.037242"', 'ixx="0.03x"', "<inertial> of link panda_link3"),
        ("link1.stl", 'link1.stl" scale="a b c', "of link panda_link1"),
    ],
)
def test_any_element_urdfdom_goes_on_without_is_an_error(
    tmp_path: Path, old: str, new: str, element: str
) -> None:
    text = PANDA.read_text()
    assert old in text
    urdf = _panda(tmp_path, text.replace(old, new, 1))
    with pytest.raises(ModelError, match="urdfdom does not read this element") as caught:
        load_robot(urdf, ee_frame="panda_hand_tcp")
    assert caught.value.exit_code == 3 and element in (caught.value.where or "")
    assert caught.value.place is not None and caught.value.place.line is not None


def test_a_massless_link_of_the_arm_is_in_the_reports_robot_section(tmp_path: Path) -> None:
    text = PANDA.read_text()
    # panda_link5's inertial removed: the link is massless, which urdfdom accepts (it is optional).
    bad = re.sub(r'(<link name="panda_link5">.*?)<inertial>.*?</inertial>', r"\1", text, count=1, flags=re.S)
    assert bad != text
    urdf = _panda(tmp_path, bad)
    report = tmp_path / "r.json"
    code, _, err = run(*VERIFY, "--robot", str(urdf), "--report", str(report), "-q")
    assert code in (0, 1), err
    robot = json.loads(report.read_text())["robot"]
    # Independently of mirrorkit: the child links of the arm's joints that have no <inertial>.
    root = ET.fromstring(bad)
    has_mass = {link.get("name") for link in root.iter("link") if link.find("inertial/mass") is not None}
    child = {j.get("name"): j.find("child").get("link") for j in root.iter("joint")}  # type: ignore[union-attr]
    expected = [child[j] for j in robot["joints"] if child[j] not in has_mass]
    assert robot["massless_links"] == expected == ["panda_link5"]
    assert load_robot("panda").to_json()["massless_links"] == []


# ---------------------------------------------------------------------------------------------
# from issue 24: encodings, entities, absurd limits


def test_a_latin1_urdf_is_one_line_naming_the_line(tmp_path: Path) -> None:
    text = PANDA.read_text().replace('<robot name="panda"', '<robot name="panda_\u00e9"', 1)
    urdf = _panda(tmp_path, text.encode("latin-1"))
    code, _, err = run(*VERIFY, "--robot", str(urdf))
    assert_one_line_error(code, err, 3, f"{urdf}:line {_line_of(text, '<robot name')}", "not UTF-8")
    declared = _panda(
        tmp_path,
        ('<?xml version="1.0" encoding="ISO-8859-1"?>' + text.split("?>", 1)[1]).encode("latin-1"),
        "d.urdf",
    )
    code, _, err = run(*VERIFY, "--robot", str(declared))
    assert_one_line_error(code, err, 3, "ISO-8859-1", "UTF-8")


def test_an_xml_bomb_urdf_is_one_line_exit_3(tmp_path: Path) -> None:
    entities = '<!ENTITY a0 "lol">' + "".join(f'<!ENTITY a{i} "{f"&a{i - 1};" * 10}">' for i in range(1, 10))
    body = PANDA.read_text().split("?>", 1)[1].replace('<robot name="panda"', '<robot name="&a9;"', 1)
    urdf = _panda(tmp_path, f'<?xml version="1.0"?>\n<!DOCTYPE robot [{entities}]>\n{body}')
    for command in (VERIFY, ("render", *VERIFY[1:-1], "-o", str(tmp_path / "x.rrd"))):
        code, _, err = run(*command, "--robot", str(urdf))
        assert_one_line_error(code, err, 3, f"{urdf}:line 2", "DOCTYPE")
    assert not (tmp_path / "x.rrd").exists()


@pytest.mark.parametrize("attribute", ["velocity", "effort"])
def test_an_absurd_urdf_limit_is_refused_at_once(tmp_path: Path, attribute: str) -> None:
    """A velocity limit of 1e300 made the joint-limit brake's arithmetic loop for ever."""
    text = PANDA.read_text()
    bad = re.sub(rf'{attribute}="[^"]*"', f'{attribute}="1e300"', text, count=1)
    urdf = _panda(tmp_path, bad)
    with pytest.raises(ModelError, match=rf"no usable {attribute} limit \(1e\+300\) \(at most") as caught:
        load_robot(urdf, ee_frame="panda_hand_tcp")
    assert caught.value.exit_code == 3
    ok = load_robot(urdf, ee_frame="panda_hand_tcp", limits={"dq_max": 2.0, "tau_max": 80.0})
    assert ok.limits.dq_max[0] == 2.0 and ok.limits.tau_max[0] == 80.0


def test_srdf_joint_values_are_read_strictly(tmp_path: Path) -> None:
    text = PANDA_SRDF.read_text()
    for old, new, fragment in [
        ('value="-0.785398"', 'value="-0,785398"', "comma"),
        ('<joint name="panda_joint2" value=', '<joint name="panda_joint22" value=', "not in the URDF"),
    ]:
        assert old in text
        srdf = tmp_path / "panda.srdf"
        bad = text.replace(old, new, 1)
        srdf.write_text(bad)
        with pytest.raises(ModelError, match=fragment) as caught:
            load_robot(PANDA, ee_frame="panda_hand_tcp", srdf=srdf)
        assert caught.value.place is not None and caught.value.place.line == _line_of(bad, new)


# ---------------------------------------------------------------------------------------------
# 2: what a URDF's meshes may be


def _mesh_urdf(tmp_path: Path, smuggled: str) -> Path:
    """The Panda's URDF with its meshes left out but two: link1's STL copied beside it (a mesh that
    belongs) and, on panda_link3, the mesh ``smuggled``."""
    text = re.sub(r"<(visual|collision)>.*?</\1>", "", PANDA.read_text(), flags=re.S)
    (tmp_path / "meshes").mkdir(exist_ok=True)
    shutil.copy(PANDA.parents[1] / "meshes" / "collision" / "link1.stl", tmp_path / "meshes" / "link1.stl")

    def visual(uri: str) -> str:
        return f'<visual><geometry><mesh filename="{uri}"/></geometry></visual>'

    text = text.replace('<link name="panda_link1">', '<link name="panda_link1">' + visual("meshes/link1.stl"))
    text = text.replace('<link name="panda_link3">', '<link name="panda_link3">\n' + visual(smuggled))
    return _panda(tmp_path, text)


@pytest.mark.parametrize(
    "uri",
    [
        "/etc/passwd",
        "file:///etc/passwd",
        "package://../../../etc/passwd",
        "package://etc/passwd",
        "../../../../../../../../../etc/passwd",
        "{tmp}/passwd.stl",  # a mesh's name, not its header
        "{tmp}/outside/a.stl",  # a real STL, outside the URDF's folder (a link out of it)
    ],
)
def test_local_files_named_as_meshes_stay_out_of_the_recording(tmp_path: Path, uri: str) -> None:
    secret = Path("/etc/passwd").read_bytes()
    assert b"root:x:0:0" in secret
    (tmp_path / "urdf").mkdir()
    (tmp_path / "urdf" / "passwd.stl").write_bytes(secret)
    (tmp_path / "outside").mkdir()
    outside = tmp_path / "outside" / "a.stl"
    outside.write_bytes(b"solid root:x:0:0\nendsolid\n")
    (tmp_path / "urdf" / "linked.stl").symlink_to(outside)
    uri = uri.replace("{tmp}/outside/a.stl", "linked.stl").replace("{tmp}", str(tmp_path / "urdf"))
    urdf = _mesh_urdf(tmp_path / "urdf", uri)
    out = tmp_path / "x.rrd"
    code, _, err = run("render", *VERIFY[1:-1], "--robot", str(urdf), "-o", str(out), "-q")
    if uri == "package://etc/passwd":  # no package "etc" beside the URDF: not found, as any mesh
        assert_one_line_error(code, err, 3, "mesh 'package://etc/passwd' not found")
        assert not out.exists()
        return
    assert code in (0, 1), err
    blobs = _asset_blobs(out)
    assert not any(b"root:x:0:0" in blob for blob in blobs) and b"root:x:0:0" not in out.read_bytes()
    warnings = [line for line in err.splitlines() if line.startswith("mirrorkit: warning:")]
    line = _line_of(urdf.read_text(), uri)
    assert len(warnings) == 1 and f"{urdf}:line {line}: mesh {uri!r}" in warnings[0], err
    # The mesh that belongs is there, byte for byte, and the only one.
    assert blobs == [(tmp_path / "urdf" / "meshes" / "link1.stl").read_bytes()]


def _asset_blobs(path: Path) -> list[bytes]:
    """Every ``Asset3D`` blob of a recording, read back with rerun's reader."""
    import rerun as rr

    blobs = []
    for chunk in rr.chunk.RrdReader(path).stream().to_chunks():
        batch = chunk.to_record_batch()
        if "Asset3D:blob" in batch.schema.names:
            for row in batch.column("Asset3D:blob").to_pylist():
                blobs += [bytes(b) for b in row or ()]
    return blobs


def test_a_huge_sparse_stl_is_left_out_before_rerun_reads_it(tmp_path: Path) -> None:
    """rerun's importer aborted (SIGABRT, 3.4 GB) on such a file."""
    (tmp_path / "urdf").mkdir()
    huge = tmp_path / "urdf" / "huge.stl"
    with huge.open("wb") as f:
        f.write(b"\0" * 80 + (80_000_000).to_bytes(4, "little"))
        f.truncate(84 + 50 * 80_000_000)  # 4 GB, sparse: no disk used
    urdf = _mesh_urdf(tmp_path / "urdf", "huge.stl")
    out = tmp_path / "x.rrd"
    code, _, err = run("render", *VERIFY[1:-1], "--robot", str(urdf), "-o", str(out), "-q")
    assert code in (0, 1), err
    assert "mesh 'huge.stl' is larger than 64 MiB" in err
    assert out.stat().st_size < 50 << 20


# ---------------------------------------------------------------------------------------------
# 2b: a mesh folder the user names ([robot] mesh_dirs)


def _config_with_mesh_dirs(tmp_path: Path, *dirs: str) -> Path:
    cfg = tmp_path / "meshes.toml"
    listed = ", ".join(json.dumps(d) for d in dirs)
    cfg.write_text((FIXTURES / "demo.toml").read_text() + f"mesh_dirs = [{listed}]\n")  # [robot] is last
    return cfg


@pytest.mark.parametrize("uri", ["{shared}/link3.stl", "link3.stl", "package://arm_meshes/link3.stl"])
def test_a_mesh_in_a_folder_the_user_names_goes_into_the_recording(tmp_path: Path, uri: str) -> None:
    """A URDF whose mesh lies in a folder of its own (a shared mesh library): left out, with one
    warning, unless ``[robot] mesh_dirs`` names that folder; then it is in the recording, byte for
    byte, read back with rerun's reader."""
    assert (FIXTURES / "demo.toml").read_text().rstrip().splitlines()[-2] == "[robot]"
    shared = tmp_path / "shared" / "arm_meshes"
    shared.mkdir(parents=True)
    link3 = PANDA.parents[1] / "meshes" / "collision" / "link3.stl"
    shutil.copy(link3, shared / "link3.stl")
    (tmp_path / "urdf").mkdir()
    urdf = _mesh_urdf(tmp_path / "urdf", uri.replace("{shared}", str(shared)))
    render = ("render", *VERIFY[1:-1], "--robot", str(urdf), "-q")
    mesh_dir = str(shared.parent) if uri.startswith("package://") else str(shared)

    out = tmp_path / "without.rrd"
    code, _, err = run(*render, "--config", str(FIXTURES / "demo.toml"), "-o", str(out))
    if uri == "link3.stl":  # found nowhere without the folder: as any missing mesh
        assert_one_line_error(code, err, 3, "mesh 'link3.stl' not found")
    elif uri.startswith("package://"):
        assert_one_line_error(code, err, 3, "mesh 'package://arm_meshes/link3.stl' not found")
    else:
        assert code in (0, 1), err
        assert "lies outside the URDF's folder and package and [robot] mesh_dirs" in err
        assert _asset_blobs(out) == [(tmp_path / "urdf" / "meshes" / "link1.stl").read_bytes()]

    out = tmp_path / "with.rrd"
    code, _, err = run(*render, "--config", str(_config_with_mesh_dirs(tmp_path, mesh_dir)), "-o", str(out))
    assert code in (0, 1), err
    assert "warning" not in err, err
    blobs = _asset_blobs(out)
    assert sorted(blobs) == sorted(
        [(tmp_path / "urdf" / "meshes" / "link1.stl").read_bytes(), link3.read_bytes()]
    )


def test_a_named_mesh_folder_gets_the_same_checks(tmp_path: Path) -> None:
    """Naming a folder lets its meshes in, not what is no mesh or what a link in it leads to."""
    shared = tmp_path / "shared"
    shared.mkdir()
    (shared / "passwd.stl").write_bytes(Path("/etc/passwd").read_bytes())
    (tmp_path / "outside.stl").write_bytes(b"solid root:x:0:0\nendsolid\n")
    (shared / "linked.stl").symlink_to(tmp_path / "outside.stl")
    cfg = _config_with_mesh_dirs(tmp_path, str(shared))
    for name, why in (("passwd.stl", "is not an STL"), ("linked.stl", "lies outside")):
        (tmp_path / name).mkdir()
        urdf = _mesh_urdf(tmp_path / name, str(shared / name))
        out = tmp_path / f"{name}.rrd"
        code, _, err = run(
            "render", *VERIFY[1:-1], "--robot", str(urdf), "--config", str(cfg), "-o", str(out), "-q"
        )
        assert code in (0, 1), err
        warnings = [line for line in err.splitlines() if line.startswith("mirrorkit: warning:")]
        assert len(warnings) == 1 and why in warnings[0], err
        assert b"root:x:0:0" not in out.read_bytes()
        assert not any(b"root:x:0:0" in blob for blob in _asset_blobs(out))


@pytest.mark.parametrize(
    ("value", "fragment"),
    [
        ('"meshes"', "[robot] mesh_dirs must be a list of names"),
        ("[1, 2]", "[robot] mesh_dirs must be a list of names"),
        ('["{missing}"]', "mesh_dirs names '{missing}', which is not a folder"),
    ],
)
def test_mesh_dirs_that_are_no_folders_are_refused(tmp_path: Path, value: str, fragment: str) -> None:
    missing = str(tmp_path / "nowhere")
    cfg = tmp_path / "bad.toml"
    cfg.write_text(
        (FIXTURES / "demo.toml").read_text() + f"mesh_dirs = {value.replace('{missing}', missing)}\n"
    )
    out = tmp_path / "x.rrd"
    code, _, err = run("render", *VERIFY[1:-1], "--config", str(cfg), "-o", str(out), "-q")
    assert_one_line_error(code, err, 3, fragment.replace("{missing}", missing))
    assert not out.exists()
