"""The stack's messages as CDR bytes and back, without rclpy: stamps, mocap poses and whole
frames, setpoints and wheel speeds, the dogs' status and their multipliers.

A raw subscription hands a node the bytes DDS received; reading the few fields a node needs from
them is cheaper than rclpy's deserializer, which builds every message object (docs/PERFORMANCE.md
has the figures; tests/nodes/test_degraded.py checks the codecs against rclpy's). Plain Python and numpy: the
in-process engine and the tests use it without DDS.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, NamedTuple

import numpy as np

from herding_core.dual_agent import DualMessage
from herding_core.estimation import stamp_ns
from herding_core.pose import quaternion_yaw, yaw_quaternion
from herding_core.scenario import MAX_COORDINATE


def stamp_to_sec(stamp: Any) -> float:  # a builtin_interfaces/Time
    return stamp.sec + stamp.nanosec * 1e-9


def sec_to_stamp(t: float, stamp: Any) -> None:
    """Fill a builtin_interfaces/Time from seconds (rounded to the nanosecond)."""
    ns = stamp_ns(t)
    stamp.sec, stamp.nanosec = divmod(ns, 1_000_000_000)


def time_key(t: float) -> int:
    """The stamp key (ns) of a time in seconds, as ``sec_to_stamp`` rounds it."""
    return stamp_ns(t)


def stamp_key(stamp: Any) -> int:
    """An exact key for a stamp (nanoseconds), for matching answers to frames."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def yaw_of(q: Any) -> float:  # a geometry_msgs/Quaternion
    return quaternion_yaw(q.x, q.y, q.z, q.w)


def set_yaw(q: Any, yaw: float) -> None:
    q.x, q.y = 0.0, 0.0
    q.z, q.w = yaw_quaternion(yaw)


@dataclass(frozen=True)
class MocapPose:
    """One body's pose from the mocap: its stamp (ns) and what the stack reads of a PoseStamped."""

    key: int  # header.stamp in ns
    x: float
    y: float
    z: float
    qx: float
    qy: float
    qz: float
    qw: float

    @classmethod
    def of(cls, msg: Any) -> MocapPose:  # a geometry_msgs/PoseStamped
        p, q = msg.pose.position, msg.pose.orientation
        return cls(stamp_key(msg.header.stamp), p.x, p.y, p.z, q.x, q.y, q.z, q.w)

    @property
    def yaw(self) -> float:
        return quaternion_yaw(self.qx, self.qy, self.qz, self.qw)


# geometry_msgs/PoseStamped in little-endian CDR (XCDR1): encapsulation header, stamp (int32
# sec, uint32 nanosec), frame_id (uint32 length with the NUL, bytes), padding to 8 (counted
# from after the encapsulation header), then position and orientation, seven float64.
_CDR_LE = b"\x00\x01\x00\x00"
_POSE_HEAD = struct.Struct("<iII")
_POSE_BODY = struct.Struct("<7d")
_U32 = struct.Struct("<I")
_I32_U32 = struct.Struct("<iI")


def _read_header(raw: bytes) -> tuple[int, int] | None:
    """The stamp (ns) of a serialized message that starts with a std_msgs/Header, and the
    offset just past its frame_id (counted from after the encapsulation header, where CDR
    alignment counts from); None when it is not little-endian CDR or is cut short."""
    if raw[:2] != _CDR_LE[:2] or len(raw) < 16:
        return None
    sec, nanosec, n = _POSE_HEAD.unpack_from(raw, 4)
    return sec * 1_000_000_000 + nanosec, 12 + n


def _header(key: int, frame_id: str) -> bytes:
    """A std_msgs/Header stamped ``key`` ns, as CDR (after the encapsulation header)."""
    sec, nanosec = divmod(key, 1_000_000_000)
    fid = frame_id.encode() + b"\x00"
    return _POSE_HEAD.pack(sec, nanosec, len(fid)) + fid


