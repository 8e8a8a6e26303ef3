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

"""Tracking from the previous result (``node.tracking``, the ``operator`` module docstring): whether a result is
a plausible successor (``track_jump``), its left image length (``left_arc``), a result cut back to the clicked arc
(``keep_arc``, the arc measured with the depth noise smoothed out: ``depth_smoothed``), the grasp's seed along
the thread (``grasp_seed``) and how far a 3D curve strays from the previous frame's (``curve_deviation``). Pure
(no rclpy)."""
from __future__ import annotations

from dataclasses import replace

import numpy as np


def track_jump(previous, current, max_jump_px: float, max_length_change: float,
               expected_grasp: np.ndarray | None = None, image_length: float | None = None,
               lengths: tuple[float, float] | None = None) -> str | None:
    """Reason why ``current`` is not a plausible successor of ``previous``, or None.

    The detector is seeded with the predicted tip and searches a region as large as a sudden
    drop (paper Fig. 9: up to ~130 px), so the tip is not gated; the grasp point (held by the
    tool: it moves as predicted, ``expected_grasp``, by default where it was) and the thread
    length, in 3D and along the left image (``left_arc``, against ``image_length`` when given: the
    clicked frame's, so that no drift adds up; the thread is inextensible, its image length changes
    little), change little, and a large change means a wrong thread or a wrong stretch was found.
    ``lengths``: the 3D arcs (before, now) to compare instead of the two results' (the tracked arc, a median
    over frames, and this frame's measured one: no single frame's depth noise sets the reference).
    """
    ref = np.asarray(previous.left.grasp if expected_grasp is None else expected_grasp, float)
    jump = float(np.hypot(*(np.asarray(current.left.grasp, float) - ref)))
    if jump > max_jump_px:
        return f"grasp point jumped {jump:.0f} px (> {max_jump_px:g})"
    before, now = (previous.length, current.length) if lengths is None else lengths
    if before and now is not None:
        change = abs(now - before) / before
        if change > max_length_change:
            return (f"length changed {100 * change:.0f}% ({before * 1e3:.1f} -> "
                    f"{now * 1e3:.1f} mm, > {100 * max_length_change:g}%)")
    before, after = left_arc(previous) if image_length is None else image_length, left_arc(current)
    if before > 0 and abs(after - before) / before > max_length_change:
        return (f"image length changed {100 * abs(after - before) / before:.0f}% ({before:.0f} -> {after:.0f} px, "
                f"> {100 * max_length_change:g}%)")
    return None


def left_arc(result) -> float:
    """Length (px) along ``result``'s left key points from the tip to its grasp (the foot of the grasp on
    them: a cut result's key points run on past it); 0 without key points."""
    kp = np.asarray(result.left.keypoints, float)
    if len(kp) < 2:
        return 0.0
    a, d = kp[:-1], np.diff(kp, axis=0)
    g = np.asarray(result.left.grasp, float)
    t = np.clip(np.einsum("ij,ij->i", g - a, d) / np.maximum(np.einsum("ij,ij->i", d, d), 1e-12), 0.0, 1.0)
    j = int(np.argmin(np.linalg.norm(a + t[:, None] * d - g, axis=1)))
    return float(_arc(kp)[j] + t[j] * np.linalg.norm(d[j]))


def _arc(points: np.ndarray) -> np.ndarray:
    """Cumulative arc length along a polyline, from 0."""
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])


def _at_arc(s: np.ndarray, values: np.ndarray, target: float) -> np.ndarray:
    """``values`` (rows paired with the arc ``s``) linearly interpolated at arc ``target``."""
    return np.array([np.interp(target, s, values[:, k]) for k in range(values.shape[1])])


def depth_smoothed(points: np.ndarray, smooth_m: float) -> np.ndarray:
    """``points`` (a 3D polyline, camera frame) with the inverse depth (disparity's unit) replaced by a local
    linear fit along the image (Gaussian weights, ``smooth_m`` metres of lateral arc; exact on a straight
    thread): stereo depth noise, largest where the thread runs along the epipolar lines, lengthens the
    3D arc (every zig-zag in depth adds to it); each point stays on its ray. ``smooth_m`` 0: unchanged."""
    pts = np.asarray(points, float)
    if smooth_m <= 0 or len(pts) < 3 or np.any(pts[:, 2] <= 0):
        return pts
    inv = 1.0 / pts[:, 2]
    q = pts[:, :2] * inv[:, None]  # normalised image coordinates
    t = _arc(q) * float(np.median(pts[:, 2]))  # lateral arc, metres
    d = t[None, :] - t[:, None]
    w = np.exp(-0.5 * (d / smooth_m) ** 2)
    s0, s1, s2 = w.sum(1), (w * d).sum(1), (w * d * d).sum(1)
    t0, t1 = w @ inv, (w * d) @ inv
    det = s0 * s2 - s1 * s1
    fit = np.where(det > 1e-12 * s0 * s2, (s2 * t0 - s1 * t1) / np.where(det > 0, det, 1.0), t0 / s0)
    return pts * (inv / np.maximum(fit, 1e-12))[:, None]


