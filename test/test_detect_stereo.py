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

"""End-to-end stereo ``detect`` on generated scenes, and the stereo CLI (JSON, overlays, exit codes)."""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from suture_perception.tools import cli
from suture_perception.pipeline.detect import detect
from suture_perception.errors import InputError, NotFoundError
from suture_perception.params import load_params


@pytest.fixture(scope="module")
def params():
    return load_params()


@pytest.mark.parametrize("scenario,seed", [("1x", 1), ("tilted", 0), ("circle_132", 0)])
def test_detect_stereo_accuracy(scene_cache, params, scenario, seed):
    scene = scene_cache.get(scenario, seed)
    tr = scene.truth
    res = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right,
                 calib=scene.calib)
    assert np.linalg.norm(res.tip_right - tr["tip_right"]) < 8.0
    assert np.linalg.norm(res.grasp_right - tr["grasp_right"]) < 9.0
    true_len = tr["length_tip_to_grasp"]
    assert abs(res.length - true_len) / true_len < 0.02
    assert res.keypoints_right.shape == res.left.keypoints.shape
    for stage in ("right_tip_s", "ipdic_s", "reconstruction_s", "total_s"):
        assert res.timing[stage] >= 0.0
    doc = res.to_json()
    json.dumps(doc)  # NaN-free, serialisable
    assert len(doc["grasp_pose"]["orientation"]) == 4 and len(doc["points"][0]) == 3


@pytest.mark.parametrize("factor", [0.1, 0.25, 4.0])
def test_detect_stereo_on_a_rig_of_another_size(scene_cache, params, factor):
    """The same images seen by a rig ``factor`` times as large (an endoscope 2-3 cm from the thread,
    a rig over a metre away): the default working volume (0.1-0.4 m) misses the thread's depth,
    the right-tip search goes on over the rest of the views' overlap and the length comes out as
    on the original rig."""
    from suture_perception.synth import scaled_world
    scene = scaled_world(scene_cache.get("1x", 1), factor)
    tr = scene.truth
    assert not params.ipdic.vp_depth_min <= tr["tip"][2] <= params.ipdic.vp_depth_max
    res = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right,
                 calib=scene.calib)
    assert np.linalg.norm(res.tip_right - tr["tip_right"]) < 8.0
    true_len = tr["length_tip_to_grasp"]
    assert abs(res.length - true_len) / true_len < 0.02
    assert res.points[0][2] == pytest.approx(tr["tip"][2], rel=0.05)
    # found beyond the working volume, where a match must reach ``min_correlation_beyond``
    with pytest.raises(NotFoundError):
        detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"],
               params.replace(ipdic__min_correlation_beyond=1.0),
               right=scene.right, calib=scene.calib)


def test_detect_stereo_on_a_vertical_rig(scene_cache, params, tmp_path):
    """The scene's pair turned a quarter turn (the right camera below the left; both images, the
    intrinsics, the tangential distortion and the extrinsics rotated with it), through ROS YAML
    files, whose rectified translation is then along y: the same length."""
    from suture_perception.geometry.calibration import StereoCalibration
    from suture_perception.synth import grasp_truth
    scene = scene_cache.get("1x", 1)
    c, tr = scene.calib, scene.truth
    h = c.left.height
    turn = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])   # x' = -y, y' = x

    def lens(cam):
        K, D = cam.K, np.asarray(cam.D, float).copy()
        D[2], D[3] = D[3], -D[2]                                           # p1' = p2, p2' = -p1
        return np.array([[K[1, 1], 0.0, h - 1 - K[1, 2]], [0.0, K[0, 0], K[0, 2]], [0.0, 0.0, 1.0]]), D

    rig = StereoCalibration.from_extrinsics(*lens(c.left), *lens(c.right), turn @ c.R @ turn.T, turn @ c.T,
                                            (h, c.left.width))
    rig.left.to_yaml(tmp_path / "left.yaml")
    rig.right.to_yaml(tmp_path / "right.yaml")
    calib = StereoCalibration.from_yaml_files(tmp_path / "left.yaml", tmp_path / "right.yaml")
    assert abs(calib.right.P[1, 3]) > 10.0 * abs(calib.right.P[0, 3])

    def image(im):
        return np.ascontiguousarray(np.rot90(im, -1))                      # (u, v) -> (h - 1 - v, u)

    def pixel(uv):
        return np.array([h - 1 - uv[1], uv[0]])

    res = detect(image(scene.left), pixel(tr["clicks"]["tip"]), pixel(tr["clicks"]["grasp"]), params,
                 right=image(scene.right), calib=calib)
    assert np.linalg.norm(res.tip_right - pixel(tr["tip_right"])) < 8.0
    true_len = grasp_truth(tr)["length"]
    assert abs(res.length - true_len) / true_len < 0.02


