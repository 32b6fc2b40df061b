"""What the arm carries at the tool: a rigid body given as libfranka's ``Robot::setLoad`` takes it
(mass [kg], centre of mass [m], inertia about the centre of mass [kg·m²], a 3 × 3 matrix as 9
values in column-major order), appended to the last link of the model so that the inverse
dynamics, the simulated arm and the torque checks carry it.

The centre of mass and the inertia's axes are those of the tool frame (``ee_frame``), the frame
mirrorkit follows; libfranka's are those of the flange (``panda_link8``), which on a Panda with its
hand is 0.1034 m behind ``panda_hand_tcp`` along its z axis, the tool's axes the flange's turned by
−45° about z: convert libfranka's figures before giving them here.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from mirrorkit.core.errors import ConfigError

FloatArray = npt.NDArray[np.float64]

#: Heaviest payload accepted [kg] and farthest centre of mass from the tool [m]: beyond them the
#: numbers are a unit slip (the Panda carries 3 kg).
MASS_MAX_KG = 1000.0
COM_MAX_M = 10.0


@dataclass(frozen=True)
class Payload:
    """A rigid body held at the tool.

    Attributes:
        mass_kg: Its mass [kg], > 0.
        com_m: (3,) its centre of mass in the tool frame [m].
        inertia_kg_m2: (9,) its inertia about the centre of mass, tool-frame axes, a 3 × 3
            symmetric matrix in column-major order [kg·m²], or None: a point mass.
    """

    mass_kg: float
    com_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia_kg_m2: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.mass_kg) and 0.0 < self.mass_kg <= MASS_MAX_KG):
            raise ConfigError(
                f"payload mass must be above 0 and at most {MASS_MAX_KG:g} kg, got {self.mass_kg!r}",
                hint="leave the payload out when the arm carries nothing",
            )
        com = np.asarray(self.com_m, dtype=np.float64)
        if com.shape != (3,) or not np.all(np.isfinite(com)) or np.linalg.norm(com) > COM_MAX_M:
            raise ConfigError(
                f"payload centre of mass must be 3 finite numbers within {COM_MAX_M:g} m of the tool "
                f"[m], got {list(self.com_m)}"
            )
        if self.inertia_kg_m2 is not None:
            _check_inertia(np.asarray(self.inertia_kg_m2, dtype=np.float64))

    @classmethod
    def from_values(
        cls,
        mass_kg: float | None,
        com_m: Sequence[float] | None = None,
        inertia_kg_m2: Sequence[float] | None = None,
    ) -> Payload | None:
        """The payload of the ``[robot]`` keys, or None without a mass.

        Raises:
            ConfigError: A centre of mass or an inertia without a mass, or values out of range.
        """
        if mass_kg is None:
            if com_m is not None or inertia_kg_m2 is not None:
                raise ConfigError(
                    "a payload centre of mass or inertia without its mass",
                    hint="give payload_mass_kg (--set robot.payload_mass_kg=KG) too",
                )
            return None
        com = (0.0, 0.0, 0.0) if com_m is None else tuple(float(x) for x in com_m)
        if len(com) != 3:
            raise ConfigError(f"payload centre of mass needs 3 numbers [m], got {len(com)}")
        inertia = None if inertia_kg_m2 is None else tuple(float(x) for x in inertia_kg_m2)
        return cls(float(mass_kg), (com[0], com[1], com[2]), inertia)

    @property
    def inertia_matrix(self) -> FloatArray:
        """(3, 3) the inertia about the centre of mass [kg·m²] (zero for a point mass)."""
        if self.inertia_kg_m2 is None:
            return np.zeros((3, 3))
        return np.asarray(self.inertia_kg_m2, dtype=np.float64).reshape(3, 3, order="F")

    def describe(self) -> str:
        """One line for the report, e.g. ``1 kg at (0, 0, 0.05) m from the tool, point mass``."""
        com = ", ".join(f"{x:.4g}" for x in self.com_m)
        inertia = (
            "point mass"
            if self.inertia_kg_m2 is None
            else "inertia diag (" + ", ".join(f"{x:.4g}" for x in np.diag(self.inertia_matrix)) + ") kg·m²"
        )
        return f"{self.mass_kg:.4g} kg at ({com}) m in the tool frame, {inertia}"

    def to_json(self) -> dict[str, Any]:
        return {
            "mass_kg": self.mass_kg,
            "com_m": list(self.com_m),
            "inertia_kg_m2": None if self.inertia_kg_m2 is None else list(self.inertia_kg_m2),
            "frame": "tool",
        }


def _check_inertia(values: FloatArray) -> None:
    """A physical inertia about the centre of mass: 9 finite values of a symmetric matrix whose
    principal moments are non-negative and obey the triangle inequality (I₁ ≤ I₂ + I₃)."""
    if values.shape != (9,) or not np.all(np.isfinite(values)):
        raise ConfigError(
            f"payload inertia needs 9 finite numbers (3 × 3, column-major) [kg·m²], got {values.size}"
        )
    matrix = values.reshape(3, 3)
    scale = max(float(np.abs(matrix).max()), 1e-12)
    if np.abs(matrix - matrix.T).max() > 1e-9 * scale:
        raise ConfigError(
            "payload inertia is not symmetric", hint="give I_xy = I_yx, I_xz = I_zx, I_yz = I_zy"
        )
    moments = np.linalg.eigvalsh(0.5 * (matrix + matrix.T))
    if moments[0] < -1e-12 * scale or moments[2] > moments[0] + moments[1] + 1e-9 * scale:
        raise ConfigError(
            "payload inertia is not that of a body: principal moments "
            + ", ".join(f"{x:.4g}" for x in moments)
            + " kg·m²",
            hint="each principal moment must be ≥ 0 and at most the sum of the other two",
        )


def attach(model: Any, frame_id: int, payload: Payload) -> None:
    """Add the payload's inertia to the body of the joint that carries frame ``frame_id`` of a
    Pinocchio ``model`` (in place), placed where the frame is."""
    import pinocchio as pin  # not with the config's import (upsample, info), which takes a Payload

    frame = model.frames[frame_id]
    body = pin.Inertia(payload.mass_kg, np.asarray(payload.com_m, dtype=np.float64), payload.inertia_matrix)
    joint = frame.parentJoint
    model.inertias[joint] = model.inertias[joint] + frame.placement.act(body)
