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

"""Tests of suture_perception.geometry.calibration (camera models, stereo geometry, file formats)."""
from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import yaml

from suture_perception.geometry.camera import CameraModel
from suture_perception.geometry.calibration import StereoCalibration
from suture_perception.errors import InputError

K1 = np.array([[2400.0, 0.0, 770.0], [0.0, 2405.0, 515.0], [0.0, 0.0, 1.0]])
K2 = np.array([[2380.0, 0.0, 760.0], [0.0, 2390.0, 520.0], [0.0, 0.0, 1.0]])
D1 = np.array([-0.12, 0.3, 0.001, -0.0008, -0.5])
D2 = np.array([-0.1, 0.2, -0.0005, 0.001, 0.1])
# strong rational distortion (a wide-angle lens)
D1R = np.array([0.9, -0.3, 0.001, -0.0008, 0.05, 1.2, 0.1, 0.02])
D2R = np.array([0.7, -0.2, -0.0005, 0.001, 0.04, 1.0, 0.05, 0.01])
R_LR = cv2.Rodrigues(np.array([0.02, -0.12, 0.01]))[0]   # converging rig
T_LR = np.array([-0.03, 0.001, 0.004])
SIZE = (1536, 1024)


def make_rig(model: str = "plumb_bob") -> StereoCalibration:
    d1, d2 = (D1, D2) if model == "plumb_bob" else (D1R, D2R)
    return StereoCalibration.from_extrinsics(K1, d1, K2, d2, R_LR, T_LR, SIZE, model)


def scene_points(cal: StereoCalibration, n: int = 500, seed: int = 0) -> np.ndarray:
    """Random points in the working volume that are visible in both images."""
    rng = np.random.default_rng(seed)
    X = np.column_stack([rng.uniform(-0.04, 0.04, 4 * n), rng.uniform(-0.03, 0.03, 4 * n),
                         rng.uniform(0.15, 0.3, 4 * n)])
    ul, ur = cal.project(X)
    keep = cal.left.inside(ul) & cal.right.inside(ur)
    assert keep.sum() >= n
    return X[keep][:n]


@pytest.fixture(scope="module", params=["plumb_bob", "rational_polynomial"])
def rig(request) -> StereoCalibration:
    return make_rig(request.param)


def test_project_matches_opencv(rig):
    X = scene_points(rig)
    ul, ur = rig.project(X)
    ref_l = cv2.projectPoints(X, np.zeros(3), np.zeros(3), rig.left.K, rig.left.D)[0].reshape(-1, 2)
    rv = cv2.Rodrigues(rig.R)[0]
    ref_r = cv2.projectPoints(X, rv, rig.T, rig.right.K, rig.right.D)[0].reshape(-1, 2)
    assert np.abs(ul - ref_l).max() < 1e-8
    assert np.abs(ur - ref_r).max() < 1e-8
    assert np.isnan(rig.left.project([[0.0, 0.0, -1.0]])).all()


def test_undistort_accuracy(rig):
    X = scene_points(rig)
    ul, _ = rig.project(X)
    ideal = (X[:, :2] / X[:, 2:]) @ rig.left.K[:2, :2].T + rig.left.K[:2, 2]
    assert np.abs(rig.left.undistort(ul) - ideal).max() < 1e-6
    # image corners, where the distortion is largest
    w, h = SIZE
    corners = np.array([[0.0, 0.0], [w - 1, 0.0], [0.0, h - 1], [w - 1, h - 1]])
    back = rig.left.distorted_pixels(rig.left.undistort_normalized(corners))
    assert np.abs(back - corners).max() < 1e-6
    assert np.abs(rig.left.distort(rig.left.undistort(corners)) - corners).max() < 1e-6
    assert np.abs(rig.left.distort(ideal) - ul).max() < 1e-6


def test_undistort_non_finite_rows(rig):
    """NaN rows stay NaN and leave the other rows as they are; no points: an empty result."""
    X = scene_points(rig, n=20)
    ul, _ = rig.project(X)
    mixed = ul.copy()
    mixed[[3, 11]] = np.nan
    out = rig.left.undistort(mixed)
    assert np.isnan(out[[3, 11]]).all()
    keep = np.isfinite(mixed[:, 0])
    assert np.array_equal(out[keep], rig.left.undistort(mixed[keep]))
    assert rig.left.undistort(np.zeros((0, 2))).shape == (0, 2)
    assert np.isnan(rig.left.undistort_normalized([[np.nan, 1.0]])).all()


