"""The single entry point of the pure core: ``detect(...)`` and its result dataclass.

Pipeline (paper section in brackets):
  left:  binarize -> three-layer contour [II-A] -> CCIC [II-B, Alg. 2] -> centreline tip
         -> key points [III-A, Alg. 3/4, stop criteria]
  right: tip search along the epipolar line [III-B, Eq. 8-9] -> IPdIC iteration
         [III-C, Eq. 10-13, Updates 1-2]
  3D:    triangulation, smoothing, length, grasp pose [III-C end]

No rclpy here: the node, the CLI and the benchmarks all call ``detect``.
Raises ``InputError`` (bad input) or ``NotFoundError`` (no thread near the clicks).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .reconstruction import Pose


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
    timing: dict[str, float] = field(default_factory=dict)  # "<stage>_s" -> seconds, plus "total_s"

    def to_json(self) -> dict:
        """The CLI's JSON shape (stable across issues): see README, "Offline CLI"."""
        out: dict = {
            "ok": True,
            "tip_left": self.left.tip.tolist(),
            "grasp_left": self.left.grasp.tolist(),
            "keypoints_left": np.asarray(self.left.keypoints).tolist(),
        }
        if self.tip_right is not None:
            out.update(
                tip_right=self.tip_right.tolist(),
                grasp_right=self.grasp_right.tolist(),
                keypoints_right=np.asarray(self.keypoints_right).tolist(),
                points=np.asarray(self.points).tolist(),
                length=float(self.length),
                grasp_pose=self.grasp_pose.to_json(),
                tip_pose=self.tip_pose.to_json(),
                reprojection_error=float(self.reprojection_error),
            )
        out["timing"] = dict(self.timing)
        return out
