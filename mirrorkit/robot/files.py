"""Where the arm's files come from: the built-in robots of example-robot-data (found through its
distribution metadata), a URDF path, and the SRDF beside a URDF."""

from __future__ import annotations

import importlib.metadata
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from mirrorkit.core.errors import ConfigError, ModelError
from mirrorkit.core.limit_profiles import JOINT_PROFILES

FloatArray = npt.NDArray[np.float64]


ERD_DISTRIBUTION = "example-robot-data"


@dataclass(frozen=True)
class _Builtin:
    urdf: str
    srdf: str | None
    ee_frame: str
    home: str | tuple[float, ...]
    profile: str


# Paths relative to the distribution's share/example-robot-data directory.
BUILTIN_ROBOTS: dict[str, _Builtin] = {
    # SRDF "default" = libfranka's ready pose (0, −π/4, 0, −3π/4, 0, π/2, π/4); tool frame
    # panda_hand_tcp, 0.1034 m along the hand's z axis, is in this URDF.
    "panda": _Builtin(
        "robots/panda_description/urdf/panda.urdf",
        "robots/panda_description/srdf/panda.srdf",
        "panda_hand_tcp",
        "default",
        "franka",
    ),
    # The SRDF's "home" (all zeros) has joints 1, 3, 5, 7 coaxial: singular. This bent pose has
    # the tool pointing down 0.33 m in front of the base, condition number 9.
    "xarm7": _Builtin(
        "robots/xarm_description/urdf/xarm7.urdf",
        "robots/xarm_description/srdf/xarm7.srdf",
        "link_eef",
        (0.0, -0.5, 0.0, 0.9, 0.0, 1.4, 0.0),
        "urdf",
    ),
    # The SRDF names no state and all zeros is stretched out (singular); this is the common UR
    # "home": upper arm up, forearm forward, tool pointing down.
    "ur5": _Builtin(
        "robots/ur_description/urdf/ur5_robot.urdf",
        "robots/ur_description/srdf/ur5.srdf",
        "tool0",
        (0.0, -np.pi / 2, np.pi / 2, -np.pi / 2, -np.pi / 2, 0.0),
        "urdf",
    ),
}


def example_robot_data_file(relative: str) -> Path:
    """A file of the installed ``example-robot-data`` distribution, found through its metadata.

    Args:
        relative: Path below ``share/example-robot-data``, e.g. ``"robots/ur_description/srdf/ur5.srdf"``.

    Raises:
        ModelError: The distribution is not installed or does not hold the file.
    """
    try:
        dist = importlib.metadata.distribution(ERD_DISTRIBUTION)
    except importlib.metadata.PackageNotFoundError as exc:
        raise ModelError(
            f"the {ERD_DISTRIBUTION} distribution is not installed",
            hint=f"pip install {ERD_DISTRIBUTION}, or pass a URDF file",
        ) from exc
    suffix = f"share/{ERD_DISTRIBUTION}/{relative}"
    for entry in dist.files or ():
        if entry.as_posix().endswith(suffix):
            return Path(str(dist.locate_file(entry)))
    raise ModelError(f"{ERD_DISTRIBUTION} {dist.version} has no file {suffix}", hint="reinstall it")


@dataclass(frozen=True)
class Located:
    """Where an arm's files are and what it defaults to: a built-in robot's, or a URDF file's.

    Attributes:
        name: The built-in robot's name; empty for a URDF file (its robot name is used).
        ee_frame: The tool frame asked for, or the built-in robot's; None: not given.
        home: As :func:`load_robot`'s ``home``, the built-in robot's by default.
        srdf_beside: The SRDF was not given but found beside the URDF.
        profile: The limits profile (checked).
        package_dirs: Where the URDF's ``package://`` mesh URIs resolve.
        source: Where the model came from, for the report.
    """

    name: str
    urdf_path: Path
    srdf_path: Path | None
    ee_frame: str | None
    home: str | Sequence[float] | None
    profile: str
    package_dirs: tuple[Path, ...]
    source: str
    srdf_beside: bool = False


def locate(
    name_or_urdf: str | Path,
    ee_frame: str | None,
    srdf: str | Path | None,
    home: str | Sequence[float] | None,
    limits_profile: str | None,
) -> Located:
    """The files and defaults of a built-in robot name or a URDF path (the options win).

    Raises:
        ModelError: neither a built-in robot nor a URDF file.
        ConfigError: an unknown limits profile.
    """
    builtin = BUILTIN_ROBOTS.get(str(name_or_urdf)) if isinstance(name_or_urdf, str) else None
    if builtin is not None:
        urdf_path = example_robot_data_file(builtin.urdf)
        where = Located(
            name=str(name_or_urdf),
            urdf_path=urdf_path,
            srdf_path=Path(srdf) if srdf is not None else _optional_erd_file(builtin.srdf),
            ee_frame=builtin.ee_frame if ee_frame is None else ee_frame,
            home=builtin.home if home is None else home,
            profile=builtin.profile if limits_profile is None else limits_profile,
            # .../share resolves the URDF's package://example-robot-data/... mesh URIs.
            package_dirs=(urdf_path.parents[3],),
            source=f"{ERD_DISTRIBUTION} {importlib.metadata.version(ERD_DISTRIBUTION)}:{builtin.urdf}",
        )
    else:
        urdf_path = Path(name_or_urdf)
        if not is_regular_file(urdf_path, "URDF"):
            raise ModelError(
                f"no robot named {str(name_or_urdf)!r} and no such URDF file",
                candidates=tuple(BUILTIN_ROBOTS),
                hint=f"use one of {', '.join(BUILTIN_ROBOTS)} or the path of a .urdf file",
            )
        numbers = home is not None and not isinstance(home, str)
        beside = _srdf_beside(urdf_path) if srdf is None and not numbers else None
        where = Located(
            name="",
            urdf_path=urdf_path,
            srdf_path=Path(srdf) if srdf is not None else beside,
            ee_frame=ee_frame,
            home=home,
            profile="urdf" if limits_profile is None else limits_profile,
            package_dirs=(urdf_path.parent,),
            source=str(name_or_urdf),
            srdf_beside=beside is not None,
        )
    if where.profile not in JOINT_PROFILES:
        raise ConfigError(
            f"unknown limits profile {where.profile!r}", hint=f"use one of {', '.join(JOINT_PROFILES)}"
        )
    return where


def _srdf_beside(urdf_path: Path) -> Path | None:
    """The SRDF of a URDF that none was given for: ``NAME.srdf`` beside it, or in ``../srdf/``
    (the layout of ROS description packages and example-robot-data), or None."""
    for candidate in (
        urdf_path.with_suffix(".srdf"),
        urdf_path.parent.parent / "srdf" / f"{urdf_path.stem}.srdf",
    ):
        if candidate.is_file():
            return candidate
    return None


def is_regular_file(path: Path, what: str) -> bool:
    """Whether ``path`` is a file; a name the file system cannot take (ENAMETOOLONG) is a ModelError."""
    try:
        return path.is_file()
    except OSError as exc:
        hint = "give a shorter path (a link, or a nearer folder)"
        raise ModelError(f"cannot look up the {what}: {exc.strerror}", hint=hint) from None


def _optional_erd_file(relative: str | None) -> Path | None:
    return None if relative is None else example_robot_data_file(relative)
