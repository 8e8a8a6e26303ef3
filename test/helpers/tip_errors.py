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

"""How far a generated scene's published tips and length are from its truth, for the frayed-tip tests."""
from __future__ import annotations

import numpy as np


def tip_errors(scene, params) -> tuple[float, float, float]:
    """(left tip px, right tip px, relative length error) of ``detect`` on ``scene`` with its own clicks."""
    from suture_perception.pipeline.detect import detect
    from suture_perception.synth import grasp_truth

    tr = scene.truth
    res = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right, calib=scene.calib)
    left = float(np.linalg.norm(res.left.tip - tr["tip_left"]))
    right = float(np.linalg.norm(res.tip_right - tr["tip_right"]))
    return left, right, abs(res.length / grasp_truth(tr)["length"] - 1.0)