def test_triangulation_exact(rig):
    X = scene_points(rig)
    ul, ur = rig.project(X)
    Xt, err = rig.triangulate(ul, ur)
    assert Xt.shape == (len(X), 3) and err.shape == (len(X),)
    assert np.abs(Xt - X).max() < 1e-6  # < 1 micrometre
    assert err.max() < 1e-6


def test_triangulation_noise_and_degenerate():
    rig = make_rig()
    X = scene_points(rig, 50)
    ul, ur = rig.project(X)
    ur_noisy = ur + [0.0, 3.0]  # vertical offset: off the epipolar line
    _, err = rig.triangulate(ul, ur_noisy)
    assert np.all(err > 0.5) and np.all(np.isfinite(err))
    Xt, err = rig.triangulate(np.array([[np.nan, 1.0]]), ur[:1])
    assert np.isinf(err[0])
    X0, e0 = rig.triangulate(np.zeros((0, 2)), np.zeros((0, 2)))
    assert X0.shape == (0, 3) and e0.shape == (0,)
    with pytest.raises(InputError):
        rig.triangulate(ul, ur[:-1])


def test_fundamental_epipolar(rig):
    X = scene_points(rig)
    ul, ur = rig.project(X)
    xl = np.column_stack([rig.left.undistort(ul), np.ones(len(X))])
    xr = np.column_stack([rig.right.undistort(ur), np.ones(len(X))])
    F = rig.fundamental
    assert abs(np.linalg.det(F)) < 1e-12 and np.linalg.matrix_rank(F, tol=1e-9) == 2
    assert np.abs(np.einsum("ij,jk,ik->i", xr, F, xl)).max() < 1e-9
    line = rig.epipolar_line(ul[0])
    assert line.shape == (3,) and abs(np.hypot(line[0], line[1]) - 1.0) < 1e-12
    assert abs(line @ xr[0]) < 1e-6  # pixels
    assert rig.epipolar_distance(ul, ur).max() < 1e-6
    assert rig.epipolar_distance(ul, ur + [0.0, 2.0]).min() > 0.1


def test_epipolar_curve_passes_through_match(rig):
    X = scene_points(rig, 20)
    ul, ur = rig.project(X)
    for i in range(len(X)):
        curve = rig.epipolar_curve(ul[i], [0.1, X[i, 2], 0.5])
        assert curve.shape == (3, 2)
        assert np.abs(curve[1] - ur[i]).max() < 1e-6
    zmin, zmax = rig.depth_range()
    assert 0 < zmin < 0.15 < 0.3 < zmax


def test_from_models_recovers_extrinsics(rig):
    rec = StereoCalibration.from_models(rig.left, rig.right)
    assert np.abs(rec.R - R_LR).max() < 1e-9
    assert np.abs(rec.T - T_LR).max() < 1e-9


def test_ros_yaml_round_trip(tmp_path, rig):
    lp, rp = tmp_path / "left.yaml", tmp_path / "right.yaml"
    rig.left.to_yaml(lp)
    rig.right.to_yaml(rp)
    doc = yaml.safe_load(lp.read_text())
    assert doc["camera_matrix"]["rows"] == 3 and doc["projection_matrix"]["cols"] == 4
    assert doc["distortion_model"] == rig.left.distortion_model
    back = StereoCalibration.from_yaml_files(lp, rp)
    assert back.left == rig.left and back.right == rig.right
    assert back.left != rig.right
    assert np.abs(back.R - R_LR).max() < 1e-9 and np.abs(back.T - T_LR).max() < 1e-9
    # and again: models -> YAML -> models is a fixed point
    back.left.to_yaml(tmp_path / "l2.yaml")
    assert yaml.safe_load((tmp_path / "l2.yaml").read_text()) == doc


