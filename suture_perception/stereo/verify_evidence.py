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

from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from .depth_fit import across_thread, project_right
from .thread_trace import curve_tangents, unit_normals
from .verify_grasp import grasp_samples, grasp_tolerance, offset_at_grasp, posterior_rms, thread_offsets

if TYPE_CHECKING:
    from ..params import BinarizeConfig, ReconstructionConfig, VerifyConfig


class GraspEvidence(NamedTuple):
    """``grasp_evidence``'s answer."""

    resolution: float       # the grasp_resolution check's value (grasp tolerances)
    centred: bool           # the thread's centres measured the grasp's disparity error
    uncertainty_px: float   # the disparity uncertainty that measurement leaves (``measured_uncertainty``; inf: none)


def grasp_evidence(calib, result, images, uv_left: np.ndarray, binarize: "BinarizeConfig",
                   recon: "ReconstructionConfig", cfg: "VerifyConfig", pale_core: float = 0.0,
                   shallow_px: float = 0.0) -> GraspEvidence:
    """The grasp's depth error from the images' evidence around it (module docstring), in grasp tolerances: the
    root mean square of the disparity error that the thread's centres, measured across the thread in both images
    on either side of the grasp (``thread_offsets``; without those that disagree with the rest,
    ``consistent_offsets``), leave at the grasp (``offset_at_grasp``), with the noise
    model (``posterior_rms``), times ``Z^2 / (f B)``; whether the centres measured it (else the rig's
    resolution alone); the disparity uncertainty (px) that measurement leaves at the grasp
    (``measured_uncertainty``; inf without one).
    ``images``: (left, right); ``uv_left``: the 3D curve's left image."""
    left, points = result.left, np.asarray(result.points, float)
    width = float(left.thread_width)
    samples, t = grasp_samples(calib, points, uv_left, left, float(cfg.grasp_evidence_widths) * width,
                               max(width, 2.0))
    rays = samples / samples[:, 2:3]
    q, J = project_right(calib, rays, samples[:, 2])
    prior = float(recon.disparity_noise_px)
    err, sd, spread = prior, float("inf"), float("inf")  # the rig's resolution alone, no measurement
    if np.all(np.isfinite(q)):
        n_r, g, sine = across_thread(q, J)
        y_r, ok_r = thread_offsets(images[1], q, n_r, result.right_thread.band, float(result.right_thread.width),
                                   binarize, pale_core)
        uv = calib.left.project(samples)
        normals = unit_normals(curve_tangents(uv))
        y_l, ok_l = thread_offsets(images[0], uv, normals, left.band, width, binarize, pale_core)
        y = (y_r - y_l) * np.sign(g)
        ok = consistent_offsets(t / width, sine, y, ok_r & ok_l, float(cfg.grasp_outlier_sigmas),
                                float(cfg.grasp_outlier_share))
        a, sd = offset_at_grasp(t / width, sine, y, ok, prior)
        # a shallow crossing (``grasp_depth_px``); the offset of an across-thread bias of the rig's noise
        bias = prior / max(float(np.sqrt(np.mean(sine[ok] ** 2))), 1e-3) if ok.any() else float("inf")
        err = posterior_rms(a, sd, prior, float(shallow_px), bias)
        spread = measured_uncertainty(t / width, sine, ok, sd, bias, prior)
    resolution = float(calib.depth_error(float(points[-1, 2]), err) / grasp_tolerance(float(result.length), cfg))
    return GraspEvidence(resolution, bool(np.isfinite(sd)), spread)


