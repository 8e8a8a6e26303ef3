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

"""Synthetic scene generator: exact truth, every scenario, determinism, sequences, CLI."""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from suture_perception.geometry.calibration import StereoCalibration
from suture_perception.tools.cli import main as cli_main
from suture_perception.errors import InputError
from suture_perception.synth import SCENARIOS, designated_grasp, generate_scene, generate_sequence, load_scene

W, H = 1536, 1024


def _gray(img: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY).astype(float)


def _sample(gray: np.ndarray, uv: np.ndarray) -> np.ndarray:
    uv = np.round(uv).astype(int)
    ok = (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
    return gray[uv[ok, 1], uv[ok, 0]]


@pytest.mark.parametrize("scenario,seed", [("1x", 0), ("2x", 0), ("tilted", 0)])
def test_truth_triangulates_through_saved_calibration(tmp_path, scene_cache, scenario, seed):
    scene = scene_cache.get(scenario, seed)
    folder = scene.save(tmp_path / "scene")
    calib = StereoCalibration.from_yaml_files(folder / "left.yaml", folder / "right.yaml")
    t = json.loads((folder / "truth.json").read_text())
    for uv_l, uv_r, X in ((t["tip_left"], t["tip_right"], t["tip"]),
                          (t["grasp_left"], t["grasp_right"], t["grasp"]),
                          (t["centreline_left"], t["centreline_right"], t["centreline"])):
        Xt, _ = calib.triangulate(np.atleast_2d(uv_l), np.atleast_2d(uv_r))
        assert np.abs(Xt - np.atleast_2d(X)).max() < 1e-6
    loaded = load_scene(folder)
    assert np.array_equal(loaded.left, scene.left) and np.array_equal(loaded.right, scene.right)
    assert loaded.truth == t and loaded.scenario == scenario and loaded.seed == seed


@pytest.mark.parametrize("scenario", list(SCENARIOS))
def test_every_scenario_renders(scene_cache, scenario):
    scene = scene_cache.get(scenario, 0)
    t = scene.truth
    spec = SCENARIOS[scenario]
    W, H = spec.image_size  # noqa: N806
    for img in (scene.left, scene.right):
        assert img.shape == (H, W, 3) and img.dtype == np.uint8
    X = np.asarray(t["centreline"])
    g = t["grasp_index"]
    step = np.linalg.norm(np.diff(X, axis=0), axis=1)
    assert step.max() <= 1e-4 + 1e-9
    assert t["length_tip_to_grasp"] == pytest.approx(step[:g].sum(), rel=1e-9)
    lo, hi = spec.tip_to_grasp_mm
    assert lo - 0.05 <= t["length_tip_to_grasp"] * 1e3 <= hi + 0.05
    if spec.shape in ("circle", "heart"):
        assert g == len(X) - 1
    assert t["self_crossing"] == (spec.shape == "crossing")
    assert (10 * spec.magnification <= t["px_per_mm"] <= 12 * spec.magnification)
    assert 1.5 < t["thread_width_px"] < (21 if spec.thread_diameter_m[1] > 0.5e-3 else 10)
    for side, img in (("left", scene.left), ("right", scene.right)):
        cl = np.asarray(t[f"centreline_{side}"])
        assert cl.min() > 0 and cl[:, 0].max() < W and cl[:, 1].max() < H
        tip = np.asarray(t[f"tip_{side}"])
        assert 40 <= tip[0] <= W - 40 and 40 <= tip[1] <= H - 40
        # the thread is darker than the background next to it
        gray = cv2.GaussianBlur(_gray(img), (0, 0), 0.7)
        body = cl[int(0.1 * g): g]
        tang = np.gradient(body, axis=0)
        normal = np.stack([-tang[:, 1], tang[:, 0]], 1) / np.linalg.norm(tang, axis=1, keepdims=True)
        off = 2.5 * t["thread_width_px"] + 6
        bg = np.concatenate([_sample(gray, body + off * normal), _sample(gray, body - off * normal)])
        assert np.median(_sample(gray, body)) < 0.75 * np.median(bg)
    clicks = t["clicks"]
    tip_err = np.linalg.norm(np.subtract(clicks["tip"], t["tip_left"]))
    assert 20 - 1e-6 <= tip_err <= 70 + 1e-6
    cl = np.asarray(t["centreline_left"])
    tangent = cl[min(g + 20, len(cl) - 1)] - cl[max(g - 20, 0)]
    tangent /= np.linalg.norm(tangent)
    d = np.subtract(clicks["grasp"], t["grasp_left"])
    assert 20 - 1e-6 <= abs(d[0] * tangent[1] - d[1] * tangent[0]) <= 60 + 1e-6
    assert abs(d @ tangent) <= 6 + 1e-6
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(cl, axis=0), axis=1))])
    for key, target in (("tip", 0), ("grasp", g)):  # no other stretch of thread nearer a click
        nearest = int(np.argmin(np.linalg.norm(cl - clicks[key], axis=1)))
        assert abs(arc[nearest] - arc[target]) <= 100.0
    for p in clicks.values():
        assert 0 <= p[0] < W and 0 <= p[1] < H