def test_detect_stereo_rejects_bad_inputs(scene_cache, params):
    scene = scene_cache.get("1x", 1)
    tr = scene.truth
    with pytest.raises(InputError):  # calibration without the right image
        detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, calib=scene.calib)
    with pytest.raises(InputError):  # not a StereoCalibration
        detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right, calib="rig.yaml")
    with pytest.raises(InputError):  # right image of another size than the calibration
        detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right[:512, :768],
               calib=scene.calib)


@pytest.fixture(scope="module")
def scene_dir(scene_cache, tmp_path_factory):
    d = tmp_path_factory.mktemp("stereo_cli")
    scene = scene_cache.get("1x", 1)
    scene.save(d)
    scene.calib.to_opencv_yaml(d / "rig.yaml")
    return d, scene.truth


def _clicks(truth):
    return ["--tip", "{:.2f},{:.2f}".format(*truth["clicks"]["tip"]),
            "--grasp", "{:.2f},{:.2f}".format(*truth["clicks"]["grasp"])]


def test_cli_stereo_json_and_overlays(scene_dir, capsys):
    d, truth = scene_dir
    out = d / "ov.png"
    rc = cli.main(["detect", "--left", str(d / "left.png"), "--right", str(d / "right.png"),
                   "--calibration", str(d / "rig.yaml"), *_clicks(truth), "--overlay", str(out),
                   "--json", str(d / "out.json")])
    assert rc == 0
    doc = json.loads(capsys.readouterr().out)
    assert doc == json.loads((d / "out.json").read_text())
    for key in ("tip_right", "grasp_right", "keypoints_right", "points", "length", "grasp_pose"):
        assert key in doc
    assert set(doc["grasp_pose"]) == {"position", "orientation"}
    assert np.linalg.norm(np.array(doc["grasp_right"]) - truth["grasp_right"]) < 9.0
    assert abs(doc["length"] - truth["length_tip_to_grasp"]) / truth["length_tip_to_grasp"] < 0.02
    ov = cv2.imread(str(out))
    assert ov.shape[1] == 2 * 1536  # both images side by side
    assert cv2.imread(str(d / "ov_3d.png")) is not None


def test_cli_stereo_with_camera_info_files(scene_dir, capsys):
    d, truth = scene_dir
    rc = cli.main(["detect", "--left", str(d / "left.png"), "--right", str(d / "right.png"),
                   "--left-info", str(d / "left.yaml"), "--right-info", str(d / "right.yaml"), *_clicks(truth)])
    assert rc == 0
    assert json.loads(capsys.readouterr().out)["ok"] is True


def test_cli_stereo_with_opencv_sample_files(scene_dir, tmp_path, capsys):
    """The layout of OpenCV's stereo_calib sample: intrinsics.yml (M1, D1, M2, D2) and extrinsics.yml
    (R, T, ...), no image size (taken from the images): the same result as the one-file rig."""
    from suture_perception.geometry.calibration import StereoCalibration

    d, truth = scene_dir
    rig = StereoCalibration.from_opencv_yaml(d / "rig.yaml")
    for name, entries in (("intrinsics.yml", {"M1": rig.left.K, "D1": rig.left.D[None], "M2": rig.right.K,
                                              "D2": rig.right.D[None]}),
                          ("extrinsics.yml", {"R": rig.R, "T": rig.T.reshape(3, 1), "R1": rig.left.R,
                                              "P1": rig.left.P})):
        fs = cv2.FileStorage(str(tmp_path / name), cv2.FILE_STORAGE_WRITE)
        for key, value in entries.items():
            fs.write(key, value)
        fs.release()
    docs = []
    for calib_args in (["--calibration", str(d / "rig.yaml")],
                       ["--calibration", str(tmp_path / "intrinsics.yml"), str(tmp_path / "extrinsics.yml")]):
        rc = cli.main(["detect", "--left", str(d / "left.png"), "--right", str(d / "right.png"), *calib_args,
                       *_clicks(truth)])
        assert rc == 0
        docs.append(json.loads(capsys.readouterr().out))
    assert abs(docs[0]["length"] - docs[1]["length"]) < 1e-9
    assert np.allclose(docs[0]["points"], docs[1]["points"], atol=1e-9)