def measured_uncertainty(t: np.ndarray, sine: np.ndarray, ok: np.ndarray, sd: float, bias_sd: float,
                         prior_px: float) -> float:
    """The disparity uncertainty (px) at the grasp that the thread's centres measured around it leave (at the signed
    arcs ``t``, in widths, and sines ``sine`` of the thread's angle to the epipolar direction; ``ok`` the found
    ones): the largest of the fit's standard error ``sd`` (``offset_at_grasp``: their own scatter), the offset an
    across-thread bias of the rig's noise ``prior_px`` on every centre gives (``bias_sd``: prior over their RMS
    sine) and the standard error of the offset at the grasp were each centre's noise the rig's (the fit's leverage
    on ``t``: ``a + b t`` from centres on one side only is an extrapolation); inf without a measurement. Where the
    thread runs along the epipolar lines at the grasp but crosses them on either side, the grasp's depth is the
    one these centres fix, not the one its own crossing leaves unfixed (``grasp_depth``)."""
    if not np.isfinite(sd):
        return float("inf")
    X = np.column_stack([sine, sine * t])[ok]
    cov = np.linalg.inv(X.T @ X)  # regular: offset_at_grasp fixed the offset (sd finite)
    return float(max(sd, bias_sd, prior_px * np.sqrt(max(float(cov[0, 0]), 0.0))))


# offsets kept at least: the median absolute deviation of fewer is too rough a scale to call one off by
_MIN_KEPT = 8


def consistent_offsets(t: np.ndarray, sine: np.ndarray, y: np.ndarray, ok: np.ndarray, sigmas: float,
                       share: float) -> np.ndarray:
    """``ok`` (the found offsets ``y`` at signed arcs ``t`` and sines ``sine``, as ``offset_at_grasp`` takes them)
    without those the others contradict: one at a time, the offset farthest from the fit ``y = sine (a + b t)``
    (``_studentized`` residuals), while that is more than ``sigmas`` robust standard deviations of them
    all (1.4826 times their median absolute deviation), at most ``share`` of the offsets and while ``_MIN_KEPT``
    are left (0 ``sigmas``: none left out); not the grasp's own offset (``t`` within half a width: it measures
    the grasp itself), nor one whose neighbour (the next sample either side) is off the fit without it too or
    left out already. One bad centre (a glint, a speck on the thread) would otherwise set the fit's
    scatter, so its standard error, and with the leverage of a high sine pull ``a`` itself: the measurement's
    resolution is the evidence's, not that sample's. A run of neighbours off the rest is no such sample but what
    the images say of the depth there (a grasp off over a stretch): it stays."""
    keep = np.asarray(ok, bool).copy()
    for _ in range(int(share * keep.sum()) if sigmas > 0 else 0):
        d = _studentized(t, sine, y, keep)
        if d is None:
            break
        idx = np.flatnonzero(keep)
        worst = idx[int(np.argmax(np.abs(d)))]
        if len(idx) <= _MIN_KEPT or abs(t[worst]) < 0.5 or \
                np.abs(d).max() <= sigmas * _robust_sd(d):
            break
        keep[worst] = False
        after = _studentized(t, sine, y, keep)
        off = ok & ~keep  # left out already (``worst`` too), or off the fit without ``worst``
        if after is not None:
            off[keep] = np.abs(after) > sigmas * _robust_sd(after)
        if after is None or off[max(worst - 1, 0):worst + 2].sum() > 1:  # a run: the depth there
            keep[worst] = True
            break
    return keep


def _robust_sd(v: np.ndarray) -> float:
    """1.4826 times the median absolute deviation of ``v``: its standard deviation, were it normal."""
    return 1.4826 * float(np.median(np.abs(v - np.median(v))))


def _studentized(t: np.ndarray, sine: np.ndarray, y: np.ndarray, keep: np.ndarray) -> np.ndarray | None:
    """Each kept offset's residual from the fit ``y = sine (a + b t)`` (``offset_at_grasp``'s) of the kept ones
    over the square root of one less its leverage (studentized: of equal spread for every sample, one of high
    leverage that pulls the fit to itself included); None with fewer than 5 or sines that leave ``a`` unfixed."""
    X = np.column_stack([sine, sine * t])[keep]
    A = X.T @ X
    if len(X) < 5 or np.linalg.det(A) <= 1e-12 * max(float(np.trace(A)) ** 2, 1e-300):
        return None
    cov = np.linalg.inv(A)
    h = np.einsum("ij,jk,ik->i", X, cov, X)
    return (y[keep] - X @ (cov @ (X.T @ y[keep]))) / np.sqrt(np.maximum(1.0 - h, 1e-12))