def smooth_length(result, smooth_m: float = 0.0) -> float | None:
    """3D arc length (m) of ``result``'s curve with its depth smoothed (``depth_smoothed``); None without one."""
    if result.points is None or result.length is None:
        return None
    if smooth_m <= 0:
        return float(result.length)
    return float(_arc(depth_smoothed(result.points, smooth_m))[-1])


def keep_arc(result, arc: float, tolerance: float = 0.005, smooth_m: float = 0.0, calib=None):
    """``result`` ending at the point ``arc`` metres of 3D arc from its tip: the grasp is the same point
    of the thread as when it was clicked. The arc is measured along the curve with its depth smoothed
    over ``smooth_m`` (``depth_smoothed``; 0: as reconstructed), so that depth noise does not move the
    cut towards the tip. A result longer than ``arc`` (by more than ``tolerance`` of it) is cut there:
    Path, grasp pose and the 2D grasp (interpolated between the key points that the 3D key points pair
    with; a curve reconstructed through other samples, the depth fit's, pairs with none: the cut point's image in
    ``calib``), its length the cut Path's; a shorter one is returned unchanged (``grasp_seed`` carries on from it)."""
    if result.points is None or result.length is None or result.length <= arc * (1 + tolerance):
        return result
    pts, rec = np.asarray(result.points, float), result.reconstruction
    s_raw = _arc(pts)
    s = s_raw if smooth_m <= 0 else _arc(depth_smoothed(pts, smooth_m))
    if s[-1] <= arc * (1 + tolerance):
        return result
    keep = int(np.searchsorted(s, arc))  # points[:keep] are before the cut
    end = _at_arc(s, pts, arc)
    raw_arc = float(np.interp(arc, s, s_raw))  # the cut's arc along the curve as reconstructed
    quats = np.asarray(rec.path_orientations, float)
    new_quats = np.vstack([quats[:keep], quats[min(keep, len(quats) - 1)]])
    new_pts = np.vstack([pts[:keep], end])
    grasp_pose = replace(result.grasp_pose, position=end, orientation=new_quats[-1])
    left = result.left
    k3 = getattr(rec, "keypoints_3d", None)
    grasp_left, grasp_right = left.grasp, result.grasp_right
    if k3 is not None and len(k3) == len(left.keypoints) >= 2:
        ks = _arc(np.asarray(k3, float))
        at = raw_arc * ks[-1] / max(s_raw[-1], 1e-12)
        grasp_left = _at_arc(ks, np.asarray(left.keypoints, float), at)
        if result.keypoints_right is not None and np.isfinite(result.keypoints_right).all():
            grasp_right = _at_arc(ks, np.asarray(result.keypoints_right, float), at)
    elif calib is not None:
        (grasp_left,), (grasp_right,) = calib.project(end[None])
    length = float(_arc(new_pts)[-1])  # = raw_arc: the published length is the Path's
    rec = replace(rec, points=new_pts, path_orientations=new_quats, grasp_pose=grasp_pose, length=length)
    return replace(result, points=new_pts, length=length, grasp_pose=grasp_pose, reconstruction=rec,
                   left=replace(left, grasp=np.asarray(grasp_left, float)), grasp_right=grasp_right)


def _tangent(result) -> np.ndarray:
    """Unit image tangent of ``result``'s left thread at its grasp (zero when it has none)."""
    kp = np.asarray(result.left.keypoints, float)
    if len(kp) < 2:
        return np.zeros(2)
    tangent = kp[-1] - kp[max(len(kp) - 4, 0)]
    norm = float(np.linalg.norm(tangent))
    return tangent / norm if norm > 0 else np.zeros(2)


def _along(result, px: float) -> np.ndarray:
    """``px`` pixels along ``result``'s thread past its grasp, as an image offset."""
    return _tangent(result) * px


def grasp_seed(result, arc: float | None, length: float | None = None) -> np.ndarray:
    """Where the tracked grasp point is expected before the motion: ``result``'s grasp, moved on along the
    thread's image tangent by what ``result`` (its arc ``length``, by default its Path's) fell short of ``arc``
    (pixels per metre from its own left key points). The grasp click goes ``node.track_grasp_lead_px``
    further, the detection reaches past the tracked point and ``keep_arc`` cuts it back there: the grasp is
    found by arc length, not by where the click landed."""
    grasp = np.asarray(result.left.grasp, float)
    kp = np.asarray(result.left.keypoints, float)
    length = result.length if length is None else length
    if arc is None or length is None or length >= arc or len(kp) < 2:
        return grasp
    px_per_m = _arc(kp)[-1] / max(length, 1e-9)
    return grasp + _along(result, (arc - length) * px_per_m)