@pytest.mark.parametrize("case", ["corrupt", "missing_key", "no_file", "second_file_missing", "info_missing_right",
                                  "wrong_size"])
def test_cli_bad_calibration_exit_2(scene_dir, tmp_path, capsys, case):
    d, truth = scene_dir
    calib_args: list[str]
    if case == "corrupt":
        bad = tmp_path / "bad.yaml"
        bad.write_text("%YAML:1.0\nK1: [this is not: a matrix\n")
        calib_args = ["--calibration", str(bad)]
    elif case == "missing_key":
        text = (d / "rig.yaml").read_text()
        bad = tmp_path / "no_t.yaml"
        start = text.index("\nT:")
        end = text.find("\n", text.index("]", start))
        bad.write_text(text[:start] + text[end:])
        calib_args = ["--calibration", str(bad)]
    elif case == "no_file":
        calib_args = ["--calibration", str(tmp_path / "missing.yaml")]
    elif case == "second_file_missing":  # intrinsics + extrinsics, the second one absent
        calib_args = ["--calibration", str(d / "rig.yaml"), str(tmp_path / "extrinsics.yml")]
    elif case == "info_missing_right":
        calib_args = ["--left-info", str(d / "left.yaml")]
    else:  # a calibration for another image size
        text = (d / "left.yaml").read_text().replace("image_width: 1536", "image_width: 1280")
        (tmp_path / "l.yaml").write_text(text)
        (tmp_path / "r.yaml").write_text((d / "right.yaml").read_text().replace("image_width: 1536",
                                                                                "image_width: 1280"))
        calib_args = ["--left-info", str(tmp_path / "l.yaml"), "--right-info", str(tmp_path / "r.yaml")]
    rc = cli.main(["detect", "--left", str(d / "left.png"), "--right", str(d / "right.png"), *calib_args,
                   *_clicks(truth)])
    captured = capsys.readouterr()
    assert rc == 2
    assert json.loads(captured.out)["ok"] is False
    assert len(captured.err.strip().splitlines()) == 1


def test_thread_along_the_epipolar_lines(scene_cache, params):
    """tilted seed 6: the thread runs within 5 deg of its epipolar lines, where a line's crossing with
    the right thread slides along it; such crossings are not taken (``ipdic.min_crossing_angle``), the
    depths come from the tip and the thread's far end instead. With them taken, the right grasp was
    30 px off and the 3D curve up to 12 mm."""
    from scipy.spatial import cKDTree

    from suture_perception.stereo.depth_fill import crossing_angles
    from suture_perception.synth import grasp_truth

    scene = scene_cache.get("tilted", 6)
    tr = scene.truth
    res = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right,
                 calib=scene.calib)
    angles = np.degrees(crossing_angles(scene.calib, scene.calib.left.undistort(res.left.keypoints)))
    assert np.median(angles) < 5.0
    assert res.depth_interpolated > 0.5 and res.to_json()["depth_interpolated"] == res.depth_interpolated
    other = scene_cache.get("1x", 1)  # a thread across the epipolar lines: its depths are measured
    tr1 = other.truth
    across = detect(other.left, tr1["clicks"]["tip"], tr1["clicks"]["grasp"], params, right=other.right,
                    calib=other.calib)
    assert across.depth_interpolated < 0.2
    g = grasp_truth(tr)
    assert np.linalg.norm(res.grasp_right - g["right"]) < 5.0
    assert abs(res.length - g["length"]) / g["length"] < 0.02
    centre = np.asarray(tr["centreline"], float)[: int(g["index"]) + 1]
    assert cKDTree(centre).query(res.points)[0].mean() < 0.5e-3


