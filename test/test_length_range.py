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

"""The length uncertainty where the depth is unmeasured (``stereo.length_range``): a dip of the thread where it
runs near the epipolar lines, its depth interpolated as IPdIC does there, comes out short and the uncertainty
covers the loss; the same thread crossing the lines has every depth measured and no uncertainty, unless the
smoothing overrode a measured dip one key point sees (counted as long as the outlier test only doubts it) or two
neighbouring key points see alike (counted however far the outlier test set them aside)."""
import numpy as np
import pytest

from suture_perception.params import load_params
from suture_perception.stereo.length_range import LengthRange, length_range
from suture_perception.stereo.reconstruction import key_sines, reconstruct

from test_calibration import make_rig

PARAMS = load_params()


def _thread(direction, dip_m: float) -> np.ndarray:
    """A straight 24 mm thread at 0.2 m along ``direction`` (x, y) with a smooth 3 mm wide dip ``dip_m``
    towards the scene in its middle (dense 3D samples)."""
    s = np.linspace(0.0, 0.024, 2401)
    d = np.asarray(direction, float) / np.linalg.norm(direction)
    z = 0.2 + dip_m * np.exp(-0.5 * ((s - 0.012) / 0.0015) ** 2)
    return np.column_stack([-0.012 * d[0] + s * d[0], -0.012 * d[1] + s * d[1], z])


def _published(direction, dip_m: float, rec=PARAMS.reconstruction):
    """(true length, published length, ``LengthRange``, key point sines): key points every 24 px of the left
    thread; those within 17 deg of their epipolar lines (the ends kept) get the depth interpolated between
    their measured neighbours (IPdIC's fill there: a depth change hardly moves the right image across)."""
    rig = make_rig()
    X = _thread(direction, dip_m)
    ul, _ = rig.project(X)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ul, axis=0), axis=1))])
    k = np.append(np.searchsorted(arc, np.arange(0.0, arc[-1] - 12.0, 24.0)), len(ul) - 1)
    sine = key_sines(rig, ul[k])
    filled = sine < 0.3
    filled[[0, -1]] = False
    keys = X[k].copy()
    measured = np.flatnonzero(~filled)
    keys[:, 2] = np.interp(k, k[measured], X[k[measured], 2])  # the depth of 3D continuity
    keys[:, :2] = keys[:, :2] * (keys[:, 2] / X[k, 2])[:, None]  # on the same left rays
    rec0 = reconstruct(rig, ul[k], rig.project(keys)[1], rec)
    true_length = float(np.linalg.norm(np.diff(X, axis=0), axis=1).sum())
    return true_length, rec0.length, length_range(rig, rec0.points, ul[k], filled, rec), sine


ALONG = (1.0, 0.03)  # about 4.5 deg off the epipolar lines of ``make_rig``


def test_a_dip_along_the_epipolar_lines_is_uncertain_and_covered():
    """Near the epipolar lines a 2.5 mm dip moves the right thread across itself by less than twice the centre's
    error (``across_noise_px``: what ``interval_depth`` takes as agreeing): it is interpolated over and the
    length is short by more than 5 %; the uncertainty says so, by at least the loss, and not by more than a
    45 deg zig-zag over the whole stretch could add."""
    rig = make_rig()
    true_length, length, got, sine = _published(ALONG, 0.0025)
    across = float(sine.max()) * 0.0025 / rig.depth_error(0.2, 1.0)
    assert across < 2.0 * PARAMS.reconstruction.across_noise_px
    assert length < 0.95 * true_length
    assert got.stretches == 1 and got.unmeasured_m > 0.5 * length
    assert length + got.uncertainty_m >= true_length
    assert got.uncertainty_m <= (np.sqrt(2.0) - 1.0) * got.unmeasured_m + 1e-9


def test_a_flat_thread_along_the_lines_has_the_same_uncertainty():
    """The images cannot tell the dip: a flat thread in the same place gets the same uncertainty (it is the
    images' resolution, not a detection of a dip), its length right."""
    true_length, length, got, _ = _published(ALONG, 0.0)
    _, _, dipped, _ = _published(ALONG, 0.0025)
    assert abs(length - true_length) < 0.01 * true_length
    assert got.uncertainty_m == pytest.approx(dipped.uncertainty_m, rel=0.1)


def test_a_thread_crossing_the_lines_is_measured():
    """Crossing the epipolar lines every key point measures the dip: no stretch, no uncertainty; off with
    ``unmeasured_max_slope`` 0."""
    true_length, length, got, sine = _published((0.3, 1.0), 0.002)
    assert np.all(sine > 0.3)
    assert got == LengthRange() and abs(length - true_length) < 0.05 * true_length
    off = PARAMS.replace(reconstruction__unmeasured_max_slope=0.0).reconstruction
    assert _published(ALONG, 0.0025, off)[2] == LengthRange()