@pytest.mark.parametrize("scenario,seed", [("1x", 0), ("2x", 1), ("crossing", 0), ("circle_132", 0)])
def test_designated_grasp_is_the_click_foot_on_the_centreline(scene_cache, scenario, seed):
    t = scene_cache.get(scenario, seed).truth
    d = t["grasp_designated"]
    assert d == designated_grasp(t)  # stored at generation, recomputable from an older truth.json
    cl, X = np.asarray(t["centreline_left"]), np.asarray(t["centreline"])
    i, f = int(d["index"]), d["index"] % 1.0
    click = np.asarray(t["clicks"]["grasp"])
    # the foot: on the centreline, and no centreline point near the intended grasp is nearer the click
    assert np.linalg.norm(d["left"] - ((1 - f) * cl[i] + f * cl[min(i + 1, len(cl) - 1)])) < 1e-9
    g = t["grasp_index"]
    near = cl[max(g - 40, 0): g + 41]
    dense = near[:-1, None] + np.linspace(0, 1, 50)[None, :, None] * np.diff(near, axis=0)[:, None]
    assert np.linalg.norm(click - d["left"]) <= np.linalg.norm(dense - click, axis=2).min() + 1e-9
    assert abs(d["offset_px"]) <= 15.0  # the click's tangential error is at most 6 px
    calib = scene_cache.get(scenario, seed).calib
    uv_l, uv_r = calib.project(np.asarray(d["point"])[None])
    assert np.linalg.norm(uv_l[0] - d["left"]) < 0.05 and np.linalg.norm(uv_r[0] - d["right"]) < 0.05
    steps = np.linalg.norm(np.diff(X, axis=0), axis=1)
    assert d["length"] == pytest.approx(steps[:i].sum() + f * (steps[i] if i < len(steps) else 0.0), rel=1e-9)


@pytest.mark.parametrize("scenario, dyed", [("1x", False), ("dyed", True)])
def test_thread_colour_sets(scene_cache, scenario, dyed):
    colour = np.asarray(scene_cache.get(scenario, 0).truth["thread_colour"])
    if dyed:  # violet, blue or green: bright in one channel, dark in another
        assert colour.max() > 0.25 > colour.min()
    else:     # blue-black, green-black, dark brown, black: dark in every channel
        assert colour.max() < 0.25


def test_deterministic_from_seed(scene_cache):
    a = scene_cache.get("noisy_1x", 0)
    b = generate_scene("noisy_1x", 0)
    c = scene_cache.get("noisy_1x", 1)
    assert np.array_equal(a.left, b.left) and np.array_equal(a.right, b.right)
    assert a.truth == b.truth
    assert not np.array_equal(a.left, c.left) and a.truth["tip"] != c.truth["tip"]
    assert a.truth["frayed_fibres"] > 0 and a.truth["lint_items"] > 0


def test_bad_scenario_and_seed():
    with pytest.raises(InputError):
        generate_scene("nope", 0)
    with pytest.raises(InputError):
        generate_scene("1x", -1)
    with pytest.raises(InputError):
        generate_sequence("1x", 0, 3, "wobble")


