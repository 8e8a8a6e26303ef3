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

"""A pale-cored thread centred as one thread (``left.pale_core``), and right points where the thread runs
along the rows moved across onto it when the rows of the two views disagree (``depth_fit._across_epipolar``)."""
import numpy as np
import pytest

from suture_perception.left.darkness import ImageDarkness
from suture_perception.left.grasp import profile_centres
from suture_perception.left.pale_core import bridge_pale_cores
from suture_perception.params import load_params
from suture_perception.stereo.depth_fit import _across_epipolar, DarknessBox
from suture_perception.stereo.thread_trace import across_offsets
from suture_perception.synth.strips import loop_top, pale_cored_strip

PARAMS = load_params().replace(binarize__channel="g")
THRESHOLD = 0.5


def _darkness(image: np.ndarray) -> DarknessBox:
    h, w = image.shape[:2]
    return DarknessBox(ImageDarkness(image, PARAMS.binarize).ratio((0, 0, w, h)), 0, 0, THRESHOLD)


def _rows(*rows: str) -> np.ndarray:
    return np.array([[c == "#" for c in r] for r in rows])


def test_bridge_joins_two_edges_not_two_strands():
    pos = _rows("..##...##..",      # two 2 px edges, 7 px outer extent: one thread 4 px wide (span 2.5 -> 10 px)
                "####..####.",      # two strands each a full width: two threads
                "##.......##")      # edges too far apart: 11 px > 10 px
    out, joined = bridge_pale_cores(pos, 1.0, 4.0, 2.5)
    assert out[0, 2:9].all() and joined[0, 2:9].all() and not joined[0, :2].any()
    assert (out[1:] == pos[1:]).all() and not joined[1:].any()
    off, _ = bridge_pale_cores(pos, 1.0, 4.0, 0.0)
    assert (off == pos).all()


@pytest.mark.parametrize("angle", [0.0, 30.0, 75.0])
def test_profile_centre_of_a_pale_cored_thread(angle):
    """From one dark edge, the centre across a pale-cored thread (8 px apparent, 5 px measured elsewhere)."""
    image, centre, normal = pale_cored_strip(width=8.0, core=0.5, angle_deg=angle)
    d = _darkness(image)
    start = (centre + 3.0 * normal)[None]
    origin = np.zeros(2)
    on = profile_centres(start, normal[None], d.darkness, origin, 5.0, THRESHOLD, pale_core=2.5)[0]
    off = profile_centres(start, normal[None], d.darkness, origin, 5.0, THRESHOLD)[0]
    assert abs((on - centre) @ normal) < 0.5
    assert abs((off - centre) @ normal) > 2.0  # run by run: stuck on the edge


def test_profile_centre_of_a_solid_thread_unchanged():
    image, centre, normal = pale_cored_strip(width=5.0, core=0.0, angle_deg=20.0)
    d = _darkness(image)
    start = (centre + 1.5 * normal)[None]
    on = profile_centres(start, normal[None], d.darkness, np.zeros(2), 5.0, THRESHOLD, pale_core=2.5)
    off = profile_centres(start, normal[None], d.darkness, np.zeros(2), 5.0, THRESHOLD)
    assert np.allclose(on, off, atol=1e-6)
    assert abs((on[0] - centre) @ normal) < 0.3


def test_across_offsets_pale_core_is_one_unique_run():
    image, centre, normal = pale_cored_strip(width=8.0, core=0.5, angle_deg=40.0)
    d = _darkness(image)
    start = (centre + 3.0 * normal)[None]
    off_on, ok_on = across_offsets(start, normal[None], d, 5.0, 10.0, unique=True, pale_core=2.5)
    _, ok_off = across_offsets(start, normal[None], d, 5.0, 10.0, unique=True)
    assert ok_on[0] and not ok_off[0]  # two runs: ambiguous unless read as one pale-cored thread
    assert abs(3.0 + off_on[0]) < 0.5


class _Thread:
    width = 4.0


