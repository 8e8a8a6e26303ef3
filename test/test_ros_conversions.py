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

"""sensor_msgs <-> numpy conversions: every encoding, stride/length validation, outputs."""
import array

import numpy as np
import pytest
from sensor_msgs.msg import Image
from std_msgs.msg import Header

from suture_perception.geometry.camera import CameraModel
from suture_perception.errors import InputError
from suture_perception.geometry.pose import Pose
from suture_perception.ros import conversions as rc

RNG = np.random.default_rng(3)
H, W = 6, 5


def raw_image(encoding, payload: np.ndarray, pad=0, bigendian=0):
    """Image message with ``pad`` extra bytes per row (payload is (H, row_bytes) bytes)."""
    rows = np.ascontiguousarray(payload).view(np.uint8).reshape(payload.shape[0], -1)
    padded = np.concatenate([rows, np.full((rows.shape[0], pad), 77, np.uint8)], axis=1)
    msg = Image(height=rows.shape[0], width=W, encoding=encoding, is_bigendian=bigendian,
                step=padded.shape[1])
    msg.data = array.array("B", padded.tobytes())
    return msg


@pytest.mark.parametrize("pad", [0, 3])
def test_colour_encodings_decode_to_bgr(pad):
    bgr = RNG.integers(0, 256, (H, W, 3), dtype=np.uint8)
    cases = {
        "bgr8": bgr,
        "rgb8": bgr[..., ::-1],
        "bgra8": np.dstack([bgr, np.full((H, W), 9, np.uint8)]),
        "rgba8": np.dstack([bgr[..., ::-1], np.full((H, W), 9, np.uint8)]),
    }
    for enc, payload in cases.items():
        out = rc.image_to_numpy(raw_image(enc, payload, pad))
        assert out.shape == (H, W, 3) and out.dtype == np.uint8, enc
        np.testing.assert_array_equal(out, bgr, err_msg=enc)


def test_mono_encodings():
    grey = RNG.integers(0, 256, (H, W), dtype=np.uint8)
    np.testing.assert_array_equal(rc.image_to_numpy(raw_image("mono8", grey, pad=2)), grey)
    deep = RNG.integers(0, 65536, (H, W)).astype(np.uint16)
    expected = np.round(deep / 257.0).astype(np.uint8)
    little = rc.image_to_numpy(raw_image("mono16", deep.astype("<u2"), pad=4))
    big = rc.image_to_numpy(raw_image("mono16", deep.astype(">u2"), bigendian=1))
    np.testing.assert_array_equal(little, expected)
    np.testing.assert_array_equal(big, expected)


@pytest.mark.parametrize("encoding,pattern", [
    ("bayer_rggb8", ("R", "G", "G", "B")), ("bayer_bggr8", ("B", "G", "G", "R")),
    ("bayer_gbrg8", ("G", "B", "R", "G")), ("bayer_grbg8", ("G", "R", "B", "G")),
])
def test_bayer_demosaic_recovers_a_flat_colour(encoding, pattern):
    h, w = 16, 16
    value = {"B": 40, "G": 120, "R": 220}
    mosaic = np.zeros((h, w), np.uint8)
    for k, (dy, dx) in enumerate([(0, 0), (0, 1), (1, 0), (1, 1)]):
        mosaic[dy::2, dx::2] = value[pattern[k]]
    msg = Image(height=h, width=w, encoding=encoding, step=w)
    msg.data = array.array("B", mosaic.tobytes())
    out = rc.image_to_numpy(msg)
    centre = out[4:-4, 4:-4].reshape(-1, 3).mean(axis=0)
    np.testing.assert_allclose(centre, [40, 120, 220], atol=2)


def test_bad_images_raise_input_error():
    good = raw_image("mono8", np.zeros((H, W), np.uint8))
    with pytest.raises(InputError, match="unsupported image encoding 'yuv422'"):
        rc.image_to_numpy(Image(height=H, width=W, encoding="yuv422", step=2 * W, data=bytes(2 * W * H)))
    with pytest.raises(InputError, match="empty image"):
        rc.image_to_numpy(Image(height=0, width=0, encoding="mono8"))
    short = raw_image("mono8", np.zeros((H, W), np.uint8))
    short.data = short.data[:-1]
    with pytest.raises(InputError, match="expected step . height"):
        rc.image_to_numpy(short)
    narrow = raw_image("bgr8", np.zeros((H, W, 3), np.uint8))
    narrow.step = W * 3 - 1
    narrow.data = array.array("B", bytes(narrow.step * H))
    with pytest.raises(InputError, match="smaller than width"):
        rc.image_to_numpy(narrow)
    assert rc.image_to_numpy(good).shape == (H, W)


def test_numpy_data_field_is_accepted():
    """rosbags deserialises ``data`` as an ndarray; the decoder takes it as is."""
    grey = RNG.integers(0, 256, (H, W), dtype=np.uint8)
    msg = raw_image("mono8", grey)
    msg_like = type("Img", (), dict(height=H, width=W, encoding="mono8", step=W, is_bigendian=0,
                                    data=grey.reshape(-1).copy()))
    np.testing.assert_array_equal(rc.image_to_numpy(msg_like), rc.image_to_numpy(msg))


