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

"""``suture-perception detect``: run ``detect`` on image files and print the result as JSON.

    suture-perception detect --left L.png --tip U,V --grasp U,V
        [--right R.png (--left-info L.yaml --right-info R.yaml [--rectified] | --calibration FILE [FILE ...])]
        [--params P.yaml] [--json OUT.json] [--overlay OUT.png]

With ``--right`` the overlay shows both images (matched key points, the tip's epipolar line)
and a second PNG ``OUT_3d.png`` plots the 3D curve.

The JSON (``DetectionResult.to_json()``) goes to stdout and to ``--json``. On failure the JSON is
``{"ok": false, "error": "..."}`` and the exit code is 1 (no thread found) or 2 (bad input:
unreadable image or calibration, bad click, bad parameter file); see ``cli.py``. A stereo result
carries ``"confidence"`` and ``"checks"`` (``verify.py``); one below ``verify.min_confidence`` also
exits 1 with ``"ok": false`` and ``"error": "low confidence ...: <failed checks>"``, and keeps the
detection and the overlay for inspection.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError, SuturePerceptionError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--left", required=True, help="left image (PNG/JPEG, 8 or 16 bit)")
    parser.add_argument("--tip", required=True, help="tip click U,V in left pixels")
    parser.add_argument("--grasp", required=True, help="grasp click U,V in left pixels")
    parser.add_argument("--right", help="right image (enables the stereo stages)")
    parser.add_argument("--left-info", help="left camera_info YAML (ROS camera_calibration format)")
    parser.add_argument("--right-info", help="right camera_info YAML")
    parser.add_argument("--calibration", nargs="+", metavar="FILE",
                        help="OpenCV FileStorage stereo calibration (K1, D1, K2, D2, R, T), one file or several "
                             "read as one (e.g. intrinsics.yml extrinsics.yml)")
    parser.add_argument("--rectified", action="store_true",
                        help="the images are rectified with the camera_info YAMLs' R and P (image_proc's image_rect); "
                             "clicks and 2D output in rectified pixels, 3D in the left optical frame")
    parser.add_argument("--params", help="parameter YAML overriding config/params.yaml")
    parser.add_argument("--json", dest="json_out", help="also write the JSON result to this file")
    parser.add_argument("--overlay", help="write an annotated PNG of the detection")


def parse_click(text: str, name: str) -> np.ndarray:
    """``"U,V"`` -> (2,) float array; ``InputError`` on anything else."""
    parts = str(text).split(",")
    try:
        if len(parts) != 2:
            raise ValueError
        p = np.array([float(parts[0]), float(parts[1])])
    except ValueError:
        raise InputError(f"--{name} must be U,V (two numbers), got {text!r}") from None
    if not np.isfinite(p).all():
        raise InputError(f"--{name} must be finite, got {text!r}")
    return p


def read_image(path: str, name: str) -> np.ndarray:
    """Image file -> uint8/uint16 grey or BGR array; ``InputError`` if unreadable."""
    if not Path(path).is_file():
        raise InputError(f"{name} image {path} does not exist")
    img = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if img is None:
        raise InputError(f"{name} image {path} cannot be decoded")
    if img.ndim == 3 and img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    return img


def _load_calibration(args, left_shape: tuple[int, ...], unit: str = "auto"):
    """(right image, calibration in metres, rotation of the 3D output into the left optical frame or
    None); ``unit`` is ``calibration.translation_unit``."""
    if args.right is None:
        if args.calibration or args.left_info or args.right_info or args.rectified:
            raise InputError("calibration or --rectified given without --right")
        return None, None, None
    from ..geometry.camera import CameraModel
    from ..geometry.calibration import StereoCalibration

    if args.rectified:
        if not (args.left_info and args.right_info) or args.calibration:
            raise InputError("--rectified needs --left-info and --right-info (the R and P the images were "
                             "rectified with)")
        from ..geometry.rectified import rectified_calibration

        rig = rectified_calibration(CameraModel.from_yaml(args.left_info), CameraModel.from_yaml(args.right_info),
                                    translation_unit=unit)
        return read_image(args.right, "right"), rig.calib, rig.to_optical
    if args.calibration:
        calib = StereoCalibration.from_opencv_yaml(args.calibration, image_size=(left_shape[1], left_shape[0]),
                                                   translation_unit=unit)
    elif args.left_info and args.right_info:
        calib = StereoCalibration.from_yaml_files(args.left_info, args.right_info, translation_unit=unit)
    else:
        raise InputError("--right needs --calibration or both --left-info and --right-info")
    return read_image(args.right, "right"), calib, None


def _emit(doc: dict, json_out: str | None) -> None:
    text = json.dumps(doc)
    print(text)
    if json_out:
        try:
            Path(json_out).write_text(text + "\n", encoding="utf-8")
        except OSError as exc:
            print(f"suture-perception detect: cannot write {json_out}: {exc.strerror}", file=sys.stderr)


def run(args: argparse.Namespace) -> int:
    from ..pipeline.detect import detect
    from ..params import load_params

    try:
        params = load_params(args.params)
        tip = parse_click(args.tip, "tip")
        grasp = parse_click(args.grasp, "grasp")
        left = read_image(args.left, "left")
        right, calib, to_optical = _load_calibration(args, left.shape, params.calibration.translation_unit)
        result = detect(left, tip, grasp, params, right=right, calib=calib)
        if calib is not None and params.calibration.translation_unit == "auto" and calib.translation_unit == "mm":
            # the conversion auto chose, once (metres, the ROS convention, go without a note)
            from ..geometry.calibration_files import describe_translation_unit

            print(f"suture-perception detect: {describe_translation_unit(calib)}", file=sys.stderr)
        if to_optical is not None:
            from ..geometry.rectified import to_optical_frame

            result = to_optical_frame(result, to_optical)
    except SuturePerceptionError as exc:
        _emit({"ok": False, "error": str(exc)}, args.json_out)
        raise
    if args.overlay:
        from .overlay import left_overlay, plot_3d, stereo_overlay, write_png

        if result.tip_right is None:
            write_png(args.overlay, left_overlay(left, result.left, tip, grasp))
        else:  # both images, and the 3D curve next to it: OUT.png -> OUT_3d.png
            write_png(args.overlay, stereo_overlay(left, right, result, tip, grasp))
            out = Path(args.overlay)
            plot_3d(result, out.with_name(out.stem + "_3d.png"))
    _emit(result.to_json(), args.json_out)
    if result.verdict is not None and result.verdict.failed:  # the detection is in the JSON, for inspection
        print(f"suture-perception detect: not found: {result.verdict.reason()}", file=sys.stderr)
        return 1
    return 0