def _planar_pose(x: float, y: float, yaw: float) -> bytes:
    """A geometry_msgs/Pose at (x, y, 0) heading ``yaw``, as CDR (aligned to 8 by the caller)."""
    return _POSE_BODY.pack(x, y, 0.0, 0.0, 0.0, *yaw_quaternion(yaw))


def _body_after_header(raw: bytes, size: int) -> tuple[int, int] | None:
    """The stamp (ns) of a serialized message made of a std_msgs/Header and then ``size`` bytes of
    float64s (aligned to 8), and the offset in ``raw`` where they start; None when it is not
    little-endian CDR or is cut short (PoseStamped, TwistStamped)."""
    head = _read_header(raw)
    if head is None:
        return None
    key, end = head
    off = 4 + end + (-end % 8)
    return (key, off) if len(raw) >= off + size else None


def parse_pose(raw: bytes) -> MocapPose | None:
    """A serialized PoseStamped (as a raw subscription takes it) without rclpy's deserializer;
    None when it is not little-endian CDR or is cut short."""
    body = _body_after_header(raw, _POSE_BODY.size)
    return None if body is None else MocapPose(body[0], *_POSE_BODY.unpack_from(raw, body[1]))


def header_and_name(raw: bytes) -> tuple[int, str] | None:
    """The stamp (ns) and the first string after the header of a serialized message that
    starts with a std_msgs/Header and a string (DualMultipliers: the sender's name), read
    without deserializing the rest; None when it is not little-endian CDR or is cut short."""
    head = _read_header(raw)
    if head is None:
        return None
    key, end = head
    off = 4 + end + (-end % 4)  # the string after frame_id, aligned to 4
    if len(raw) < off + 4:
        return None
    (m,) = _U32.unpack_from(raw, off)
    if m == 0 or len(raw) < off + 4 + m:
        return None
    return key, raw[off + 4 : off + 3 + m].decode(errors="replace")


def sender_prefix(frame_id: str, name: str) -> bytes:
    """The bytes after the stamp of a message that starts with a std_msgs/Header and a string,
    through that string (``header_and_name``'s fields): ``raw[12:12 + len(prefix)] == prefix``
    tells a message of this frame_id and sender without reading it."""
    w = CdrWriter()
    w.header(0, frame_id)
    w.string(name)
    return bytes(w.out[8:])


@dataclass
class DualFields:
    """A herding_msgs/DualMultipliers as a dog reads it (``parse_dual``)."""

    key: int  # header.stamp in ns
    dog: str
    round: int
    mu: np.ndarray
    residual: float
    block_dogs: list[str]
    blocks: np.ndarray
    complete: bool
    stand_in_dogs: list[str]
    resent: bool


_F64 = struct.Struct("<d")


_STRINGS: dict[tuple[tuple[str, ...], int], bytes] = {}  # CdrWriter.strings, encoded
_STRINGS_KEPT = 256


class CdrWriter:
    """Appends little-endian CDR (XCDR1) fields, each aligned to its size from the start of the
    body (after the encapsulation header): for the messages written every frame."""

    def __init__(self) -> None:
        self.out = bytearray()

    def align(self, n: int) -> None:
        self.out += bytes(-len(self.out) % n)

    def header(self, key: int, frame_id: str) -> None:
        """A std_msgs/Header stamped ``key`` ns (``_header``), aligned to 4."""
        self.align(4)
        self.out += _header(key, frame_id)

    def u32(self, v: int) -> None:
        self.align(4)
        self.out += _U32.pack(v)

    def f64(self, v: float) -> None:
        self.align(8)
        self.out += _F64.pack(v)

    def byte(self, v: int) -> None:  # uint8, int8 (as its unsigned byte) or bool
        self.out.append(v & 0xFF)

    def string(self, v: str) -> None:
        b = v.encode()
        self.u32(len(b) + 1)
        self.out += b + b"\x00"

    def strings(self, vs: Sequence[str]) -> None:
        # A string sequence's bytes depend only on its strings and on where it starts modulo 4
        # (its counts align to 4): the names a status carries every frame are encoded once.
        key = (tuple(vs), len(self.out) % 4)
        done = _STRINGS.get(key)
        if done is None:
            w = CdrWriter()
            w.out = bytearray(key[1])
            w.u32(len(vs))
            for v in vs:
                w.string(v)
            done = bytes(w.out[key[1] :])
            if len(_STRINGS) >= _STRINGS_KEPT:
                _STRINGS.clear()
            _STRINGS[key] = done
        self.out += done

    def f64s(self, vs: Sequence[float]) -> None:
        self.u32(len(vs))
        if len(vs):  # an empty sequence has no padding
            self.align(8)
            self.out += struct.pack(f"<{len(vs)}d", *vs)

    def message(self) -> bytes:
        return _CDR_LE + bytes(self.out)