def test_numpy_to_image_round_trip_and_errors():
    for img in (RNG.integers(0, 256, (H, W, 3), dtype=np.uint8), RNG.integers(0, 256, (H, W), dtype=np.uint8)):
        msg = rc.numpy_to_image(img, frame_id="cam", stamp=rc.ns_to_stamp(1_234_000_000_567))
        assert msg.header.frame_id == "cam" and rc.stamp_to_ns(msg.header.stamp) == 1_234_000_000_567
        np.testing.assert_array_equal(rc.image_to_numpy(msg), img)
    deep = np.array([[0, 65535]], np.uint16)
    assert rc.numpy_to_image(deep).encoding == "mono16"
    with pytest.raises(InputError):
        rc.numpy_to_image(np.zeros((2, 2, 2), np.uint8))
    with pytest.raises(InputError):
        rc.numpy_to_image(np.zeros((2, 2), np.float32))
    with pytest.raises(InputError):
        rc.numpy_to_image(np.zeros((0, 3), np.uint8))


def test_camera_info_round_trip():
    K = np.array([[1000.0, 0, 760], [0, 1001.0, 515], [0, 0, 1]])
    P = np.hstack([K, [[-60.0], [0], [0]]])
    model = CameraModel(1536, 1024, K, [0.01, -0.02, 0.0, 0.0, 0.001], R=np.eye(3), P=P, name="right")
    msg = rc.model_to_camera_info(model, frame_id="right_optical")
    back = rc.camera_info_to_model(msg)
    assert back.size == (1536, 1024) and back.name == "right_optical"
    np.testing.assert_allclose(back.K, K)
    np.testing.assert_allclose(back.P, P)
    np.testing.assert_allclose(back.D, model.D)
    msg.k = [0.0] * 9
    with pytest.raises(InputError, match="uncalibrated"):
        rc.camera_info_to_model(msg)


def test_pose_path_and_markers():
    header = Header(frame_id="left_optical", stamp=rc.ns_to_stamp(42))
    pts = np.array([[0.0, 0, 0.1], [0.01, 0, 0.1], [0.02, 0.001, 0.1]])
    quats = np.tile([0.0, 0.0, 0.0, 1.0], (3, 1))
    path = rc.path_msg(pts, quats, header)
    assert len(path.poses) == 3 and path.header.frame_id == "left_optical"
    assert all(p.header.stamp == header.stamp for p in path.poses)
    assert path.poses[2].pose.position.y == pytest.approx(0.001)
    with pytest.raises(InputError):
        rc.path_msg(pts, quats[:2], header)
    pose = rc.pose_stamped(Pose(np.array([1.0, 2.0, 3.0]), np.array([0.0, 0.0, 0.6, 0.8])), header)
    assert (pose.pose.position.z, pose.pose.orientation.w) == (3.0, 0.8)
    markers = rc.thread_markers(pts, pts[0], pts[-1], 0.0201, header).markers
    assert [m.type for m in markers] == [4, 2, 2, 9]  # LINE_STRIP, SPHERE, SPHERE, TEXT_VIEW_FACING
    assert len(markers[0].points) == 3 and markers[3].text == "20.1 mm"
    assert all(m.header.frame_id == "left_optical" for m in markers)
    assert rc.delete_markers(header).markers[0].action == 3  # DELETEALL


def test_compressed_images_decode_like_raw_ones():
    """image_transport's compressed PNG/JPEG (bgr8, rgb8, mono8) -> the core's layout; depth maps
    and undecodable data are one-line input errors."""
    import cv2
    from sensor_msgs.msg import CompressedImage

    from suture_perception.ros.conversions import compressed_to_numpy

    def compressed(img, codec="png", quality=95):
        enc = "mono8" if img.ndim == 2 else "bgr8"
        data = cv2.imencode("." + codec, img, [cv2.IMWRITE_JPEG_QUALITY, quality] if codec == "jpeg" else [])[1]
        return CompressedImage(format=f"{enc}; {codec} compressed {enc}", data=data.tobytes())

    rng = np.random.default_rng(0)
    bgr = rng.integers(0, 256, (24, 32, 3), dtype=np.uint8)
    grey = bgr[..., 1].copy()
    assert np.array_equal(compressed_to_numpy(compressed(bgr)), bgr)
    assert np.array_equal(compressed_to_numpy(compressed(grey)), grey)
    smooth = cv2.GaussianBlur(bgr, (0, 0), 3)  # JPEG is lossy: compare on a smooth image
    jpeg = compressed_to_numpy(compressed(smooth, "jpeg", 100))
    assert jpeg.shape == smooth.shape and np.abs(jpeg.astype(int) - smooth).mean() < 2
    msg = CompressedImage(format="rgb8; png compressed rgb8")  # pixels packed as RGB
    msg.data = cv2.imencode(".png", bgr[..., ::-1])[1].tobytes()
    assert np.array_equal(compressed_to_numpy(msg), bgr)
    deep = CompressedImage(format="png")
    deep.data = cv2.imencode(".png", (grey.astype(np.uint16) * 257))[1].tobytes()
    assert np.array_equal(compressed_to_numpy(deep), grey)
    for fmt, data in (("16UC1; compressedDepth png", deep.data), ("jpeg", b"not an image"), ("png", b"")):
        with pytest.raises(InputError) as err:
            compressed_to_numpy(CompressedImage(format=fmt, data=data))
        assert "\n" not in str(err.value)
