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

"""``Pose``: a position and orientation quaternion in the left optical frame."""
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
