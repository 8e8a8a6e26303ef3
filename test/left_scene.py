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

"""Tiny local thread renderer for the left-image tests (independent of the synth package).

A dark anti-aliased thread of a given width along a polyline, on a noisy pinkish background,
rendered from the exact distance to the polyline (so the centreline truth is exact).
"""
from __future__ import annotations

import cv2
import numpy as np
from scipy.spatial import cKDTree


def arc(n: int = 2000) -> np.ndarray:
    t = np.linspace(0.0, 1.0, n)
    return np.stack([150 + 500 * t, 300 + 120 * np.sin(3 * t)], 1)


def loop(n: int = 3000) -> np.ndarray:
    """A thread crossing itself once (a loop between tip and end)."""
    t = np.linspace(0.0, 1.0, n)
    ang = 2 * np.pi * 1.25 * t - np.pi / 2
    return np.stack([200 + 380 * t + 110 * np.cos(ang), 300 + 110 * np.sin(ang)], 1)


def render(curve: np.ndarray, width: float = 3.0, size=(800, 600), seed: int = 0, noise: float = 6.0,
           depth: float = 0.8) -> np.ndarray:
    """BGR uint8 image of a thread of ``width`` px along ``curve`` ((N, 2) dense polyline)."""
    w, h = size
    rng = np.random.default_rng(seed)
    img = np.full((h, w, 3), (150, 160, 200), np.float32) + rng.normal(0, noise, (h, w, 3))
    near = np.zeros((h, w), np.uint8)  # exact distances only where the thread can be
    cv2.polylines(near, [np.round(curve).astype(np.int32)], False, 1, int(np.ceil(width)) + 4)
    yy, xx = np.nonzero(near)
    d, _ = cKDTree(curve).query(np.stack([xx, yy], 1))
    alpha = np.zeros((h, w), np.float32)
    alpha[yy, xx] = np.clip(width / 2 + 0.5 - d, 0, 1)
    img *= 1 - depth * alpha[..., None]
    return np.clip(img, 0, 255).astype(np.uint8)


def centreline_distance(points: np.ndarray, curve: np.ndarray) -> np.ndarray:
    return cKDTree(curve).query(np.asarray(points).reshape(-1, 2))[0]


def outline(curve: np.ndarray, width: float, step: float = 0.5) -> np.ndarray:
    """Closed outline (dense polyline) of a thread of ``width`` along ``curve`` with round caps,
    starting at the apex of the cap at ``curve[0]`` (the contour tip)."""
    seg = np.linalg.norm(np.diff(curve, axis=0), axis=1)
    s = np.concatenate([[0], np.cumsum(seg)])
    t = np.arange(0, s[-1], step)
    c = np.stack([np.interp(t, s, curve[:, 0]), np.interp(t, s, curve[:, 1])], 1)
    tan = np.gradient(c, axis=0)
    tan /= np.linalg.norm(tan, axis=1, keepdims=True)
    nrm = np.stack([-tan[:, 1], tan[:, 0]], 1)
    r = width / 2
    n_cap = max(int(np.pi * r / step), 4)

    def cap(centre, direction, start_normal):
        ang0 = np.arctan2(start_normal[1], start_normal[0])
        sweep = np.arctan2(direction[1], direction[0]) - ang0
        sweep = (sweep + np.pi) % (2 * np.pi) - np.pi
        a = ang0 + np.linspace(0, 2 * sweep, n_cap)
        return centre + r * np.stack([np.cos(a), np.sin(a)], 1)

    side_a = c + r * nrm
    side_b = (c - r * nrm)[::-1]
    end_cap = cap(c[-1], tan[-1], nrm[-1])
    start_cap = cap(c[0], -tan[0], -nrm[0])
    ring = np.vstack([side_a, end_cap, side_b, start_cap])
    apex = np.argmin(np.linalg.norm(ring - (c[0] - r * tan[0]), axis=1))
    return np.roll(ring, -apex, axis=0)