def test_right_mask_broken_by_a_fade_is_searched_again(params):
    """A stretch of the right thread faded to 60 % of its contrast breaks the right mask (the left
    one is whole): the right tip search runs again with the retry threshold
    (``ipdic.retry_outline_ratio``) and the right outline covers the thread again."""
    from scipy.spatial import cKDTree

    from test_ipdic import _background, _draw, _rig, _thread

    from suture_perception.geometry.polyline import closed_length

    calib = _rig()
    X = _thread("curved")
    uvl, uvr = calib.project(X)
    left = _draw(_background(0), uvl)
    bg = _background(1)
    right = _draw(bg, uvr)
    n = len(uvr)
    stretch = np.zeros(right.shape[:2], np.uint8)
    piece = np.round(uvr[int(0.35 * n):int(0.42 * n)]).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(stretch, [piece], False, 1, 12)
    faded = (bg + 0.6 * (right.astype(float) - bg)).clip(0, 255).astype(np.uint8)
    right[stretch > 0] = faded[stretch > 0]
    clicks = (uvl[0] + [25.0, -20.0], uvl[int(0.7 * n)] + [10.0, 12.0])
    # the background is plain enough for binarize.plain_hysteresis to join the fade in one pass (and
    # gap bridging closes it too): without both (as on texture) the retry is what joins it
    textured = params.replace(binarize__plain_hysteresis=1.0)
    once = detect(left, *clicks, textured.replace(ipdic__retry_outline_ratio=0.0, keypoints__bridge_widths=0.0),
                  right=right, calib=calib)
    res = detect(left, *clicks, textured, right=right, calib=calib)
    whole = closed_length(res.left.contour)
    assert closed_length(once.right_thread.contour) < 0.5 * whole
    assert closed_length(res.right_thread.contour) > 0.9 * whole
    plain = detect(left, *clicks, params.replace(ipdic__retry_outline_ratio=0.0, keypoints__bridge_widths=0.0),
                   right=right, calib=calib)
    assert closed_length(plain.right_thread.contour) > 0.9 * whole
    ok = np.all(np.isfinite(res.keypoints_right), axis=1)
    assert ok.all() and cKDTree(uvr).query(res.keypoints_right)[0].max() < 1.5


def test_bright_thread_polarity(scene_cache, params):
    """``binarize.polarity: bright`` finds a thread lighter than its surroundings: on the negative of a
    scene (a light thread on dark tissue) it sees exactly what ``dark`` sees on the scene itself."""
    scene = scene_cache.get("1x", 3)
    tr = scene.truth
    clicks = tr["clicks"]["tip"], tr["clicks"]["grasp"]
    ref = detect(scene.left, *clicks, params, right=scene.right, calib=scene.calib).to_json()
    neg_l, neg_r = cv2.bitwise_not(scene.left), cv2.bitwise_not(scene.right)
    got = detect(neg_l, *clicks, params.replace(binarize__polarity="bright"), right=neg_r, calib=scene.calib).to_json()
    for doc in (ref, got):
        doc.pop("timing")
    assert got == ref
    with pytest.raises(NotFoundError):  # the dark default finds nothing dark and thin at the negative's tip
        detect(neg_l, *clicks, params, right=neg_r, calib=scene.calib)