def _one_key_point_dip(dip_m: float, noise_px: float = 0.0, seed: int = 0, mismatch_px: float = 0.0):
    """(true length, ``Reconstruction``, ``LengthRange``) of a 24 mm thread at 0.2 m crossing the epipolar lines
    (every key point measured, 24 px apart: 2 mm) with a dip ``dip_m`` 1 mm wide (sigma) at its middle key point:
    only that key point sees it. The right key points exact, or with ``noise_px`` (per coordinate) added; the
    middle one moved ``mismatch_px`` of disparity along its epipolar line (a mismatch)."""
    rig = make_rig()
    flat = _thread((0.3, 1.0), 0.0)
    ul, _ = rig.project(flat)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ul, axis=0), axis=1))])
    k = np.append(np.searchsorted(arc, np.arange(0.0, arc[-1] - 12.0, 24.0)), len(ul) - 1)
    mid = k[len(k) // 2]
    s = np.linspace(0.0, 0.024, len(flat))
    X = flat * (1.0 + dip_m / 0.2 * np.exp(-0.5 * ((s - s[mid]) / 0.001) ** 2))[:, None]  # on the same left rays
    ul, ur = rig.project(X)
    kr = ur[k] + np.random.default_rng(seed).normal(0.0, noise_px, (len(k), 2))
    kr[len(k) // 2] = rig.project(X[mid:mid + 1] * (1.0 + mismatch_px * rig.depth_error(0.2, 1.0) / 0.2))[1][0]
    rec = PARAMS.reconstruction
    rec0 = reconstruct(rig, ul[k], kr, rec)
    got = length_range(rig, rec0.points, ul[k], None, rec, (rec0.raw_points, rec0.keypoints_3d))
    return float(np.linalg.norm(np.diff(X, axis=0), axis=1).sum()), rec0, got


def test_a_doubtful_dip_one_key_point_measures_is_covered():
    """A 1 mm dip narrower than the key point spacing, measured exactly by one key point: the outlier test
    cannot tell it from a mismatch and weighs it softly, the curve comes out short with every depth measured
    (no unmeasured stretch); the uncertainty counts the overridden measurement and covers the loss, within a
    tenth of the length."""
    true_length, rec0, got = _one_key_point_dip(0.001)
    assert rec0.length < 0.99 * true_length
    assert got.stretches == 0 and got.overridden == 1
    assert true_length <= rec0.length + got.uncertainty_m < 1.1 * true_length


def test_a_mismatch_set_aside_adds_no_uncertainty():
    """A flat thread whose middle right key point sits 3 px of disparity off along its epipolar line: the outlier
    test sets it aside entirely (a mismatch), the length is right and no dip is counted there."""
    true_length, rec0, got = _one_key_point_dip(0.0, mismatch_px=3.0)
    assert abs(rec0.length - true_length) < 0.01 * true_length
    assert abs(rec0.raw_points[len(rec0.raw_points) // 2, 2] - 0.2) > 0.001
    assert got == LengthRange()


@pytest.mark.parametrize("seed", range(4))
def test_a_flat_thread_with_the_centres_noise_overrides_nothing(seed):
    """The same thread flat, its right key points off by the centres' noise (``across_noise_px`` over both
    coordinates): the smoothing stays within half ``outlier_sigma`` of every measurement, no uncertainty."""
    true_length, rec0, got = _one_key_point_dip(0.0, PARAMS.reconstruction.across_noise_px / np.sqrt(2.0), seed)
    assert abs(rec0.length - true_length) < 0.01 * true_length
    assert got == LengthRange()


def _two_key_point_dip(dip_m: float, mismatch_px: tuple[float, float] | None = None):
    """(true length, ``Reconstruction``, ``LengthRange``) of the thread of ``_one_key_point_dip`` with a
    flat-bottomed dip ``dip_m`` over its two middle key points (0.8 mm sides, sigma), the right key points exact;
    or flat, those two right key points moved ``mismatch_px`` of disparity along their epipolar lines."""
    rig = make_rig()
    flat = _thread((0.3, 1.0), 0.0)
    ul, _ = rig.project(flat)
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ul, axis=0), axis=1))])
    k = np.append(np.searchsorted(arc, np.arange(0.0, arc[-1] - 12.0, 24.0)), len(ul) - 1)
    m = len(k) // 2
    s = np.linspace(0.0, 0.024, len(flat))
    gap = np.maximum(np.abs(s - 0.5 * (s[k[m - 1]] + s[k[m]])) - 0.5 * (s[k[m]] - s[k[m - 1]]), 0.0)
    X = flat * (1.0 + dip_m / 0.2 * np.exp(-0.5 * (gap / 0.0008) ** 2))[:, None]  # on the same left rays
    ul, ur = rig.project(X)
    kr = ur[k].copy()
    for j, px in zip((m - 1, m), mismatch_px or ()):
        kr[j] = rig.project(X[k[j]:k[j] + 1] * (1.0 + px * rig.depth_error(0.2, 1.0) / 0.2))[1][0]
    rec = PARAMS.reconstruction
    rec0 = reconstruct(rig, ul[k], kr, rec)
    got = length_range(rig, rec0.points, ul[k], None, rec, (rec0.raw_points, rec0.keypoints_3d))
    return float(np.linalg.norm(np.diff(X, axis=0), axis=1).sum()), rec0, got


def test_a_dip_two_key_points_measure_alike_is_covered():
    """A 2 mm dip both middle key points measure exactly: each is predicted from the other and looks a mismatch,
    the outlier test sets both aside beyond its soft band and the curve takes the chord (6 % short, every depth
    measured). The two agree with each other: the uncertainty counts them and covers the loss."""
    true_length, rec0, got = _two_key_point_dip(0.002)
    assert rec0.length < 0.95 * true_length
    assert got.stretches == 0 and got.overridden == 1
    assert true_length <= rec0.length + got.uncertainty_m < 1.1 * true_length


def test_two_mismatches_that_disagree_add_no_uncertainty():
    """The two middle right key points of a flat thread 3 px of disparity off, one each way: set aside, the length
    right, no dip counted (they do not measure the same one)."""
    true_length, rec0, got = _two_key_point_dip(0.0, (3.0, -3.0))
    assert abs(rec0.length - true_length) < 0.01 * true_length
    assert got == LengthRange()