def test_ros_yaml_round_trip_of_a_vertical_rig(tmp_path):
    """A rig with the right camera below the left (the rectified translation along y, ``P[1,3]``)."""
    T = np.array([0.001, -0.03, 0.004])
    rig = StereoCalibration.from_extrinsics(K1, D1, K2, D2, R_LR, T, SIZE)
    assert abs(rig.right.P[1, 3]) > 10.0 * abs(rig.right.P[0, 3])
    rig.left.to_yaml(tmp_path / "left.yaml")
    rig.right.to_yaml(tmp_path / "right.yaml")
    back = StereoCalibration.from_yaml_files(tmp_path / "left.yaml", tmp_path / "right.yaml")
    assert np.abs(back.R - R_LR).max() < 1e-9 and np.abs(back.T - T).max() < 1e-9
    X = scene_points(back, 10)
    ul, ur = back.project(X)
    assert back.epipolar_distance(ul, ur).max() < 1e-6


@pytest.mark.parametrize("ext", ["yaml", "xml"])
def test_opencv_filestorage_round_trip(tmp_path, rig, ext):
    path = tmp_path / f"stereo.{ext}"
    rig.to_opencv_yaml(path)
    back = StereoCalibration.from_opencv_yaml(path)
    assert back.left.distortion_model == rig.left.distortion_model
    assert np.array_equal(back.left.K, rig.left.K) and np.array_equal(back.right.D, rig.right.D)
    assert np.abs(back.R - rig.R).max() < 1e-12 and np.abs(back.T - rig.T).max() < 1e-15
    assert np.abs(back.right.P - rig.right.P).max() < 1e-9


def test_opencv_file_written_by_opencv(tmp_path):
    """A file as a typical cv2.stereoCalibrate script writes it: R as a Rodrigues vector,
    the image size as a ``size`` node, no distortion model (inferred from D)."""
    path = tmp_path / "calib.yml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("K1", K1)
    fs.write("D1", D1R[None])
    fs.write("K2", K2)
    fs.write("D2", D2R[None])
    fs.write("R", cv2.Rodrigues(R_LR)[0])
    fs.write("T", T_LR)
    fs.write("size", np.array([[SIZE[0], SIZE[1]]], dtype=np.int32))
    fs.release()
    cal = StereoCalibration.from_opencv_yaml(path)
    assert cal.left.distortion_model == "rational_polynomial"
    assert cal.image_size == SIZE
    assert np.abs(cal.R - R_LR).max() < 1e-12


def test_opencv_files_with_other_key_names(tmp_path, rig):
    """``M1``/``cameraMatrix1`` names, the rig split over two files, the size passed by the caller."""
    intr, extr = tmp_path / "intrinsics.yml", tmp_path / "extrinsics.xml"
    for path, entries in ((intr, {"cameraMatrix1": rig.left.K, "distCoeffs1": rig.left.D[None], "M2": rig.right.K,
                                  "D2": rig.right.D[None]}), (extr, {"R": rig.R, "T": rig.T.reshape(3, 1)})):
        fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
        for key, value in entries.items():
            fs.write(key, value)
        fs.release()
    with pytest.raises(InputError, match="image_width"):
        StereoCalibration.from_opencv_yaml([intr, extr])
    back = StereoCalibration.from_opencv_yaml([intr, extr], image_size=rig.image_size)
    assert back.image_size == rig.image_size
    assert np.array_equal(back.left.K, rig.left.K) and np.array_equal(back.right.D, rig.right.D)
    assert np.abs(back.R - rig.R).max() < 1e-12 and np.abs(back.T - rig.T).max() < 1e-15
    with pytest.raises(InputError, match="K1"):  # the extrinsics file alone: R and T, no K1
        StereoCalibration.from_opencv_yaml([extr], image_size=rig.image_size)


def test_camera_info_duck_typed(rig):
    m = rig.right
    msg = SimpleNamespace(width=m.width, height=m.height, distortion_model=m.distortion_model,
                          d=list(m.D), k=list(m.K.ravel()), r=list(m.R.ravel()), p=list(m.P.ravel()),
                          header=SimpleNamespace(frame_id="cam_right_optical"))
    cm = CameraModel.from_camera_info(msg)
    assert cm.name == "cam_right_optical"
    assert np.array_equal(cm.K, m.K) and np.array_equal(cm.P, m.P) and np.array_equal(cm.D, m.D)
    msg.k = [0.0] * 9
    with pytest.raises(InputError, match="uncalibrated"):
        CameraModel.from_camera_info(msg)