def test_hazy_pair_is_detected_after_its_black_level_is_removed(scene_cache, params):
    """Strong haze (``0.4 I + 90`` on both images) drops the thread's relative darkness under
    ``binarize.min_peak``: no detection, unless the failed detection is repeated with each image's
    black level removed (``binarize.haze_percentile``), which finds the thread as in the clear pair."""
    scene = scene_cache.get("cloth_25", 0)
    tr = scene.truth
    clicks = tr["clicks"]["tip"], tr["clicks"]["grasp"]
    left, right = (cv2.convertScaleAbs(im, alpha=0.4, beta=90) for im in (scene.left, scene.right))
    with pytest.raises(NotFoundError):
        detect(left, *clicks, params.replace(binarize__haze_percentile=0.0), right=right, calib=scene.calib)
    res = detect(left, *clicks, params, right=right, calib=scene.calib)
    assert np.linalg.norm(res.tip_right - tr["tip_right"]) < 8.0
    assert np.linalg.norm(res.grasp_right - tr["grasp_right"]) < 9.0
    true_len = tr["length_tip_to_grasp"]
    assert abs(res.length - true_len) / true_len < 0.05


def test_hazy_off_thread_clicks_fail_despite_the_black_level_repeat(scene_cache, params):
    """Clicks beside the thread on a hazy pair (dark seed 1, ``0.4 I + 90``): the black level's
    removal lifts the texture there to about 0.47 of its surroundings, over ``min_peak``; the
    repeat's own ``haze_min_peak`` keeps it from becoming a detection."""
    scene = scene_cache.get("dark", 1)
    left, right = (cv2.convertScaleAbs(im, alpha=0.4, beta=90) for im in (scene.left, scene.right))
    clicks = np.array([152.0, 534.3]), np.array([101.4, 519.0])
    # (without gap bridging: with it, the loose repeat's texture finds no right thread either)
    loose = params.replace(binarize__haze_min_peak=params.binarize.min_peak, keypoints__bridge_widths=0.0)
    detect(left, *clicks, loose, right=right, calib=scene.calib)
    with pytest.raises(NotFoundError):
        detect(left, *clicks, params, right=right, calib=scene.calib)


def _grasp_3d_error(scene, res) -> float:
    from suture_perception.synth import grasp_truth

    return float(np.linalg.norm(res.grasp_pose.position - np.asarray(grasp_truth(scene.truth)["point"])))


def test_glints_break_the_left_thread(scene_cache, params):
    """glints seed 4: two specular glints cut the left thread (the right one is whole). The left outline
    is followed across both gaps (``keypoints.bridge_gaps``) to the grasp click; without that the thread
    'did not pass through the RoI of the grasp click' and the lower retry threshold found texture."""
    scene = scene_cache.get("glints", 4)
    tr = scene.truth
    assert [len(g) for g in tr["glints_m"]] == [2, 0]
    res = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right,
                 calib=scene.calib)
    from suture_perception.synth import grasp_truth

    g = grasp_truth(tr)
    assert np.linalg.norm(res.left.grasp - g["left"]) < 3.0 and np.linalg.norm(res.grasp_right - g["right"]) < 3.0
    assert _grasp_3d_error(scene, res) < 1e-3
    assert abs(res.length - g["length"]) / g["length"] < 0.03


@pytest.mark.parametrize("seed", [3, 6])
def test_glints_break_the_right_thread(scene_cache, params, seed):
    """glints seeds 3 and 6: glints cut the right thread. The right outline is followed across the gaps
    (bridged in the window's band, which reaches the grasp's side when the outline stays short), so
    the key points beyond them are matched instead of given the depth of the last one before the gap:
    before, seed 6 had 43 % of its depths interpolated and its 3D grasp 1.7 mm off, seed 3 found no
    right thread at all."""
    scene = scene_cache.get("glints", seed)
    tr = scene.truth
    assert len(tr["glints_m"][1]) >= 1
    res = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right,
                 calib=scene.calib)
    assert res.right_thread.gaps and res.depth_interpolated < 0.2
    assert _grasp_3d_error(scene, res) < 1e-3


def test_detect_stereo_with_a_calibration_in_millimetres(scene_cache, params, tmp_path):
    """mm_calib: the scene's calibration files hold the stereo translation in millimetres, as many tools
    write it; read back from them, the detection is the same as with the metre calibration."""
    from suture_perception.synth import load_scene

    scene = load_scene(scene_cache.get("mm_calib", 0).save(tmp_path / "s"))
    tr = scene.truth
    res = detect(scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"], params, right=scene.right,
                 calib=scene.calib)
    assert _grasp_3d_error(scene, res) < 1e-3


