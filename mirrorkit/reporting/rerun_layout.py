"""What a recording names and how the viewer shows it: the timeline, the entity paths, their colours,
and the blueprint (the layout rerun opens with)."""

from __future__ import annotations

import uuid
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from mirrorkit.config import VerifyConfig


TIMELINE = "time"


APPLICATION_ID = "mirrorkit"


#: Rate of the arm's joint transforms and the command pose in the 3D view [Hz]: smooth to the eye,
#: a tenth of the 1 kHz command's rows.
DEFAULT_RATE_3D_HZ = 100.0


ARM = "/arm"


HAND = "/scene/hand"


HAND_SAMPLES = "/scene/hand_samples"


COMMAND = "/scene/command"


TOOL_PATH = "/scene/tool_path"


ORIENTATION = "/plots/orientation"


ANGULAR_SPEED = "/plots/angular_speed"


LINEAR_SPEED = "/plots/linear_speed"


JOINT_POSITION = "/plots/joint_position"


JOINT_TORQUE = "/plots/joint_torque"


IK_RESIDUAL = "/plots/ik_residual"


FINDINGS = "/log/findings"


CHECKS = "/log/checks"


QUAT_COMPONENTS = ("w", "x", "y", "z")


# The paper's colours: input red, SLERP blue, output black (here light grey, on rerun's dark theme).
INPUT = (230, 70, 70)


SLERP = (80, 140, 240)


INPUT_CLOUD = (245, 165, 165)  # opaque light red: alpha renders as a dark line in the viewer


OUTPUT = (255, 150, 0)  # orange: reads on the light and the dark theme


LIMIT = (150, 150, 150)


AXES = ((230, 60, 60), (70, 200, 70), (70, 120, 250))


# One colour per joint (matplotlib's "tab10").
PALETTE = (
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
)


HAND_AXIS_M = 0.04


COMMAND_AXIS_M = 0.06


# uuid5 namespace of recording ids (a fixed random UUID: ids differ from other tools' uuid5 ids).
ID_NAMESPACE = uuid.UUID("5f0c4b8e-2d4a-4c1e-9a57-3f1f0f6b7a21")


def viewer_blueprint(
    rrb: Any, robot_entity: str, base_frame: str, config: VerifyConfig, top: dict[str, float]
) -> Any:
    """3D view and text log on the left, orientation and speeds in the middle, joints on the right.

    Plots with a limit get a y range up to 1.15 × the limit (or the largest value plotted, ``top``,
    if larger), so that the limit line is not drawn on the panel's border; it opens paused.
    """

    def plot(origin: str, name: str, limit: float | None = None, largest: float = 0.0) -> Any:
        legend = rrb.PlotLegend(corner=rrb.components.Corner2D.RightTop)
        if limit is None:
            return rrb.TimeSeriesView(origin=origin, name=name, plot_legend=legend)
        axis = rrb.ScalarAxis(range=(0.0, 1.15 * max(limit, largest)))
        return rrb.TimeSeriesView(origin=origin, name=name, plot_legend=legend, axis_y=axis)

    up, chk = config.upsample, config.checks

    scene = rrb.Spatial3DView(
        name="hand, command and arm",
        origin="/",
        contents=[f"+ {ARM}/**", f"- {robot_entity}/collision_geometries/**", "+ /scene/**"],
        spatial_information=rrb.SpatialInformation(target_frame=base_frame, show_axes=True),
    )
    log = rrb.TextLogView(origin="/log", name="findings and failed checks")
    orientation = [plot(f"{ORIENTATION}/{c}", f"q{c}: input, SLERP, output") for c in QUAT_COMPONENTS]
    layout = rrb.Horizontal(
        rrb.Vertical(scene, log, row_shares=[4, 1]),
        rrb.Vertical(
            *orientation,
            plot(ANGULAR_SPEED, "|ω| [rad/s]", up.omega_max_rad_s, top["omega"]),
            plot(LINEAR_SPEED, "|v| [m/s]", up.v_max_m_s, top["v"]),
        ),
        rrb.Vertical(
            plot(JOINT_POSITION, "joint positions [rad]"),
            plot(JOINT_TORQUE, "joint torques [N·m]"),
            plot(f"{IK_RESIDUAL}/position_mm", "IK residual [mm]", chk.ik_residual_mm, top["mm"]),
            plot(f"{IK_RESIDUAL}/rotation_deg", "IK residual [deg]", chk.ik_residual_deg, top["deg"]),
            row_shares=[2, 2, 1, 1],
        ),
        column_shares=[2, 1, 1],
    )
    return rrb.Blueprint(
        layout,
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        rrb.TimePanel(state="expanded", timeline=TIMELINE, play_state="paused"),
    )
