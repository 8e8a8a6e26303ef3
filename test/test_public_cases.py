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

"""Cases of the public UCSD dataset imitated on our own generated scenes (none of its data here):
a calibration file with the translation in millimetres, a right view whose thread is shorter than
the left one's (its mask breaks further along), a thin thread wider at the grasp than its tip
width, a rescue pass carrying the thread on to a tip the retry mask lost."""
from __future__ import annotations

import json
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
from scipy.spatial import cKDTree

from suture_perception.tools import cli
from suture_perception.stereo import right_tip
from suture_perception.geometry.calibration import StereoCalibration
from suture_perception.geometry.calibration_files import resolve_translation_unit
from suture_perception.pipeline.detect import detect
from suture_perception.pipeline import left_pass
from suture_perception.pipeline.passes import detect_left
from suture_perception.left import grasp as grasp_mod
from suture_perception.errors import InputError, NotFoundError
from suture_perception.params import ThreadConfigs, load_params


@pytest.fixture(scope="module")
def params():
    return load_params()


def _write_opencv(path, calib: StereoCalibration, t_scale: float) -> None:
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for key, value in (("K1", calib.left.K), ("D1", calib.left.D.reshape(1, -1)), ("K2", calib.right.K),
                       ("D2", calib.right.D.reshape(1, -1)), ("R", calib.R),
                       ("T", np.asarray(calib.T, float).reshape(3, 1) * t_scale)):
        fs.write(key, np.asarray(value, float))
    fs.write("image_width", calib.left.width)
    fs.write("image_height", calib.left.height)
    fs.release()


def test_translation_unit_rules():
    assert resolve_translation_unit(5.9, "auto") == "mm"
    assert resolve_translation_unit(0.5, "auto") == "m"
    assert resolve_translation_unit(0.5, "mm") == "mm"
    with pytest.raises(InputError):
        resolve_translation_unit(0.5, "inch")


def test_mm_calibration_file_gives_metres(scene_cache, tmp_path, capsys):
    """An OpenCV file with T in millimetres (the UCSD real set's): the CLI's 3D output is in metres
    and it says which unit it took; forcing metres on such a file is refused with a hint."""
    scene = scene_cache.get("1x", 1)
    scene.save(tmp_path)
    _write_opencv(tmp_path / "rig_mm.yaml", scene.calib, 1000.0)
    tr = scene.truth
    rc = cli.main(["detect", "--left", str(tmp_path / "left.png"), "--right", str(tmp_path / "right.png"),
                   "--calibration", str(tmp_path / "rig_mm.yaml"),
                   "--tip", "{:.2f},{:.2f}".format(*tr["clicks"]["tip"]),
                   "--grasp", "{:.2f},{:.2f}".format(*tr["clicks"]["grasp"])])
    assert rc == 0
    captured = capsys.readouterr()
    doc = json.loads(captured.out)
    assert abs(doc["length"] - tr["length_tip_to_grasp"]) / tr["length_tip_to_grasp"] < 0.02
    assert "millimetres" in captured.err
    calib = StereoCalibration.from_opencv_yaml(tmp_path / "rig_mm.yaml", translation_unit="mm")
    assert calib.baseline == pytest.approx(scene.calib.baseline, rel=1e-9)
    big = StereoCalibration.from_extrinsics(scene.calib.left.K, scene.calib.left.D, scene.calib.right.K,
                                            scene.calib.right.D, scene.calib.R, np.array([-60.0, 0, 0]),
                                            scene.calib.left.size, translation_unit="auto")
    assert big.baseline == pytest.approx(0.06)
    with pytest.raises(InputError, match="translation_unit"):
        StereoCalibration.from_extrinsics(scene.calib.left.K, scene.calib.left.D, scene.calib.right.K,
                                          scene.calib.right.D, scene.calib.R, np.array([-60.0, 0, 0]),
                                          scene.calib.left.size, translation_unit="m")


