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

"""The thread's own colour as evidence in the right image's darkness.

The darkness ``r`` is a grey measure (``left/darkness.py``): a shadow or a fold beside the thread, or a
vessel under a dyed thread, can be as dark as the thread or darker in the grey channel (a green thread's
green channel is bright, so its ``max`` grey is too). A profile across the thread then centres on the
thread and the shadow together, half a width or more to the shadow's side; where the thread runs near the
epipolar lines that across error moves the right grasp ``1 / sine`` times as far along them.

A shadow only darkens the surface it falls on: its colour (B, G, R) is the surface's times a factor. The part
of a pixel's colour no multiple of the surface's colour explains is its component along the unit vector ``u``
orthogonal to the surface's colour ``b`` in the plane of ``b`` and the thread's colour: ``e = x . u``, linear
in the pixel (a pixel holding a share ``f`` of thread has ``f`` times the thread's ``e``; a shadow, or the
surface at any brightness, about 0). The surface's colour is the median of the left image (a 3x3 box mean)
on both sides of the left key points, 1.5 widths plus 2 px off, the thread's the median at the key points.
A pixel's darkness is scaled by ``clip(e / (ipdic.hue_full_share e_thread), 0, 1)`` (at 1, by the share of
thread the pixel holds): a shadow loses its darkness, the thread keeps it. This is used only where the
thread's colour is distinct: ``e_thread`` at least ``ipdic.hue_min_separation`` times the larger spread (MAD)
of ``e`` over the thread's samples and over the surface's (its texture, the image noise); and only where the
grey fails: the thread's brightest channel at least ``ipdic.hue_grey_share`` of the surface's (a shadow that
darkens the surface to half is then as dark as the thread; a darker thread is the darkest thing there, and
gating it only adds the colour's noise to its profiles); and only for a thread coloured in its own right, its
channels' (max - min) / max at least ``ipdic.hue_thread_saturation``. An additive veil (haze, smoke, a tinted
light) breaks the model: it lightens a grey thread to the surface's brightness and gives it the veil's colour,
which no multiple of the surface's explains either, so the gate would follow the veil (bench_verify's haze 0.4
variant: grey threads at saturation 0.03-0.14 gated, two grasps 4-7 mm off; dyed threads 0.46-0.57). A grey
image, or a thread whose colour differs from the surface's by little more than that, keeps the grey darkness.

The right image's darkness is gated: IPdIC's right key points (the crossings refined on the right band's
darkness) and the depth fit's right profiles. Of the left key points only the grasp moves, across the thread
by what the gate changes in its own profile's centre (``recentred_grasp``), so that both views' grasps follow
the same evidence (a shadow's pull left in one view only is a depth error). The other left key points keep
their grey centring (the lit side's correction): moving them all put a thread under strong light 8 % short.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np

from ..left.darkness import ImageDarkness, sample_across
from ..left.grasp import profile_centres
from ..params import IpdicConfig
from .thread_trace import curve_tangents, unit_normals

_MIN_SAMPLES = 5  # key points needed to measure the colours (a median and its spread)


@dataclass(frozen=True)
class ThreadHue:
    """``weights`` (B, G, R): a pixel's colour dotted with them is its gate before clipping (``u`` over
    ``hue_full_share`` times the thread's ``e``)."""

    weights: np.ndarray

    def gate(self, image_box: np.ndarray) -> np.ndarray:
        """The darkness factor (float32, 0..1) of each pixel of a colour image crop."""
        e = cv2.transform(image_box.astype(np.float32), self.weights.reshape(1, 3).astype(np.float32))
        return np.clip(e.reshape(image_box.shape[:2]), 0.0, 1.0)