class CdrReader:
    """Reads what CdrWriter writes, from ``off`` in ``body`` (the bytes after the encapsulation
    header); raises ValueError (or struct.error) when the message is cut short."""

    def __init__(self, body: memoryview, off: int) -> None:
        self.body, self.off = body, off

    def u32(self) -> int:
        self.off += -self.off % 4
        (v,) = _U32.unpack_from(self.body, self.off)
        self.off += 4
        return v

    def f64(self) -> float:
        self.off += -self.off % 8
        (v,) = _F64.unpack_from(self.body, self.off)
        self.off += 8
        return v

    def byte(self) -> int:
        v = self.body[self.off]
        self.off += 1
        return v

    def string(self) -> str:
        m = self.u32()
        if m == 0 or self.off + m > len(self.body):
            raise ValueError("string cut short")
        v = bytes(self.body[self.off : self.off + m - 1]).decode(errors="replace")
        self.off += m
        return v

    def strings(self) -> list[str]:
        return [self.string() for _ in range(self.u32())]

    def f64s(self) -> list[float]:
        n = self.u32()
        if n == 0:
            return []
        self.off += -self.off % 8
        if self.off + 8 * n > len(self.body):
            raise ValueError("sequence cut short")
        v = list(struct.unpack_from(f"<{n}d", self.body, self.off))
        self.off += 8 * n
        return v


def parse_dual(raw: bytes) -> DualFields | None:
    """A serialized DualMultipliers without rclpy's deserializer (a dog reads one from every
    neighbour every round); None when it is not little-endian CDR or is cut short. The layout,
    after the header: the sender's name, round (uint32), mu (uint32 count, then float64s aligned
    to 8; an empty sequence has no padding), residual (float64), block_dogs (count, then strings),
    blocks (as mu), complete (bool), stand_in_dogs, resent (bool).

    Read inline, field by field: a round's message of Algorithm 1 (no blocks, no stand-ins)
    costs a few struct reads; the relay's blocks and stand-ins are read with ``CdrReader``."""
    head = _read_header(raw)
    if head is None:
        return None
    key, off = head
    body = memoryview(raw)[4:]
    size = len(body)
    try:
        off += -off % 4
        (m,) = _U32.unpack_from(body, off)
        off += 4
        if m == 0 or off + m > size:
            return None
        dog = bytes(body[off : off + m - 1]).decode(errors="replace")
        off += m
        off += -off % 4
        rnd, n = _U32x2.unpack_from(body, off)  # round, then mu's count (both aligned to 4)
        off += 8
        if n:
            off += -off % 8
            if off + 8 * n > size:
                return None
            mu = np.frombuffer(body, dtype="<f8", count=n, offset=off).astype(float)
            off += 8 * n
        else:
            mu = np.zeros(0)
        off += -off % 8
        (residual,) = _F64.unpack_from(body, off)
        off += 8
        if body[off : off + 8] == _NO_BLOCKS:  # no block_dogs, no blocks
            complete = body[off + 8] != 0
            tail = off + 9
            tail += -tail % 4
            (k,) = _U32.unpack_from(body, tail)
            if k == 0:  # no stand-ins
                return DualFields(key, dog, rnd, mu, residual, [], np.zeros(0), complete, [], body[tail + 4] != 0)
        r = CdrReader(body, off)
        block_dogs, blocks, complete = r.strings(), np.array(r.f64s(), dtype=float), r.byte() != 0
        stand_in, resent = r.strings(), r.byte() != 0
    except (struct.error, ValueError, IndexError):
        return None
    return DualFields(key, dog, rnd, mu, residual, block_dogs, blocks, complete, stand_in, resent)


