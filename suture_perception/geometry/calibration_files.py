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

"""ROS camera_info: camera_calibration YAML files and their matrices, sensor_msgs/CameraInfo messages (the
I/O of ``CameraModel``: ``from_dict``, ``to_dict``, ``from_yaml``, ``to_yaml``, ``from_camera_info``); the
translation unit of a stereo calibration (OpenCV FileStorage files: ``geometry.opencv_calibration``)."""
from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any, Mapping

import numpy as np
import yaml

from ..errors import InputError
from ..yaml_io import read_yaml

if TYPE_CHECKING:  # only named in annotations; calibration and camera import this module
    from .calibration import StereoCalibration
    from .camera import CameraModel


def _matrix_from_yaml(d: Mapping[str, Any], key: str, shape: tuple[int, ...], source: str) -> np.ndarray:
    node = d.get(key)
    if node is None:
        raise InputError(f"{source}: missing key {key!r}")
    data = node.get("data") if isinstance(node, Mapping) else node
    try:
        arr = np.asarray(data, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputError(f"{source}: {key} must hold numbers") from None
    if isinstance(node, Mapping) and "rows" in node and "cols" in node:
        try:
            rows, cols = int(node["rows"]), int(node["cols"])
        except (TypeError, ValueError):
            raise InputError(f"{source}: {key} rows/cols must be integers") from None
        if rows * cols != arr.size:
            raise InputError(f"{source}: {key} has {arr.size} values, rows x cols = {rows}x{cols}")
    if shape and arr.size != int(np.prod(shape)):
        raise InputError(f"{source}: {key} must have {int(np.prod(shape))} values, got {arr.size}")
    return arr.reshape(shape) if shape else arr


def camera_from_dict(cls: type[CameraModel], d: Mapping[str, Any], source: str = "camera calibration") -> CameraModel:
    """``CameraModel.from_dict``: a ``cls`` (``CameraModel``) from the ROS camera_calibration YAML mapping;
    ``source`` names the file in errors."""
    if not isinstance(d, Mapping):
        raise InputError(f"{source}: must be a YAML mapping")
    for key in ("image_width", "image_height", "camera_matrix", "distortion_coefficients"):
        if key not in d:
            raise InputError(f"{source}: missing key {key!r}")
    K = _matrix_from_yaml(d, "camera_matrix", (3, 3), source)
    D = _matrix_from_yaml(d, "distortion_coefficients", (), source)
    R = _matrix_from_yaml(d, "rectification_matrix", (3, 3), source) if "rectification_matrix" in d else np.eye(3)
    P = _matrix_from_yaml(d, "projection_matrix", (3, 4), source) if "projection_matrix" in d else None
    try:
        return cls(
            width=d["image_width"], height=d["image_height"], K=K, D=D,
            distortion_model=str(d.get("distortion_model", "plumb_bob")), R=R, P=P,
            name=str(d.get("camera_name", "camera")),
        )
    except InputError as exc:
        raise InputError(f"{source}: {exc}") from None


def camera_to_dict(camera: CameraModel) -> dict[str, Any]:
    """``CameraModel.to_dict``: the ROS camera_calibration YAML mapping of ``camera`` (full float precision)."""

    def mat(a: np.ndarray) -> dict[str, Any]:
        a2 = np.atleast_2d(a)
        return {"rows": int(a2.shape[0]), "cols": int(a2.shape[1]), "data": [float(v) for v in a2.ravel()]}

    return {
        "image_width": camera.width,
        "image_height": camera.height,
        "camera_name": camera.name,
        "camera_matrix": mat(camera.K),
        "distortion_model": camera.distortion_model,
        "distortion_coefficients": mat(camera.D[None, :]),
        "rectification_matrix": mat(camera.R),
        "projection_matrix": mat(camera.P),
    }


def read_camera_yaml(cls: type[CameraModel], path: str | os.PathLike) -> CameraModel:
    """``CameraModel.from_yaml``: read a ROS camera_calibration YAML file as a ``cls`` (``CameraModel``)."""
    path = Path(path)
    doc = read_yaml(path, "camera calibration")
    return camera_from_dict(cls, doc, source=str(path))


def write_camera_yaml(camera: CameraModel, path: str | os.PathLike) -> None:
    """``CameraModel.to_yaml``: write a ROS camera_calibration YAML file (readable by camera_info_manager)."""
    with open(path, "w", encoding="utf-8") as fh:
        yaml.safe_dump(camera_to_dict(camera), fh, sort_keys=False, default_flow_style=None)


def camera_from_info(cls: type[CameraModel], msg: Any, name: str | None = None) -> CameraModel:
    """``CameraModel.from_camera_info``: a ``cls`` (``CameraModel``) from a sensor_msgs/CameraInfo (duck-typed:
    ``width, height, distortion_model, d, k, r, p``; ROS 1 upper-case ``D, K, R, P`` also accepted). The name
    defaults to ``header.frame_id``."""

    def get(field_name: str) -> Any:
        for attr in (field_name, field_name.upper()):
            if hasattr(msg, attr):
                return getattr(msg, attr)
        raise InputError(f"CameraInfo message has no field {field_name!r}")

    if name is None:
        name = getattr(getattr(msg, "header", None), "frame_id", "") or "camera"
    try:
        K = np.asarray(get("k"), dtype=float)
        D = np.asarray(get("d"), dtype=float)
        R = np.asarray(get("r"), dtype=float)
        P = np.asarray(get("p"), dtype=float)
    except (TypeError, ValueError):
        raise InputError("CameraInfo message: k, d, r, p must be numeric arrays") from None
    if not K.any():
        raise InputError("CameraInfo message is uncalibrated (K is all zeros)")
    if not R.any():  # an all-zero R means "no rectification" in some drivers
        R = np.eye(3)
    if not P.any():
        P = None
    try:
        return cls(width=get("width"), height=get("height"), K=K, D=D,
                   distortion_model=str(get("distortion_model") or "plumb_bob"), R=R, P=P, name=name)
    except InputError as exc:
        raise InputError(f"CameraInfo message: {exc}") from None


TRANSLATION_UNITS = ("auto", "m", "mm")


_AUTO_MM_ABOVE = 1.0  # translation_unit auto: a baseline longer than this (in the file's unit) is millimetres


def resolve_translation_unit(baseline: float, unit: str = "auto") -> str:
    """The unit ("m" or "mm") of a stereo translation whose length is ``baseline`` in its file:
    ``unit`` itself, or for ``auto`` millimetres when the baseline exceeds 1 (no stereo endoscope
    or surgical microscope has a baseline of a metre; one of 1 mm or more written in millimetres
    reads above 1)."""
    if unit not in TRANSLATION_UNITS:
        raise InputError(f"translation unit must be one of {', '.join(TRANSLATION_UNITS)}, got {unit!r}")
    if unit != "auto":
        return unit
    return "mm" if baseline > _AUTO_MM_ABOVE else "m"


def describe_translation_unit(calib: "StereoCalibration") -> str:
    """One log line: which unit the calibration's translation was read in."""
    mm = calib.translation_unit == "mm"
    return (f"calibration: translation T read in {'millimetres' if mm else 'metres'} "
            f"(baseline {calib.baseline:g} m), 3D output in metres")
