"""From the hand to the joints: retargeting into the robot's frame, placement of the motion in the workspace,
the IK that follows the command within every joint limit.

Internal: the public API is `mirrorkit` itself (docs/api.md); modules here may change between releases.
"""
