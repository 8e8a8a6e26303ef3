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

"""One detection of an ``Operator`` job, run as the node runs it (``detect_job``): the job's search regions
(``job_params``), the tracked result cut at the clicked arc and checked again, the retry across a hidden stretch.
Pure (no rclpy)."""
from __future__ import annotations

import contextlib

from ..errors import NotFoundError
from .operator import Job, Operator
from .track_depth import filtered_grasp, tracked_check
from .tracking import curve_deviation, keep_arc, length_filtered


def job_params(job: Job, params):
    """``params`` with the job's search regions (``ccic.roi_size``, ``ccic.retry_roi_size``)."""
    if job.roi_sizes is None:
        return params
    first, retry = job.roi_sizes
    if (first, retry) == (params.ccic.roi_size, params.ccic.retry_roi_size):
        return params
    return params.replace(ccic__roi_size=first, ccic__retry_roi_size=max(retry, first))


def _patch_refused(result) -> bool:
    """``result``'s self-check failed its grasp patch (among others)."""
    failed = getattr(result.verdict, "failed", None)
    return isinstance(failed, list) and "grasp_patch" in failed


def _attempt(operator: Operator, job: Job, detector, params, to_optical, lock, bridge_widths=None):
    """One detection of ``job`` with ``params`` (``detect_job``); ``bridge_widths``: a tracking result that
    keeps to the previous frame's curve (``curve_deviation`` within ``node.track_prior_tolerance_m``) is
    verified with hidden runs up to that many widths left out."""
    from ..geometry.rectified import to_optical_frame
    from ..stereo.verify import LowConfidenceError, verify
    frame = job.frame
    result = detector(frame.left, job.tip, job.grasp, params, right=frame.right, calib=frame.calib,
                      prior=job.prior)
    if result.points is None or result.length is None:
        raise NotFoundError("no 3D reconstruction (stereo stage returned nothing)")
    with lock:
        arc, depth_prior = operator.tracked_arc(job), operator.depth_prior(job)
    depth, check, measured = None, params, None
    if arc is not None:
        cut = keep_arc(result, arc, smooth_m=params.node.track_arc_smooth_m, calib=frame.calib)
        if params.node.track_depth_noise_m > 0:
            cut, depth = filtered_grasp(cut, (frame.left, frame.right), frame.calib, params, depth_prior)
            check = tracked_check(params)
        measured = float(cut.length)
        with lock:
            length = operator.tracked_length(job, measured)
        cut = length_filtered(cut, length, params.node.track_arc_smooth_m, frame.calib, params.reconstruction.pose_z)
        if result.verdict is not None and (cut is not result or check is not params and _patch_refused(result)):
            cut.verdict = verify(cut, frame.left, frame.right, frame.calib, check)
        result = cut
    raw = result
    if to_optical is not None:  # rectified input: 3D back into the left optical frame
        result = to_optical_frame(result, to_optical)
    if bridge_widths is not None and result.verdict is not None and result.verdict.failed \
            and curve_deviation(result, job.prior) <= params.node.track_prior_tolerance_m:
        hidden = verify(raw, frame.left, frame.right, frame.calib, check, bridge_widths=bridge_widths)
        result.verdict = hidden if hidden is not None else result.verdict
    with lock:
        result = operator.accept(job, result, depth, measured)
    verdict = getattr(result, "verdict", None)
    if verdict is not None and verdict.failed:
        raise LowConfidenceError(result)
    return result


def detect_job(operator: Operator, job: Job, detector, params, to_optical=None, lock=None):
    """Run ``job``: ``detector`` (``detect.detect``'s signature) on its frame with its seeds and search
    regions; a tracking result cut at the tracked grasp (``keep_arc``), its grasp's depth filtered over the frames
    (``track_depth.filtered_grasp``, with ``node.track_depth_noise_m`` > 0) and checked again there
    (``verify.verify``: the self-check is of what is published); the 3D result turned into the left
    optical frame (``to_optical``: rectified input); checked against the last one (``Operator.accept``).
    A tracking frame that fails so runs once more across a stretch hidden by an instrument (gap bridging
    and the self-check's unseen runs up to ``node.track_hidden_widths`` widths), verified only where its
    3D curve keeps to the previous frame's (``curve_deviation``): that frame saw the hidden stretch.
    ``lock`` guards the operator's state when given. Returns the result to publish; NotFoundError
    (``LowConfidenceError`` for a failed self-check; the first attempt's) or InputError otherwise.
    ``operator.succeeded`` / ``failed`` is the caller's next step."""
    lock = lock if lock is not None else contextlib.nullcontext()
    run_params = job_params(job, params)
    try:
        return _attempt(operator, job, detector, run_params, to_optical, lock)
    except NotFoundError as first:
        hidden = params.node.track_hidden_widths
        if job.prior is None or hidden <= params.keypoints.bridge_widths:
            raise
        wide = run_params.replace(keypoints__bridge_widths=hidden)
        try:
            return _attempt(operator, job, detector, wide, to_optical, lock, hidden)
        except NotFoundError:
            raise first from None