def _one_line(exc: pytest.ExceptionInfo) -> str:
    text = str(exc.value)
    assert "\n" not in text and text
    return text


def _good_dict() -> dict:
    return make_rig().left.to_dict()


@pytest.mark.parametrize(
    "mutate, fragment",
    [
        (lambda d: d.pop("camera_matrix"), "camera_matrix"),
        (lambda d: d["camera_matrix"].update(data=[1.0] * 8), "camera_matrix"),
        (lambda d: d["camera_matrix"]["data"].__setitem__(0, -5.0), "focal"),
        (lambda d: d["camera_matrix"]["data"].__setitem__(0, float("nan")), "non-finite"),
        (lambda d: d.update(image_width=0), "size"),
        (lambda d: d.update(distortion_model="fisheye9"), "distortion_model"),
        (lambda d: d["distortion_coefficients"].update(data=[0.1, 0.2, 0.0], cols=3), "distortion coefficients"),
        (lambda d: d["rectification_matrix"].update(data=[2.0, 0, 0, 0, 1, 0, 0, 0, 1]), "rotation"),
        (lambda d: d["camera_matrix"].update(data="abc"), "numbers"),
    ],
)
def test_bad_camera_dict_rejected(tmp_path, mutate, fragment):
    d = _good_dict()
    mutate(d)
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(d))
    with pytest.raises(InputError) as exc:
        CameraModel.from_yaml(path)
    text = _one_line(exc)
    assert fragment in text and str(path) in text


def test_corrupt_or_missing_files(tmp_path):
    bad = tmp_path / "corrupt.yaml"
    bad.write_text("image_width: [1, 2\n  camera_matrix: {")
    with pytest.raises(InputError) as exc:
        CameraModel.from_yaml(bad)
    assert str(bad) in _one_line(exc)
    with pytest.raises(InputError) as exc:
        CameraModel.from_yaml(tmp_path / "nope.yaml")
    _one_line(exc)
    binary = tmp_path / "binary.yaml"
    binary.write_bytes(b"image_width: \x9c\xff\x00")
    with pytest.raises(InputError) as exc:
        CameraModel.from_yaml(binary)
    assert "not UTF-8" in _one_line(exc)
    with pytest.raises(InputError) as exc:
        StereoCalibration.from_opencv_yaml(tmp_path / "nope.yml")
    _one_line(exc)
    with pytest.raises(InputError) as exc:
        StereoCalibration.from_opencv_yaml(bad)
    _one_line(exc)
    half = tmp_path / "half.yml"
    fs = cv2.FileStorage(str(half), cv2.FILE_STORAGE_WRITE)
    fs.write("K1", K1)
    fs.release()
    with pytest.raises(InputError, match="D1"):
        StereoCalibration.from_opencv_yaml(half)


def test_bad_rigs_rejected():
    rig = make_rig()
    with pytest.raises(InputError, match="zero"):
        StereoCalibration.from_extrinsics(K1, D1, K2, D2, R_LR, np.zeros(3), SIZE)
    with pytest.raises(InputError, match="metres"):
        StereoCalibration(rig.left, rig.right, R_LR, T_LR * 1000.0)
    with pytest.raises(InputError, match="rotation"):
        StereoCalibration(rig.left, rig.right, R_LR * 1.1, T_LR)
    other = CameraModel(1280, 1024, K2, D2, name="small")
    with pytest.raises(InputError, match="sizes"):
        StereoCalibration(rig.left, other, R_LR, T_LR)
    # swapped cameras: the left P has the baseline column
    with pytest.raises(InputError, match="translation"):
        StereoCalibration.from_models(rig.right, rig.left)
    # two unrectified monocular calibrations: no baseline in P
    mono_l = CameraModel(*SIZE, K1, D1, name="l")
    mono_r = CameraModel(*SIZE, K1, D2, name="r")
    with pytest.raises(InputError, match="baseline"):
        StereoCalibration.from_models(mono_l, mono_r)
    # rectified focal lengths differ
    P2 = rig.right.P.copy()
    P2[0, 0] *= 1.01
    bad_r = CameraModel(*SIZE, rig.right.K, rig.right.D, R=rig.right.R, P=P2, name="r")
    with pytest.raises(InputError, match="consistent"):
        StereoCalibration.from_models(rig.left, bad_r)
    # a vertical component in the rectified translation
    P2 = rig.right.P.copy()
    P2[1, 3] = 0.5 * P2[0, 3]
    bad_r = CameraModel(*SIZE, rig.right.K, rig.right.D, R=rig.right.R, P=P2, name="r")
    with pytest.raises(InputError, match="neither along x nor along y"):
        StereoCalibration.from_models(rig.left, bad_r)


