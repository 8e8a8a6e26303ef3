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

"""Right-image matching where the right thread's mask breaks (the UCSD real set's cases, imitated on
generated scenes; none of its data here): a thin red thread on white at 640x480, a rectified rig
with its translation in millimetres, glints that cut the right thread only (one or two a few pixels
from its tip), and a left view whose thread ends before the right one's (the right end reaching past
the left tip's epipolar line)."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from suture_perception.geometry.calibration import StereoCalibration
from suture_perception.params import load_params
from suture_perception.pipeline.detect import detect

WIDTH_PX = 3.5   # the thread's width
SS = 4           # supersampling of the drawing


@pytest.fixture(scope="module")
def params():
    return load_params()


def _rig() -> StereoCalibration:
    """Rectified 640x480 pinhole pair, f 800 px, 5 mm apart (T given in millimetres)."""
    K = np.array([[800.0, 0.0, 320.0], [0.0, 800.0, 240.0], [0.0, 0.0, 1.0]])
    return StereoCalibration.from_extrinsics(K, np.zeros(5), K, np.zeros(5), np.eye(3), np.array([-5.0, 0.0, 0.0]),
                                             (640, 480), translation_unit="mm")


def _curve() -> np.ndarray:
    """The thread in 3D (m): a gentle arc over the image, 90-130 mm deep (disparities 44-31 px), tip
    first, leaving the tip at about 60 deg to the rows."""
    s = np.linspace(0.0, 1.0, 4000)
    return np.column_stack([0.03 - 0.02 * s - 0.035 * s * s, -0.012 + 0.04 * s - 0.01 * s * s, 0.09 + 0.04 * s])


def _arc(uv: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(uv, axis=0), axis=1))])


def _draw(uv: np.ndarray, keep: np.ndarray) -> np.ndarray:
    """A red thread along ``uv`` (the samples where ``keep``) on white, antialiased."""
    canvas = np.zeros((480 * SS, 640 * SS), np.uint8)
    runs = np.split(np.arange(len(uv)), np.flatnonzero(np.diff(keep.astype(int)) != 0) + 1)
    for run in runs:
        if keep[run[0]] and len(run) > 1:
            pts = np.round((uv[run] + 0.5) * SS - 0.5).astype(np.int32).reshape(-1, 1, 2)
            cv2.polylines(canvas, [pts], False, 255, int(round(WIDTH_PX * SS)), cv2.LINE_8)
    cover = cv2.resize(canvas, (640, 480), interpolation=cv2.INTER_AREA).astype(np.float32)[..., None] / 255.0
    red = np.array([40.0, 35.0, 175.0], np.float32)
    return np.clip(255.0 * (1.0 - cover) + red * cover, 0, 255).astype(np.uint8)


def _scene(right_gaps=(), left_cut=0.0):
    """calib, left, right, left and right true centrelines, tip and grasp clicks. ``right_gaps``:
    (start, length) stretches of arc (px, from the tip) missing from the right thread (glints);
    ``left_cut``: px of the left thread's tip end missing."""
    calib = _rig()
    X = _curve()
    uv_l, uv_r = calib.project(X)
    s_l, s_r = _arc(uv_l), _arc(uv_r)
    keep_r = np.ones(len(uv_r), bool)
    for a, n in right_gaps:
        keep_r &= ~((s_r >= a) & (s_r < a + n))
    left = _draw(uv_l, s_l >= left_cut)
    right = _draw(uv_r, keep_r)
    start = int(np.searchsorted(s_l, left_cut))
    tip_click = uv_l[start] + 10.0 * np.array([np.cos(2.3), np.sin(2.3)])
    g = int(np.searchsorted(s_l, 0.6 * s_l[-1]))
    grasp_click = uv_l[g] + 10.0 * np.array([np.cos(-0.6), np.sin(-0.6)])
    return calib, left, right, uv_l[start:], uv_r, tip_click, grasp_click


def _distance(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    a, d = line[:-1], np.diff(line, axis=0)
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
    t = np.clip(np.einsum("kij,ij->ki", points[:, None, :] - a[None], d) / dd, 0.0, 1.0)
    return np.linalg.norm(points[:, None, :] - (a[None] + t[..., None] * d[None]), axis=2).min(axis=1)


def _right_errors(params, **scene):
    calib, left, right, line_l, line_r, tip_click, grasp_click = _scene(**scene)
    res = detect(left, tip_click, grasp_click, params, right=right, calib=calib)
    kr = np.asarray(res.keypoints_right, float)
    assert np.all(np.isfinite(kr))
    rows = np.abs(kr[:, 1] - np.asarray(res.left.keypoints, float)[:, 1])
    return res, _distance(kr, line_r), rows


def _tip_error(params, gaps) -> tuple[float, np.ndarray, np.ndarray]:
    res, dist, rows = _right_errors(params, right_gaps=gaps)
    line_r = _scene(right_gaps=gaps)[4]
    return float(np.linalg.norm(res.tip_right - line_r[0])), dist, rows


def test_right_tip_follows_the_thread_across_a_glint_next_to_it(params):
    """A glint 2-3 px wide cuts the last 6 px off the right thread's mask, out of reach of the left
    tip's epipolar line: the right tip is the end beyond it (``gaps.tip_across_gaps``; before,
    no candidate's tip lay on the line and the pair was refused), and every right key point lies on
    the right centreline, in its left key point's row."""
    err, dist, rows = _tip_error(params, [(6.0, 6.0)])
    assert err < 1.0
    assert dist.max() < 2.0 and rows.max() < 1e-6


def test_right_tip_follows_a_run_of_glints(params):
    """Two glints near the right tip leave two short pieces beyond the right outline's end: both are
    followed, nearest first, and the tip is the far one's end."""
    err, dist, rows = _tip_error(params, [(5.0, 6.0), (16.0, 6.0)])
    assert err < 1.0
    assert dist.max() < 2.0 and rows.max() < 1e-6


def test_right_tip_where_the_right_end_reaches_past_the_left_tip(params):
    """The left view's thread ends 8 px short of the right one's, the thread running at 60 deg to the
    rows: the left tip's epipolar line crosses the right thread inside, and that crossing is the
    right tip (``ipdic.tip_crossing_angle``), not the foot of the right end on the line, which lies
    beside the thread (2.6 px from its centreline)."""
    res, dist, rows = _right_errors(params, left_cut=8.0)
    assert dist[0] < 1.0
    assert dist.max() < 2.0 and rows.max() < 1e-6
