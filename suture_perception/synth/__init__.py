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

"""Synthetic stereo scenes of a suture thread with exact ground truth (test and benchmark data).

``SCENARIOS`` (paper Section IV conditions), ``generate_scene(scenario, seed) -> Scene``,
``generate_sequence(scenario, seed, n_frames, motion)``, ``load_scene(dir)``,
``grasp_truth(truth)`` (the centreline point the grasp click designates), ``enlarged_scene(scene, f)``
(the scene at ``f`` times the resolution), ``scaled_world(scene, f)`` (the same images from a rig
``f`` times as large). Modules: ``rig``
(cameras, plane, lamp), ``curves`` (thread shapes), ``texture`` (backgrounds), ``render``
(both views), ``scenarios``, ``scene`` (assembly, truth, clicks, I/O), ``cli``.
"""
from .scenarios import SCENARIOS, ScenarioSpec
from .scene import (Scene, designated_grasp, enlarged_scene, generate_scene, generate_sequence, grasp_truth, load_scene,
                    scaled_world)

__all__ = ["SCENARIOS", "ScenarioSpec", "Scene", "designated_grasp", "enlarged_scene", "generate_scene",
           "generate_sequence",
           "grasp_truth", "load_scene", "scaled_world"]
