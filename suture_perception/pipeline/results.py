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

"""The result types of ``detect``: ``LeftDetection`` and ``DetectionResult`` (with its JSON); a pass's
``PassResult`` and its ``Outcome``."""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np

from ..errors import NotFoundError
from ..left.binarize import Band
from ..geometry.pose import Pose


@dataclass
class LeftDetection:
    """Result of the left-image half (CCIC + key points), original left pixels."""

    tip: np.ndarray                 # (2,) centreline end point (not the contour's sharpest pixel)
    grasp: np.ndarray               # (2,) refined grasp point on the centreline (Alg. 3)
    keypoints: np.ndarray           # (G, 2) W_1..W_G, tip first, grasp last
    keypoints_extra: np.ndarray     # (M, 2) second set for a self-intersecting thread (Fig. 14), may be empty
    contour: np.ndarray             # (E, 2) closed contour P^S_{1,E}, ordered, starting at the contour tip
    tip_index: int                  # index of the contour tip in ``contour``
    roi: tuple[int, int, int, int]  # (x0, y0, x1, y1) of the CCIC RoI
    thread_width: float             # estimated thread width (px)
    tip_contour: np.ndarray | None = None  # (2,) the contour's sharpest point (Eq. 5), before the centreline offset
    holes: list = field(default_factory=list)  # closed outlines inside the thread's outline (loops)
    band: Band | None = None        # the binarised band the contour was found in
    self_crossing: bool = False     # the thread outline encloses a loop (Fig. 14)
    grasp_edges: tuple | None = None  # outline indices of the grasp's Alg. 3 edge points (P_j, P_k or None)
    keypoints_inserted: np.ndarray | None = None  # (G,) bool: inserted at a tight bend (optional in the matching)
    tip_faint: bool = False  # the tip was taken off faint fibres running on from it (``faint_end``)


@dataclass
class DetectionResult:
    """Everything ``detect`` computes. 2D in original pixels, 3D in metres, left optical frame."""

    left: LeftDetection
    tip_right: np.ndarray | None = None        # (2,)
    grasp_right: np.ndarray | None = None      # (2,)
    keypoints_right: np.ndarray | None = None  # (G, 2), pairs with left.keypoints
    points: np.ndarray | None = None           # (N, 3) smoothed 3D curve, tip to grasp
    length: float | None = None                # metres along the curve, tip to grasp
    tip_pose: Pose | None = None
    grasp_pose: Pose | None = None
    reprojection_error: float | None = None    # px, mean over key point pairs
    keypoints_extra_right: np.ndarray | None = None  # (M, 2) pairs with left.keypoints_extra (self-crossing)
    points_extra: np.ndarray | None = None     # (K, 3) triangulated matched pairs of the second set, in order
    right_thread: Any = None                   # ipdic.RightThread: right contour, epipolar curve, Eq. 9 score
    reconstruction: Any = None                 # reconstruction.Reconstruction (raw points, path orientations)
    timing: dict[str, float] = field(default_factory=dict)  # "<stage>_s" -> seconds, plus "total_s"
    working_scale: int = 1                     # the images were reduced by this factor (``working_scale``)
    # share of the key points whose right point (hence depth) IPdIC interpolated along the thread, where
    # it runs along the epipolar lines: no stereo measurement there, the length tends to come out short
    depth_interpolated: float | None = None
    depth_filled: np.ndarray | None = None     # (G,) bool: that key point's depth was interpolated
    # where the depth is unmeasured the length may be longer (a dip smoothed over): length_range.LengthRange
    length_range: Any = None
    verdict: Any = None  # verify.Verdict: the self-check of a stereo result (confidence, checks), else None

    def to_json(self) -> dict:
        """The CLI's JSON shape (stable across issues): see README, "Offline CLI"."""
        out: dict = {
            "ok": True,
            "tip_left": self.left.tip.tolist(),
            "grasp_left": self.left.grasp.tolist(),
            "keypoints_left": np.asarray(self.left.keypoints).tolist(),
            "keypoints_extra_left": np.asarray(self.left.keypoints_extra).reshape(-1, 2).tolist(),
        }
        if self.tip_right is not None:
            out.update(
                tip_right=self.tip_right.tolist(),
                grasp_right=self.grasp_right.tolist(),
                keypoints_right=[p.tolist() if np.all(np.isfinite(p)) else None  # unmatched -> null
                                 for p in np.asarray(self.keypoints_right, dtype=float)],
                points=np.asarray(self.points).tolist(),
                length=float(self.length),
                grasp_pose=self.grasp_pose.to_json(),
                tip_pose=self.tip_pose.to_json(),
                reprojection_error=float(self.reprojection_error),
                keypoints_extra_right=[p.tolist() if np.all(np.isfinite(p)) else None
                                       for p in np.asarray(self.keypoints_extra_right, dtype=float).reshape(-1, 2)],
                points_extra=np.asarray(self.points_extra, dtype=float).reshape(-1, 3).tolist(),
                depth_interpolated=None if self.depth_interpolated is None else float(self.depth_interpolated),
            )
            if self.length_range is not None:
                out.update(self.length_range.to_json())
        if self.verdict is not None:
            out.update(confidence=round(float(self.verdict.confidence), 4), checks=self.verdict.to_json())
            if self.verdict.failed:
                out.update(ok=False, error=self.verdict.reason())
        out["working_scale"] = int(self.working_scale)
        out["timing"] = dict(self.timing)
        return out


class Outcome(Enum):
    """How a pass of ``detect`` ended (``pipeline.passes``)."""

    FOUND = "found"                  # the thread, its grasp a foot of the grasp click
    NO_FOOT = "no foot"              # the thread, but its grasp is no foot of the grasp click (the click points at
    #                                  the end found as the tip)
    MISSED_GRASP = "missed grasp"    # tip candidates, none of whose outlines reaches the grasp click
    NEARER_THREAD = "nearer thread"  # a thread nearer the grasp click that the tip's outline does not reach
    NOT_FOUND = "not found"          # no thread


@dataclass(frozen=True)
class PassResult:
    """One pass's result: ``found`` (a ``LeftDetection`` of a left pass, a ``DetectionResult`` of a detection
    pass) for FOUND and NO_FOOT; else ``error``, what ``detect`` raises when this result stands, and for
    MISSED_GRASP and NEARER_THREAD the (centreline tip, width) of the outlines that missed (``pieces``)."""

    outcome: Outcome
    found: Any = None
    error: NotFoundError | None = None
    pieces: tuple = ()

    @property
    def missed(self) -> bool:
        """Tip outlines were found but none reaches the grasp click (the rescue pass bridges from them)."""
        return self.outcome in (Outcome.MISSED_GRASP, Outcome.NEARER_THREAD)