def _colours(image: np.ndarray, keypoints: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
    """The colours (B, G, R; 3x3 box means, the image noise down) at the key points (G, 3) and beside them on
    both sides (2G, 3)."""
    normal = unit_normals(curve_tangents(keypoints))
    off = 1.5 * float(width) + 2.0
    lo = np.floor(keypoints.min(axis=0) - off - 2.0).astype(int).clip(0)
    hi = np.ceil(keypoints.max(axis=0) + off + 3.0).astype(int)
    crop = cv2.blur(image[lo[1]:hi[1], lo[0]:hi[0]], (3, 3)).astype(np.float32)
    taus = np.array([-off, 0.0, off])
    samples = np.stack([sample_across(np.ascontiguousarray(crop[..., c]), lo.astype(float), keypoints, normal, taus)
                        for c in range(3)], axis=-1)  # (G, 3 offsets, 3 channels)
    return samples[:, 1], samples[:, [0, 2]].reshape(-1, 3)


def _mad(v: np.ndarray) -> float:
    return 1.4826 * float(np.median(np.abs(v - np.median(v))))


def thread_hue(left_image: np.ndarray | None, keypoints: np.ndarray, width: float, ip: IpdicConfig
               ) -> ThreadHue | None:
    """The gate of the thread's colour against the surface's beside it at the left key points (module
    docstring), or None when off (``ipdic.hue_min_separation`` 0), the image is grey or the thread's colour
    is not distinct."""
    k = float(ip.hue_min_separation)
    kp = np.asarray(keypoints, float)
    kp = kp[np.all(np.isfinite(kp), axis=1)]
    if k <= 0.0 or left_image is None or left_image.ndim != 3 or len(kp) < _MIN_SAMPLES:
        return None
    thread, surface = _colours(left_image, kp, width)
    level = np.median(surface, axis=0)
    t = np.median(thread, axis=0)
    if not float(level @ level) > 0.0 or float(t.max()) < float(ip.hue_grey_share) * float(level.max()):
        return None  # a thread much darker than the surface: the grey darkness tells it from a shadow
    if float(t.max() - t.min()) < float(ip.hue_thread_saturation) * float(t.max()):
        return None  # a grey thread: its colour is a veil's (haze, a tinted light), not its own
    b = level / np.linalg.norm(level)
    r = t - (t @ b) * b
    e_thread = float(np.linalg.norm(r))
    if not e_thread > 0.0:
        return None
    u = r / e_thread
    spread = max(_mad(thread @ u), _mad(surface @ u))
    if e_thread < k * spread:
        return None
    return ThreadHue(u / (float(ip.hue_full_share) * e_thread))


class HueDarkness(ImageDarkness):
    """An ``ImageDarkness`` whose ``ratio`` is scaled by a ``ThreadHue``'s gate of the same pixels."""

    def __init__(self, image: np.ndarray, cfg, hue: ThreadHue):
        super().__init__(image, cfg)
        self.hue = hue

    def ratio(self, box: tuple[int, int, int, int]) -> np.ndarray:
        ox, oy = self.region[:2]
        x0, y0, x1, y1 = box
        return super().ratio(box) * self.hue.gate(self.image[y0 + oy:y1 + oy, x0 + ox:x1 + ox])


def right_darkness(image: np.ndarray, cfg, hue: ThreadHue | None) -> ImageDarkness:
    """The right image's darkness, hue-gated when the thread's hue is distinct (``hue`` not None)."""
    return ImageDarkness(image, cfg) if hue is None else HueDarkness(image, cfg, hue)


def _gated(band, image: np.ndarray, hue: ThreadHue) -> np.ndarray:
    """The darkness of the ``binarize.Band`` ``band`` of ``image`` scaled by ``hue``'s gate."""
    x0, y0, x1, y1 = band.box
    return band.darkness * hue.gate(image[y0:y1, x0:x1])


def hued_thread(thread, image: np.ndarray, hue: ThreadHue | None):
    """``thread`` (a ``RightThread``) with its band's darkness hue-gated (the same thread when ``hue`` is None)."""
    band = getattr(thread, "band", None)
    if hue is None or band is None:
        return thread
    return replace(thread, band=replace(band, darkness=_gated(band, image, hue)))


def recentred_grasp(keypoints: np.ndarray, band, image: np.ndarray, hue: ThreadHue, width: float) -> np.ndarray:
    """The left grasp (the last of ``keypoints``, on the left ``band`` of ``image``) moved across the thread by
    what ``hue``'s gate changes in its darkness profile's centre (``grasp.profile_centres`` on the gated
    darkness minus on the grey one): the right grasp is centred on the gated darkness, and a shadow's pull
    left in one view only is a depth error. A profile the gate leaves alone keeps the grasp where it was."""
    pts = np.asarray(keypoints, float)
    normal = unit_normals(curve_tangents(pts))[-1:]
    origin = np.array([band.x0, band.y0], float)
    grey, hued = (profile_centres(pts[-1:], normal, d, origin, float(width), float(band.threshold))
                  for d in (band.darkness, _gated(band, image, hue)))
    return pts[-1] + (hued - grey)[0]
