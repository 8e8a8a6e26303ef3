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

"""Rectified input (image_rect of image_proc): detection on rectified pixels, 3D in the left optical frame."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from suture_perception.pipeline.detect import detect
from suture_perception.params import load_params
from suture_perception.geometry.rectified import rectified_calibration, to_optical_frame
from suture_perception.synth import grasp_truth


def _rectify(img: np.ndarray, cam) -> np.ndarray:
    maps = cv2.initUndistortRectifyMap(cam.K, cam.D, cam.R, cam.P[:, :3], cam.size, cv2.CV_32FC1)
    return cv2.remap(img, *maps, cv2.INTER_LINEAR)


def _rectified_point(uv, cam) -> np.ndarray:
    pts = np.asarray(uv, float).reshape(1, 1, 2)
    return cv2.undistortPoints(pts, cam.K, cam.D, R=cam.R, P=cam.P[:, :3]).reshape(2)


@pytest.mark.parametrize("scenario,seed", [("1x", 1), ("tilted", 0)])
def test_rectified_pair_gives_the_raw_pairs_result(scene_cache, scenario, seed):
    scene = scene_cache.get(scenario, seed)
    left_cam, right_cam = scene.calib.left, scene.calib.right
    assert np.abs(left_cam.R - np.eye(3)).max() > 1e-3  # a real rectification rotation to undo
    tr = scene.truth
    rig = rectified_calibration(left_cam, right_cam)
    assert np.allclose(rig.calib.R, np.eye(3), atol=1e-9) and abs(rig.calib.T[1]) < 1e-12
    res = detect(_rectify(scene.left, left_cam), _rectified_point(tr["clicks"]["tip"], left_cam),
                 _rectified_point(tr["clicks"]["grasp"], left_cam), load_params(),
                 right=_rectify(scene.right, right_cam), calib=rig.calib)
    out = to_optical_frame(res, rig.to_optical)
    true_len = tr["length_tip_to_grasp"]
    assert abs(out.length - true_len) / true_len < 0.02
    assert np.linalg.norm(out.grasp_pose.position - grasp_truth(tr)["point"]) < 1e-3
    assert np.linalg.norm(out.points[0] - tr["tip"]) < 1.5e-3
    # the rotation is what puts it there: in the rectified frame the grasp is elsewhere
    assert np.linalg.norm(res.grasp_pose.position - grasp_truth(tr)["point"]) > 2e-3
    # poses rotate with the points: x along the curve's direction at the grasp
    from scipy.spatial.transform import Rotation
    x_axis = Rotation.from_quat(out.grasp_pose.orientation).as_matrix()[:, 0]
    chord = out.points[-1] - out.points[-3]
    assert x_axis @ chord / np.linalg.norm(chord) > 0.95
    assert np.allclose(out.reconstruction.points, out.points)


def test_cli_rectified_pair(scene_cache, tmp_path, capsys):
    """``detect --rectified`` with the camera_info YAMLs the pair was rectified with."""
    import json

    from suture_perception.tools import cli

    scene = scene_cache.get("1x", 1)
    scene.save(tmp_path)
    left_cam, right_cam, tr = scene.calib.left, scene.calib.right, scene.truth
    cv2.imwrite(str(tmp_path / "left_rect.png"), _rectify(scene.left, left_cam))
    cv2.imwrite(str(tmp_path / "right_rect.png"), _rectify(scene.right, right_cam))
    tip, grasp = (_rectified_point(tr["clicks"][k], left_cam) for k in ("tip", "grasp"))
    args = ["detect", "--left", str(tmp_path / "left_rect.png"), "--right", str(tmp_path / "right_rect.png"),
            "--left-info", str(tmp_path / "left.yaml"), "--right-info", str(tmp_path / "right.yaml"),
            "--tip", "{:.2f},{:.2f}".format(*tip), "--grasp", "{:.2f},{:.2f}".format(*grasp)]
    assert cli.main([*args, "--rectified"]) == 0
    doc = json.loads(capsys.readouterr().out)
    assert np.linalg.norm(np.array(doc["grasp_pose"]["position"]) - grasp_truth(tr)["point"]) < 1e-3
    assert abs(doc["length"] - tr["length_tip_to_grasp"]) / tr["length_tip_to_grasp"] < 0.02
    assert cli.main([*args[:5], "--calibration", str(tmp_path / "left.yaml"), *args[9:], "--rectified"]) == 2
    assert "--rectified needs --left-info" in capsys.readouterr().out