def test_grasp_along_the_epipolar_lines_takes_depths_past_it(scene_cache, params):
    """1x seed 10: the last two key points and the grasp lie where the thread runs along the epipolar
    lines, so their depths are interpolated, between the last measured key point and the thread's far
    end 170 px beyond the grasp: the grasp came out 2.6 mm off in 3D. The thread traced on past the
    grasp crosses the epipolar lines again within 20 widths, and those crossings
    (``ipdic.past_grasp_widths``) give the grasp's depth from both sides of it: within 1 mm (the depth fit for
    an unmeasured grasp, ``reconstruction.depth_fit_grasp_min_sine``, off: this is IPdIC's own interpolation)."""
    scene = scene_cache.get("1x", 10)
    tr = scene.truth
    args = (scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"])
    params = params.replace(reconstruction__depth_fit_grasp_min_sine=0.0)
    res = detect(*args, params.replace(ipdic__past_grasp_widths=20.0), right=scene.right, calib=scene.calib)
    assert res.depth_filled[-1]
    assert _grasp_3d_error(scene, res) < 1e-3
    off = detect(*args, params.replace(ipdic__past_grasp_widths=0.0), right=scene.right, calib=scene.calib)
    assert _grasp_3d_error(scene, off) > 2e-3


def test_a_grasp_depth_one_measurement_decides_is_not_trusted(params):
    """``depth_fit._grasp_influence`` (``reconstruction.depth_fit_grasp_max_influence_px``): a depth measured at
    every sample moves the grasp by a fraction of its noise when one is left out; the pattern of bench_verify's
    glints 9 haze0.4 (a few measurements far before the grasp, then one at the grasp 6 mm off the others' line,
    nothing past it) moves it by that whole 6 mm, and the same pattern on the line by nothing."""
    from suture_perception.stereo.depth_fit import _grasp_influence

    rec = params.reconstruction
    t = np.arange(0.0, 210.0, 10.0)
    truth = 0.191 - 8e-6 * t
    sig = np.full(len(t), 3e-3)
    every = truth + np.random.default_rng(0).normal(0.0, 1e-4, len(t))
    assert _grasp_influence(t, every, sig, rec, 20) < 2e-4
    few = np.full(len(t), np.nan)
    few[[0, 1, 8, 12, 13, 14, 15, 20]] = truth[[0, 1, 8, 12, 13, 14, 15, 20]]
    sig[[0, 20]] = 0.4e-3, 1.4e-3
    assert _grasp_influence(t, few, sig, rec, 20) < 1e-6
    few[20] -= 6e-3
    assert _grasp_influence(t, few, sig, rec, 20) > 5e-3


def test_an_unmeasured_grasp_takes_the_depth_fit_at_any_disparity(scene_cache, params):
    """vga_thin seed 15: the thread runs along the epipolar lines up to the grasp, IPdIC interpolates the last key
    points' depths (hundreds of pixels of disparity: the depth fit does not run) and the 3D grasp came out 1.5 mm
    off. The depth fit for an unmeasured grasp (``reconstruction.depth_fit_grasp_min_sine``: the dense samples
    weighted by their crossing sine; off by default: bench_verify's silent wrong grasp at 0.05, glints 9 haze0.4, is
    now refused by ``depth_fit_grasp_max_influence_px``, a full re-measurement is pending) measures it: within
    0.5 mm, the fit not refused (no one measurement decides its grasp)."""
    params = params.replace(reconstruction__depth_fit_grasp_min_sine=0.05)
    scene = scene_cache.get("vga_thin", 15)
    tr = scene.truth
    args = (scene.left, tr["clicks"]["tip"], tr["clicks"]["grasp"])
    off = detect(*args, params.replace(reconstruction__depth_fit_grasp_min_sine=0.0), right=scene.right,
                 calib=scene.calib)
    assert off.depth_filled[-1] and _grasp_3d_error(scene, off) > 1.2e-3
    res = detect(*args, params, right=scene.right, calib=scene.calib)
    assert not res.depth_filled[-1]
    assert _grasp_3d_error(scene, res) < 0.5e-3
