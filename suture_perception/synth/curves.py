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

"""Thread shapes in surface-plane coordinates (metres), sampled by arc length.

A shape is a dense polyline ``ab (N, 2)`` on the tissue plane, ordered from the cut tip
to where the thread enters the tissue, plus a height profile ``h (N,)`` above the plane
(the centreline of a thread resting on the surface is one radius above it). Shapes follow
the thread configurations of the paper's experiments (Section IV-A to IV-D): random smooth
curves, 132 mm quasi-circles and hearts ending at the exit point, self-crossing loops,
partly lifted sections.
"""
from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial import cKDTree

#: centreline sample spacing (metres); the truth is this dense (<= 0.1 mm required)
DS = 5e-5


def n_samples(length: float) -> int:
    return int(round(length / DS)) + 1


def integrate_heading(theta: np.ndarray, ds: float = DS) -> np.ndarray:
    """Planar curve with heading ``theta`` (radians) at every sample, step ``ds``."""
    step = np.stack([np.cos(theta), np.sin(theta)], axis=1) * ds
    ab = np.zeros((len(theta), 2))
    ab[1:] = np.cumsum(0.5 * (step[1:] + step[:-1]), axis=0)
    return ab


def random_curvature(rng: np.random.Generator, n: int, kappa_max: float,
                     wavelengths: tuple[float, float] = (0.006, 0.05)) -> np.ndarray:
    """Smooth random curvature profile (1/m) of ``n`` samples: a few random sinusoids in arc
    length, rescaled to a random fraction of ``kappa_max``."""
    s = np.arange(n) * DS
    kappa = np.zeros(n)
    for _ in range(int(rng.integers(2, 6))):
        lam = math.exp(rng.uniform(math.log(wavelengths[0]), math.log(wavelengths[1])))
        kappa += rng.normal() * np.sin(2 * math.pi * s / lam + rng.uniform(0, 2 * math.pi))
    kappa += rng.normal(0.0, 0.5)  # a net bend
    peak = np.abs(kappa).max()
    return kappa * (rng.uniform(0.25, 1.0) * kappa_max / max(peak, 1e-12))


def resample(ab: np.ndarray, length: float | None = None) -> np.ndarray:
    """Re-sample a polyline to spacing ``DS``; if ``length`` is given, scale it to that length."""
    seg = np.linalg.norm(np.diff(ab, axis=0), axis=1)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    if length is not None:
        ab = ab * (length / s[-1])
        s = s * (length / s[-1])
    t = np.linspace(0.0, s[-1], n_samples(s[-1]))
    return np.stack([np.interp(t, s, ab[:, 0]), np.interp(t, s, ab[:, 1])], axis=1)


