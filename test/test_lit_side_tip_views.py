# Copyright 2026 suture_perception maintainers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""A thread lit on one side centred between its edges (``left.lit_side``), and the tip moved back to the
stretch both views show when the left tip's row passes beside the right thread's end (``stereo.tip_views``)."""
import numpy as np
import pytest

from suture_perception.geometry.calibration import StereoCalibration
from suture_perception.left.darkness import ImageDarkness
from suture_perception.left.grasp import profile_centres
from suture_perception.params import load_params
from suture_perception.stereo.depth_fit import DarknessBox
from suture_perception.stereo.tip_views import tip_seen_in_both
from suture_perception.synth.strips import lit_side_strip, tip_rows_apart

PARAMS = load_params().replace(binarize__channel="g")
THRESHOLD = 0.5


def _darkness(image: np.ndarray) -> DarknessBox:
    h, w = image.shape[:2]
    return DarknessBox(ImageDarkness(image, PARAMS.binarize).ratio((0, 0, w, h)), 0, 0, THRESHOLD)


@pytest.mark.parametrize("angle", [0.0, 30.0, 70.0])
def test_lit_side_centred_between_the_edges(angle):
    """The darkness centroid of a thread lit on one side lies on its shaded side; the edges' mid-point is
    its centre (from a start towards the shaded side, as a mask outline's mid-point is: the pale side's
    darkness is below half the threshold)."""
    image, centre, normal = lit_side_strip(width=6.0, lit=0.8, lit_share=0.6, angle_deg=angle)
    d = _darkness(image)
    starts = centre + np.array([[0.6], [1.2]]) * normal
    normals = np.tile(normal, (2, 1))
    on = profile_centres(starts, normals, d.darkness, np.zeros(2), 6.0, THRESHOLD, lit=PARAMS.keypoints)
    off = profile_centres(starts, normals, d.darkness, np.zeros(2), 6.0, THRESHOLD)
    assert np.all(np.abs((on - centre) @ normal) < 0.4)
    assert np.all((off - centre) @ normal > 0.8)  # the centroid: towards the shaded side (+normal)


def test_evenly_dark_thread_keeps_its_centroid():
    """A thread dark across its whole width: centroid and extent agree, the centroid stands unchanged."""
    image, centre, normal = lit_side_strip(width=6.0, lit=0.0, angle_deg=20.0)
    d = _darkness(image)
    start = (centre + 1.0 * normal)[None]
    on = profile_centres(start, normal[None], d.darkness, np.zeros(2), 6.0, THRESHOLD, lit=PARAMS.keypoints)
    off = profile_centres(start, normal[None], d.darkness, np.zeros(2), 6.0, THRESHOLD)
    assert np.array_equal(on, off)
    assert abs((on[0] - centre) @ normal) < 0.3


def _rectified_rig(size) -> StereoCalibration:
    K = np.array([[500.0, 0.0, size[1] / 2.0], [0.0, 500.0, size[0] / 2.0], [0.0, 0.0, 1.0]])
    return StereoCalibration.from_extrinsics(K, np.zeros(5), K, np.zeros(5), np.eye(3),
                                             np.array([-0.005, 0.0, 0.0]), (size[1], size[0]))


def _pairs(row_offset: float, angle: float = 15.0, width: float = 4.0, disparity: float = 30.0):
    """Left key points along the left thread from its tip, their row-consistent right pixels on the right
    thread (the tip's: its row at the thread's disparity, beside the right end when the rows disagree)."""
    image, tip, direction, tip_r = tip_rows_apart(width=width, angle_deg=angle, row_offset=row_offset,
                                                  disparity=disparity)
    kl = tip + np.array([[0.0], [20.0], [40.0]]) * direction
    # the right centreline point in each left key point's row (none beyond the right end: the tip's is beside)
    s = np.maximum(np.array([0.0, 20.0, 40.0]) - row_offset / -direction[1], 0.0)
    kr = tip_r + s[:, None] * direction
    kr[:, 1] = kl[:, 1]
    kr[0] = tip - [disparity, 0.0]
    return image, kl, kr, tip_r, direction


@pytest.mark.parametrize("angle, row_offset", [(15.0, 4.0), (20.0, 4.0), (20.0, 6.0), (30.0, 5.0)])
def test_tip_moved_back_to_the_stretch_both_views_show(angle, row_offset):
    """The left tip's row passes beside the right thread's end: the tip moves back along the left thread,
    farther the shallower the thread and the more the rows disagree, to a point matched on the right thread."""
    image, kl, kr, tip_r, direction = _pairs(row_offset, angle)
    width = 4.0
    moved = tip_seen_in_both(_rectified_rig(image.shape), kl, kr, _darkness(image), width, PARAMS.ipdic)
    assert moved is not None
    q, qr = moved
    t = (q - kl[0]) @ direction
    side = direction[0] * (q - kl[0])[1] - direction[1] * (q - kl[0])[0]
    assert row_offset / np.tan(np.radians(angle)) - 4.0 < t < 20.0 and abs(side) < 1e-6  # back along the left thread
    assert abs(qr[1] - q[1]) < 1e-6  # the same row: rectified
    n = np.array([-direction[1], direction[0]])
    assert abs((qr - tip_r) @ n) <= PARAMS.ipdic.tip_views_widths * width + 0.3  # on the right thread


def test_tip_on_the_right_thread_stands():
    """Rows that agree (the tip's row meets the right end), no point up to the first key point on the right
    thread (a shallow thread, rows far apart), or the mechanism off: the tip pair stands."""
    image, kl, kr, _, _ = _pairs(0.0)
    assert tip_seen_in_both(_rectified_rig(image.shape), kl, kr, _darkness(image), 4.0, PARAMS.ipdic) is None
    image, kl, kr, _, _ = _pairs(6.0, angle=10.0)
    assert tip_seen_in_both(_rectified_rig(image.shape), kl, kr, _darkness(image), 4.0, PARAMS.ipdic) is None
    image, kl, kr, _, _ = _pairs(4.0)
    off = PARAMS.replace(ipdic__tip_views_widths=0.0).ipdic
    assert tip_seen_in_both(_rectified_rig(image.shape), kl, kr, _darkness(image), 4.0, off) is None