_U32x2 = struct.Struct("<II")
_NO_BLOCKS = bytes(8)  # block_dogs and blocks, both empty: two zero counts


class StatusFields(NamedTuple):
    """A herding_msgs/DogStatus as the monitor reads it (every field, the stamp in ns)."""

    key: int
    frame_id: str
    dog: str
    controller: str
    assigned_sheep: list[str]
    h_labels: list[str]
    h: list[float]
    qp_status: int
    qp_status_text: str
    solve_time: float
    iterations: int
    residual: float
    missed_rounds: int
    commanded_speed: float
    saturated: bool
    mode: str
    slack: float
    stale_bodies: list[str]
    stopped_stale: bool
    alive_dogs: list[str]
    events: list[str]
    barrier_met: int
    neighbours: list[str]
    graph_pieces: int
    external_nominals: list[str]
    own_nominals: list[str]
    herd_names: list[str]
    herd_estimate: list[float]
    herd_std: list[float]


def serialize_status(st: StatusFields) -> bytes:
    """A herding_msgs/DogStatus as the CDR bytes Publisher.publish would send for it (every dog
    sends one a frame: built as a message and serialized by rclpy it cost more, docs/PERFORMANCE.md)."""
    w = CdrWriter()
    w.header(st.key, st.frame_id)
    w.string(st.dog)
    w.string(st.controller)
    w.strings(st.assigned_sheep)
    w.strings(st.h_labels)
    w.f64s(st.h)
    w.byte(st.qp_status)
    w.string(st.qp_status_text)
    w.f64(st.solve_time)
    w.u32(st.iterations)
    w.f64(st.residual)
    w.u32(st.missed_rounds)
    w.f64(st.commanded_speed)
    w.byte(bool(st.saturated))
    w.string(st.mode)
    w.f64(st.slack)
    w.strings(st.stale_bodies)
    w.byte(bool(st.stopped_stale))
    w.strings(st.alive_dogs)
    w.strings(st.events)
    w.byte(st.barrier_met)
    w.strings(st.neighbours)
    w.u32(st.graph_pieces)
    w.strings(st.external_nominals)
    w.strings(st.own_nominals)
    w.strings(st.herd_names)
    w.f64s(st.herd_estimate)
    w.f64s(st.herd_std)
    return w.message()


def parse_status(raw: bytes) -> StatusFields | None:
    """A serialized DogStatus without rclpy's deserializer; None when it is not little-endian
    CDR or is cut short. The layout is DogStatus.msg's fields in order (serialize_status)."""
    if raw[:2] != _CDR_LE[:2] or len(raw) < 16:
        return None
    body = memoryview(raw)[4:]
    try:
        sec, nanosec = _I32_U32.unpack_from(body, 0)
        r = CdrReader(body, 8)
        frame_id, dog, controller = r.string(), r.string(), r.string()
        assigned, labels, h = r.strings(), r.strings(), r.f64s()
        qp_status, qp_text = r.byte(), r.string()
        solve_time, iterations, residual, missed = r.f64(), r.u32(), r.f64(), r.u32()
        speed, saturated, mode, slack = r.f64(), r.byte() != 0, r.string(), r.f64()
        stale, stopped, alive, events = r.strings(), r.byte() != 0, r.strings(), r.strings()
        met = r.byte()
        neighbours, pieces, external, own = r.strings(), r.u32(), r.strings(), r.strings()
        herd_names, herd_estimate, herd_std = r.strings(), r.f64s(), r.f64s()
    except (struct.error, ValueError, IndexError):
        return None
    return StatusFields(
        sec * 1_000_000_000 + nanosec,
        frame_id,
        dog,
        controller,
        assigned,
        labels,
        h,
        qp_status,
        qp_text,
        solve_time,
        iterations,
        residual,
        missed,
        speed,
        saturated,
        mode,
        slack,
        stale,
        stopped,
        alive,
        events,
        met - 256 if met > 127 else met,  # int8
        neighbours,
        pieces,
        external,
        own,
        herd_names,
        herd_estimate,
        herd_std,
    )


