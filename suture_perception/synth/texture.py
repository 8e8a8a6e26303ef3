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

"""Procedural surface textures in surface-plane coordinates.

Backgrounds of the paper's experiments (Section IV): two artificial tissues and a grained
cloth. A texture is a raster over the part of the plane both cameras see: albedo (BGR,
linear 0..1), a height map (metres, for bump normals and hence view-dependent specular
glints), a wetness map (specular strength) and the texel geometry. Both cameras sample the
same raster (see ``render.py``), so the two views are consistent.

Looks: ``skin`` (pinkish, mottled, pores, fine wrinkles, moist), ``vessels`` (reddish, wet,
dark branching red vessels, some thin and thread-like), ``cloth`` (woven yarn, plain or
twill weave, slubs and fuzz, matte), ``drape`` (a white surgical drape: near-uniform, soft folds,
a faint non-woven grain, matte).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

LOOKS = ("skin", "vessels", "cloth", "drape")


@dataclass
class Texture:
    """Raster over plane coordinates: texel (col, row) = ((a - a0) / dt, (b - b0) / dt)."""

    albedo: np.ndarray      # (H, W, 3) float32, BGR
    height: np.ndarray      # (H, W) float32, metres
    wetness: np.ndarray     # (H, W) float32, specular weight
    a0: float
    b0: float
    dt: float               # texel size, metres
    look: str
    shininess: float
    specular: float

    def __post_init__(self) -> None:
        #: height gradient (metres per metre) along a and b, for the bump normals
        scale = 1.0 / (8 * self.dt)
        self.grad_a = cv2.Sobel(self.height, cv2.CV_32F, 1, 0, ksize=3, scale=scale)
        self.grad_b = cv2.Sobel(self.height, cv2.CV_32F, 0, 1, ksize=3, scale=scale)

    def to_texel(self, ab: np.ndarray) -> np.ndarray:
        return (np.asarray(ab, dtype=float) - [self.a0, self.b0]) / self.dt

    @property
    def shape(self) -> tuple[int, int]:
        return self.albedo.shape[:2]


def fbm(rng: np.random.Generator, shape: tuple[int, int], period: float, octaves: int = 4,
        gain: float = 0.5) -> np.ndarray:
    """Fractal value noise (zero mean, ~unit std) with the coarsest feature ``period`` texels.

    Octaves are accumulated coarse to fine (each level up-sampled x2 and a finer random grid
    added), so the whole sum costs about one full-resolution cubic resize."""
    h, w = shape
    acc = None
    amp, total = 1.0, 0.0
    for _ in range(octaves):
        size = (max(2, int(w / period) + 3), max(2, int(h / period) + 3))
        grid = rng.standard_normal((size[1], size[0])).astype(np.float32) * amp
        acc = grid if acc is None else cv2.resize(acc, size, interpolation=cv2.INTER_CUBIC) + grid
        total += amp * amp
        amp *= gain
        period /= 2.0
        if period < 1.5:
            break
    return cv2.resize(acc, (w, h), interpolation=cv2.INTER_CUBIC) * np.float32(1.0 / math.sqrt(total))


def _jitter(rng: np.random.Generator, colour, spread: float) -> np.ndarray:
    scaled = np.asarray(colour, dtype=float) * rng.uniform(1 - spread, 1 + spread, 3)
    return np.clip(scaled, 0.0, 1.0).astype(np.float32)


def _dots(rng, shape, count: int, radius_tx: tuple[float, float]) -> np.ndarray:
    """Soft round dots (pores) in [0, 1]: random impulses blurred to blobs; the impulse
    strength spreads the apparent radius over about ``radius_tx`` (texels)."""
    h, w = shape
    layer = np.zeros(shape, np.float32)
    if count <= 0:
        return layer
    sigma = max(0.5, 0.5 * (radius_tx[0] + radius_tx[1]) / 1.2)
    layer[rng.integers(0, h, count), rng.integers(0, w, count)] = rng.uniform(0.5, 2.5, count).astype(np.float32)
    layer = cv2.GaussianBlur(layer, (0, 0), sigma)
    layer *= np.float32(2 * math.pi * sigma * sigma * 1.6)
    return np.minimum(layer, 1.0)


def _specks(rng, shape, count: int, radius_tx: tuple[float, float]) -> np.ndarray:
    """A few anti-aliased dark dots (dust, pigment) mask in [0, 1]."""
    mask = np.zeros(shape, np.float32)
    for _ in range(count):
        x, y = rng.uniform([0, 0], [shape[1], shape[0]])
        cv2.circle(mask, (int(x * 16), int(y * 16)), max(1, int(rng.uniform(*radius_tx) * 16)),
                   float(rng.uniform(0.5, 1.0)), -1, cv2.LINE_AA, 4)
    return mask


def _random_walk(rng, start, heading, n, step, wiggle) -> np.ndarray:
    theta = heading + np.cumsum(rng.normal(0.0, wiggle, n))
    theta = cv2.GaussianBlur(theta.reshape(-1, 1), (1, 0), 3).ravel() if n > 8 else theta
    return start + np.cumsum(np.stack([np.cos(theta), np.sin(theta)], 1) * step, axis=0)


def _draw_curve(img, pts, thickness, colour) -> None:
    """Anti-aliased polyline with sub-texel precision (``colour`` scalar or tuple)."""
    p = np.round(pts * 16).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(img, [p], False, colour, max(1, int(round(thickness))), cv2.LINE_AA, 4)


def _vessels(rng, shape, dt: float) -> np.ndarray:
    """Branching vessel strength map in [0, 1]."""
    h, w = shape
    mask = np.zeros(shape, np.float32)
    n_trees = int(rng.integers(4, 10))
    stack = []
    for _ in range(n_trees):
        stack.append((rng.uniform([0, 0], [w, h]), rng.uniform(0, 2 * math.pi),
                      rng.uniform(0.25e-3, 0.6e-3) / dt, rng.uniform(0.5, 1.0), 0))
    while stack:
        start, heading, thick, strength, depth = stack.pop()
        n = int(rng.uniform(8e-3, 30e-3) / (0.2e-3))
        pts = _random_walk(rng, start, heading, n, 0.2e-3 / dt, 0.06)
        _draw_curve(mask, pts, thick, float(strength))
        if depth < 3 and thick > 1.2:
            for _ in range(int(rng.integers(1, 4))):
                k = int(rng.integers(n // 4, n))
                stack.append((pts[k], heading + rng.choice([-1, 1]) * rng.uniform(0.4, 1.2),
                              thick * rng.uniform(0.45, 0.75), strength * rng.uniform(0.7, 1.0), depth + 1))
    # thin, curvy, thread-like capillaries
    for _ in range(int(rng.integers(3, 9))):
        n = int(rng.uniform(5e-3, 25e-3) / 0.2e-3)
        pts = _random_walk(rng, rng.uniform([0, 0], [w, h]), rng.uniform(0, 2 * math.pi), n, 0.2e-3 / dt, 0.12)
        _draw_curve(mask, pts, rng.uniform(0.08e-3, 0.16e-3) / dt, float(rng.uniform(0.6, 1.0)))
    return cv2.GaussianBlur(mask, (0, 0), max(0.6, 0.03e-3 / dt))


def _wrinkles(rng, shape, dt) -> np.ndarray:
    """Fine oriented, wavy skin lines (period 0.2-0.5 mm) with a patchy strength."""
    ang = rng.uniform(0, math.pi)
    lam = rng.uniform(0.2e-3, 0.5e-3) / dt
    y = np.arange(shape[0], dtype=np.float32)[:, None]
    x = np.arange(shape[1], dtype=np.float32)[None, :]
    phase = (math.cos(ang) * 2 * math.pi / lam) * x + (math.sin(ang) * 2 * math.pi / lam) * y
    phase += 4.0 * fbm(rng, shape, 3e-3 / dt, 2)
    strength = np.clip(0.5 + fbm(rng, shape, 2e-3 / dt, 2), 0.0, 1.0)
    line = np.sin(phase)
    line *= line
    line *= line
    line *= line  # sin^8: narrow grooves
    return line * strength


def _droplets(rng, shape, dt, per_mm2: float) -> np.ndarray:
    """Sparse smooth domes (moisture droplets, papillae) in [0, 1]: each shows one small
    specular glint where its normal meets the half vector."""
    count = int(per_mm2 * shape[0] * shape[1] * (dt * 1e3) ** 2)
    layer = np.zeros(shape, np.float32)
    layer[rng.integers(0, shape[0], count), rng.integers(0, shape[1], count)] = rng.uniform(0.5, 1.5, count)
    sigma = rng.uniform(0.06e-3, 0.15e-3) / dt
    layer = cv2.GaussianBlur(layer, (0, 0), sigma) * np.float32(2 * math.pi * sigma * sigma)
    return layer


def _skin(rng, shape, dt):
    base = _jitter(rng, (0.56, 0.62, 0.86), 0.07)
    mottle = np.clip(fbm(rng, shape, rng.uniform(4e-3, 12e-3) / dt, 4), -2.0, 2.0)
    fine = fbm(rng, shape, 0.4e-3 / dt, 3)
    wr = _wrinkles(rng, shape, dt)
    pores = _dots(rng, shape, int(rng.uniform(0.5, 2.5) * shape[0] * shape[1] * (dt * 1e3) ** 2),
                  (0.03e-3 / dt, 0.07e-3 / dt))
    shade = 1.0 + 0.035 * mottle + 0.03 * fine - 0.06 * wr - 0.22 * pores
    redden = np.array([-0.018, -0.022, 0.006], np.float32)   # darker patches are redder
    albedo = base * shade[..., None] - redden * mottle[..., None]
    drops = _droplets(rng, shape, dt, rng.uniform(0.2, 1.0))
    height = 3e-6 * fbm(rng, shape, 0.8e-3 / dt, 4) - 4e-6 * wr - 10e-6 * pores + 25e-6 * drops
    wet = np.clip(0.4 + 0.6 * fbm(rng, shape, rng.uniform(2e-3, 6e-3) / dt, 3), 0.0, 1.0)
    return albedo, height, wet, rng.uniform(150, 400), rng.uniform(0.3, 0.6)


def _vessel_tissue(rng, shape, dt):
    base = _jitter(rng, (0.30, 0.34, 0.74), 0.08)
    vessel_col = _jitter(rng, (0.13, 0.11, 0.40), 0.15)
    mottle = fbm(rng, shape, rng.uniform(3e-3, 10e-3) / dt, 4)
    fine = fbm(rng, shape, 0.3e-3 / dt, 3)
    ves = _vessels(rng, shape, dt)
    shade = 1.0 + 0.08 * mottle + 0.04 * fine
    albedo = (base + (vessel_col - base) * ves[..., None]) * shade[..., None]
    drops = _droplets(rng, shape, dt, rng.uniform(0.5, 2.0))
    height = 3e-6 * fbm(rng, shape, 0.6e-3 / dt, 4) + 6e-6 * ves + 25e-6 * drops
    wet = np.clip(0.7 + 0.5 * fbm(rng, shape, rng.uniform(2e-3, 6e-3) / dt, 3), 0.0, 1.0)
    return albedo, height, wet, rng.uniform(200, 500), rng.uniform(0.5, 0.9)


def _weave_tile(rep: int, res: int, twill: bool) -> np.ndarray:
    """Yarn crown height in [0, 1] over one ``rep x rep`` repeat of the weave (``res`` texels
    per yarn period): plain weave (over/under alternating) or a 2/1 twill."""
    t = (np.arange(rep * res, dtype=np.float32) + 0.5) / res
    v, u = np.meshgrid(t, t, indexing="ij")
    i, j = np.floor(u), np.floor(v)
    fu, fv = u - i, v - j
    over = ((i + j) % 3 == 0) if twill else ((i + j) % 2 == 0)    # warp yarn on top
    prof_u = np.sqrt(np.clip(1 - (2 * fu - 1) ** 2 / 0.85, 0, 1))  # across a warp yarn
    prof_v = np.sqrt(np.clip(1 - (2 * fv - 1) ** 2 / 0.85, 0, 1))
    crown_warp = prof_u * (0.75 + 0.25 * np.sin(math.pi * fv))
    crown_weft = prof_v * (0.75 + 0.25 * np.sin(math.pi * fu))
    return np.where(over, crown_warp, crown_weft).astype(np.float32)


def _cloth(rng, shape, dt):
    h, w = shape
    colour = _jitter(rng, [(0.80, 0.82, 0.84), (0.62, 0.74, 0.80), (0.42, 0.55, 0.38), (0.70, 0.55, 0.35)]
                     [int(rng.integers(0, 4))], 0.06)
    period = rng.uniform(0.35e-3, 0.7e-3) / dt
    ang = rng.uniform(0, math.pi)
    twill = rng.random() < 0.4
    rep, res = (3 if twill else 2), 24
    tile = _weave_tile(rep, res, twill)
    x = np.arange(w, dtype=np.float32)[None, :]
    y = np.arange(h, dtype=np.float32)[:, None]
    warp = fbm(rng, shape, 6e-3 / dt, 2) * np.float32(0.15 * period)
    u = (math.cos(ang) / period) * x + (math.sin(ang) / period) * y + warp / period
    v = (-math.sin(ang) / period) * x + (math.cos(ang) / period) * y + (0.7 / period) * warp
    slub = 0.6 * _per_yarn(rng, u) + 0.4 * _per_yarn(rng, v)
    crown = cv2.remap(tile, np.mod(u, rep) * res - 0.5, np.mod(v, rep) * res - 0.5, cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_WRAP)
    fuzz = fbm(rng, shape, max(2.0, 0.08e-3 / dt), 2)
    shade = (0.55 + 0.45 * crown) * (1 + 0.06 * slub + 0.05 * fuzz + 0.05 * fbm(rng, shape, 8e-3 / dt, 3))
    albedo = colour * shade[..., None]
    height = 40e-6 * crown + 3e-6 * fuzz
    wet = np.full(shape, 0.3, np.float32)
    return albedo, height, wet, rng.uniform(8, 20), rng.uniform(0.03, 0.08)


def _drape(rng, shape, dt):
    """White non-woven drape: bright, soft folds (shading and height), a faint fibre grain."""
    colour = _jitter(rng, (0.86, 0.88, 0.9), 0.03)
    folds = fbm(rng, shape, rng.uniform(8e-3, 20e-3) / dt, 3)
    grain = fbm(rng, shape, max(2.0, 0.15e-3 / dt), 2)
    shade = 1.0 + 0.05 * folds + 0.02 * grain
    height = 150e-6 * folds + 2e-6 * grain
    wet = np.full(shape, 0.15, np.float32)
    return colour * shade[..., None], height, wet, rng.uniform(5, 12), rng.uniform(0.02, 0.05)


def _per_yarn(rng, coord: np.ndarray) -> np.ndarray:
    """A random value per yarn (integer part of ``coord``): slubs, thickness variation."""
    index = np.floor(coord).astype(np.int64)
    lo = int(index.min())
    table = rng.standard_normal(int(index.max()) - lo + 1).astype(np.float32)
    return table[index - lo]


def make_texture(rng: np.random.Generator, look: str, extent: tuple[float, float, float, float],
                 dt: float) -> Texture:
    """Texture of ``look`` over the plane rectangle ``extent = (a_min, b_min, a_max, b_max)``."""
    a0, b0, a1, b1 = extent
    shape = (int(math.ceil((b1 - b0) / dt)) + 1, int(math.ceil((a1 - a0) / dt)) + 1)
    if look not in LOOKS:
        raise ValueError(f"unknown surface look {look!r} (one of {LOOKS})")
    make = {"skin": _skin, "vessels": _vessel_tissue, "cloth": _cloth, "drape": _drape}[look]
    albedo, height, wet, shin, spec = make(rng, shape, dt)
    height = height.astype(np.float32)
    # a few dark specks anywhere (dust, pigment): background distractors of every scene
    specks = _specks(rng, shape, int(rng.integers(0, 6)), (0.04e-3 / dt, 0.12e-3 / dt))
    albedo = albedo * (1 - 0.7 * specks[..., None])
    return Texture(np.clip(albedo, 0, 1).astype(np.float32), height, wet.astype(np.float32),
                   a0, b0, dt, look, float(shin), float(spec))


def _crop(tex: Texture, centre_tx: np.ndarray, half: float) -> tuple[slice, slice, np.ndarray]:
    """Slices of a square window of the texture around ``centre_tx`` and its origin (texels)."""
    h, w = tex.shape
    x0, y0 = (max(0, int(centre_tx[0] - half)), max(0, int(centre_tx[1] - half)))
    x1, y1 = (min(w, int(centre_tx[0] + half) + 1), min(h, int(centre_tx[1] + half) + 1))
    return slice(y0, max(y1, y0 + 1)), slice(x0, max(x1, x0 + 1)), np.array([x0, y0], float)


def _blend(tex: Texture, rows: slice, cols: slice, layer: np.ndarray, colour, alpha: float) -> None:
    a = alpha * layer[..., None]
    tex.albedo[rows, cols] = tex.albedo[rows, cols] * (1 - a) + a * np.asarray(colour, np.float32)


def add_lint(rng: np.random.Generator, tex: Texture, centre_ab: np.ndarray, radius: float,
             thread_colour: np.ndarray) -> list[dict]:
    """Short thin dark fibres and specks lying on the surface within ``radius`` of
    ``centre_ab`` (the noisy-tip scenarios). Returns their descriptions for the truth."""
    items = []
    c = tex.to_texel(np.asarray(centre_ab)[None])[0]
    rad = radius / tex.dt
    rows, cols, origin = _crop(tex, c, rad + 4e-3 / tex.dt)
    for _ in range(int(rng.integers(4, 10))):
        kind = "fibre" if rng.random() < 0.6 else "speck"
        p = c + rng.uniform(-rad, rad, 2)
        if rng.random() < 0.5:
            col = np.clip(thread_colour * rng.uniform(0.8, 2.5), 0, 1)
        else:
            col = _jitter(rng, (0.12, 0.12, 0.14), 0.4)
        layer = np.zeros((rows.stop - rows.start, cols.stop - cols.start), np.float32)
        if kind == "fibre":
            n = int(rng.uniform(0.5e-3, 3e-3) / 0.05e-3)
            pts = _random_walk(rng, p - origin, rng.uniform(0, 2 * math.pi), n, 0.05e-3 / tex.dt, 0.12)
            width = rng.uniform(0.02e-3, 0.06e-3) / tex.dt
            _draw_curve(layer, pts, max(1.0, width), 1.0)
            layer *= min(1.0, width)
        else:
            q = p - origin
            r = rng.uniform(0.03e-3, 0.12e-3) / tex.dt
            cv2.circle(layer, (int(q[0] * 16), int(q[1] * 16)), max(1, int(r * 16)), 1.0, -1, cv2.LINE_AA, 4)
        _blend(tex, rows, cols, layer, col, rng.uniform(0.6, 0.95))
        items.append({"kind": kind, "at_plane_m": (p * tex.dt + [tex.a0, tex.b0]).tolist()})
    return items


def add_puncture(tex: Texture, ab: np.ndarray, radius: float) -> None:
    """Dark, slightly reddish hole where the thread enters or exits the tissue."""
    c = tex.to_texel(np.asarray(ab)[None])[0]
    rows, cols, origin = _crop(tex, c, 4 * radius / tex.dt + 8)
    q = c - origin
    layer = np.zeros((rows.stop - rows.start, cols.stop - cols.start), np.float32)
    cv2.circle(layer, (int(q[0] * 16), int(q[1] * 16)), max(1, int(radius / tex.dt * 16)), 1.0, -1, cv2.LINE_AA, 4)
    layer = cv2.GaussianBlur(layer, (0, 0), max(1.0, 0.5 * radius / tex.dt))
    _blend(tex, rows, cols, layer, (0.10, 0.08, 0.22), 0.8)
