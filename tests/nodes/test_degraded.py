"""The core of fault handling, without DDS: dead dogs, predicted stale sheep, partial frames."""

import math
import time

import numpy as np
import pytest
from geometry_msgs.msg import PoseStamped

from conftest import SCENARIOS
from herding_core.controllers import QPStatus, violation
from herding_core.graph import consensus_weights, graph_adjacency
from herding_core.herding import HerdingController, predict_sheep, velocities
from herding_core.scenario import load_scenario
from herding_core.world import World
from herding_ros.cdr import sec_to_stamp, set_yaw
from herding_ros.frames import FrameAssembler


def _s(controller, **kw):
    return load_scenario(SCENARIOS / "paper_3v3.yaml").with_(controller=controller, **kw)


@pytest.mark.parametrize("mode", ["faithful", "robust"])
@pytest.mark.parametrize("controller", ["one_to_one", "centralized", "dual_subgradient"])
def test_without_a_dead_dog_the_others_solve_the_problem_of_the_live_dogs(controller, mode):
    # A top speed the live dogs can meet the rows within, the rows of eq. (1) as printed (no
    # sheep cap) and a slack weight above the hard problem's multipliers (|u| ~ 500 m/s here), so
    # that the robust mode needs no slack and the property below is checked in every case.
    s = _s(controller, mode=mode, max_speed=1000.0)
    s = s.with_(robust=s.robust.__class__(slack_weight=1e5))
    x_S, x_D = s.x_S0 + np.array([[-0.75, -0.25], [-0.85, 0.0], [-0.75, 0.25]]), s.x_D0  # near the zone: rows bind
    ctrl = HerdingController(s)
    alive = np.array([True, False, True])
    said = ctrl.set_alive(alive, x_S, x_D)
    assert said and "dogs alive: dog_0, dog_2" in said[0]
    cmds, p = ctrl.step(x_S, x_D, np.zeros((3, 2)))
    rows, u = p.rows, velocities(cmds)
    np.testing.assert_array_equal(u[1], 0.0)  # the dead robot is not commanded
    assert np.all(np.isfinite(u))
    if controller == "one_to_one":
        assert 1 not in ctrl.dog_of  # its sheep went to a live dog
        assert any("goes to" in line for line in said)
    # The live dogs' commands meet the rows with the dead robot standing still (where the
    # problem is solved without slack: the robust mode may soften rows it cannot meet).
    assert (rows.b < 0).any()
    live = [c for k, c in enumerate(cmds) if alive[k]]
    # The property holds where neither slack nor a fallback was used: make sure that is this case.
    assert all(c.status == QPStatus.SOLVED and not c.fallback and c.slack <= 1e-9 for c in live), cmds
    tol = 1e-3 if controller == "dual_subgradient" else 1e-6
    if controller == "one_to_one":  # each row by its holder, the others at their estimates (0)
        for row, i in enumerate(rows.sheep):
            k = ctrl.dog_of[i]
            assert rows.A[row, k] @ u[k] <= rows.b_H(k, np.zeros((3, 2)))[row] + tol * abs(rows.b[row])
    else:
        assert violation(rows, u) <= tol * max(1.0, np.abs(rows.b).max())


def test_consensus_weights_of_the_live_dogs_are_doubly_stochastic():
    s = load_scenario(SCENARIOS / "arena_dual_2v4.yaml").with_(dogs=_s("centralized").dogs)
    W = consensus_weights(graph_adjacency(s), np.array([True, True, False]))
    np.testing.assert_allclose(W.sum(axis=0)[:2], 1.0)
    np.testing.assert_allclose(W.sum(axis=1)[:2], 1.0)
    assert np.all(W[2] == 0) and np.all(W[:, 2] == 0)