# geometry_msgs/TwistStamped and herding_msgs/WheelSpeeds, the commands: the header as above,
# padding to 8, then linear and angular (six float64) / left, right (float64), left_units,
# right_units (int32), saturated (bool). A setpoint is read by its bridge, the simulator and the
# monitor every frame: rclpy's deserializer builds five objects a message (docs/PERFORMANCE.md).
_TWIST = struct.Struct("<6d")
_WHEELS = struct.Struct("<2d2i?")


class PlanarTwist(NamedTuple):
    """A TwistStamped as the nodes read it: its stamp (ns), linear x and y, angular z."""

    key: int
    vx: float
    vy: float
    wz: float


def parse_twist(raw: bytes) -> PlanarTwist | None:
    """A serialized TwistStamped without rclpy's deserializer; None when it is not
    little-endian CDR or is cut short."""
    body = _body_after_header(raw, _TWIST.size)
    if body is None:
        return None
    vx, vy, _, _, _, wz = _TWIST.unpack_from(raw, body[1])
    return PlanarTwist(body[0], vx, vy, wz)


def _padded_header(key: int, frame_id: str) -> bytes:
    """The encapsulation header and a std_msgs/Header, padded to 8 for the float64s after it."""
    head = _header(key, frame_id)
    return _CDR_LE + head + b"\x00" * (-len(head) % 8)


def serialize_twist(key: int, frame_id: str, vx: float, vy: float, wz: float) -> bytes:
    """A TwistStamped (linear x, y; angular z; the rest 0) stamped ``key`` ns, as CDR bytes."""
    return _padded_header(key, frame_id) + _TWIST.pack(vx, vy, 0.0, 0.0, 0.0, wz)


def serialize_wheels(
    key: int, frame_id: str, left: float, right: float, left_units: int, right_units: int, saturated: bool
) -> bytes:
    """A herding_msgs/WheelSpeeds stamped ``key`` ns, as CDR bytes."""
    return _padded_header(key, frame_id) + _WHEELS.pack(left, right, left_units, right_units, saturated)


def serialize_dual(
    key: int,
    frame_id: str,
    dog: str,
    round_: int,
    mu: Sequence[float],
    residual: float,
    block_dogs: Sequence[str] = (),
    blocks: Sequence[float] = (),
    complete: bool = False,
    stand_in_dogs: Sequence[str] = (),
    resent: bool = False,
) -> bytes:
    """A herding_msgs/DualMultipliers stamped ``key`` ns, as CDR bytes (the layout ``parse_dual``
    reads): a dog sends one every round of every step."""
    w = CdrWriter()
    w.header(key, frame_id)
    w.string(dog)
    w.u32(round_)
    w.f64s(mu)
    w.f64(residual)
    w.strings(block_dogs)
    w.f64s(blocks)
    w.byte(bool(complete))
    w.strings(stand_in_dogs)
    w.byte(bool(resent))
    return w.message()


def serialize_pose(key: int, frame_id: str, x: float, y: float, yaw: float) -> bytes:
    """A PoseStamped at (x, y, 0) heading ``yaw``, stamped ``key`` ns, as CDR bytes (what
    Publisher.publish sends for a message, at a fraction of the cost)."""
    return _padded_header(key, frame_id) + _planar_pose(x, y, yaw)


# herding_msgs/NamedPoseArray in the same CDR: the header as above, then the sequence length
# (uint32, aligned to 4) and per body its name (uint32 length with the NUL, bytes, aligned to 4)
# and its pose (seven float64, aligned to 8). Offsets align from after the encapsulation header.