def curve_deviation(result, prior) -> float:
    """Largest distance (m) between ``result``'s 3D curve and ``prior``'s at the same share of their arc from
    the tip, ``prior`` moved by the displacement of the tips blended along the arc into that of the grasps
    (a thread that slides and turns a little keeps it near 0; a stretch bridged to another shape does not)."""
    u = np.linspace(0.0, 1.0, 64)
    a, b = (_at_shares(np.asarray(r.points, float), u) for r in (result, prior))
    moved = b + np.outer(1.0 - u, a[0] - b[0]) + np.outer(u, a[-1] - b[-1])
    return float(np.max(np.linalg.norm(a - moved, axis=1)))


def _at_shares(points: np.ndarray, u: np.ndarray) -> np.ndarray:
    """``points`` (a polyline) at the shares ``u`` of its arc length."""
    s = _arc(points)
    return np.column_stack([np.interp(u * s[-1], s, points[:, k]) for k in range(points.shape[1])])


def along_rays(result, scale: np.ndarray, calib, pose_z: str):
    """``result`` with each point of its curve moved along its ray by the factor ``scale`` (one per point; its 3D
    key points by their nearest point's): the left image of the curve stays; the path orientations of the moved
    points, the tip and grasp poses, the right grasp and the length follow."""
    from ..stereo.reconstruction import orientations

    pts, scale = np.asarray(result.points, float), np.asarray(scale, float)
    new = pts * scale[:, None]
    rec = result.reconstruction
    quats = np.array(rec.path_orientations, float)
    moved = scale != 1.0
    quats[moved] = orientations(new, np.gradient(new, axis=0), pose_z)[moved]
    k3 = getattr(rec, "keypoints_3d", None)
    if k3 is not None and len(k3):
        k3 = np.asarray(k3, float)
        k3 = k3 * scale[np.argmin(np.linalg.norm(k3[:, None, :] - pts[None, :, :], axis=2), axis=1)][:, None]
    length = float(_arc(new)[-1])
    grasp_pose = replace(result.grasp_pose, position=new[-1].copy(), orientation=quats[-1].copy())
    tip_pose = replace(result.tip_pose, position=new[0].copy(), orientation=quats[0].copy())
    rec = replace(rec, points=new, keypoints_3d=k3, length=length, grasp_pose=grasp_pose, tip_pose=tip_pose,
                  path_orientations=quats)
    grasp_right = calib.project(new[-1:])[1][0]
    return replace(result, points=new, length=length, grasp_pose=grasp_pose, tip_pose=tip_pose,
                   reconstruction=rec, grasp_right=grasp_right)


def detail_scaled(points: np.ndarray, smooth_m: float):
    """The factors along their rays, as a function of ``share``, that give ``points`` (a 3D polyline) the inverse
    depth of ``depth_smoothed`` plus ``share`` of its detail (the difference from it), less a linear blend along
    the image arc that keeps both ends where they are: ``share`` 1 the curve as it is, 0 its depth smoothed but for
    its ends. The smoothing is done once, here."""
    pts = np.asarray(points, float)
    inv, smooth = 1.0 / pts[:, 2], 1.0 / depth_smoothed(pts, smooth_m)[:, 2]
    detail = inv - smooth
    t = _arc(pts[:, :2] / pts[:, 2:3])
    t = t / max(float(t[-1]), 1e-12)
    ends = (1.0 - t) * detail[0] + t * detail[-1]
    return lambda share: inv / (smooth + share * detail + (1.0 - share) * ends)


def length_filtered(result, length: float | None, smooth_m: float, calib, pose_z: str, steps: int = 20):
    """``result`` with the detail of its Path's depth (``detail_scaled``) reduced until its 3D arc is ``length``
    (the thread's filtered arc from the tip to the grasp), no further than to the depth smoothed: depth noise,
    which differs from frame to frame, lengthens each frame's arc, a relief the frames agree on stays. The tip, the
    grasp and the left image of the curve stay. Unchanged when not longer than ``length``."""
    if length is None or smooth_m <= 0 or result.points is None or len(result.points) < 3 \
            or result.length is None or result.length <= length:
        return result
    pts = np.asarray(result.points, float)
    scale = detail_scaled(pts, smooth_m)
    lo, hi = 0.0, 1.0
    for _ in range(steps):  # the arc grows with the share of detail kept: bisection
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if _arc(pts * scale(mid)[:, None])[-1] < length else (lo, mid)
    return along_rays(result, scale(lo), calib, pose_z)