@pytest.mark.parametrize("row_offset", [0.0, 2.0, -2.0])
def test_loop_top_moved_across_onto_the_right_thread(row_offset):
    """Right points at the left view's top row (the thread along the rows, J along the rows): moved across
    by the rows' disagreement less the centre's noise; none moved when the rows agree."""
    image, top, radius = loop_top(width=4.0, radius=30.0, row_offset=row_offset)
    cols = top[0] + np.linspace(-6.0, 6.0, 7)
    q = np.column_stack([cols, np.full(len(cols), top[1])])
    J = np.tile([-30.0, 0.0], (len(q), 1))  # px per depth unit: along the rows (a rectified rig)
    moved = _across_epipolar((q, J), _Thread(), _darkness(image), PARAMS.reconstruction,
                             PARAMS.ipdic.max_epipolar_px, PARAMS.ipdic.pale_core_widths)
    noise = PARAMS.reconstruction.disparity_noise_px
    want = np.sign(row_offset) * max(abs(row_offset) - noise, 0.0)
    mid = len(q) // 2  # the top itself (the arc bends away from the row beside it)
    assert abs((q[mid, 1] - moved[mid, 1]) - want) < 0.35
    assert np.allclose(moved[:, 0], q[:, 0], atol=0.5)  # across the rows, not along them


def test_well_crossing_points_not_moved():
    """Where the thread crosses the rows the depth fit measured the depth: points stay."""
    image, centre, normal = pale_cored_strip(width=4.0, core=0.0, angle_deg=80.0)
    tangent = np.array([normal[1], -normal[0]])
    q = centre + 1.5 * normal + np.linspace(-5, 5, 5)[:, None] * tangent
    J = np.tile([-30.0, 0.0], (len(q), 1))
    moved = _across_epipolar((q, J), _Thread(), _darkness(image), PARAMS.reconstruction,
                             PARAMS.ipdic.max_epipolar_px, PARAMS.ipdic.pale_core_widths)
    assert np.array_equal(moved, q)


def test_bridge_needs_edges_of_like_darkness():
    """A thread's dark run beside a faint fibre or shadow (peak under half the thread's) is no pale core."""
    pos = _rows("..##...##..", "..##...##..")
    weight = np.where(pos, 1.0, 0.0)
    weight[1, 7:9] = 0.3                      # row 1: the second run only a faint fibre
    out, joined = bridge_pale_cores(pos, 1.0, 4.0, 2.5, weight)
    assert out[0, 2:9].all() and joined[0, 2:9].all()
    assert (out[1] == pos[1]).all() and not joined[1].any()


def test_profile_centre_not_pulled_to_a_faint_fibre():
    """A full-contrast thread with a faint fibre 6.5 px beside it (``frayed_1x`` seed 11, a right key point's
    sample): its centre stays on the thread with the pale-core rule on; two alike edges are still joined."""
    x = np.arange(60, dtype=float)

    def edge(centre, peak, sigma):
        return peak * THRESHOLD * np.exp(-0.5 * ((x - centre) / sigma) ** 2)

    dark = np.tile((edge(30.0, 1.3, 1.2) + edge(36.5, 0.65, 1.4)).astype(np.float32), (40, 1))
    start, nrm = np.array([[30.0, 20.0]]), np.array([[1.0, 0.0]])
    on = profile_centres(start, nrm, dark, np.zeros(2), 4.5, THRESHOLD, pale_core=2.5)[0]
    off = profile_centres(start, nrm, dark, np.zeros(2), 4.5, THRESHOLD)[0]
    assert abs(on[0] - off[0]) < 0.1 and abs(on[0] - 30.0) < 0.3
    twin = np.tile((edge(30.0, 1.3, 1.2) + edge(37.0, 1.3, 1.2)).astype(np.float32), (40, 1))  # edges alike
    moved = profile_centres(start, nrm, twin, np.zeros(2), 4.5, THRESHOLD, pale_core=2.5)[0]
    assert moved[0] > on[0] + 1.0