def resample_3d(ab: np.ndarray, h: np.ndarray, grasp_length: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Re-sample plane curve + height by *3D* arc length, so that the sample at index
    ``round(grasp_length / DS)`` lies exactly ``grasp_length`` from the tip along the 3D
    polyline (lifted sections make the 3D curve longer than its footprint).

    Returns ``(ab, h, S)`` with ``S`` the 3D arc length of the *old* samples (to map indices)."""
    S = np.concatenate([[0.0], np.cumsum(np.sqrt(np.sum(np.diff(ab, axis=0) ** 2, axis=1) + np.diff(h) ** 2))])
    step = grasp_length / max(1, round(grasp_length / DS))
    t = np.arange(0.0, S[-1] + 1e-12, step)
    if S[-1] - t[-1] > 1e-3 * step:
        t = np.append(t, S[-1])
    out = np.stack([np.interp(t, S, ab[:, 0]), np.interp(t, S, ab[:, 1]), np.interp(t, S, h)], axis=1)
    return out[:, :2], out[:, 2], S / step


def arc_length(ab: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(ab, axis=0), axis=1))])


def close_pairs(ab: np.ndarray, distance: float, min_arc: float) -> np.ndarray:
    """Index pairs ``(i, j)`` (i < j) of samples closer than ``distance`` in the plane but more
    than ``min_arc`` apart along the curve: the places where the curve meets itself."""
    step = max(1, int(distance / DS / 3))
    idx = np.arange(0, len(ab), step)
    pairs = cKDTree(ab[idx]).query_pairs(distance, output_type="ndarray")
    if len(pairs) == 0:
        return np.zeros((0, 2), int)
    i, j = idx[pairs[:, 0]], idx[pairs[:, 1]]
    keep = np.abs(j - i) * DS > min_arc
    return np.sort(np.stack([i[keep], j[keep]], axis=1), axis=1)


def crossings(ab: np.ndarray, min_arc: float = 2e-3) -> list[tuple[int, int]]:
    """Self-intersections of the planar polyline as sample index pairs (earlier, later)."""
    pairs = close_pairs(ab, 4 * DS, min_arc)
    out: list[tuple[int, int]] = []
    for i, j in pairs:
        if any(abs(i - a) * DS < min_arc and abs(j - b) * DS < min_arc for a, b in out):
            continue
        lo_i, hi_i = max(i - 60, 0), min(i + 60, len(ab) - 1)
        lo_j, hi_j = max(j - 60, 0), min(j + 60, len(ab) - 1)
        d = np.linalg.norm(ab[lo_i:hi_i, None] - ab[None, lo_j:hi_j], axis=2)
        a, b = np.unravel_index(np.argmin(d), d.shape)
        out.append((lo_i + int(a), lo_j + int(b)))
    return out


def smooth_bump(n: int, centre: float, width: float) -> np.ndarray:
    """C-infinity-looking bump in [0, 1] along sample index (raised cosine squared)."""
    x = (np.arange(n) - centre) / max(width, 1.0)
    return np.where(np.abs(x) < 1.0, np.cos(0.5 * math.pi * x) ** 2, 0.0)


# ---------------------------------------------------------------------- shapes
def random_thread(rng: np.random.Generator, tip_to_grasp: float, grasp_to_entry: float,
                  kappa_max: float) -> tuple[np.ndarray, int]:
    """A random smooth thread (no self contact); returns (ab, grasp_index)."""
    n = n_samples(tip_to_grasp + grasp_to_entry)
    for _ in range(200):
        theta = rng.uniform(0, 2 * math.pi) + np.cumsum(random_curvature(rng, n, kappa_max)) * DS
        ab = integrate_heading(theta)
        if len(close_pairs(ab, 1.5e-3, 4e-3)) == 0:
            return ab, n_samples(tip_to_grasp) - 1
    raise RuntimeError("could not draw a thread without self contact")


def crossing_thread(rng: np.random.Generator, tip_to_grasp: float, grasp_to_entry: float,
                    kappa_max: float) -> tuple[np.ndarray, int, tuple[int, int]]:
    """A thread with one self-crossing loop between the tip and the grasp point."""
    n = n_samples(tip_to_grasp + grasp_to_entry)
    g = n_samples(tip_to_grasp) - 1
    for _ in range(400):
        r_loop = rng.uniform(2.5e-3, 5e-3)
        loop_len = 2 * math.pi * r_loop * rng.uniform(1.05, 1.2)
        start = rng.uniform(0.2, 0.75) * (tip_to_grasp - loop_len)
        if start < 3e-3:
            continue
        i0, i1 = int(start / DS), int((start + loop_len) / DS)
        kappa = random_curvature(rng, n, kappa_max * 0.5)
        ramp = np.clip(np.minimum(np.arange(n) - i0, i1 - np.arange(n)) / (1.5e-3 / DS), 0.0, 1.0)
        loop = ramp * (2 * math.pi / ((i1 - i0 - 1.5e-3 / DS) * DS))
        kappa = kappa + rng.choice([-1.0, 1.0]) * loop
        theta = rng.uniform(0, 2 * math.pi) + np.cumsum(kappa) * DS
        ab = integrate_heading(theta)
        cr = crossings(ab)
        if len(cr) != 1 or not (cr[0][0] < g and cr[0][1] < g) or cr[0][0] * DS < 3e-3:
            continue
        i, j = cr[0]
        ti = ab[min(i + 1, n - 1)] - ab[max(i - 1, 0)]
        tj = ab[min(j + 1, n - 1)] - ab[max(j - 1, 0)]
        cosang = abs(ti @ tj) / (np.linalg.norm(ti) * np.linalg.norm(tj))
        if cosang > math.cos(math.radians(30)):
            continue  # too shallow a crossing: the branches would run along each other
        # the branches must only meet at the crossing
        far = close_pairs(ab, 1.2e-3, 4e-3)
        near_cross = (np.abs(far[:, 0] - i) * DS < 3e-3) & (np.abs(far[:, 1] - j) * DS < 3e-3)
        if np.all(near_cross):
            return ab, g, (i, j)
    raise RuntimeError("could not draw a self-crossing thread")


def closed_shape(rng: np.random.Generator, kind: str, length: float) -> np.ndarray:
    """132 mm quasi-circle or heart from the cut tip round to the exit point (the grasp point
    of Section IV-D); the two ends are a few millimetres apart."""
    for _ in range(200):
        if kind == "circle":
            gap = rng.uniform(0.05, 0.12) * 2 * math.pi
            t = np.linspace(0.5 * gap, 2 * math.pi - 0.5 * gap, 4000)
            r = 1.0 + sum(rng.normal(0, 0.035) * np.cos(k * t + rng.uniform(0, 2 * math.pi)) for k in (2, 3, 4))
            ab = np.stack([r * np.cos(t), r * np.sin(t) * rng.uniform(0.85, 1.0)], axis=1)
        else:
            d = rng.uniform(0.42, 0.6)
            t = np.linspace(d, 2 * math.pi - d, 4000)
            x = 16 * np.sin(t) ** 3
            y = -(13 * np.cos(t) - 5 * np.cos(2 * t) - 2 * np.cos(3 * t) - np.cos(4 * t))
            ab = np.stack([x, y], axis=1) * rng.uniform(0.95, 1.05, size=2)
            ab = gaussian_filter1d(ab, 70, axis=0, mode="nearest")  # a thread has no cusps
        ab = resample(ab, length)
        ab = ab @ _rotation2(rng.uniform(0, 2 * math.pi)).T
        if rng.random() < 0.5:
            ab = ab[::-1].copy()
        if len(close_pairs(ab, 1.5e-3, 5e-3)) == 0:
            return ab - ab.mean(axis=0)
    raise RuntimeError(f"could not draw a {kind}")


def _rotation2(angle: float) -> np.ndarray:
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s], [s, c]])


def rigid(ab: np.ndarray, angle: float, shift: np.ndarray, pivot: np.ndarray) -> np.ndarray:
    """Rotate ``ab`` by ``angle`` about ``pivot`` and translate by ``shift``."""
    return (ab - pivot) @ _rotation2(angle).T + pivot + shift


# ---------------------------------------------------------------------- heights
def height_profile(rng: np.random.Generator, n: int, radius: float, lift_prob: float,
                   max_lift: float, protect: tuple[int, int], entry_at_end: bool = True) -> tuple[np.ndarray, list]:
    """Height of the centreline above the surface: ``radius`` where the thread rests, smooth
    lifted sections (up to ``max_lift``) with probability ``lift_prob`` each, never within
    the sample range ``protect`` (e.g. the tip region), and a dip into the tissue at the end."""
    h = np.full(n, radius)
    lifts = []
    for _ in range(2):
        if rng.random() >= lift_prob:
            continue
        width = rng.uniform(3e-3, 8e-3) / DS
        lo, hi = protect[1] + width, n - width - 2e-3 / DS
        if hi <= lo:
            continue
        c = rng.uniform(lo, hi)
        amp = rng.uniform(0.3e-3, max_lift)
        h += amp * smooth_bump(n, c, width)
        lifts.append({"centre_index": int(c), "height_m": float(amp)})
    if entry_at_end:  # the last ~1.5 mm goes into the tissue: the end sits on the surface
        k = int(1.5e-3 / DS)
        h[-k:] *= np.cos(0.5 * math.pi * np.linspace(0.0, 1.0, k)) ** 0.5
        h[-1] = 0.0
    return h, lifts


def crossing_lift(n: int, crossing: tuple[int, int], radius: float, upper: int) -> np.ndarray:
    """Extra height that makes branch ``upper`` (0: earlier, 1: later) rest on the other one."""
    c = crossing[upper]
    return 2.0 * radius * smooth_bump(n, c, 2.5e-3 / DS)
