"""The URDF and SRDF files as text that urdfdom and Pinocchio can be trusted to read in full.

urdfdom (inside Pinocchio) reads a URDF with tinyxml2 and, where an element does not parse (a mass
written ``3,228604``), prints a complaint on stderr and goes on without it: the link is then
massless and a torque check can pass that should fail. Pinocchio's SRDF reader reads ``0,5`` as 0.
So mirrorkit reads the files first (:func:`read_robot_xml`): bounded in size, UTF-8 (what tinyxml2
reads), well-formed, without a DOCTYPE (no entities: no XML bomb, nothing tinyxml2 would leave
unexpanded), each element with its line; :func:`urdfdom_complaint` turns what urdfdom printed about
a URDF that it still read into the error naming the element and its line, and :func:`check_srdf_states`
reads the SRDF's joint values strictly.
"""

from __future__ import annotations

import re
import xml.parsers.expat
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from mirrorkit.core.errors import ModelError, Place

#: The largest URDF or SRDF read [bytes] (the Panda's URDF: 16 KB; a generated one with every
#: inertia and mesh of a humanoid: below 1 MB).
MAX_ROBOT_XML_BYTES = 16 << 20

_DECLARED_ENCODING = re.compile(rb"""\A(?:\xef\xbb\xbf)?<\?xml[^>]*?\bencoding\s*=\s*["']([^"']*)["']""")
_URDFDOM_PREFIX = re.compile(r"^(Error|Warning):\s*")
_URDFDOM_SOURCE = re.compile(r"^\s*at line \d+ in \S+$")
_NAMED = re.compile(r"\b(link|joint)\s*\[([^\]]*)\]", re.IGNORECASE)
_ELEMENT = re.compile(r"Could not parse (\w+) element")
_QUOTED = re.compile(r"[\[(]([^\])]*)[\])]")


@dataclass(frozen=True)
class XmlElement:
    """One element of the file: its tag, attributes, line (from 1) and parent (an index, -1 at the top)."""

    tag: str
    attrs: dict[str, str]
    line: int
    parent: int


@dataclass(frozen=True)
class RobotXml:
    """A checked URDF or SRDF: its path, text and elements in document order."""

    path: Path
    text: str
    elements: tuple[XmlElement, ...] = field(repr=False)

    def named(self, tag: str, name: str) -> int | None:
        """The index of the first element ``<tag name="name">`` (None: none)."""
        for i, element in enumerate(self.elements):
            if element.tag == tag and element.attrs.get("name") == name:
                return i
        return None

    def within(self, ancestor: int) -> Iterator[int]:
        """The indices of the elements inside element ``ancestor``, in document order."""
        inside = {ancestor}
        for i in range(ancestor + 1, len(self.elements)):
            if self.elements[i].parent not in inside:
                break
            inside.add(i)
            yield i


class _Refused(Exception):
    """Raised from expat's handlers to stop at a DOCTYPE."""


def read_robot_xml(path: Path, kind: str) -> RobotXml:
    """Read a URDF or SRDF (``kind``) so that what urdfdom or Pinocchio reads is what was checked.

    Raises:
        ModelError: larger than :data:`MAX_ROBOT_XML_BYTES`, not UTF-8 (the line of the first byte
            that is not), another encoding declared, not well-formed XML, or a DOCTYPE (entities).
    """
    try:
        with path.open("rb") as f:
            data = f.read(MAX_ROBOT_XML_BYTES + 1)
    except OSError as exc:
        raise ModelError(f"cannot read the {kind}: {exc.strerror or exc}", path=path) from None
    if len(data) > MAX_ROBOT_XML_BYTES:
        raise ModelError(
            f"the {kind} is larger than {MAX_ROBOT_XML_BYTES >> 20} MiB",
            path=path,
            hint=f"is it a {kind}? an arm's fits in well under a megabyte",
        )
    declared = _DECLARED_ENCODING.match(data)
    if declared is not None and declared.group(1).decode("ascii", "replace").lower() not in ("utf-8", "utf8"):
        raise ModelError(
            f"the {kind} declares the encoding {declared.group(1).decode('ascii', 'replace')!r}; "
            f"urdfdom reads UTF-8 only",
            path=path,
            where=Place(line=1),
            hint='save it as UTF-8 with <?xml version="1.0" encoding="UTF-8"?>',
        )
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        line = data[: exc.start].count(b"\n") + 1
        raise ModelError(
            f"the {kind} is not UTF-8 text (byte 0x{data[exc.start]:02x})",
            path=path,
            where=Place(line=line),
            hint="save it as UTF-8 (e.g. iconv -f latin1 -t utf-8)",
        ) from None
    return RobotXml(path, text, _elements(data, path, kind))