def test_a_stale_sheep_is_predicted_by_its_model():
    """Half a second without a sheep's pose: eq. (1) from its last pose lands near where the
    world (integrated accurately, dogs still) put it, much nearer than holding the old pose."""
    s = _s("one_to_one", sheep_max_speed=0.3)
    world = World(s.x_S0, s.x_D0, np.zeros(3), s.make_sheep_model(), s.zones)
    world.advance(0.5, np.zeros((3, 2)))
    truth = world.state.x_S
    stale = np.array([False, True, False])
    pred = predict_sheep(s.x_S0, s.x_D0, stale, np.array([0.0, 0.5, 0.0]), s.make_sheep_model())
    np.testing.assert_array_equal(pred[~stale], s.x_S0[~stale])
    err_pred = np.linalg.norm(pred[1] - truth[1])
    err_hold = np.linalg.norm(s.x_S0[1] - truth[1])
    assert err_pred < 0.1 * err_hold


def _pose(t, x, y):
    m = PoseStamped()
    sec_to_stamp(t, m.header.stamp)
    m.pose.position.x, m.pose.position.y = x, y
    set_yaw(m.pose.orientation, 0.0)
    return m


@pytest.mark.parametrize("sync", ["exact", "latest"])
def test_a_frame_missing_a_body_completes_after_the_wait_with_its_last_pose_marked_stale(sync):
    fa = FrameAssembler(["a", "b"], sync)
    assert not fa.has_partial()
    assert fa.add("a", _pose(0.0, 1.0, 0.0)) is None
    assert fa.has_partial()  # a dog's flush timer runs while this holds (dog_node.arm_flush)
    assert fa.add("b", _pose(0.0, 2.0, 0.0)) is not None
    assert not fa.has_partial()
    assert fa.add("a", _pose(0.05, 1.1, 0.0)) is None  # b's pose of 0.05 never comes
    assert fa.has_partial()
    assert fa.flush_partial(0.05) is None  # not yet due
    time.sleep(0.06)
    f = fa.flush_partial(0.05)
    assert f is not None and f.t == pytest.approx(0.05)
    np.testing.assert_allclose(f.x, [[1.1, 0.0], [2.0, 0.0]])
    assert f.stale == {"b": pytest.approx(0.05)}
    assert not fa.has_partial()
    assert fa.flush_partial(0.05) is None  # once
    # b is back: the next frame is whole again
    fa.add("a", _pose(0.10, 1.2, 0.0))
    g = fa.add("b", _pose(0.10, 2.1, 0.0))
    assert g is not None and g.stale == {} and not fa.has_partial()
    # garbage is dropped, not used
    assert fa.add("a", _pose(0.15, float("nan"), 0.0)) is None
    assert fa.add("b", _pose(0.15, 5e3, 0.0)) is None
    assert fa.dropped_nonfinite == 2


def test_a_recorder_keeps_the_partial_frames_a_newer_frame_overtook():
    """world.dropout through the graph: the monitor (keep_overtaken) records every frame, a body's
    missing pose as no row, even when the next frame is whole before the wait is over; a flushed
    partial frame is named by its own stamp, not by a later pose of the body it lacked."""
    fa = FrameAssembler(["a", "b"], "exact", keep_overtaken=True)
    assert fa.add("a", _pose(0.0, 1.0, 0.0)) is None and fa.add("b", _pose(0.0, 2.0, 0.0)) is not None
    assert fa.add("a", _pose(0.05, 1.1, 0.0)) is None  # b lost from 0.05
    fa.add("a", _pose(0.10, 1.2, 0.0))
    g = fa.add("b", _pose(0.10, 2.2, 0.0))  # 0.10 is whole: it overtakes 0.05
    assert g is not None and g.t == pytest.approx(0.10)
    (late,) = fa.take_overtaken(np.array([[1.0, 0.0], [2.0, 0.0]]))
    assert late.t == pytest.approx(0.05) and late.stale.keys() == {"b"}
    np.testing.assert_allclose(late.x, [[1.1, 0.0], [2.0, 0.0]])  # b where the last frame had it
    assert fa.take_overtaken(None) == []  # once
    dog = FrameAssembler(["a", "b"], "exact")  # a dog acts on the newest: nothing kept
    dog.add("a", _pose(0.0, 1.0, 0.0)), dog.add("b", _pose(0.0, 2.0, 0.0)), dog.add("a", _pose(0.05, 1.1, 0.0))
    dog.add("a", _pose(0.10, 1.2, 0.0)), dog.add("b", _pose(0.10, 2.2, 0.0))
    assert dog.take_overtaken(np.zeros((2, 2))) == []
    # a partial frame flushed after a later pose of its missing body came is still its own frame
    fa.add("a", _pose(0.15, 1.3, 0.0))  # b lost from 0.15
    fa.add("b", _pose(0.20, 2.4, 0.0))  # b's next pose, before a's
    time.sleep(0.06)
    f = fa.flush_partial(0.05)
    assert f is not None and f.t == pytest.approx(0.15) and "b" in f.stale


