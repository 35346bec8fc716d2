"""The simulator's pose faults, without DDS: which frame each hits, and refusals by name."""

import numpy as np
import pytest

from herding_sim.pose_faults import PoseFaultError, PoseFaults

NAMES = ["sheep_0", "sheep_1", "dog_0"]


def test_each_fault_hits_its_frames_only():
    windows = {"freeze": "dog_0@1:0.5", "nan": "sheep_1@2", "glitch": "sheep_0@1:0.4", "swap": "sheep_0+dog_0@3:1"}
    f = PoseFaults(NAMES, 0.025, **windows)
    x, yaw = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]), np.array([0.1, 0.2, 0.3])
    f.distort(1.02, x, yaw)  # within half a period of the glitch's frame
    assert x[0, 0] == pytest.approx(0.4) and x[1, 0] == 1.0
    x2 = x.copy()
    f.distort(1.05, x2, yaw)  # the next frame: no glitch
    assert np.array_equal(x2, x)
    f.distort(3.0, x, yaw)  # swapped labels, poses and headings alike
    assert x[0, 0] == 2.0 and x[2, 0] == pytest.approx(0.4) and yaw.tolist() == [0.3, 0.2, 0.1]
    assert [f.hidden("dog_0", t) for t in (0.99, 1.0, 1.49, 1.5)] == [False, True, True, False]
    assert [f.garbage("sheep_1", t) for t in (1.95, 2.0, 2.03)] == [False, True, False]
    assert not f.hidden("sheep_0", 1.2) and not f.garbage("sheep_0", 2.0)


@pytest.mark.parametrize(
    ("kw", "why"),
    [({"freeze": "wolf@1:1"}, "no body 'wolf'"), ({"swap": "sheep_0+wolf@1:1"}, "no body 'wolf'"),
     ({"glitch": "sheep_0@x"}, "expected 'body@t:d,...'"), ({"nan": "sheep_0"}, "expected")],
)  # fmt: skip
def test_a_fault_that_does_not_parse_or_names_no_body_is_refused(kw, why):
    with pytest.raises(PoseFaultError, match=why):
        PoseFaults(NAMES, 0.025, **kw)