def serialize_frame(key: int, frame_id: str, names: list[str], x: np.ndarray, yaw: np.ndarray) -> bytes:
    """A NamedPoseArray of these bodies at (x, y, 0) heading ``yaw``, stamped ``key`` ns, as the
    CDR bytes Publisher.publish would send for the message."""
    out = bytearray(_header(key, frame_id))
    out += b"\x00" * (-len(out) % 4) + _U32.pack(len(names))
    for name, (px, py), a in zip(names, x, yaw, strict=True):
        b = name.encode() + b"\x00"
        out += b"\x00" * (-len(out) % 4) + _U32.pack(len(b)) + b
        out += b"\x00" * (-len(out) % 8) + _planar_pose(float(px), float(py), float(a))
    return _CDR_LE + bytes(out)


@dataclass
class WholeFrame:
    """One NamedPoseArray read once per process (the dogs of a process share it): its stamp,
    its bodies' names and their poses as rows of ``values``. The poses as ``MocapPose``, which
    are sound (``pose_is_finite``), the positions and the headings are worked out for all bodies
    when first asked for (a dog asks for positions and headings only), each as
    ``pose_is_finite`` and ``MocapPose.yaw`` work it out for one body."""

    key: int
    names: tuple[str, ...]
    values: np.ndarray  # (N, 7): x, y, z, qx, qy, qz, qw

    @cached_property
    def poses(self) -> list[MocapPose]:
        key = self.key
        return [MocapPose(key, *row) for row in self.values.tolist()]

    @cached_property
    def ok(self) -> np.ndarray:  # (N,) bool
        v = self.values
        with np.errstate(invalid="ignore"):
            q = v[:, 3:]
            unit = np.abs(q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1] + q[:, 2] * q[:, 2] + q[:, 3] * q[:, 3] - 1.0) < 0.1
            return np.isfinite(v).all(axis=1) & (np.abs(v[:, :3]).max(axis=1, initial=0.0) <= MAX_COORDINATE) & unit

    @property
    def xy(self) -> np.ndarray:  # (N, 2), a view of values
        return self.values[:, :2]

    @cached_property
    def yaw(self) -> np.ndarray:  # (N,)
        # MocapPose.yaw (quaternion_yaw), body by body: numpy's arctan2 takes a SIMD path on
        # AVX-512 machines that differs from C's atan2 in the last bit, and a dog reading whole
        # frames must hold the headings a bridge reading one pose holds
        return np.array([quaternion_yaw(*row[3:]) for row in self.values.tolist()], dtype=float)


_last_frame: tuple[bytes, WholeFrame | None] = (b"", None)


def read_frame(raw: bytes) -> WholeFrame | None:
    """A serialized NamedPoseArray, every pose stamped with the frame's stamp, without rclpy's
    deserializer; None when it is not little-endian CDR or is cut short. The same bytes again
    (the dogs of one process each take the frame) are not read again: the answer is the last
    one, which callers must not change."""
    global _last_frame
    if raw == _last_frame[0]:
        return _last_frame[1]
    out = _parse_frame(raw)
    _last_frame = (raw, out)
    return out