def _cut_right_thread(scene, keep: float) -> np.ndarray:
    """The right image with the thread beyond the first ``keep`` of its length painted out."""
    uv = np.asarray(scene.truth["centreline_right"], float)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(uv, axis=0), axis=1))])
    gone = uv[s > keep * s[-1]]
    mask = np.zeros(scene.right.shape[:2], np.uint8)
    cv2.polylines(mask, [np.round(gone).astype(np.int32).reshape(-1, 1, 2)], False, 255,
                  int(np.ceil(scene.truth["thread_width_px"] * 2 + 6)))
    return cv2.inpaint(scene.right, mask, 5, cv2.INPAINT_TELEA)


def test_right_tip_when_the_right_thread_is_shorter(scene_cache, params):
    """The right mask breaks well before the left one's end (a glint, a fade): Eq. 9 compares the
    two outlines over the arc both have, and the right tip is still found."""
    scene = scene_cache.get("1x", 3)
    tr = scene.truth
    left = detect_left(scene.left, np.asarray(tr["clicks"]["tip"]), np.asarray(tr["clicks"]["grasp"]), params)
    right = _cut_right_thread(scene, 0.15)
    thread = right_tip.find_right_tip(right, left, scene.calib, ThreadConfigs.of(params))
    assert np.linalg.norm(thread.tip - np.asarray(tr["tip_right"])) < 4.0
    assert thread.correlation >= params.ipdic.min_correlation


_UCSD_K = np.array([[888.9, 0.0, 320.0], [0.0, 888.9, 240.0], [0.0, 0.0, 1.0]])


def _grey_pair(calib: StereoCalibration, X: np.ndarray, dark: np.ndarray, line_px: int = 6):
    """Left and right 640x480 images of the 3D centreline ``X`` drawn as a thin grey thread on flat
    grey (``dark``: its darkness per sample; ``line_px`` its width at 4x, anti-aliased, then reduced)."""
    images = []
    for uv, seed in zip(calib.project(X), (0, 1)):
        rng = np.random.default_rng(seed)
        img = np.full((480, 640, 3), 206.0, np.float32) + rng.normal(0.0, 0.8, (480, 640, 1)).astype(np.float32)
        canvas = np.zeros((480 * 4, 640 * 4), np.float32)
        for a in range(0, len(uv) - 10, 10):  # darkness per stretch
            pts = np.round(((uv[a:a + 11] + 0.5) * 4 - 0.5) * 16).astype(np.int32).reshape(-1, 1, 2)
            cv2.polylines(canvas, [pts], False, float(dark[a]), line_px, cv2.LINE_AA, shift=4)
        m = cv2.resize(canvas, (640, 480), interpolation=cv2.INTER_AREA)
        images.append(np.clip(img * (1.0 - 0.4 * m[..., None]), 0, 255).astype(np.uint8))
    return images[0], images[1]


def _flat_grey_scene(baseline: float, faint: float):
    """A UCSD-like simulated pair: 640x480 pinhole cameras (f 889 px, R = I), a thin (1.6 px)
    grey thread 12 m away (``baseline`` m apart: 12 / baseline baselines) on flat grey, its
    middle third ``faint`` times as dark as the rest. Returns calib, 3D centreline, left, right."""
    calib = StereoCalibration.from_extrinsics(_UCSD_K, np.zeros(5), _UCSD_K, np.zeros(5), np.eye(3),
                                              np.array([-baseline, 0.0, 0.0]), (640, 480))
    s = np.linspace(0.0, 1.0, 3000)
    X = np.column_stack([-2.0 + 3.5 * s + 0.5 * np.sin(3.0 * np.pi * s), -1.5 + 3.0 * s, 12.0 + 1.5 * s])
    left, right = _grey_pair(calib, X, np.where((s > 0.35) & (s < 0.65), faint, 1.0))
    return calib, X, left, right


