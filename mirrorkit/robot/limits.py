"""The arm's joint limits (:class:`JointLimits`): the URDF's, libfranka's published ones, and the
config's overrides, each checked to be a limit an arm can have."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from mirrorkit.core.errors import ConfigError, ModelError
from mirrorkit.core.limit_profiles import FRANKA_JOINT_LIMITS, LIMIT_RANGES

FloatArray = npt.NDArray[np.float64]


# A URDF has no acceleration or jerk limits; these are MoveIt's defaults for a joint without them
# (trajectory_processing/ruckig_traj_smoothing.cpp): 10 rad/s², 1000 rad/s³. Override them in the
# [limits] table with the arm's own figures.
URDF_DEFAULT_DDQ_MAX = 10.0


URDF_DEFAULT_DDDQ_MAX = 1000.0


# Nor a torque-rate limit: a URDF's joints get libfranka's 1000 N·m/s (the one published figure at
# hand; a Panda read from its URDF then keeps the torque rate that ``--robot panda`` keeps). Override
# it in the [limits] table (``dtau_max``) with the arm's own figure.
URDF_DEFAULT_DTAU_MAX = 1000.0


LIMIT_KEYS = ("q_min", "q_max", "dq_max", "ddq_max", "dddq_max", "tau_max", "dtau_max")


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Per-joint limits, each (n,).

    Attributes:
        q_min, q_max: Position limits [rad] (or [m] for a prismatic joint).
        dq_max: Velocity limits [rad/s].
        tau_max: Torque limits [N·m].
        ddq_max: Acceleration limits [rad/s²] (``urdf``: ``URDF_DEFAULT_DDQ_MAX``).
        dddq_max: Jerk limits [rad/s³] (``urdf``: ``URDF_DEFAULT_DDDQ_MAX``).
        dtau_max: Torque-rate limits [N·m/s] (``urdf``: ``URDF_DEFAULT_DTAU_MAX``).
        profile: Where they come from: ``"urdf"`` or ``"franka"`` (libfranka's table), ``+overrides``.
    """

    q_min: FloatArray
    q_max: FloatArray
    dq_max: FloatArray
    tau_max: FloatArray
    ddq_max: FloatArray | None = None
    dddq_max: FloatArray | None = None
    dtau_max: FloatArray | None = None
    profile: str = "urdf"

    def __post_init__(self) -> None:
        n = self.q_min.shape[0]
        for key in LIMIT_KEYS:
            value = getattr(self, key)
            if value is None:
                continue
            if value.shape != (n,) or not np.all(np.isfinite(value)):
                raise ConfigError(f"limit {key} must be {n} finite numbers, got {value.tolist()}")
            if key not in ("q_min", "q_max") and np.any(value <= 0.0):
                raise ConfigError(f"limit {key} must be positive, got {value.tolist()}")
        if np.any(self.q_min >= self.q_max):
            raise ConfigError(
                f"q_min must be below q_max, got {self.q_min.tolist()} and {self.q_max.tolist()}"
            )

    @classmethod
    def from_model(cls, model: Any) -> JointLimits:
        """The URDF's limits from a Pinocchio model (position, velocity, effort), with the default
        acceleration and jerk limits."""
        n = int(model.nq)
        return cls(
            q_min=np.array(model.lowerPositionLimit, dtype=np.float64),
            q_max=np.array(model.upperPositionLimit, dtype=np.float64),
            dq_max=np.array(model.velocityLimit, dtype=np.float64),
            tau_max=np.array(model.upperEffortLimit, dtype=np.float64),
            ddq_max=np.full(n, URDF_DEFAULT_DDQ_MAX),
            dddq_max=np.full(n, URDF_DEFAULT_DDDQ_MAX),
            dtau_max=np.full(n, URDF_DEFAULT_DTAU_MAX),
        )

    def with_overrides(self, overrides: Mapping[str, float | Sequence[float]]) -> JointLimits:
        """These limits with some replaced: each value one number for every joint, or one per joint.

        Raises:
            ConfigError: An unknown key, or a value of the wrong length or sign.
        """
        n = self.q_min.shape[0]
        changes: dict[str, Any] = {}
        for key, value in overrides.items():
            if key not in LIMIT_KEYS:
                raise ConfigError(f"unknown limit {key!r}", hint=f"use one of {', '.join(LIMIT_KEYS)}")
            arr = np.array(value, dtype=np.float64).reshape(-1)
            if arr.shape[0] == 1:
                arr = np.full(n, arr[0])
            if arr.shape[0] != n:
                raise ConfigError(f"[limits] {key} needs 1 or {n} values (one per joint), got {arr.shape[0]}")
            changes[key] = arr
        if not changes:
            return self
        return replace(self, profile=f"{self.profile}+overrides", **changes)

    def to_json(self) -> dict[str, Any]:
        """Plain lists for the report (absent limits as null)."""
        out: dict[str, Any] = {"profile": self.profile}
        for key in LIMIT_KEYS:
            value = getattr(self, key)
            out[key] = None if value is None else [float(x) for x in value]
        return out