def _elements(data: bytes, path: Path, kind: str) -> tuple[XmlElement, ...]:
    parser = xml.parsers.expat.ParserCreate()
    elements: list[XmlElement] = []
    open_: list[int] = []

    def start(tag: str, attrs: dict[str, str]) -> None:
        elements.append(XmlElement(tag, attrs, parser.CurrentLineNumber, open_[-1] if open_ else -1))
        open_.append(len(elements) - 1)

    def end(tag: str) -> None:
        open_.pop()

    def doctype(*args: object) -> None:
        raise _Refused

    parser.StartElementHandler = start
    parser.EndElementHandler = end
    parser.StartDoctypeDeclHandler = doctype
    try:
        parser.Parse(data, True)
    except _Refused:
        raise ModelError(
            f"the {kind} has a DOCTYPE (entity declarations), which urdfdom does not expand",
            path=path,
            where=Place(line=parser.CurrentLineNumber),
            hint=f"remove the <!DOCTYPE ...> and write the values out (xacro makes a plain {kind})",
        ) from None
    except xml.parsers.expat.ExpatError as exc:
        raise ModelError(
            f"the {kind} is not well-formed XML: {xml.parsers.expat.ErrorString(exc.code)}",
            path=path,
            where=Place(line=exc.lineno, column=exc.offset + 1),
            hint=f"check the {kind}'s XML",
        ) from None
    return tuple(elements)


def urdfdom_complaint(urdf: RobotXml, printed: Sequence[str]) -> ModelError | None:
    """The error for what urdfdom printed while it still built a model: a complaint means that it
    dropped or defaulted part of the URDF (an ``<inertial>`` that did not parse leaves the link
    without mass). None when it printed no error or warning.

    The error names the element and its line in the URDF (urdfdom names its own source line only):
    the element whose attribute holds the value urdfdom quotes, else the element it could not
    parse, else the link or joint.
    """
    complaints = [
        _URDFDOM_PREFIX.sub("", line.strip())
        for line in printed
        if _URDFDOM_PREFIX.match(line.strip()) and not _URDFDOM_SOURCE.match(line)
    ]
    if not complaints:
        return None
    detail = "; ".join(complaints)
    owner = _NAMED.search(detail)
    index: int | None = None
    if owner is not None:
        index = urdf.named(owner.group(1).lower(), owner.group(2))
    element = _ELEMENT.search(detail)
    quoted = [q for q in _QUOTED.findall(detail) if q and (owner is None or q != owner.group(2))]
    scope = list(urdf.within(index)) if index is not None else list(range(len(urdf.elements)))
    found = next((i for i in scope for q in quoted if q in urdf.elements[i].attrs.values()), None)
    if found is None and element is not None:
        found = next((i for i in scope if urdf.elements[i].tag == element.group(1)), None)
    if found is None:
        found = index
    where: Place | None = None
    if found is not None:
        e = urdf.elements[found]
        where = Place(
            line=e.line,
            text=f"<{e.tag}>" + ("" if owner is None else f" of {owner.group(1).lower()} {owner.group(2)}"),
        )
    comma = any(re.fullmatch(r"[-+]?\d+,\d*", q.strip()) for q in quoted)
    return ModelError(
        f"urdfdom does not read this element and would go on without it ({detail})",
        path=urdf.path,
        where=where,
        hint="write numbers with a decimal point, not a comma" if comma else "fix the element in the URDF",
    )


def check_srdf_states(srdf: RobotXml, joints: dict[str, int]) -> None:
    """Read each ``<group_state>``'s ``<joint value="...">`` as Pinocchio does not: every value a
    number (Pinocchio reads ``0,5`` as 0), as many as the joint takes (``joints``: name → count), and
    every joint in the model (Pinocchio leaves one it does not know at its neutral value).

    Raises:
        ModelError: naming the state, the joint and the line.
    """
    for element in srdf.elements:
        if element.tag != "joint" or element.parent < 0 or srdf.elements[element.parent].tag != "group_state":
            continue
        state = srdf.elements[element.parent].attrs.get("name", "?")
        name = element.attrs.get("name", "")
        where = Place(line=element.line, text=f"group_state {state}, joint {name}")
        if name not in joints:
            raise ModelError(
                f"the state names a joint that is not in the URDF ({name!r})",
                path=srdf.path,
                where=where,
                hint="use the SRDF written for this URDF",
            )
        tokens = element.attrs.get("value", "").split()
        try:
            values = [float(t) for t in tokens]
        except ValueError:
            values = []
        if len(values) != joints[name] or not all(v == v and abs(v) != float("inf") for v in values):
            raise ModelError(
                f"joint value {element.attrs.get('value', '')!r} is not {joints[name]} finite number"
                + ("s" if joints[name] != 1 else ""),
                path=srdf.path,
                where=where,
                hint="write numbers with a decimal point, not a comma"
                if "," in element.attrs.get("value", "")
                else "fix the value in the SRDF",
            )