@pytest.mark.parametrize("faint", [0.5, 1.0])
def test_thin_faint_thread_on_flat_grey_far_from_a_small_rig(params, faint):
    """The UCSD simulated set's case: a 1.6 px thread 80 baselines away (far beyond the working
    volume), its middle third at half its contrast (or not faded), clicks 14 px off obliquely:
    found whole (binarize.plain_hysteresis), matched beyond the working volume (Eq. 9 over the
    common arc, V^C around the tip's depth), length within 5 %."""
    calib, X, left, right = _flat_grey_scene(0.15, faint)
    uv = calib.project(X)[0]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(X, axis=0), axis=1))])
    g = int(np.searchsorted(s, 0.8 * s[-1]))
    tip_click = uv[0] + 14.0 * np.array([np.cos(2.0), np.sin(2.0)])
    grasp_click = uv[g] + 14.0 * np.array([np.cos(-1.2), np.sin(-1.2)])
    res = detect(left, tip_click, grasp_click, params, right=right, calib=calib)
    assert np.linalg.norm(res.left.tip - uv[0]) < 3.0
    near = int(np.argmin(np.linalg.norm(uv - res.left.grasp, axis=1)))  # the grasp's foot on the truth
    assert abs(res.length - s[near]) / s[near] < 0.05


def test_mm_calib_scene_reads_back_in_metres(tmp_path):
    """A scene saved with its calibration in millimetres (synth ``mm_calib``) reads back as the CLI
    reads it (``translation_unit: auto``): the same rig, in metres."""
    from suture_perception.synth import generate_scene, load_scene

    scene = generate_scene("mm_calib", 0)
    back = load_scene(scene.save(tmp_path / "scene"))
    assert back.calib.translation_unit == "mm"
    assert back.calib.baseline == pytest.approx(scene.calib.baseline, rel=1e-9)
    assert StereoCalibration.from_opencv_yaml(tmp_path / "scene" / "stereo.yaml",
                                              translation_unit="auto").baseline == pytest.approx(scene.calib.baseline)


def _polyline_distance(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    a, d = line[:-1], np.diff(line, axis=0)
    dd = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
    t = np.clip(np.einsum("kij,ij->ki", points[:, None, :] - a[None], d) / dd, 0.0, 1.0)
    return np.linalg.norm(points[:, None, :] - (a[None] + t[..., None] * d[None]), axis=2).min(axis=1)


@pytest.mark.parametrize("scenario", ["vga_thin", "epipolar"])
def test_depth_fit_reprojects_onto_both_threads(scene_cache, params, scenario):
    """reconstruction.depth_fit (the UCSD simulated set: 2-3 px threads at 640x480, 20-100 baselines
    deep, threads along the epipolar lines, a right band ending before the thread does): the fitted
    right key points lie on the true right centreline, the dense samples follow the left thread
    between the key points, and the length stays within 3 % of the truth's up to the designated grasp."""
    from suture_perception.stereo import thread_trace
    from suture_perception.synth import grasp_truth

    # our scenes have 200-400 px of disparity: the fit is forced (the UCSD rigs have 9-40 px)
    on = params.replace(reconstruction__depth_fit=True, reconstruction__depth_fit_max_disparity_px=1e6)
    scene = scene_cache.get(scenario, 2)
    tr = scene.truth
    res = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], on, right=scene.right, calib=scene.calib)
    assert "depth_fit_s" in res.timing
    kr = np.asarray(res.keypoints_right, float)
    assert np.all(np.isfinite(kr))
    # the grasp inherits the left grasp's own offset along the thread: the others lie on the right thread
    assert np.max(_polyline_distance(kr[:-1], np.asarray(tr["centreline_right"], float))) < 1.0
    g = grasp_truth(tr)
    assert abs(res.length - g["length"]) / g["length"] < 0.03
    samples, _, ok = thread_trace.dense_samples(np.asarray(res.left.keypoints, float), res.left.band,
                                                float(res.left.thread_width), 2.0 * float(res.left.thread_width))
    inner = ok.copy()
    inner[[0, -1]] = False  # the tip and the grasp are the left detection's
    assert inner.sum() > len(res.left.keypoints)
    assert np.max(_polyline_distance(samples[inner], np.asarray(tr["centreline_left"], float))) < 1.0


