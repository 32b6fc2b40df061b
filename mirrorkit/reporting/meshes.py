"""Which URDF meshes go into a recording: only those that resolve inside the URDF's folder, its
package, a ROS package beside it or a folder of ``[robot] mesh_dirs``, with a mesh suffix and a
header that matches it, within size bounds (docs/reliability.md); the URDF with the others left out."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from mirrorkit.core.errors import ConfigError, ModelError
from mirrorkit.robot.urdf import read_robot_xml

if TYPE_CHECKING:
    from mirrorkit.robot.model import Robot


def resolved_urdf(robot: Robot, mesh_dirs: Sequence[str | Path] = ()) -> str:
    """The robot's URDF with every mesh ``filename`` an absolute path, for reading from elsewhere,
    and without the meshes that may not go into a recording (:func:`_refusal`): a recording is
    shared, and rerun copies each mesh file into it.

    ``package://PKG/REST`` is looked up as ``DIR/PKG/REST`` (and ``DIR/REST`` when ``DIR`` is named
    ``PKG``) for each ``DIR`` of ``robot.package_dirs``, and as ``PKG/REST`` in a folder named
    ``PKG`` that holds the URDF or, if it is a ROS package (it has a ``package.xml``), lies beside
    one of the URDF's parent folders; ``file://`` and other names are taken from the URDF's folder.
    ``mesh_dirs`` (``[robot] mesh_dirs``) are folders the user names: ``package://`` is looked up
    there as in ``robot.package_dirs``, a relative name there after the URDF's folder, and a mesh
    may resolve inside them. A mesh that resolves elsewhere, is no mesh, or is too large, is left
    out (its ``<visual>`` or ``<collision>``) with one warning line on stderr.

    Raises:
        ModelError: A mesh file does not exist, or the URDF does not read (:func:`read_robot_xml`).
        ConfigError: A folder of ``mesh_dirs`` is not one.
    """
    import xml.etree.ElementTree as ET  # only render: this module is imported with the pipeline

    named = tuple(Path(d) for d in mesh_dirs)
    for folder in named:
        if not folder.is_dir():
            raise ConfigError(
                f"[robot] mesh_dirs names {str(folder)!r}, which is not a folder",
                hint="name folders that hold the URDF's meshes, or leave mesh_dirs out",
            )
    checked = read_robot_xml(robot.urdf_path, "URDF")
    root = ET.fromstring(checked.text)
    lines = {id(element): e.line for element, e in zip(root.iter(), checked.elements, strict=True)}
    budget = [MAX_MESHES_BYTES]
    for link in root.iter("link"):
        for part in [*link.findall("visual"), *link.findall("collision")]:
            mesh = part.find("geometry/mesh")
            if mesh is None:
                continue
            uri = mesh.get("filename", "")
            path, refusal = _mesh_file(robot, uri, budget, named)
            if refusal is not None:
                where = f"{robot.urdf_path}:line {lines[id(mesh)]}"
                _warn(f"{where}: mesh {uri!r} {refusal}; left out of the recording")
                link.remove(part)
            else:
                mesh.set("filename", path.as_posix())
    return ET.tostring(root, encoding="unicode")


#: The largest mesh file copied into a recording [bytes] (the Panda's largest: 1.5 MB), and all of
#: a URDF's together. A binary STL has 50 bytes a triangle, so at most 1.3 million triangles.
MAX_MESH_BYTES = 64 << 20


MAX_MESHES_BYTES = 256 << 20


#: The mesh formats rerun's URDF importer reads, by suffix; each file is checked by its header too.
MESH_SUFFIXES = (".stl", ".dae", ".obj", ".glb")


def _warn(message: str) -> None:
    print(f"mirrorkit: warning: {message}", file=sys.stderr, flush=True)


def _mesh_file(
    robot: Robot, uri: str, budget: list[int], mesh_dirs: tuple[Path, ...] = ()
) -> tuple[Path, str | None]:
    """The mesh file a URDF names, resolved, and why it may not be loaded (None: it may).

    Raises:
        ModelError: no file by that name, anywhere it is looked for.
    """
    urdf = robot.urdf_path
    dirs = [*map(Path, robot.package_dirs), *mesh_dirs]
    allowed = [d.resolve() for d in dirs] + [urdf.parent.resolve()]
    if uri.startswith("package://"):
        package, _, rest = uri.removeprefix("package://").partition("/")
        candidates: list[Path] = []
        if package in ("", ".", "..") or "\\" in package:
            return Path(uri), "names no package"
        for d in dirs:
            candidates += [d / package / rest, *([d / rest] if d.name == package else [])]
        candidates += [d / rest for d in mesh_dirs if d.name != package]
        for parent in urdf.resolve().parents:
            # The URDF's own package (a folder of that name above it), or a ROS package beside one.
            for folder in (parent, parent / package):
                if folder.name == package and (folder == parent or (folder / "package.xml").is_file()):
                    allowed.append(folder)
                    candidates.append(folder / rest)
    else:
        name = uri.removeprefix("file://")
        candidates = [urdf.parent / name, *(d / name for d in mesh_dirs if not Path(name).is_absolute())]
    existing = [c for c in candidates if c.is_file()]
    if not existing:
        if any(c.exists() for c in candidates):
            return Path(uri), "is not a regular file"
        raise ModelError(
            f"mesh {uri!r} not found",
            path=urdf,
            hint="looked for " + ", ".join(dict.fromkeys(str(p) for p in candidates)),
        )
    path = existing[0].resolve()
    if not any(path.is_relative_to(folder) for folder in allowed):
        return path, "lies outside the URDF's folder and package and [robot] mesh_dirs (docs/reliability.md)"
    refusal = _refusal(path)
    if refusal is None:
        size = path.stat().st_size
        if size > budget[0]:
            return path, f"would take the meshes of this URDF over {MAX_MESHES_BYTES >> 20} MiB"
        budget[0] -= size
    return path, refusal


def _refusal(path: Path) -> str | None:
    """Why the file at ``path`` is not a mesh rerun may copy into a recording, or None: its suffix
    (:data:`MESH_SUFFIXES`), its size (:data:`MAX_MESH_BYTES`), its header."""
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        return f"is not a mesh file ({', '.join(MESH_SUFFIXES)})"
    try:
        size = path.stat().st_size
        with path.open("rb") as f:
            head = f.read(4096)
    except OSError as exc:
        return f"cannot be read ({exc.strerror or exc})"
    if size > MAX_MESH_BYTES:
        return f"is larger than {MAX_MESH_BYTES >> 20} MiB ({size} bytes)"
    if suffix == ".stl":
        if len(head) >= 84 and 84 + 50 * int.from_bytes(head[80:84], "little") == size:
            return None  # binary: 80-byte header, triangle count, 50 bytes a triangle
        if head.lstrip().startswith(b"solid") and _is_text(head):
            return None
        return "is not an STL (neither binary with a matching triangle count nor ASCII)"
    if suffix == ".glb":
        ok = len(head) >= 12 and head[:4] == b"glTF" and int.from_bytes(head[8:12], "little") == size
        return None if ok else "is not a binary glTF (magic 'glTF' and its length)"
    if suffix == ".dae":
        return None if _is_text(head) and b"<COLLADA" in head else "is not a COLLADA file"
    return None if _is_text(head) else "is not an OBJ (text)"


def _is_text(head: bytes) -> bool:
    """The first bytes of a file are UTF-8 text without control characters but tab and line ends."""
    text = head.decode("utf-8", errors="ignore")
    return (
        bool(head)
        and not any(ord(c) < 32 and c not in "\t\r\n" for c in text)
        and (
            len(text.encode()) >= len(head) - 3  # a character cut at the end of the head
        )
    )
