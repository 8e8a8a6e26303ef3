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

"""``StereoGeometry``: the virtual points and pinhole models built once per calibration."""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..geometry.calibration import CalibrationCache, StereoCalibration
from ..errors import InputError
from ..params import IpdicConfig
from .virtual_points import VirtualPoints, working_volume


@dataclass
class StereoGeometry:
    """Per-calibration data of the matcher: the virtual points V^C and their undistorted pixels
    (all of V^C, or the part ``vp.box`` of it: ``stereo_geometry``), and the working volume
    ``depth_range`` that the right-tip search walks first (``search_stages``)."""

    calib: StereoCalibration
    vp: VirtualPoints
    vp_left_u: np.ndarray
    depth_range: tuple[float, float]

    rays: np.ndarray = field(init=False, repr=False)  # (N, 3) left viewing rays with z = 1

    def __post_init__(self) -> None:
        self.rays = self.vp.X / self.vp.X[:, 2:]

    @cached_property
    def vp_right_u(self) -> np.ndarray:
        """Undistorted right pixels of the virtual points, made on first use (only
        ``triangle_plane: virtual`` takes them as they are)."""
        return _pinhole(self.calib.right.K, self.calib.to_right(self.vp.X))

    @classmethod
    def build(cls, calib: StereoCalibration, ipdic: IpdicConfig, box: tuple[float, float, float, float] | None = None
              ) -> "StereoGeometry":
        """V^C from the calibration (``virtual_points``; only the part around the left ``box``
        if given); its undistorted pixels are the pinhole projections (Eq. 10 without distortion)
        of the points, in closed form. The k-d tree of Update 1's neighbour queries (left pixels
        for ``triangle_plane: anchor``, else 3D) is built here too: it belongs to the calibration,
        not to a frame."""
        vp = VirtualPoints.from_params(calib, ipdic, box)
        _ = vp.tree if ipdic.triangle_plane == "anchor" else vp.tree_3d
        return cls(calib, vp, _pinhole(calib.left.K, vp.X), working_volume(calib, ipdic))

    def search_stages(self):
        """The depth ranges of the right-tip search, stage by stage (a generator: each stage is
        made only when the one before found nothing): the working volume, then the rest of the
        depths at which the views overlap (``StereoCalibration.depth_range``, made once per
        calibration). The paper walks the whole epipolar line; the working volume first saves the
        windows beyond it, and a rig of another size still finds its thread."""
        lo, hi = self.depth_range
        yield ((lo, hi),)
        try:
            near, far = self.calib.depth_range()
        except InputError:  # the views do not overlap at the sampled rays: nothing more to search
            return
        rest = tuple(r for r in ((near, min(lo, far)), (max(hi, near), far)) if r[1] > r[0])
        if rest:
            yield rest


def _pinhole(K: np.ndarray, X: np.ndarray) -> np.ndarray:
    """Undistorted pixels ``(N, 2)`` of camera-frame points ``X`` ``(N, 3)`` (Eq. 10)."""
    x = X @ K.T
    return np.column_stack([x[:, 0] / x[:, 2], x[:, 1] / x[:, 2]])


_GEOMETRY_CACHE = CalibrationCache()


def stereo_geometry(calib: StereoCalibration, ipdic: IpdicConfig, near: np.ndarray | None = None) -> StereoGeometry:
    """``StereoGeometry`` for ``calib``, built once per calibration object and vp_* values.

    ``near`` (M, 2), the left key points of a frame: while no full geometry of the calibration
    exists and ``triangle_plane`` is ``anchor`` (Update 1 then only needs the ``triangle_k``
    nearest virtual points of each key point in the left image), a first call builds V^C only
    around them (a margin of ``vp_grid_step_px * sqrt(triangle_k / vp_depth_layers)``, ~1.8 times
    the radius holding ``triangle_k`` points at the grid's density): a one-pair process such as
    the CLI saves most of the build. That part serves a frame only if it gives each of its key
    points the same neighbours as the full set (``VirtualPoints.covers``); otherwise, and for any
    call without ``near``, the full geometry is built, kept and used from then on.
    """
    key = tuple(sorted((k, v) for k, v in ipdic.items() if k.startswith("vp_")))
    built = _GEOMETRY_CACHE.get(calib, key, dict)  # "full" and/or "part" of this calibration
    if "full" not in built and near is not None and len(near) and ipdic.triangle_plane == "anchor":
        near = np.asarray(near, dtype=float).reshape(-1, 2)
        if "part" not in built:
            margin = ipdic.vp_grid_step_px * np.sqrt(ipdic.triangle_k / ipdic.vp_depth_layers)
            (u0, v0), (u1, v1) = near.min(axis=0) - margin, near.max(axis=0) + margin
            try:
                built["part"] = StereoGeometry.build(calib, ipdic, (u0, v0, u1, v1))
            except InputError:  # fewer than 3 points around them: the full set decides
                built["part"] = None
        if built["part"] is not None and built["part"].vp.covers(near, ipdic.triangle_k):
            return built["part"]
    if "full" not in built:
        built["full"] = StereoGeometry.build(calib, ipdic)
        built.pop("part", None)
    return built["full"]