def test_real_camera_info_message(rig):
    """The same through a real sensor_msgs/CameraInfo (array.array d, numpy k/r/p)."""
    msgs = pytest.importorskip("sensor_msgs.msg")
    m = rig.left
    msg = msgs.CameraInfo(width=m.width, height=m.height, distortion_model=m.distortion_model,
                          d=m.D.tolist(), k=m.K.ravel(), r=m.R.ravel(), p=m.P.ravel())
    msg.header.frame_id = "left_optical"
    cm = CameraModel.from_camera_info(msg)
    assert cm == CameraModel(m.width, m.height, m.K, m.D, m.distortion_model, m.R, m.P, "left_optical")


def test_from_models_without_zero_disparity():
    """Rectified principal points may differ between the cameras (no CALIB_ZERO_DISPARITY)."""
    R1, R2, P1, P2, *_ = cv2.stereoRectify(K1, D1, K2, D2, SIZE, R_LR, T_LR, flags=0, alpha=0.5)
    assert abs(P1[0, 2] - P2[0, 2]) > 1.0
    left = CameraModel(*SIZE, K1, D1, R=R1, P=P1, name="l")
    right = CameraModel(*SIZE, K2, D2, R=R2, P=P2, name="r")
    rec = StereoCalibration.from_models(left, right)
    assert np.abs(rec.R - R_LR).max() < 1e-9 and np.abs(rec.T - T_LR).max() < 1e-9


# ------------------------------------------------------------------ degenerate and absurd models
def _info(model: CameraModel, **changes) -> SimpleNamespace:
    fields = dict(width=model.width, height=model.height, distortion_model=model.distortion_model,
                  d=list(model.D), k=list(model.K.ravel()), r=list(model.R.ravel()), p=list(model.P.ravel()))
    fields.update(changes)
    return SimpleNamespace(**fields)


def test_singular_projections_are_rejected_up_front():
    """Both P's with an all-zero third row were consistent with each other and crashed
    ``from_models`` with LinAlgError (issue #20); such a P is not a projection."""
    rig = make_rig()
    for side in (rig.left, rig.right):
        p = side.P.copy()
        p[2] = 0.0
        with pytest.raises(InputError, match="singular or non-rectified projection"):
            CameraModel.from_camera_info(_info(side, p=list(p.ravel())))
    p = rig.right.P.copy()
    p[1, 0] = 5.0
    with pytest.raises(InputError, match="singular or non-rectified"):
        CameraModel(*SIZE, K2, D2, P=p)


def test_baselines_of_the_wrong_sign_or_zero_name_the_calibration():
    rig = make_rig()
    for axis in (0, 1):
        p = rig.right.P.copy()
        p[0, 3], p[1, 3] = 0.0, 0.0
        p[axis, 3] = 50.0  # positive: the right camera left of (above) the left one
        right = CameraModel(*SIZE, rig.right.K, rig.right.D, R=rig.right.R, P=p, name="cam_r")
        with pytest.raises(InputError, match=rf"'cam_r'.*P\[{axis},3\] = 50 is positive.*wrong sign"):
            StereoCalibration.from_models(rig.left, right)
    p[0, 3] = p[1, 3] = 0.0
    with pytest.raises(InputError, match="no baseline"):
        StereoCalibration.from_models(rig.left, CameraModel(*SIZE, rig.right.K, rig.right.D, R=rig.right.R, P=p))
    with pytest.raises(InputError, match="wrong sign"):  # swapped cameras in an extrinsic calibration
        StereoCalibration.from_extrinsics(K1, D1, K2, D2, np.eye(3), [0.03, 0.0, 0.0], SIZE)


