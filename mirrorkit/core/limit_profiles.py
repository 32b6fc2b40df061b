"""Where an arm's limits come from: the named profiles, and libfranka's published limits of the
Franka Emika Robot (Panda) — the one copy of that table in mirrorkit.

Two kinds of profile, named apart:

- :data:`JOINT_PROFILES`, the ``[robot] limits_profile`` of the joint limits: ``"urdf"`` (the URDF's
  position, velocity and effort limits) or ``"franka"`` (:data:`FRANKA_JOINT_LIMITS`).
- :data:`CARTESIAN_PROFILES`, the ``--limits`` of the up-sampler: the tool's speed and acceleration
  limits under the keys of the ``[upsample]`` table (:data:`FRANKA_CARTESIAN_LIMITS`).

No imports: the command line reads these for its help text.
"""

from __future__ import annotations

#: libfranka's joint limits (Franka Control Interface, "Robot and interface specifications", joint
#: space): position [rad], velocity [rad/s], acceleration [rad/s²], jerk [rad/s³], torque [N·m] and
#: torque rate [N·m/s], joints 1 to 7. The position, velocity and torque limits equal the URDF's.
FRANKA_JOINT_LIMITS: dict[str, tuple[float, ...]] = {
    "q_min": (-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973),
    "q_max": (2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973),
    "dq_max": (2.1750, 2.1750, 2.1750, 2.1750, 2.6100, 2.6100, 2.6100),
    "ddq_max": (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0),
    "dddq_max": (7500.0, 3750.0, 5000.0, 6250.0, 7500.0, 10000.0, 10000.0),
    "tau_max": (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0),
    "dtau_max": (1000.0,) * 7,
}

#: libfranka's Cartesian limits of the tool (``franka::kMaxTranslationalVelocity`` etc.):
#: translation 1.7 m/s, 13 m/s²; rotation 2.5 rad/s, 25 rad/s²; under the ``[upsample]`` keys.
FRANKA_CARTESIAN_LIMITS: dict[str, float] = {
    "v_max_m_s": 1.7,
    "a_max_m_s2": 13.0,
    "omega_max_rad_s": 2.5,
    "alpha_max_rad_s2": 25.0,
}

#: The sources of an arm's joint limits (``[robot] limits_profile``).
JOINT_PROFILES = ("urdf", "franka")

#: The up-sampler's Cartesian profiles (``--limits NAME``): ``[upsample]`` values under their keys.
CARTESIAN_PROFILES: dict[str, dict[str, float]] = {"franka": FRANKA_CARTESIAN_LIMITS}


#: What a joint limit of ``[limits]`` (and of a URDF) can be: (low, high, unit) per key. Wide ranges
#: (they catch nonsense: NaN, a negative limit, a unit slip by 10⁶; a velocity limit of 1e300 is no
#: limit, and the brake's arithmetic would not end), not tuning advice. The config checks its
#: ``[limits]`` keys against them, the robot its URDF's limits.
LIMIT_RANGES: dict[str, tuple[float, float, str]] = {
    "q_min": (-1e3, 1e3, "rad or m"),
    "q_max": (-1e3, 1e3, "rad or m"),
    "dq_max": (1e-6, 1e4, "rad/s"),
    "ddq_max": (1e-6, 1e6, "rad/s^2"),
    "dddq_max": (1e-6, 1e9, "rad/s^3"),
    "tau_max": (1e-6, 1e6, "N*m"),
    "dtau_max": (1e-6, 1e9, "N*m/s"),
}

#: MoveIt Servo's defaults for the Jacobian's condition number: warn, fail.
SINGULARITY_WARN = 17.0
SINGULARITY_FAIL = 30.0
