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

"""ROS camera_info YAML matrices (``CameraModel.from_yaml``) and the translation unit of a stereo calibration
(OpenCV FileStorage files: ``geometry.opencv_calibration``)."""
from __future__ import annotations

from typing import TYPE_CHECKING, Any, Mapping

import numpy as np

from ..errors import InputError

if TYPE_CHECKING:  # only named in an annotation; calibration imports this module
    from .calibration import StereoCalibration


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