@dataclass(frozen=True)
class _FrameLayout:
    """Where a NamedPoseArray's fields lie, for one frame_id length and list of names: every
    frame of a mocap stream has the same, so a frame that matches it byte for byte where its
    lengths and names are is read with two numpy calls instead of a Python step per body."""

    size: int  # bytes of the whole message
    names: tuple[str, ...]
    where: np.ndarray  # offsets (in the message) of the frame_id length, the count, each name's length and bytes
    expect: np.ndarray  # (uint8) the bytes there
    rows: np.ndarray  # (N, 7): each pose's fields, as float64 indices from the message's byte 4

    def matches(self, raw: bytes) -> bool:
        return len(raw) == self.size and bool((np.frombuffer(raw, np.uint8)[self.where] == self.expect).all())

    def values(self, raw: bytes) -> np.ndarray:
        return np.frombuffer(raw, "<f8", count=(self.size - 4) // 8, offset=4)[self.rows].astype(float, copy=False)


_layout: _FrameLayout | None = None


def _parse_frame(raw: bytes) -> WholeFrame | None:
    global _layout
    head = _read_header(raw)
    if head is None:
        return None
    key, off = head
    if _layout is not None and _layout.matches(raw):
        return WholeFrame(key, _layout.names, _layout.values(raw))
    body = memoryview(raw)[4:]
    where = [range(12, 16)]  # the frame_id's length: every offset after it depends on it
    off += -off % 4
    if len(body) < off + 4:
        return None
    (count,) = _U32.unpack_from(body, off)
    where.append(range(4 + off, 8 + off))
    off += 4
    names, rows = [], []
    for _ in range(count):
        off += -off % 4
        if len(body) < off + 4:
            return None
        (m,) = _U32.unpack_from(body, off)
        end = off + 4 + m
        where.append(range(4 + off, 4 + end))
        off = end + (-end % 8)
        if m == 0 or len(body) < off + 56:
            return None
        names.append(bytes(body[end - m : end - 1]).decode(errors="replace"))
        rows.append(range(off // 8, off // 8 + 7))
        off += 56
    at = np.array([i for r in where for i in r], dtype=np.intp)
    poses = np.array(rows, dtype=np.intp).reshape(-1, 7)
    _layout = _FrameLayout(len(raw), tuple(names), at, np.frombuffer(raw, np.uint8)[at].copy(), poses)
    return WholeFrame(key, _layout.names, _layout.values(raw))


def pose_is_finite(p: MocapPose) -> bool:
    """Finite, and in the arena: a position further than MAX_COORDINATE from the origin, or a
    quaternion far from unit length, is a garbage sample, not a pose."""
    if not all(math.isfinite(v) for v in (p.x, p.y, p.z, p.qx, p.qy, p.qz, p.qw)):
        return False
    if max(abs(p.x), abs(p.y), abs(p.z)) > MAX_COORDINATE:
        return False
    return abs(p.qx * p.qx + p.qy * p.qy + p.qz * p.qz + p.qw * p.qw - 1.0) < 0.1


# --------------------------------------------------------------------------------------
# A dog's multipliers (approach 2's DualMessage) and its status, as the dog node sends them
# --------------------------------------------------------------------------------------

BARRIER_UNKNOWN = -1  # herding_msgs/DogStatus.BARRIER_UNKNOWN (tests/nodes/test_msgs.py checks it)


def serialize_dual_message(key: int, frame_id: str, dogs: Sequence[str], d: DualMessage) -> bytes:
    """One agent message (``DualMessage``, dogs by index) as the herding_msgs/DualMultipliers of
    the frame ``key`` (dogs by name); the relay's blocks flattened in the order of block_dogs."""
    relay = d.blocks is not None
    return serialize_dual(
        key,
        frame_id,
        dogs[d.dog],
        d.round,
        d.mu.tolist(),
        float(d.residual),
        [dogs[k] for k in d.blocks] if d.blocks is not None else (),
        np.concatenate(list(d.blocks.values())).tolist() if d.blocks is not None else (),
        d.complete,
        [dogs[k] for k in d.stand_ins] if relay else (),
        d.resent,
    )


def dual_message(msg: DualFields, r: int, period: int, dog_index: dict[str, int]) -> DualMessage | None:
    """The agent message of a multiplier message from dog r, for the control period ``period``;
    None for a relay message whose blocks do not split among its dogs, or that names a stranger."""
    blocks = None
    if msg.block_dogs:
        flat = msg.blocks
        if flat.size % len(msg.block_dogs) or any(d not in dog_index for d in msg.block_dogs):
            return None
        parts = np.split(flat, len(msg.block_dogs))
        blocks = {dog_index[d]: p for d, p in zip(msg.block_dogs, parts, strict=True)}
    later = tuple(dog_index[d] for d in msg.stand_in_dogs if d in dog_index)
    return DualMessage(r, period, msg.round, msg.mu, msg.residual, blocks, msg.complete, later, msg.resent)
