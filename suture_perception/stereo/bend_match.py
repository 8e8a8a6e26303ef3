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

"""Optional key points: those inserted at tight bends of the left thread (``keypoints.bend_widths``,
``left.bends``), matched without letting a doubtful match move the 3D curve.

The walk's own key points are matched by one chain without the inserted ones (``ipdic.match_ipdic`` of them
alone: exactly as with ``bend_widths`` 0, so a bad match at a bend's apex cannot lead the chain onto the
bend's other strand). Each inserted point then gets the depth interpolated in left arc length between its
matched walk neighbours and the right point that depth gives; it takes the centreline crossing of its
epipolar line nearest to that point, refined to subpixel like the others, only when that match is
*consistent*: the line meets the left thread steeply on both sides of the point (the chords to its
neighbouring key points, sine at least ``reconstruction.depth_fit_min_sine``, as the depth fit's and the
past-grasp measurements: at a bend's apex the line often runs along one strand); no other crossing of the
line lies within the snap radius (``snap_radius_widths`` widths) of the interpolated point (at an apex the
line may cross both strands); and the match lies within that radius (not a depth outlier against its
neighbours). Otherwise the point keeps the interpolated depth (``MatchStep.depth``): it still shapes the
curve in the image, not its depth. Without inserted points this is ``match_ipdic``.
"""
from __future__ import annotations

import numpy as np

from ..geometry.camera import distort
from ..geometry.calibration import StereoCalibration
from .depth_fill import _centreline_on_lines, _interpolated_right, crossing_sine
from . import ipdic
from .ipdic import KeypointMatch
from .ipdic_steps import MatchConfigs, MatchStep, StepKind
from .right_tip import RightThread

__all__ = ["match_with_optional"]


def match_with_optional(calib: StereoCalibration, keypoints_left: np.ndarray, optional: np.ndarray | None,
                        thread: RightThread, cfg: MatchConfigs, geometry=None, left=None) -> KeypointMatch:
    """``match_ipdic`` of ``keypoints_left`` (tip first, grasp last) where the rows ``optional`` (bool, G;
    never the tip or the grasp) keep their match only when it is consistent (module docstring)."""
    kl = np.asarray(keypoints_left, dtype=float)
    opt = np.zeros(len(kl), bool) if optional is None else np.array(optional, bool)
    opt[[0, -1]] = False  # the tip and the grasp are never optional
    if not opt.any():
        return ipdic.match_ipdic(calib, kl, thread, cfg, geometry, left=left)
    m = _walk_only(calib, kl, opt, thread, cfg, geometry, left)
    ks = np.flatnonzero(opt)
    interp, crossings, steep = _around(calib, kl, m.keypoints, opt, thread, cfg)
    near = np.array([c[np.argmin(np.linalg.norm(c - p, axis=1))] if len(c) else p for c, p in zip(crossings, interp)])
    refined = _subpixel(calib, kl, m.keypoints, near, ks, thread, cfg)
    kept = _consistent(calib, refined, interp, crossings, steep, thread, cfg)
    m.keypoints[ks] = np.where(kept[:, None], refined, distort(calib.right, interp))
    m.predicted[ks] = distort(calib.right, interp)
    for k, good in zip(ks, kept):
        m.steps[k] = MatchStep(StepKind.EPIPOLAR, depth=not good)
    return m


def _walk_only(calib, kl, opt, thread, cfg, geometry, left) -> KeypointMatch:
    """The walk's key points matched on their own, spread over all G rows (NaN and a START step on the
    optional ones until they are matched)."""
    walk = np.flatnonzero(~opt)
    m = ipdic.match_ipdic(calib, kl[walk], thread, cfg, geometry, left=left)
    out = np.full((len(kl), 2), np.nan)
    pred = np.full((len(kl), 2), np.nan)
    out[walk], pred[walk] = m.keypoints, m.predicted
    steps = [MatchStep(StepKind.START)] * len(kl)
    for i, k in enumerate(walk):
        steps[k] = m.steps[i]
    return KeypointMatch(out, pred, steps)


def _around(calib: StereoCalibration, kl: np.ndarray, kr: np.ndarray, opt: np.ndarray, thread: RightThread,
            cfg: MatchConfigs) -> tuple[np.ndarray, list, np.ndarray]:
    """For each optional row, given the right points ``kr`` (original pixels) of the walk's key points: the
    right point (undistorted) its depth interpolated in left arc length between them gives, the centreline
    crossings of its epipolar line (undistorted) and whether the line meets the left thread steeply enough."""
    kl_u = calib.left.undistort(kl)
    good = ~opt & np.all(np.isfinite(kr), axis=1)
    kr_u = np.full_like(kl_u, np.nan)
    kr_u[good] = calib.right.undistort(kr[good])
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(kl_u, axis=0), axis=1))])
    ks = np.flatnonzero(opt)
    interp = _interpolated_right(calib, kl_u, kr_u, good, ks, arc, None)
    outline = thread.cache.setdefault(id(calib), {}).get("outline")
    lines = calib.epipolar_lines_undistorted(kl_u[ks])
    crossings = ([np.zeros((0, 2))] * len(ks) if outline is None else
                 outline.chords_of_lines(lines, cfg.ipdic.max_chord_widths * float(thread.width), calib.epipole_right))
    before, after = kl_u[ks] - kl_u[np.maximum(ks - 1, 0)], kl_u[np.minimum(ks + 1, len(kl) - 1)] - kl_u[ks]
    sine = np.minimum(crossing_sine(calib, kl_u[ks], before), crossing_sine(calib, kl_u[ks], after))
    return interp, crossings, sine >= float(cfg.reconstruction.depth_fit_min_sine)


def _consistent(calib: StereoCalibration, right: np.ndarray, interp: np.ndarray, crossings: list, steep: np.ndarray,
                thread: RightThread, cfg: MatchConfigs) -> np.ndarray:
    """Whether each optional row's right point ``right`` (original pixels) is a consistent match: its line
    steep enough, one crossing of it within the snap radius of the interpolated point ``interp``
    (undistorted), and ``right`` that close to it too."""
    snap = float(cfg.ipdic.snap_radius_widths) * float(thread.width)
    dev = np.linalg.norm(calib.right.undistort(np.asarray(right, float)) - interp, axis=1)
    unique = np.array([int(np.sum(np.linalg.norm(c - p, axis=1) <= snap)) == 1 if len(c) else False
                       for c, p in zip(crossings, interp)])
    return steep & unique & (dev <= snap)


def _subpixel(calib, kl, kr, near_u, ks, thread, cfg: MatchConfigs) -> np.ndarray:
    """The crossings ``near_u`` (undistorted) of the rows ``ks`` refined to subpixel (original pixels), the
    right thread's direction there from the walk neighbours' right points ``kr``."""
    good = np.all(np.isfinite(kr), axis=1)
    good[ks] = False
    prev, nxt = _neighbours(good, ks)
    tang = calib.right.undistort(kr[nxt]) - calib.right.undistort(kr[prev])
    lines = calib.epipolar_lines_undistorted(calib.left.undistort(kl[ks]))
    return _centreline_on_lines(calib, near_u, lines, thread, tang, cfg.ipdic.subpixel_min_sine,
                                cfg.ipdic.pale_core_widths)


def _neighbours(good: np.ndarray, ks: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each row ``ks``, the nearest ``good`` rows before and after it (the row itself's end when none)."""
    valid = np.flatnonzero(good)
    pos = np.searchsorted(valid, ks)
    return valid[np.clip(pos - 1, 0, len(valid) - 1)], valid[np.clip(pos, 0, len(valid) - 1)]
