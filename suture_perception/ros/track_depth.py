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

"""The tracked grasp's depth filtered over frames (``node.track_depth_noise_m``), pure (no rclpy).

Where the thread runs near the epipolar lines at the grasp, one pair measures the grasp's depth poorly: the
reconstruction's depth there scatters by millimetres from frame to frame and the grasp patch's match
(``verify_grasp.grasp_patch_depths``) is flat along the epipolar line over as much. The grasp, held by a tool,
moves steadily in depth between frames. A constant-velocity Kalman filter (``DepthTrack``: ``start``, ``predict``,
``fuse``) combines the reconstruction's grasp depth of each frame (the measurement, never the published depth: the
filter does not feed on its own output) with the previous frames'; the published grasp takes the depth nearest the
filtered one among those where the grasp patch matches within ``node.track_depth_margin`` of its best
(``filtered_grasp``): the prior only chooses between depths the images support, and the self-check still measures
the published curve against the images (its grasp patch counting every depth of that set as a match, where the
images cannot tell them apart: ``tracked_check``). A measurement beyond ``node.track_depth_gate``
sigmas of the prediction, or a filtered depth no supported depth is near, restarts the filter from the measurement
and leaves the result as reconstructed. The depth change fades out along ``node.track_depth_ramp_m`` of arc before
the grasp (``redepth_end``: every point moves along its own ray, the left image of the curve stays)."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class DepthTrack:
    """The filtered grasp depth (m, the detection's camera frame), its velocity (m per frame) and their
    covariance ((2, 2), m^2 and m^2 per frame); ``var`` the depth's variance."""

    z: float
    v: float = 0.0
    cov: tuple = ((0.0, 0.0), (0.0, 0.0))

    @property
    def var(self) -> float:
        return float(self.cov[0][0])


def start(z: float, noise_m: float, motion_m: float) -> DepthTrack:
    """A filter started at the measured depth ``z`` (sigma ``noise_m``), its velocity 0 give or take ``motion_m``."""
    return DepthTrack(float(z), 0.0, ((noise_m ** 2, 0.0), (0.0, motion_m ** 2)))


def predict(state: DepthTrack, frames: int, motion_m: float) -> DepthTrack:
    """``state`` ``frames`` frames on at its velocity (constant velocity), the covariance grown by a velocity that
    changes by ``motion_m`` (m per frame, 1 sigma) each frame (white noise acceleration)."""
    n = float(max(frames, 1))
    f = np.array([[1.0, n], [0.0, 1.0]])
    q = motion_m ** 2 * np.array([[n ** 3 / 3.0, n ** 2 / 2.0], [n ** 2 / 2.0, n]])
    cov = f @ np.asarray(state.cov, float) @ f.T + q
    return DepthTrack(state.z + n * state.v, state.v, tuple(map(tuple, cov)))


def fuse(pred: DepthTrack, z: float, noise_m: float, gate: float, motion_m: float = 0.0) -> tuple[DepthTrack, bool]:
    """(posterior of ``pred`` and the measurement ``z`` of sigma ``noise_m``, True); (a ``start`` at ``z``, False)
    when ``z`` is more than ``gate`` sigmas of the innovation from the prediction (a drop, a new depth)."""
    cov = np.asarray(pred.cov, float)
    s = cov[0, 0] + noise_m ** 2
    y = z - pred.z
    if y ** 2 > gate ** 2 * s:
        return start(z, noise_m, motion_m), False
    k = cov[:, 0] / s
    post = cov - np.outer(k, cov[0, :])
    return DepthTrack(float(pred.z + k[0] * y), float(pred.v + k[1] * y), tuple(map(tuple, post))), True


def tracked_check(params):
    """``params`` for the self-check of a tracked result whose depth is filtered: the grasp patch counts every
    disparity it matches within ``node.track_depth_margin`` of its best as a match (``verify.patch_noise``), the
    set ``filtered_grasp`` chooses the depth in: where the images cannot tell those depths apart, the check does
    not pick one of them (its best, biased by the patch's slide along the thread)."""
    return params.replace(verify__patch_noise=max(params.verify.patch_noise, params.node.track_depth_margin))


def filtered_grasp(result, images, calib, params, pred: DepthTrack | None):
    """(``result`` with its grasp at the supported depth nearest the filtered one, the filter's new state);
    ``result`` unchanged with a restarted state when the filter and the images disagree (module docstring);
    ``pred`` None (the first tracked frame): a start at the measured depth. A grasp without a depth
    measurement (``unmeasured_grasp``) is not fused: the prediction, at rest from here on, is the filtered depth."""
    from ..stereo.verify_grasp import grasp_patch_depths, grasp_sine, grasp_tolerance

    node = params.node
    z = float(result.points[-1, 2])
    fresh = start(z, node.track_depth_noise_m, node.track_depth_motion_m)
    if pred is None or result.right_thread is None:
        return result, fresh
    if unmeasured_grasp(result):  # no measurement of this frame's grasp depth: the previous frames' holds it
        state = DepthTrack(pred.z, 0.0, pred.cov)
    else:
        state, agreed = fuse(pred, z, node.track_depth_noise_m, node.track_depth_gate, node.track_depth_motion_m)
        if not agreed:
            return result, state
    cfg = tracked_check(params).verify
    left = result.left
    depths = grasp_patch_depths(images[0], images[1], calib, left.grasp, z, left.thread_width,
                                grasp_tolerance(float(result.length), cfg), params.binarize, cfg,
                                (left.band, result.right_thread.band),
                                grasp_sine(calib, left.keypoints, params.reconstruction))
    if not len(depths):
        return result, state
    best = float(depths[int(np.argmin(np.abs(depths - state.z)))])
    if (best - state.z) ** 2 > node.track_depth_gate ** 2 * (state.var + node.track_depth_noise_m ** 2):
        return result, fresh  # no depth the images support is near the filtered one: trust neither
    return redepth_end(result, best, node.track_depth_ramp_m, calib, params.reconstruction.pose_z), state


def unmeasured_grasp(result) -> bool:
    """Whether ``result``'s grasp has no depth measurement of its own: both key points of its last interval
    (``depth_filled``, a tracked grasp lies within it: ``node.track_grasp_lead_px`` before the detection's end)
    had their depth interpolated, neither IPdIC nor the depth fit measured it. Such a depth is carried from
    farther measurements across a stretch along the epipolar lines (it drifted 3 mm off over 5 frames of a
    lift, bench_tracking seq 5), no evidence to fuse: the filter keeps its prediction, at rest."""
    filled = getattr(result, "depth_filled", None)
    return filled is not None and len(filled) >= 2 and bool(np.all(np.asarray(filled, bool)[-2:]))


def redepth_end(result, z_grasp: float, ramp_m: float, calib, pose_z: str):
    """``result`` with its grasp at depth ``z_grasp``: each point of the curve (and of its 3D key points) moved
    along its ray by the grasp's depth ratio, faded out smoothly over ``ramp_m`` of arc before the grasp; the
    path orientations of the moved points, the grasp pose, the right grasp and the length follow."""
    from .tracking import along_rays

    pts = np.asarray(result.points, float)
    ratio = z_grasp / float(pts[-1, 2])
    if ratio == 1.0:
        return result
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    u = np.clip(1.0 - (s[-1] - s) / max(ramp_m, 1e-12), 0.0, 1.0)
    return along_rays(result, 1.0 + (ratio - 1.0) * u * u * (3.0 - 2.0 * u), calib, pose_z)  # smoothstep: no kink
