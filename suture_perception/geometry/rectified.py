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

"""Rectified input: stereo pairs already rectified (``image_rect`` of image_proc /
stereo_image_proc), described by the same CameraInfo as the raw images.

The rectified pixels of each camera are a pinhole projection with ``P[:, :3]`` and no
distortion, in the rectified frame ``X_rect = R1 @ X_left`` of the left camera (CameraInfo
``R``). Detection and triangulation run in that space (``rectified_calibration``); its 3D
results are turned back into the left camera's optical frame with ``R1.T``
(``to_optical_frame``), so the outputs are the same as for raw input.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .camera import CameraModel
from .calibration import StereoCalibration
from ..errors import InputError
from .pose import Pose


@dataclass(frozen=True)
class RectifiedRig:
    """The calibration of the rectified images and the rotation back to the left optical frame."""

    calib: StereoCalibration  # left frame = the left camera's rectified frame
    to_optical: np.ndarray    # (3, 3): X_left_optical = to_optical @ X_rectified (= R1.T)


def _pinhole(model: CameraModel, side: str) -> CameraModel:
    """The camera of ``model``'s rectified image: K = P[:, :3], no distortion, no rotation."""
    if model.P is None:
        raise InputError(f"{side} camera {model.name!r}: rectified input needs the projection matrix P")
    return CameraModel(width=model.width, height=model.height, K=model.P[:, :3], D=np.zeros(5),
                       distortion_model="plumb_bob", R=np.eye(3), P=model.P, name=f"{model.name} (rectified)")


def rectified_calibration(left: CameraModel, right: CameraModel, translation_unit: str = "m") -> RectifiedRig:
    """The rig of a rectified pair from the two cameras' CameraInfo (``R``, ``P``); ``translation_unit``
    as for ``StereoCalibration.from_models``."""
    calib = StereoCalibration.from_models(_pinhole(left, "left"), _pinhole(right, "right"), translation_unit)
    return RectifiedRig(calib=calib, to_optical=np.asarray(left.R, float).T.copy())


def _points(X, R: np.ndarray):
    return None if X is None else np.asarray(X, float) @ R.T


def _quats(q, R: np.ndarray):
    return None if q is None else (Rotation.from_matrix(R) * Rotation.from_quat(q)).as_quat()


def _pose(pose: Pose | None, R: np.ndarray) -> Pose | None:
    if pose is None:
        return None
    return Pose(R @ np.asarray(pose.position, float), _quats(pose.orientation, R))


def to_optical_frame(result, R: np.ndarray):
    """``result`` (a ``DetectionResult`` in the rectified frame) with every 3D quantity rotated
    into the left optical frame; 2D (rectified pixels) and scalars are unchanged."""
    rec = result.reconstruction
    if rec is not None:
        rec = dataclasses.replace(
            rec, points=_points(rec.points, R), raw_points=_points(rec.raw_points, R),
            keypoints_3d=_points(rec.keypoints_3d, R), tip_pose=_pose(rec.tip_pose, R),
            grasp_pose=_pose(rec.grasp_pose, R), path_orientations=_quats(rec.path_orientations, R))
    return dataclasses.replace(
        result, points=_points(result.points, R), points_extra=_points(result.points_extra, R),
        tip_pose=_pose(result.tip_pose, R), grasp_pose=_pose(result.grasp_pose, R), reconstruction=rec)
