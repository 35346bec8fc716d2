"""A heading through the wire: what the in-process engine steers by is what a bridge reads."""

import numpy as np


def test_the_in_process_engine_steers_by_the_heading_a_bridge_reads_from_the_pose():
    """heading_read_back is, to the bit, what a bridge reads back from the simulator's pose of a
    heading (its quaternion), and that is not always the heading itself: the engines agree only
    if the in-process one steers by the heading read back too."""
    from herding_core.pose import heading_read_back
    from herding_ros.cdr import parse_pose, serialize_pose

    rng = np.random.default_rng(1)
    yaws = np.concatenate([rng.uniform(-np.pi, np.pi, 2000), [0.0, -0.0, np.pi, -np.pi, np.pi / 2, 1e-300]])
    read = [parse_pose(serialize_pose(1, "world", 0.0, 0.0, float(a))).yaw for a in yaws]
    mine = [heading_read_back(float(a)) for a in yaws]
    assert np.array_equal(np.array(mine), np.array(read)) and np.signbit(mine).tolist() == np.signbit(read).tolist()
    assert 0 < sum(m != a for m, a in zip(mine, yaws, strict=True))  # the read back differs in the last bits
    np.testing.assert_allclose(mine, np.arctan2(np.sin(yaws), np.cos(yaws)), atol=1e-15)
