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

"""The images' own measurement of the grasp's depth (``verify``'s ``grasp_resolution``, module docstring of
``verify``): the thread's centres across the projected curve in both images on either side of the grasp."""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .depth_fit import across_thread, project_right
from .thread_trace import curve_tangents, unit_normals
from .verify_grasp import grasp_samples, grasp_tolerance, offset_at_grasp, posterior_rms, thread_offsets

if TYPE_CHECKING:
    from ..params import BinarizeConfig, ReconstructionConfig, VerifyConfig


def grasp_evidence(calib, result, images, uv_left: np.ndarray, binarize: "BinarizeConfig",
                   recon: "ReconstructionConfig", cfg: "VerifyConfig", pale_core: float = 0.0,
                   shallow_px: float = 0.0) -> tuple[float, bool]:
    """The grasp's depth error from the images' evidence around it (module docstring), in grasp tolerances: the
    root mean square of the disparity error that the thread's centres, measured across the thread in both images
    on either side of the grasp (``thread_offsets``), leave at the grasp (``offset_at_grasp``), with the noise
    model (``posterior_rms``), times ``Z^2 / (f B)``; and whether the centres measured it (else the rig's
    resolution alone). ``images``: (left, right); ``uv_left``: the 3D curve's left image."""
    left, points = result.left, np.asarray(result.points, float)
    width = float(left.thread_width)
    samples, t = grasp_samples(calib, points, uv_left, left, float(cfg.grasp_evidence_widths) * width,
                               max(width, 2.0))
    rays = samples / samples[:, 2:3]
    q, J = project_right(calib, rays, samples[:, 2])
    prior = float(recon.disparity_noise_px)
    err, sd = prior, float("inf")  # the rig's resolution alone, without a measurement
    if np.all(np.isfinite(q)):
        n_r, g, sine = across_thread(q, J)
        y_r, ok_r = thread_offsets(images[1], q, n_r, result.right_thread.band, float(result.right_thread.width),
                                   binarize, pale_core)
        uv = calib.left.project(samples)
        normals = unit_normals(curve_tangents(uv))
        y_l, ok_l = thread_offsets(images[0], uv, normals, left.band, width, binarize, pale_core)
        ok = ok_r & ok_l
        a, sd = offset_at_grasp(t / width, sine, (y_r - y_l) * np.sign(g), ok, prior)
        # a shallow crossing (``grasp_depth_px``); the offset of an across-thread bias of the rig's noise
        bias = prior / max(float(np.sqrt(np.mean(sine[ok] ** 2))), 1e-3) if ok.any() else float("inf")
        err = posterior_rms(a, sd, prior, float(shallow_px), bias)
    return (float(calib.depth_error(float(points[-1, 2]), err) / grasp_tolerance(float(result.length), cfg)),
            bool(np.isfinite(sd)))