def test_sequence_drop_and_move(scene_cache):
    drop = scene_cache.sequence("1x", 5, 3, "drop")  # rests, drops at frame 1, rests
    assert len(drop) == 3
    assert all(s.calib is drop[0].calib for s in drop)
    tips = np.array([s.truth["tip_left"] for s in drop])
    grasps = np.array([s.truth["grasp_left"] for s in drop])
    assert np.allclose(tips[1], tips[2])
    assert not np.array_equal(drop[1].left, drop[2].left)  # fresh sensor noise every frame
    jump = np.linalg.norm(tips[1] - tips[0])
    assert 25 <= jump <= 135
    assert np.abs(grasps - grasps[0]).max() < 1e-6  # the part beyond the bend stays
    assert drop[2].truth["length_tip_to_grasp"] == pytest.approx(drop[0].truth["length_tip_to_grasp"], rel=1e-6)
    move = scene_cache.sequence("2x", 6, 2, "move")
    tips = np.array([s.truth["tip_left"] for s in move])
    steps = np.linalg.norm(np.diff(tips, axis=0), axis=1)
    assert np.all(steps > 0.2) and np.all(steps < 40)
    entries = np.array([s.truth["centreline_left"][-1] for s in move])
    assert np.abs(entries - entries[0]).max() < 1e-6  # the thread stays in the tissue


def test_cli_writes_scenes_and_bag(tmp_path, capsys):
    from suture_perception.ros.bag_read import read_bag

    rc = cli_main(["synth", "--scenario", "cloth_15", "--count", "1", "--seed", "7", "--out", str(tmp_path / "s"),
                   "--bag", str(tmp_path / "b"), "--frames", "2", "--rate", "10", "--motion", "drop"])
    assert rc == 0
    folder = tmp_path / "s" / "cloth_15_7"
    for name in ("left.png", "right.png", "left.yaml", "right.yaml", "truth.json", "sequence.json"):
        assert (folder / name).is_file()
    topics = [m[0] for m in read_bag(tmp_path / "b")]
    assert sum(tp.endswith("left/image_raw") for tp in topics) == 2
    assert sum(tp.endswith("clicks") for tp in topics) == 2


@pytest.mark.parametrize("argv", [
    ["synth", "--scenario", "nope", "--out", "{tmp}"],
    ["synth", "--scenario", "1x", "--out", "{tmp}/file.txt/sub"],
    ["synth", "--scenario", "1x", "--count", "0", "--out", "{tmp}"],
    ["synth", "--scenario", "1x", "--motion", "wobble", "--bag", "{tmp}/b"],
    ["synth", "--scenario", "1x"],
])
def test_cli_bad_arguments_exit_2_one_line(tmp_path, capsys, argv):
    (tmp_path / "file.txt").write_text("x")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    try:
        rc = cli_main(argv)
    except SystemExit as exc:  # argparse usage errors
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err.strip()
    assert err and len(err.splitlines()) == 1


def test_new_scenario_fields_change_nothing_by_default():
    """The fields added for the user-data scenarios (image size, thread diameter, glints, epipolar
    placement, depth in baselines, calibration unit, the frayed tip's fibres) default to the old draws: the paper's
    scenarios render as before (their images and truth are pinned by these digests)."""
    import hashlib

    digest = {("1x", 0): "53809b3f5fb23bb673b4062c1572adfb", ("tilted", 7): "2f6c28515aefa2d3d7af41476c1f6c17",
              ("crossing", 0): "2be37179c421b2121cfd5799e6cc3c0e", ("dyed", 7): "17d3968dfadf83e645fcdc6c44bb1411",
              ("noisy_1x", 0): "fe9ed3947118cd4d2e3027e4aaeba66b", ("noisy_2x", 3): "1adc171f66f5f290cc217c31fbae0aa9"}
    for (name, seed), want in digest.items():
        s = generate_scene(name, seed)
        got = hashlib.md5(s.left.tobytes() + s.right.tobytes() + json.dumps(s.truth, sort_keys=True).encode())
        assert got.hexdigest() == want, (name, seed)