def test_depth_fit_skipped_at_large_disparity(scene_cache, params):
    """Our scenes' hundreds of pixels of disparity: the default leaves IPdIC's key points as they are, but for an
    unmeasured grasp (1x seed 0: the last key points' depths interpolated), whose run from the last measured key
    point on takes the depth fit's depths (``reconstruction.depth_fit_grasp_min_sine``; 0: as IPdIC left it)."""
    scene = scene_cache.get("1x", 0)
    tr = scene.truth
    off = params.replace(reconstruction__depth_fit=False)
    args = (scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"])
    a = detect(*args, params.replace(reconstruction__depth_fit_grasp_min_sine=0.0), right=scene.right,
               calib=scene.calib)
    b = detect(*args, off, right=scene.right, calib=scene.calib)
    np.testing.assert_array_equal(a.keypoints_right, b.keypoints_right)
    assert a.length == b.length
    grasp = detect(*args, params.replace(reconstruction__depth_fit_grasp_shallow_sine=0.0), right=scene.right,
                   calib=scene.calib)
    run = int(np.flatnonzero(~b.depth_filled)[-1]) + 1
    assert run < len(b.depth_filled)
    np.testing.assert_array_equal(grasp.keypoints_right[:run], b.keypoints_right[:run])
    # with depth_fit_grasp_shallow_sine the run reaches back over the key points measured on shallow crossings too
    from suture_perception.stereo.depth_fill import crossing_angles

    sine = np.sin(crossing_angles(scene.calib, scene.calib.left.undistort(np.asarray(b.left.keypoints, float))))
    start = len(sine) - 1
    while start > 1 and sine[start - 1] < params.reconstruction.depth_fit_grasp_shallow_sine:
        start -= 1
    start = min(run, start) if sine[-1] < params.reconstruction.depth_fit_grasp_shallow_sine else run
    shallow = detect(*args, params, right=scene.right, calib=scene.calib)
    np.testing.assert_array_equal(shallow.keypoints_right[:start], b.keypoints_right[:start])


def test_thread_leaving_the_image_is_not_cut_off_by_the_band(params):
    """The UCSD real set's threads leave the image: a right window's band ending 2 px short of the image
    edge (its clipping) must not count the thread reaching that edge as cut off by the band, or no
    right tip candidate is left; a band edge inside the image still cuts."""
    shape, edge = (480, 640), params.ipdic.image_edge_px
    leaving = np.array([81.0, 71.0, 523.0, 477.0])
    assert not right_tip._touches_border(leaving, (58, 43, 608, 478), shape, edge)
    assert right_tip._touches_border(leaving, (58, 43, 608, 400), shape, edge)
    assert right_tip._touches_border(np.array([81.0, 44.0, 523.0, 300.0]), (58, 43, 608, 478), shape, edge)


def _strip_outline(length: float, gap: float, y0: float = 100.0) -> np.ndarray:
    """Closed outline of a straight thread piece ``gap`` px across, starting at its tip (x = 0)."""
    top = np.column_stack([np.arange(0.0, length, 0.5), np.full(int(length / 0.5), y0)])
    far = np.column_stack([np.full(int(gap / 0.5), length), y0 + np.arange(0.0, gap, 0.5)])
    bottom = np.column_stack([np.arange(length, 0.0, -0.5), np.full(int(length / 0.5), y0 + gap)])
    near = np.column_stack([np.zeros(int(gap / 0.5)), y0 + gap - np.arange(0.0, gap, 0.5)])
    outline = np.vstack([top, far, bottom, near])
    return np.roll(outline, -int(np.argmin(np.linalg.norm(outline - [0.0, y0 + gap / 2], axis=1))), axis=0)


def test_grasp_edge_pair_on_a_thread_a_pixel_wider_than_its_tip_width(params):
    """UCSD blend5_4: a 2 px thread whose tip-end width comes out 1 px (outline pairs 2 px apart less
    the outline's 1 px offset) while its mask is 3 px across at the grasp: the opposite edge there
    is found (the pair bound adds the outline's offset back) and the grasp lies between the edges."""
    outline = _strip_outline(200.0, 3.0)
    grasp = grasp_mod.out_of_edge_refinement(np.array([120.0, 113.0]), [outline], 1.0, params.keypoints, params.ipdic)
    assert grasp.point == pytest.approx([120.0, 101.5], abs=0.3)
    with pytest.raises(NotFoundError):  # a pair farther apart than the bound is no thread
        grasp_mod.out_of_edge_refinement(np.array([120.0, 113.0]), [_strip_outline(200.0, 4.5)], 1.0, params.keypoints,
                                         params.ipdic)


def test_rescue_extends_the_retry_piece_to_the_tip_its_mask_lost():
    """UCSD thread2_116: the retry pass's outline ends 12 px short of the thread's tip (its last
    pixels fell below the retry threshold); the rescue's thread reaching on to the tip extends that
    piece (its tip lies inside the rescue's outline, within the first key point step). A piece off
    the rescue's outline, or farther along it than that step, is another piece."""
    outline = _strip_outline(200.0, 3.0)
    res = SimpleNamespace(tip=np.array([0.5, 101.5]), contour=outline,
                          keypoints=np.array([[0.5, 101.5], [20.0, 101.5], [40.0, 101.5]]))
    assert left_pass._extended_piece(res, [(np.array([12.0, 101.5]), 3.0)]) == 3.0
    assert left_pass._extended_piece(res, [(np.array([1.5, 101.0]), 2.0)]) == 2.0
    assert left_pass._extended_piece(res, [(np.array([12.0, 120.0]), 3.0)]) is None
    assert left_pass._extended_piece(res, [(np.array([30.0, 101.5]), 3.0)]) is None


def test_far_rig_depth_wiggle_along_the_epipolar_lines(params):
    """A UCSD-like far rig (640x480, f 889 px, 22 baselines away: 40 px of disparity) and a thread
    whose depth rises and falls by 6 % while it runs along the epipolar lines at its crests, through
    an S-bend tighter than the key point spacing, and on along them to the grasp: the right image
    measures no depth there, so the depth fit bridges those stretches with the least bent curve
    through the measured ones (3D continuity; IPdIC's depths plus a bridged correction shortened the
    thread by ~5 %) and samples the S-bend on the thread (the key points' curve cuts it). Length
    within 2.5 % of the truth's up to the grasp's foot, 3D curve within 1 % of that length of the
    true centreline on average."""
    calib = StereoCalibration.from_extrinsics(_UCSD_K, np.zeros(5), _UCSD_K, np.zeros(5), np.eye(3),
                                              np.array([-0.1, 0.0, 0.0]), (640, 480))
    s = np.linspace(0.0, 1.0, 4000)
    bend = 0.03 * np.exp(-(((s - 0.7) / 0.04) ** 2)) * np.sin(np.pi * (s - 0.7) / 0.04)  # an S-bend across it
    X = np.column_stack([-0.35 + 0.7 * s, 0.12 * np.sin(2.5 * np.pi * s) + bend,
                         2.2 + 0.13 * np.sin(3.0 * np.pi * s + 0.4)])
    left, right = _grey_pair(calib, X, np.ones(len(s)), 7)
    uv = calib.project(X)[0]
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(X, axis=0), axis=1))])
    g = int(np.searchsorted(arc, 0.92 * arc[-1]))
    res = detect(left, uv[0] + 10.0 * np.array([np.cos(2.0), np.sin(2.0)]),
                 uv[g] + 10.0 * np.array([np.cos(-1.2), np.sin(-1.2)]), params, right=right, calib=calib)
    assert "depth_fit_s" in res.timing
    near = int(np.argmin(np.linalg.norm(uv - res.left.grasp, axis=1)))  # the grasp's foot on the truth
    assert abs(res.length - arc[near]) / arc[near] < 0.025
    assert cKDTree(X[: near + 1]).query(res.points)[0].mean() / arc[near] < 0.01
