"""Topic names and the world frame (docs/INTERFACES.md).

Plain Python: the launcher and the tools read them without rclpy.
"""

from __future__ import annotations

DUAL_TOPIC = "/herding/dual"


# whole mocap frames (NamedPoseArray): the simulator's alternative to a PoseStamped topic per body
FRAME_TOPIC = "/herding/mocap_frames"


STATUS_TOPIC = "/herding/status"


MARKERS_TOPIC = "/herding/markers"


START_TOPIC = "/herding/start"  # latched: the positions the dogs built their controllers from (herd_start.py)


WORLD_FRAME = "world"


def pose_topic(prefix: str, body: str) -> str:
    return f"{prefix.rstrip('/')}/{body}/pose"


def setpoint_topic(robot: str) -> str:
    return f"/{robot}/velocity_setpoint"


def nominal_topic(robot: str) -> str:
    """A planner's nominal velocity for this dog's robust QP (``nominal.external``)."""
    return f"/{robot}/nominal_velocity"


def cmd_vel_topic(robot: str) -> str:
    return f"/{robot}/cmd_vel"


def wheel_topic(robot: str) -> str:
    return f"/{robot}/wheel_speeds"


def alive_topic(robot: str) -> str:
    return f"/{robot}/alive"