def test_user_data_scenarios(scene_cache):
    """glints (bright across the whole thread for 2-8 px), 640x480 with 3-5 / 2-3 px threads, a white
    drape, 20-25 baselines away."""
    g = scene_cache.get("glints", 0)
    t = g.truth
    X = np.asarray(t["centreline"])
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(X, axis=0), axis=1))])
    assert sum(len(v) for v in t["glints_m"]) >= 1
    for cam, img in enumerate((g.left, g.right)):
        uv = np.asarray(t["centreline_left" if cam == 0 else "centreline_right"])
        gray = _gray(img)
        for centre, half, _ in t["glints_m"][cam]:
            at = uv[np.searchsorted(s, centre)]
            ahead = uv[np.searchsorted(s, centre + half + 1e-3)]  # 1 mm on: the dark thread again
            assert _sample(gray, at[None])[0] > 1.5 * _sample(gray, ahead[None])[0]
            length_px = 2 * (half - 0.5 * t["thread_diameter_m"]) * t["px_per_mm"] * 1e3
            assert 2.0 - 1e-6 <= length_px <= 8.0 + 1e-6
    for name, lo, hi in (("vga", 3.0, 5.0), ("vga_thin", 1.8, 3.2)):
        v = scene_cache.get(name, 0)
        assert v.left.shape == (480, 640, 3) and v.calib.image_size == (640, 480)
        assert lo <= v.truth["thread_width_px"] <= hi
    d = scene_cache.get("drape", 0)
    assert d.truth["background"] == "drape" and np.median(_gray(d.left)) > 170
    f = scene_cache.get("far", 0).truth["rig"]
    assert 20.0 <= f["working_distance_m"] / f["baseline_m"] <= 25.0


def test_thick_frayed_scenarios(scene_cache):
    """thick_frayed: 12-20 px threads at 2X with 4-9 long loose fibres at the tip; frayed_1x: the same
    fibres at 1X; the operator's clicks as far off as Table I's manual errors (tip 20-70 px, grasp
    20-60 px to the side)."""
    for name, lo, hi in (("thick_frayed", 11.5, 20.5), ("frayed_1x", 1.8, 4.5)):
        for seed in (0, 1):
            t = scene_cache.get(name, seed).truth
            assert lo <= t["thread_width_px"] <= hi and 4 <= t["frayed_fibres"] <= 9
            assert 20.0 - 1e-6 <= t["click_error_px"]["tip"] <= 70.0 + 1e-6
            assert 19.0 <= t["click_error_px"]["grasp"] <= 61.0
    assert scene_cache.get("thick_frayed", 0).truth["magnification"] == 2


def test_epipolar_scenario_runs_along_the_epipolar_lines(scene_cache):
    """Most of the thread from the tip to the grasp within 15 deg of its epipolar lines."""
    from suture_perception.stereo.depth_fill import crossing_angles

    shares = []
    for seed in range(4):
        sc = scene_cache.get("epipolar", seed)
        uv = np.asarray(sc.truth["centreline_left"])[: sc.truth["grasp_index"] + 1: 10]
        shares.append(np.mean(np.degrees(crossing_angles(sc.calib, sc.calib.left.undistort(uv)))[1:] < 15.0))
    assert min(shares) > 0.5 and np.mean(shares) > 0.65


def test_calibration_written_in_millimetres(scene_cache, tmp_path):
    """mm_calib: the right camera's projection matrix and the OpenCV stereo.yaml hold the baseline in mm;
    the scene's own calibration and truth stay in metres."""
    import yaml

    sc = scene_cache.get("mm_calib", 0)
    d = sc.save(tmp_path / "s")
    P = np.asarray(yaml.safe_load((d / "right.yaml").read_text())["projection_matrix"]["data"]).reshape(3, 4)
    assert P[0, 3] == pytest.approx(sc.calib.right.P[0, 3] * 1e3)
    fs = cv2.FileStorage(str(d / "stereo.yaml"), cv2.FILE_STORAGE_READ)
    T = fs.getNode("T").mat().ravel()
    fs.release()
    assert np.allclose(T, np.asarray(sc.calib.T) * 1e3)
    assert 0.02 <= sc.calib.baseline <= 0.04 and json.loads((d / "truth.json").read_text())["calibration_unit"] == "mm"