def limits_of(
    model: Any, profile: str, overrides: Mapping[str, float | Sequence[float]], urdf_path: Path
) -> JointLimits:
    """The limits of the profile (libfranka's or the URDF's), with the overrides applied.

    Raises:
        ConfigError: the franka profile for an arm of other than 7 joints, or a bad override.
        ModelError: a limit the URDF lacks and no override gives (:func:`_urdf_limits`).
    """
    if profile == "franka":
        if model.nq != 7:
            raise ConfigError(f"the franka limits profile is for 7 joints, this arm has {model.nq}")
        limits = JointLimits(
            **{k: np.array(v, dtype=np.float64) for k, v in FRANKA_JOINT_LIMITS.items()}, profile="franka"
        )
    else:
        limits = _urdf_limits(model, urdf_path, overrides)
    return limits.with_overrides(overrides)


def _urdf_limits(model: Any, urdf_path: Path, overrides: Mapping[str, Any]) -> JointLimits:
    """The URDF's limits, where ``overrides`` does not replace them; a missing or zero limit is an
    error naming the joint, the URDF and the fix.

    Raises:
        ModelError: a limit the URDF leaves out (±inf, 0) and no override gives.
    """
    values = {
        "q_min": np.array(model.lowerPositionLimit, dtype=np.float64),
        "q_max": np.array(model.upperPositionLimit, dtype=np.float64),
        "dq_max": np.array(model.velocityLimit, dtype=np.float64),
        "tau_max": np.array(model.upperEffortLimit, dtype=np.float64),
    }
    attribute = {"q_min": "lower", "q_max": "upper", "dq_max": "velocity", "tau_max": "effort"}
    placeholders = False
    for key, value in values.items():
        positive = key in ("dq_max", "tau_max")
        # What the config accepts for the limit is what an arm can have: a velocity limit of 1e300
        # is no limit (and the brake's arithmetic would not end), as a missing one is.
        _, ceiling, unit = LIMIT_RANGES[key]
        bad = np.flatnonzero(
            ~np.isfinite(value) | ((value <= 0.0) if positive else False) | (np.abs(value) > ceiling)
        )
        if bad.size and key not in overrides:
            joint = model.names[int(bad[0]) + 1]
            bound = f" (at most {ceiling:g} {unit})" if np.isfinite(value[bad[0]]) else ""
            raise ModelError(
                f"joint {joint!r} has no usable {attribute[key]} limit ({value[bad[0]]:g}){bound}",
                path=urdf_path,
                where=f"joint {joint}",
                hint=f'give it its real <limit {attribute[key]}="..."/>'
                + (" > 0" if positive else "")
                + f" in the URDF, or set [limits] {key} in the config",
            )
        if bad.size:  # a placeholder the override replaces
            values[key][bad] = {"q_min": -1.0, "q_max": 1.0}.get(key, 1.0)
            placeholders = True
    if not placeholders:
        return JointLimits.from_model(model)
    q_min, q_max = values["q_min"], values["q_max"]
    q_min = np.where(q_min < q_max, q_min, q_max - 1.0)
    n = q_min.shape[0]
    return JointLimits(
        q_min=q_min,
        q_max=q_max,
        dq_max=values["dq_max"],
        tau_max=values["tau_max"],
        ddq_max=np.full(n, URDF_DEFAULT_DDQ_MAX),
        dddq_max=np.full(n, URDF_DEFAULT_DDDQ_MAX),
        dtau_max=np.full(n, URDF_DEFAULT_DTAU_MAX),
    )