def test_poses_are_read_and_written_as_rclpy_serializes_them(rng):
    """The raw CDR reader/writer of PoseStamped (the nodes skip rclpy's (de)serializer for
    poses, the most frequent message) agree with rclpy (byte for byte but for the padding,
    which rclpy leaves uninitialized)."""
    from rclpy.serialization import deserialize_message, serialize_message

    from herding_ros.cdr import MocapPose, parse_pose, serialize_pose, stamp_key

    for frame_id in ("world", "", "a", "mocap_frame_x", "vicon/world"):
        for _ in range(20):
            x, y, yaw = rng.normal(size=3).tolist()
            t = float(rng.uniform(0, 2e9))
            m = _pose(t, x, y)
            m.header.frame_id = frame_id
            set_yaw(m.pose.orientation, yaw)
            m.pose.position.z = float(rng.normal())
            raw = serialize_message(m)
            assert parse_pose(raw) == MocapPose.of(m)
            m.pose.position.z = 0.0  # what the writer sends: a planar pose
            mine = serialize_pose(stamp_key(m.header.stamp), frame_id, x, y, yaw)
            theirs = serialize_message(m)
            pad = range(16 + len(frame_id) + 1, len(theirs) - 56)
            assert len(mine) == len(theirs)
            assert all(a == b for i, (a, b) in enumerate(zip(mine, theirs, strict=True)) if i not in pad)
            assert deserialize_message(mine, PoseStamped) == m
    assert parse_pose(b"\x00\x00\x00\x00" + bytes(60)) is None  # big-endian CDR: not read here
    assert parse_pose(serialize_message(_pose(1.0, 1.0, 2.0))[:30]) is None  # cut short


def test_statuses_are_read_and_written_as_rclpy_serializes_them(rng):
    """The raw DogStatus writer (each dog, every frame) and reader (the monitor, every dog's every
    frame) agree with rclpy's message, field for field, for any contents."""
    from rclpy.serialization import deserialize_message, serialize_message

    from herding_msgs.msg import DogStatus
    from herding_ros.cdr import StatusFields, parse_status, serialize_status

    def names(k: int) -> list[str]:
        return [f"dög_{int(rng.integers(0, 100))}" * int(rng.integers(1, 3)) for _ in range(k)]

    for _ in range(50):
        n = [int(v) for v in rng.integers(0, 4, 8)]
        fields = StatusFields(
            key=int(rng.integers(0, 2**31)) * 1_000_000_000 + int(rng.integers(0, 1_000_000_000)),
            frame_id=str(rng.choice(["world", "", "vicon/world"])),
            dog=names(1)[0],
            controller="dual_subgradient",
            assigned_sheep=names(n[0]),
            h_labels=names(n[1]),
            h=rng.normal(size=n[1]).tolist(),
            qp_status=int(rng.integers(0, 4)),
            qp_status_text="max_iter",
            solve_time=float(rng.uniform(0, 0.1)),
            iterations=int(rng.integers(0, 2**32)),
            residual=float(rng.normal()),
            missed_rounds=int(rng.integers(0, 100)),
            commanded_speed=float(rng.uniform(0, 1)),
            saturated=bool(rng.integers(0, 2)),
            mode=str(rng.choice(["faithful", "robust"])),
            slack=float(rng.uniform(0, 1)),
            stale_bodies=names(n[2]),
            stopped_stale=bool(rng.integers(0, 2)),
            alive_dogs=names(n[3]),
            events=names(n[4]),
            barrier_met=int(rng.integers(-1, 2)),
            neighbours=names(n[5]),
            graph_pieces=int(rng.integers(0, 2**32)),
            external_nominals=names(n[6]),
            own_nominals=names(n[7]),
            herd_names=names(n[0]),
            herd_estimate=rng.normal(size=n[0]).tolist(),
            herd_std=rng.uniform(0, 1, n[0]).tolist(),
        )
        msg = DogStatus(**{k: v for k, v in fields._asdict().items() if k not in ("key", "frame_id")})
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(fields.key, 1_000_000_000)
        msg.header.frame_id = fields.frame_id
        mine = serialize_status(fields)
        theirs = serialize_message(msg)
        # rclpy's sometimes ends up to 16 bytes later, past the last field (the padding an empty
        # float64[] would have, h's or the herd's two): read by no one
        assert len(theirs) - 16 <= len(mine) <= len(theirs)
        assert deserialize_message(mine, DogStatus) == msg
        assert parse_status(theirs) == fields
    assert parse_status(theirs[:40]) is None  # cut short
    assert parse_status(b"\x00\x00\x00\x00" + theirs[4:]) is None  # big-endian CDR: not read here


