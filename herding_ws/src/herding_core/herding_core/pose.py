"""Planar headings as the quaternions a mocap pose carries, and back.

Every pose this stack sends is planar (qx = qy = 0). The in-process engine reads a heading back
through its quaternion as a node reads it from the wire, so that both engines compute the same
numbers to the bit.
"""

from __future__ import annotations

import math


def quaternion_yaw(qx: float, qy: float, qz: float, qw: float) -> float:
    """The yaw of a quaternion (q.y * q.y, not q.y**2: C's pow differs from the product in the
    last bit at times)."""
    return math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))


def yaw_quaternion(yaw: float) -> tuple[float, float]:
    """(qz, qw) of a planar heading ``yaw`` (qx = qy = 0): what every pose this stack sends holds."""
    return math.sin(0.5 * yaw), math.cos(0.5 * yaw)


def heading_read_back(yaw: float) -> float:
    """The heading a mocap reader gets back from a planar pose of heading ``yaw`` (its quaternion,
    read as MocapPose.yaw reads it): ``yaw`` up to the last bits. The in-process engine steers
    its unicycles by it, as a bridge does, so both engines compute the same numbers."""
    return quaternion_yaw(0.0, 0.0, *yaw_quaternion(yaw))
