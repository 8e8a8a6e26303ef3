"""3D reconstruction: triangulated key point pairs -> smooth curve, length, poses."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Pose:
    """Position (metres) and orientation quaternion (x, y, z, w) in the left optical frame."""

    position: np.ndarray     # (3,)
    orientation: np.ndarray  # (4,) x, y, z, w

    def to_json(self) -> dict:
        return {"position": self.position.tolist(), "orientation": self.orientation.tolist()}
