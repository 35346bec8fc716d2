"""visualization_msgs/MarkerArray as CDR bytes, without rclpy's message classes.

The monitor draws the scene (zones, bodies, trails, commands) about ten times a second for the
bag and the live view; built from rclpy's Marker objects and serialized by rclpy, a scene was a
large share of the monitor's CPU (docs/PERFORMANCE.md).
A ``Mark`` holds only what a scene sets; every other field of the Marker is written empty.
"""

from __future__ import annotations

import struct
from collections.abc import Iterable
from typing import NamedTuple

import numpy as np

from herding_ros.cdr import CdrWriter

# visualization_msgs/Marker types and actions (Marker.msg)
ARROW, CYLINDER, SPHERE, LINE_STRIP, LINE_LIST = 0, 3, 2, 4, 5
ADD = 0

_I32x3 = struct.Struct("<3i")
_POSE_SCALE = struct.Struct("<10d")  # pose (position, orientation xyzw) and scale
_COLOR = struct.Struct("<4f")


class Mark(NamedTuple):
    """One Marker of a scene: what the scene sets; the rest of the message is empty."""

    ns: str
    id: int
    type: int
    rgba: tuple[float, float, float, float]
    scale: tuple[float, float, float]
    position: tuple[float, float] = (0.0, 0.0)
    points: np.ndarray | None = None  # (k, 2) in the plane, z = 0
    text: str = ""


def serialize_marker_array(key: int, frame_id: str, marks: Iterable[Mark]) -> bytes:
    """A MarkerArray of ``marks``, each stamped ``key`` ns in ``frame_id`` with action ADD and
    lifetime 0 (for ever), as the CDR bytes Publisher.publish would send for the message."""
    marks = list(marks)
    w = CdrWriter()
    w.u32(len(marks))
    for m in marks:
        w.header(key, frame_id)
        w.string(m.ns)
        w.align(4)
        w.out += _I32x3.pack(m.id, m.type, ADD)
        w.align(8)
        x, y = m.position
        w.out += _POSE_SCALE.pack(x, y, 0.0, 0.0, 0.0, 0.0, 1.0, *m.scale)
        w.out += _COLOR.pack(*m.rgba)  # aligned: after float64s
        w.u32(0)  # lifetime (int32 sec, uint32 nanosec: 0)
        w.u32(0)
        w.out += b"\x00"  # frame_locked
        pts = np.zeros((0, 2)) if m.points is None else np.asarray(m.points, dtype=float).reshape(-1, 2)
        w.u32(len(pts))
        if len(pts):
            w.align(8)
            w.out += np.column_stack([pts, np.zeros(len(pts))]).astype("<f8").tobytes()
        w.u32(0)  # colors
        w.string("")  # texture_resource
        w.header(0, "")  # texture.header
        w.string("")  # texture.format
        w.u32(0)  # texture.data
        w.u32(0)  # uv_coordinates
        w.string(m.text)
        w.string("")  # mesh_resource
        w.string("")  # mesh_file.filename
        w.u32(0)  # mesh_file.data
        w.out += b"\x00"  # mesh_use_embedded_materials
    return w.message()
