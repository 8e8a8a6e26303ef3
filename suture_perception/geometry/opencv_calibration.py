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

"""OpenCV ``cv2.FileStorage`` YAML/XML stereo calibrations (one file for the rig, or several read as one):
``K1, D1, K2, D2, R, T`` (or ``M1, M2`` / ``cameraMatrix1, distCoeffs1, ...``) and the image size as
``image_width``/``image_height`` or a ``size``/``imageSize`` node; ``StereoCalibration.from_opencv_yaml`` and
``to_opencv_yaml`` read and write them with these functions."""
from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any, Sequence

import cv2
import numpy as np

from ..errors import InputError

if TYPE_CHECKING:  # only named in an annotation; calibration imports this module
    from .calibration import StereoCalibration


#: OpenCV FileStorage names of the stereo calibration entries (first found wins)
_OPENCV_KEYS = {
    "K1": ("K1", "M1", "cameraMatrix1", "camera_matrix_1"),
    "K2": ("K2", "M2", "cameraMatrix2", "camera_matrix_2"),
    "D1": ("D1", "distCoeffs1", "dist_coeffs_1"),
    "D2": ("D2", "distCoeffs2", "dist_coeffs_2"),
    "size": ("size", "imageSize", "image_size"),
}


def _open_filestorage(path: Path) -> "cv2.FileStorage":
    """A ``cv2.FileStorage`` opened for reading, or ``InputError`` (missing file, parse error)."""
    if not path.is_file():
        raise InputError(f"cannot read stereo calibration {path}: no such file")
    try:
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
    except (cv2.error, SystemError) as exc:  # cv2 parse errors surface as SystemError
        cause = exc.__cause__ or exc.__context__ or exc
        detail = (str(cause).strip().splitlines() or ["parse error"])[-1]
        raise InputError(f"stereo calibration {path} is not a valid OpenCV YAML/XML file: {detail}") from None
    if not fs.isOpened():
        raise InputError(f"stereo calibration {path} is not an OpenCV YAML/XML file")
    return fs


class _Storages:
    """Opened FileStorage files read as one: a key's first non-empty node, in ``_OPENCV_KEYS`` order, then
    file order; ``name`` (the files) starts the error messages."""

    def __init__(self, storages: list, name: str):
        self.storages, self.name = storages, name

    def node(self, key: str):
        for k in _OPENCV_KEYS.get(key, (key,)):
            for fs in self.storages:
                n = fs.getNode(k)
                if not (n.empty() or n.isNone()):
                    return n
        return None

    def mat(self, key: str) -> np.ndarray:
        n = self.node(key)
        if n is None:
            raise InputError(f"stereo calibration {self.name}: missing key {key!r}")
        if n.isSeq():
            return np.asarray([n.at(i).real() for i in range(n.size())], dtype=float)
        try:
            m = n.mat() if n.isMap() else None  # a string or a number where a matrix belongs
        except cv2.error:  # a map that is not an opencv-matrix
            m = None
        if m is None:
            raise InputError(f"stereo calibration {self.name}: {key} is not a matrix")
        return np.asarray(m, dtype=float)


def _image_size(files: _Storages, image_size: Sequence[int] | None) -> tuple[Any, Any]:
    """(width, height): ``image_width``/``image_height``, else a ``size`` node, else ``image_size``."""
    wn, hn = files.node("image_width"), files.node("image_height")
    if wn is not None and hn is not None:
        return wn.real(), hn.real()
    if files.node("size") is not None:
        size = files.mat("size").ravel()
        if size.size != 2:
            raise InputError(f"stereo calibration {files.name}: the image size must be [width, height]")
        w, h = size
        return w, h
    if image_size is not None:
        w, h = image_size
        return w, h
    raise InputError(f"stereo calibration {files.name}: missing key 'image_width'/'image_height' "
                     "(or 'size')")


def read_opencv_rig(paths: Sequence[Path], name: str, image_size: Sequence[int] | None = None
                    ) -> tuple[dict[str, np.ndarray], tuple[Any, Any], str]:
    """The matrices ``K1, D1, K2, D2, R, T`` of the files ``paths`` (read as one; ``name`` names them in errors),
    the image size (w, h; ``image_size`` when the files hold none) and the distortion model (the string
    ``distortion_model``, else from the length of D: 8 rational_polynomial, otherwise plumb_bob)."""
    storages = []
    try:
        for p in paths:
            storages.append(_open_filestorage(p))
        files = _Storages(storages, name)
        mats = {k: files.mat(k) for k in ("K1", "D1", "K2", "D2", "R", "T")}
        size = _image_size(files, image_size)
        model_node = files.node("distortion_model")
        model = model_node.string() if model_node is not None and model_node.isString() else None
    finally:
        for fs in storages:
            fs.release()
    if model is None:
        n = max(mats["D1"].size, mats["D2"].size)
        model = "rational_polynomial" if n == 8 else "plumb_bob"
    return mats, size, model


def write_opencv_rig(calib: "StereoCalibration", path: str | Path) -> None:
    """An OpenCV FileStorage file (YAML or XML by extension) of ``calib`` that ``read_opencv_rig`` reads (plus
    R1, R2, P1, P2 of the rectification)."""
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    if not fs.isOpened():
        raise InputError(f"cannot write stereo calibration {path}")
    try:
        fs.write("image_width", calib.left.width)
        fs.write("image_height", calib.left.height)
        fs.write("distortion_model", calib.left.distortion_model)
        fs.write("K1", calib.left.K)
        fs.write("D1", calib.left.D[None, :])
        fs.write("K2", calib.right.K)
        fs.write("D2", calib.right.D[None, :])
        fs.write("R", calib.R)
        fs.write("T", calib.T.reshape(3, 1))
        fs.write("R1", calib.left.R)
        fs.write("R2", calib.right.R)
        fs.write("P1", calib.left.P)
        fs.write("P2", calib.right.P)
    finally:
        fs.release()