@pytest.mark.parametrize("D, what", [
    ([-5.0, 0.0, 0.0, 0.0, 0.0], "folds the image"),      # the k1 = -5: 175 million grid points
    ([-0.5, 0.0, 0.0, 0.0, 0.0], "folds the image"),      # turns back just before the corner
    ([0.0, 0.0, 0.0, 0.0, -40.0], "folds the image"),
    ([1e6, 0.0, 0.0, 0.0, 0.0], "implausible"),           # the whole image from a pinhole's speck
    ([0.0, 0.0, 0.0, 0.0, 0.0, 3.0, 0.0, 0.0], "folds the image"),   # a denominator that wins
])
def test_distortions_that_fold_or_blow_up_the_image_are_rejected(D, what):
    K = np.array([[1000.0, 0.0, 768.0], [0.0, 1000.0, 512.0], [0.0, 0.0, 1.0]])
    model = "plumb_bob" if len(D) == 5 else "rational_polynomial"
    with pytest.raises(InputError, match=what):
        CameraModel(*SIZE, K, D, model)


def test_real_lenses_pass_the_distortion_check():
    make_rig("plumb_bob"), make_rig("rational_polynomial")  # the strong wide-angle D1R, D2R included
    K = np.array([[1000.0, 0.0, 768.0], [0.0, 1000.0, 512.0], [0.0, 0.0, 1.0]])
    for D in ([-0.3, 0.1, 0.0, 0.0, 0.0], [0.5, 0.0, 0.0, 0.0, 0.0], [-0.4, 0.15, 0.001, 0.001, -0.02]):
        CameraModel(*SIZE, K, D)


def test_derived_caches_are_bounded_and_free_what_they_drop():
    """A value that holds its calibration (ipdic's geometry does) kept the calibration alive for
    ever: 1.2 MB per new calibration (issue #20). The cache keeps a few, least recently used out."""
    import gc
    import weakref

    from suture_perception.geometry.calibration import CalibrationCache

    cache = CalibrationCache(size=3)
    refs = []
    for i in range(10):
        rig = make_rig()
        refs.append(weakref.ref(rig))
        assert cache.get(rig, "k", lambda: {"calib": rig, "blob": np.zeros(100_000)})["calib"] is rig
        del rig
    gc.collect()
    alive = [i for i, r in enumerate(refs) if r() is not None]
    assert alive == [7, 8, 9] and len(cache) == 3
    kept = refs[8]()
    assert cache.get(kept, "k", lambda: None)["calib"] is kept  # a hit refreshes it
    cache.get(make_rig(), "k", lambda: {})
    gc.collect()
    assert refs[7]() is None and refs[8]() is not None


@pytest.mark.parametrize("change, what", [
    (dict(K=[[1000.0, 1e300, 768.0], [0.0, 1000.0, 512.0], [0.0, 0.0, 1.0]]), "implausible"),   # the fuzz run's
    (dict(K=[[1000.0, 0.0, -1e300], [0.0, 1000.0, 512.0], [0.0, 0.0, 1.0]]), "principal point"),
    (dict(K=[[1000.0, 0.0, 768.0], [0.0, 1e-3, 512.0], [0.0, 0.0, 1.0]]), "implausible"),
    (dict(D=[0.0, 0.0, 1e300, 0.0, 0.0]), "tangential distortion"),
])
def test_absurd_intrinsics_are_rejected(change, what):
    """Values that passed and then made V^C's grid or the undistortion unbounded (60 MB per geometry,
    'arange: cannot compute length' in the fuzz run)."""
    args = dict(K=[[1000.0, 0.0, 768.0], [0.0, 1000.0, 512.0], [0.0, 0.0, 1.0]], D=np.zeros(5))
    args.update(change)
    with pytest.raises(InputError, match=what):
        CameraModel(*SIZE, **args)


@pytest.mark.parametrize("value", ["abc", "3.5", "{a: 1}"])
def test_opencv_file_with_a_non_matrix_where_a_matrix_belongs(tmp_path, value):
    path = tmp_path / "calib.yml"
    path.write_text(f"%YAML:1.0\n---\nK1: {value}\n")
    with pytest.raises(InputError, match="K1 is not a matrix"):
        StereoCalibration.from_opencv_yaml(path)