def test_marker_scenes_are_written_as_rclpy_serializes_them(rng):
    """The monitor's scene (herding_sim.markers, without rclpy's message classes) is the
    MarkerArray rclpy would send for the same markers, field for field and byte count."""
    from builtin_interfaces.msg import Time
    from geometry_msgs.msg import Point
    from rclpy.serialization import deserialize_message, serialize_message
    from visualization_msgs.msg import Marker, MarkerArray

    from herding_sim.markers import ARROW, LINE_STRIP, SPHERE, Mark, serialize_marker_array

    for frame_id, n_points, text in (("world", 0, ""), ("", 2, "sheep_0"), ("vicon/world", 49, "dog_12")):
        key = int(rng.integers(0, 2**31)) * 1_000_000_000 + int(rng.integers(0, 1_000_000_000))
        marks = [
            Mark(
                f"ns{i}",
                i,
                kind,
                tuple(rng.uniform(0, 1, 4).astype(np.float32).tolist()),  # ColorRGBA holds float32
                tuple(rng.uniform(0, 1, 3).tolist()),
                tuple(rng.normal(size=2).tolist()),
                rng.normal(size=(n_points, 2)) if n_points else None,
                text,
            )
            for i, kind in enumerate((SPHERE, LINE_STRIP, ARROW))
        ]
        expected = MarkerArray()
        for mark in marks:
            mk = Marker()
            mk.header.frame_id = frame_id
            mk.header.stamp = Time(sec=key // 1_000_000_000, nanosec=key % 1_000_000_000)
            mk.ns, mk.id, mk.type, mk.action = mark.ns, mark.id, mark.type, Marker.ADD
            mk.color.r, mk.color.g, mk.color.b, mk.color.a = mark.rgba
            mk.scale.x, mk.scale.y, mk.scale.z = mark.scale
            mk.pose.position.x, mk.pose.position.y = mark.position
            mk.pose.orientation.w = 1.0
            if mark.points is not None:
                mk.points = [Point(x=float(px), y=float(py), z=0.0) for px, py in mark.points]
            mk.text = text
            expected.markers.append(mk)
        mine = serialize_marker_array(key, frame_id, marks)
        assert len(mine) == len(serialize_message(expected))
        assert deserialize_message(mine, MarkerArray) == expected
    assert deserialize_message(serialize_marker_array(0, "world", []), MarkerArray) == MarkerArray()


def test_commands_are_read_and_written_as_rclpy_serializes_them(rng):
    """The raw CDR reader of TwistStamped and the writers of TwistStamped and WheelSpeeds (a
    setpoint is read by its bridge, the simulator and the monitor every frame) agree with
    rclpy's serializer for any stamp, frame id and numbers, and refuse what they cannot read."""
    from geometry_msgs.msg import TwistStamped
    from rclpy.serialization import deserialize_message, serialize_message

    from herding_msgs.msg import WheelSpeeds
    from herding_ros.cdr import PlanarTwist, parse_twist, serialize_twist, serialize_wheels

    for frame_id in ("world", "", "a", "dog_12", "vicon/world"):
        for _ in range(40):
            key = int(rng.integers(0, 2**31)) * 1_000_000_000 + int(rng.integers(0, 10**9))
            vx, vy, wz, a, b, c = rng.normal(size=6).tolist()
            m = TwistStamped()
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(key, 1_000_000_000)
            m.header.frame_id = frame_id
            m.twist.linear.x, m.twist.linear.y, m.twist.linear.z = vx, vy, a
            m.twist.angular.x, m.twist.angular.y, m.twist.angular.z = b, c, wz
            raw = serialize_message(m)
            assert parse_twist(raw) == PlanarTwist(key, vx, vy, wz)
            assert parse_twist(raw[: int(rng.integers(4, len(raw) - 1))]) is None  # cut short
            m.twist.linear.z = m.twist.angular.x = m.twist.angular.y = 0.0  # what the writer sends
            assert deserialize_message(serialize_twist(key, frame_id, vx, vy, wz), TwistStamped) == m
            units = rng.integers(-(2**31), 2**31, size=2).tolist()
            w = WheelSpeeds(left=a, right=b, left_units=units[0], right_units=units[1], saturated=bool(c > 0))
            w.header = m.header
            mine = serialize_wheels(key, frame_id, a, b, units[0], units[1], bool(c > 0))
            assert deserialize_message(mine, WheelSpeeds) == w
            assert len(mine) == len(serialize_message(w))
    assert parse_twist(b"\x00\x00\x00\x00" + bytes(60)) is None  # big-endian CDR: not read here


def test_a_whole_frame_judges_and_reads_every_body_as_one_pose_is_judged_and_read(rng):
    """WholeFrame works out which poses are sound, the positions and the headings for all
    bodies at once; each equals, to the bit, what pose_is_finite and MocapPose.yaw say of that
    body alone: garbage (NaN, inf, far away, a quaternion off unit length) and empty frames too."""
    from herding_ros.cdr import MocapPose, WholeFrame, pose_is_finite

    for _ in range(2000):
        n = int(rng.integers(0, 12))
        v = rng.normal(size=(n, 7)) * rng.choice([0.01, 1.0, 10.0, 1e3], size=(n, 1))
        unit = rng.random(n) < 0.7
        q = v[unit, 3:]
        v[unit, 3:] = q / np.linalg.norm(q, axis=1, keepdims=True) * (1 + 0.03 * rng.normal(size=(len(q), 1)))
        for i in np.flatnonzero(rng.random(n) < 0.1):
            v[i, rng.integers(0, 7)] = rng.choice([np.nan, np.inf, -np.inf])
        poses = [MocapPose(7, *map(float, row)) for row in v]
        whole = WholeFrame(7, tuple(f"b{i}" for i in range(n)), v.reshape(-1, 7))
        assert whole.ok.tolist() == [pose_is_finite(p) for p in poses]
        assert np.array_equal(whole.yaw, np.array([p.yaw for p in poses], dtype=float), equal_nan=True)
        assert np.array_equal(whole.xy, v[:, :2].reshape(-1, 2), equal_nan=True)


def test_whole_frames_are_read_and_written_as_rclpy_serializes_them(rng):
    """The raw CDR reader/writer of herding_msgs/NamedPoseArray (a frame in one message) agree
    with rclpy's for any names, frame ids and numbers of bodies (none included)."""
    from rclpy.serialization import deserialize_message, serialize_message

    from herding_msgs.msg import NamedPose, NamedPoseArray
    from herding_ros.cdr import MocapPose, read_frame, serialize_frame

    for frame_id in ("world", "", "a", "vicon/world"):
        for count in range(6):
            names = ["x" * int(rng.integers(1, 12)) + str(j) for j in range(count)]
            x, yaw = rng.normal(size=(count, 2)), rng.uniform(-math.pi, math.pi, count)
            key = int(rng.integers(0, 2**31)) * 1_000_000_000 + int(rng.integers(0, 10**9))
            m = NamedPoseArray()
            m.header.stamp.sec, m.header.stamp.nanosec = divmod(key, 1_000_000_000)
            m.header.frame_id = frame_id
            for name, (px, py), a in zip(names, x, yaw, strict=True):
                p = NamedPose(name=name)
                p.pose.position.x, p.pose.position.y = float(px), float(py)
                set_yaw(p.pose.orientation, float(a))
                m.poses.append(p)
            mine = serialize_frame(key, frame_id, names, x, yaw)
            assert deserialize_message(mine, NamedPoseArray) == m
            theirs = serialize_message(m)
            assert len(mine) == len(theirs)
            got = read_frame(theirs)
            assert list(got.names) == names
            for pose, p in zip(got.poses, m.poses, strict=True):
                q, r = p.pose.orientation, p.pose.position
                assert pose == MocapPose(key, r.x, r.y, r.z, q.x, q.y, q.z, q.w)
            if count:
                assert read_frame(theirs[:-1]) is None  # cut short
    assert read_frame(b"\x00\x00\x00\x00" + bytes(60)) is None  # big-endian CDR: not read here


def test_a_frame_read_by_the_last_frames_layout_is_read_as_if_field_by_field(rng):
    """A frame whose lengths and names lie where the last frame's did is read by that layout
    (two numpy calls): the same stamp, names and poses, to the bit, as reading it field by field;
    and a frame that differs in any of them (a name of the same length, another frame_id length,
    a body more, a message cut short) is not taken for the last one."""
    from herding_ros import cdr

    def fresh(raw: bytes):
        cdr._layout = None
        return cdr._parse_frame(raw)

    base = ["sheep_0", "sheep_1", "dog_0", "dog_1"]
    layouts = [base, ["sheep_0", "sheep_1", "dog_0", "dog_2"], [*base, "dog_9"], base[:1], []]
    fast, names, frame_id = 0, base, "world"
    for _ in range(400):
        if rng.random() < 0.3:  # mostly the stream's own layout, now and then another
            names = layouts[int(rng.integers(len(layouts)))]
            frame_id = str(rng.choice(["world", "wORLD", "map", "vicon/world"]))
        x, yaw = rng.normal(size=(len(names), 2)), rng.uniform(-math.pi, math.pi, len(names))
        x[rng.random(x.shape) < 0.05] = np.nan
        key = int(rng.integers(0, 2**40))
        raw = cdr.serialize_frame(key, frame_id, names, x, yaw)
        if rng.random() < 0.1:
            raw = raw[: int(rng.integers(0, len(raw)))]  # cut short
        layout = cdr._layout
        fast += layout is not None and layout.matches(raw)
        got = cdr._parse_frame(raw)
        want = fresh(raw)
        if want is None:
            assert got is None
            continue
        assert (got.key, got.names) == (want.key, want.names) == (key, tuple(names))
        assert np.array_equal(got.values, want.values, equal_nan=True)
        assert got.poses == want.poses or np.isnan(want.values).any()
    assert fast > 150  # the layout was used, not only the field-by-field reading


@pytest.mark.parametrize("sync", ["exact", "latest"])
def test_a_whole_frame_message_is_assembled_as_its_bodies_one_by_one(rng, sync):
    """FrameAssembler.add_frame (the dogs' path for a NamedPoseArray) yields what ``add`` of each
    body in turn yields, frame for frame and counter for counter: whole, sound frames; a body
    missing, non-finite or out of range; a frame sent again; an older one; a frame begun body by
    body; bodies the assembler does not know; another order of names."""
    from herding_ros.cdr import read_frame, serialize_frame

    names = ["sheep_0", "sheep_1", "dog_0", "dog_1"]
    whole, one_by_one = FrameAssembler(names, sync), FrameAssembler(names, sync)
    cases = []
    for k in range(1, 40):
        order = list(names)
        x, yaw = rng.normal(size=(4, 2)), rng.uniform(-math.pi, math.pi, 4)
        what = k % 8
        if what == 1:
            x[2, 0] = float("nan")
        elif what == 2:
            x[1, 1] = 5e3
        elif what == 3:
            order, x, yaw = order[:3], x[:3], yaw[:3]  # dog_1 missing
        elif what == 4:
            order, x, yaw = [*order, "stranger"], np.vstack([x, [[0.0, 0.0]]]), np.append(yaw, 0.0)
        elif what == 5:
            order, x, yaw = order[::-1], x[::-1], yaw[::-1]
        key = (k if what != 6 else k - 3) * 50_000_000  # 6: an older frame
        cases.append((key, order, x, yaw))
        if what == 7:
            cases.append((key, order, x, yaw))  # the same frame again
    per_body = []  # the bodies add_frame handed to add (the fast path hands none)
    add = whole.add
    whole.add = lambda n, p: per_body.append(n) or add(n, p)
    for i, (key, order, x, yaw) in enumerate(cases):
        if i % 11 == 10:  # begun body by body (a per-body driver), then whole
            for a in (whole, one_by_one):
                a.add(order[0], read_frame(serialize_frame(key, "world", order, x, yaw)).poses[0])
        frame = read_frame(serialize_frame(key, "world", order, x, yaw))
        got = whole.add_frame(frame)
        want = [
            f
            for f in (one_by_one.add(n, p) for n, p in zip(frame.names, frame.poses, strict=True) if n in names)
            if f is not None
        ]
        assert [(f.key, f.stale) for f in got] == [(f.key, f.stale) for f in want], i
        for f, g in zip(got, want, strict=True):
            np.testing.assert_array_equal(f.x, g.x)
            np.testing.assert_array_equal(f.yaw, g.yaw)
        assert (whole.dropped_nonfinite, whole.dropped_old, whole.last_frame_key) == (
            one_by_one.dropped_nonfinite,
            one_by_one.dropped_old,
            one_by_one.last_frame_key,
        )
        assert whole.latest == one_by_one.latest and whole._key == one_by_one._key
    assert whole.dropped_nonfinite > 0 and whole.dropped_old > 0
    if sync == "exact":  # the simulator's: most frames took the fast path
        assert len(per_body) < 0.6 * sum(len(c[1]) for c in cases)


def test_multiplier_messages_are_read_as_rclpy_deserializes_them(rng):
    """The raw CDR reader and writer of herding_msgs/DualMultipliers (a dog reads one from every
    neighbour every round, and sends one) agree with rclpy's for any names, lengths (none
    included) and flags."""
    from rclpy.serialization import deserialize_message, serialize_message

    from herding_msgs.msg import DualMultipliers
    from herding_ros.cdr import parse_dual, serialize_dual

    def name() -> str:
        return "dog_" + "x" * int(rng.integers(0, 9)) + str(int(rng.integers(0, 100)))

    for _ in range(300):
        m = DualMultipliers(dog=name(), round=int(rng.integers(0, 2**32)), residual=float(rng.normal()))
        m.header.stamp.sec, m.header.stamp.nanosec = int(rng.integers(0, 2**31)), int(rng.integers(0, 10**9))
        m.header.frame_id = ["world", "", "ab", "mocap"][int(rng.integers(0, 4))]
        m.mu = rng.normal(size=int(rng.integers(0, 8))).tolist()
        m.block_dogs = [name() for _ in range(int(rng.integers(0, 4)))]
        m.blocks = rng.normal(size=int(rng.integers(0, 9))).tolist()
        m.complete, m.resent = bool(rng.integers(0, 2)), bool(rng.integers(0, 2))
        m.stand_in_dogs = [name() for _ in range(int(rng.integers(0, 3)))]
        raw = serialize_message(m)
        got = parse_dual(raw)
        assert got is not None
        assert got.key == m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec
        assert (got.dog, got.round, got.residual, got.complete, got.resent) == (
            m.dog,
            m.round,
            m.residual,
            m.complete,
            m.resent,
        )
        assert got.mu.tolist() == list(m.mu) and got.blocks.tolist() == list(m.blocks)
        assert got.block_dogs == list(m.block_dogs) and got.stand_in_dogs == list(m.stand_in_dogs)
        assert parse_dual(raw[: int(rng.integers(4, len(raw) - 1))]) is None  # cut short
        mine = serialize_dual(
            got.key,
            m.header.frame_id,
            m.dog,
            m.round,
            list(m.mu),
            m.residual,
            list(m.block_dogs),
            list(m.blocks),
            m.complete,
            list(m.stand_in_dogs),
            m.resent,
        )
        assert deserialize_message(mine, DualMultipliers) == m  # and the writer's bytes are rclpy's message
    assert parse_dual(b"\x00\x00\x00\x00" + bytes(60)) is None  # big-endian CDR: not read here
