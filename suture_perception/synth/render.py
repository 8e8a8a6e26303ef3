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

"""Physically motivated, vectorised rendering of one camera view of a synthetic scene.

Surface: every pixel's viewing ray (``CameraModel.ray``: exact inverse of the distorted
projection, evaluated on a 4x coarser grid and bilinearly up-sampled, the maps are smooth)
is intersected with the tissue plane; the plane coordinates index the shared texture with
``cv2.remap``. Shading: ambient + a point lamp (Lambert on bump normals from the height
map) + Blinn-Phong speculars, so glints are small bright blobs that move between the views
like real ones; soft shadows and contact occlusion of the thread are evaluated in plane
coordinates, hence consistent in both views.

Thread: the dense 3D centreline is projected through the real (distorted) camera model;
per pixel in a band around it the exact distance to the projected polyline, the arc length
and the side are computed (nearest sample by k-d tree, then the exact distance to the two
adjacent segments). Coverage is the box-filtered footprint of a tube whose projected radius
follows the depth, so edges are sub-pixel accurate. Shading: cylinder falloff, braid
(periodic in arc length, slanted across the thread), a lighter core highlight. Where the
thread crosses itself the nearer branch occludes the farther one (front/back layers). The
cut tip is a half-round cap or a (possibly oblique) flat cut about a radius beyond the
centreline end; the other end enters the tissue.

Camera: exposure, white balance, vignetting, optical blur, signal-dependent sensor noise,
8-bit quantisation.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np
from scipy.spatial import cKDTree
from scipy.special import erf

from .rig import HEIGHT, WIDTH, Rig
from .texture import Texture

_COARSE = 4  # grid step of the exactly evaluated surface maps (pixels)


@dataclass
class ThreadLook:
    colour: np.ndarray      # BGR reflectance of the thread body
    diameter: float         # metres
    braid_pitch: float      # metres along the thread
    braid_amp: float
    braid_slant: float      # braid phase change across the thread (cycles per radius)
    hl_amp: float           # core highlight strength
    hl_offset: float        # highlight position across the thread, in radii
    hl_width: float         # in radii
    tone_period: float      # slow colour variation along the thread (metres)
    tone_phase: float
    cap: str                # "round" or "flat"
    cap_offset: float       # flat cut: distance beyond the centreline end, in radii
    cap_angle: float        # flat cut obliquity (radians)
    glints: tuple = ()      # (arc length, half length, strength) of specular glints across the thread (metres)


@dataclass
class Photometry:
    exposure: float
    white_balance: np.ndarray   # (3,) BGR
    ambient: float
    direct: float
    specular_scale: float
    vignette: float
    vignette_centre: np.ndarray  # (2,) pixels
    blur_sigma: float
    shot_noise: float            # variance per unit signal
    read_noise: float            # std
    gain: float                  # digital gain after noise


@dataclass
class SurfaceView:
    """Static per-camera surface terms (reused by every frame of a sequence)."""

    texel: np.ndarray     # (H, W, 2) float32 texel coordinates of every pixel
    albedo: np.ndarray    # (H, W, 3)
    ambient: float        # ambient irradiance
    direct: np.ndarray    # (H, W) direct irradiance on the bumpy surface
    spec: np.ndarray      # (H, W) specular radiance
    flat: np.ndarray      # (H, W) irradiance of a surface facing the plane normal (thread lighting)
    radiance: np.ndarray  # (H, W, 3) unshadowed surface radiance


# ---------------------------------------------------------------------- polyline geometry
def nearest_on_polyline(P: np.ndarray, q: np.ndarray, tree: cKDTree | None = None) -> dict[str, np.ndarray]:
    """Exact nearest point on the densely sampled polyline ``P (n, 2)`` for every ``q (m, 2)``.

    The nearest vertex comes from a k-d tree; the foot lies on the segment after it when
    ``q`` projects forwards onto that segment, else on the segment before it. Returns ``d``
    (distance), ``k`` (segment index), ``t`` (unclamped parameter on that segment, ``tc``
    clamped), ``side`` (+1 left of the direction of travel in image coordinates, -1 right),
    ``perp`` (distance to the segment's supporting line), ``seg`` (segment length)."""
    n = len(P)
    if tree is None:
        tree = cKDTree(P)
    _, j = tree.query(q)
    jn = np.minimum(j + 1, n - 1)
    forward = np.einsum("ij,ij->i", q - P[j], P[jn] - P[j]) > 0
    k = np.clip(np.where(forward, j, j - 1), 0, n - 2)
    A, AB = P[k], P[k + 1] - P[k]
    L2 = np.maximum(np.einsum("ij,ij->i", AB, AB), 1e-18)
    AQ = q - A
    t = np.einsum("ij,ij->i", AQ, AB) / L2
    tc = np.clip(t, 0.0, 1.0)
    d = np.linalg.norm(AQ - tc[:, None] * AB, axis=1)
    cross = AB[:, 0] * AQ[:, 1] - AB[:, 1] * AQ[:, 0]
    seg = np.sqrt(L2)
    return {"d": d, "k": k, "t": t, "tc": tc, "side": np.where(cross >= 0, 1.0, -1.0),
            "perp": np.abs(cross) / seg, "seg": seg}


def coverage_1d(d: np.ndarray, r: np.ndarray) -> np.ndarray:
    """Fraction of a unit pixel (box filter across the edge) covered by a strip of half-width
    ``r`` whose centre line is at distance ``d`` (also right for strips thinner than a pixel)."""
    return np.clip(np.minimum(d + 0.5, r) - np.maximum(d - 0.5, -r), 0.0, 1.0)


def band_pixels(uv: np.ndarray, radius: float, shape: tuple[int, int]) -> np.ndarray:
    """Integer pixel coordinates ``(m, 2)`` (x, y), sorted by row, within about ``radius`` of
    the polyline ``uv`` and inside an image of ``shape``; rasterised in the bounding box only."""
    pad = int(math.ceil(radius)) + 2
    x0, y0 = np.maximum(np.floor(uv.min(axis=0)).astype(int) - pad, 0)
    x1, y1 = np.minimum(np.ceil(uv.max(axis=0)).astype(int) + pad, [shape[1] - 1, shape[0] - 1])
    if x1 < x0 or y1 < y0:
        return np.zeros((0, 2), int)
    mask = np.zeros((y1 - y0 + 1, x1 - x0 + 1), np.uint8)
    pts = np.round((uv - [x0, y0]) * 16).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(mask, [pts], False, 255, 2 * int(math.ceil(radius)) + 1, cv2.LINE_8, 4)
    ys, xs = np.nonzero(mask)
    return np.stack([xs + x0, ys + y0], axis=1)


# ---------------------------------------------------------------------- surface
def texture_extent(rig: Rig, margin: float = 3e-3) -> tuple[float, float, float, float]:
    """Plane rectangle (a_min, b_min, a_max, b_max) seen by either camera, plus a margin."""
    g = np.linspace(-0.5, 1.0, 13)
    width, height = rig.size
    border = np.concatenate([np.stack([g * width, np.full_like(g, y)], 1) for y in (-0.5, height - 0.5)]
                            + [np.stack([np.full_like(g, x), g * height], 1) for x in (-0.5, width - 0.5)])
    border = np.clip(border, -0.5, [width - 0.5, height - 0.5])
    ab = []
    for cam in (0, 1):
        origin, dirs = _rays_left(rig, cam, border)
        t = rig.plane.intersect(origin, dirs)
        ab.append(rig.plane.to_plane(origin + t[:, None] * dirs)[0])
    ab = np.concatenate(ab)
    lo, hi = ab.min(axis=0) - margin, ab.max(axis=0) + margin
    return float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])


def _rays_left(rig: Rig, cam: int, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Origin and unit directions, in the left frame, of the rays through pixels of ``cam``."""
    d = rig.model(cam).ray(uv)
    if cam == 0:
        return rig.centres[0], d
    return rig.centres[1], d @ rig.calib.R  # R^T applied to row vectors


def surface_view(rig: Rig, tex: Texture, cam: int, photo: Photometry) -> SurfaceView:
    """Texture sampling maps and static shading of camera ``cam``."""
    width, height = rig.size
    us = np.arange(_COARSE / 2 - 0.5, width, _COARSE)
    vs = np.arange(_COARSE / 2 - 0.5, height, _COARSE)
    uu, vv = np.meshgrid(us, vs)
    uv = np.stack([uu.ravel(), vv.ravel()], axis=1)
    origin, dirs = _rays_left(rig, cam, uv)
    t = rig.plane.intersect(origin, dirs)
    P = origin + t[:, None] * dirs
    ab, _ = rig.plane.to_plane(P)
    frame = np.stack([rig.plane.e1, rig.plane.e2, rig.plane.normal])  # rows: local axes
    to_l = rig.light_pos - P
    dist_l = np.linalg.norm(to_l, axis=1, keepdims=True)
    l_loc = (to_l / dist_l) @ frame.T
    v_loc = ((origin - P) / np.linalg.norm(origin - P, axis=1, keepdims=True)) @ frame.T
    h_loc = l_loc + v_loc
    h_loc /= np.linalg.norm(h_loc, axis=1, keepdims=True)
    falloff = (np.median(dist_l) / dist_l) ** 2

    def up(a: np.ndarray, size: tuple[int, int] = (width, height)) -> np.ndarray:
        """Coarse (n, c) values -> (H, W[, c]) float32 at ``size``, bilinear (pixel centres
        stay aligned: cv2.resize maps cell centres to cell centres)."""
        a = a.astype(np.float32).reshape(len(vs), len(us), -1)
        return cv2.resize(a, size, interpolation=cv2.INTER_LINEAR)

    def full(a: np.ndarray) -> np.ndarray:
        return cv2.resize(a, (width, height), interpolation=cv2.INTER_LINEAR)

    texel = tex.to_texel(ab)
    mx, my = up(texel[:, :1]), up(texel[:, 1:])
    albedo = cv2.remap(tex.albedo, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    # lighting on a half-resolution grid (bump normals, Lambert, Blinn-Phong), then up-sampled:
    # a quarter of the per-pixel work; the optical blur is wider than the lost detail
    half = (width // 2, height // 2)
    hx_map, hy_map = up(texel[:, :1], half), up(texel[:, 1:], half)

    def sample(img: np.ndarray) -> np.ndarray:
        return cv2.remap(img, hx_map, hy_map, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)

    wet, gx, gy = sample(tex.wetness), sample(tex.grad_a), sample(tex.grad_b)
    nz = 1.0 / cv2.sqrt(1.0 + gx * gx + gy * gy)
    lx, ly, lz = (up(l_loc[:, i:i + 1], half) for i in range(3))
    hx, hy, hz = (up(h_loc[:, i:i + 1], half) for i in range(3))
    fall = up(falloff, half)
    ndl = np.maximum((lz - gx * lx - gy * ly) * nz, 0.0)   # n = (-gx, -gy, 1) / |.|
    ndh = np.maximum((hz - gx * hx - gy * hy) * nz, 0.0)
    spec = cv2.pow(ndh, tex.shininess)
    spec *= float(photo.specular_scale * tex.specular)
    spec *= wet * fall
    spec, direct = full(spec), full((photo.direct * ndl) * fall)
    flat = full(photo.ambient + (photo.direct * np.maximum(lz, 0.0)) * fall)
    radiance = albedo * (photo.ambient + direct)[..., None]
    radiance += spec[..., None]
    return SurfaceView(texel=cv2.merge([mx, my]), albedo=albedo, ambient=float(photo.ambient), direct=direct,
                       spec=spec, flat=flat, radiance=radiance)


def shade_surface(view: SurfaceView, shadow: tuple[np.ndarray, np.ndarray],
                  occlusion: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Surface radiance (H, W, 3) with the thread's cast shadow (removes direct light and
    speculars) and contact occlusion (removes ambient light); both given sparsely as
    ``(pixels (m, 2) x/y, strength (m,))``."""
    img = view.radiance.copy()
    pix, sh = shadow
    y, x = pix[:, 1], pix[:, 0]
    img[y, x] -= (view.albedo[y, x] * view.direct[y, x][:, None] + view.spec[y, x][:, None]) * sh[:, None]
    pix, ao = occlusion
    y, x = pix[:, 1], pix[:, 0]
    img[y, x] -= view.albedo[y, x] * (view.ambient * ao)[:, None]
    return img


def shadow_maps(rig: Rig, cam: int, view: SurfaceView, tex: Texture, X: np.ndarray,
                radius: float) -> tuple[np.ndarray, np.ndarray]:
    """Cast shadow (lamp of finite size: penumbra grows with the height) and ambient contact
    occlusion of a tube of ``radius`` along ``X``, evaluated in plane coordinates. Returns
    both sparsely: ``(pixels (m, 2), strength (m,))`` each."""
    plane = rig.plane
    out = {}
    foot_ab, h = plane.to_plane(X)
    L = rig.light_pos
    t = ((plane.point - L) @ plane.normal) / ((X - L) @ plane.normal)
    Xs = L + t[:, None] * (X - L)
    shadow_ab, _ = plane.to_plane(Xs)
    sigma = rig.light_radius * np.linalg.norm(Xs - X, axis=1) / np.linalg.norm(X - L, axis=1) + 0.3 * radius
    lift = np.maximum(h - radius, 0.0)
    ao_sigma = 1.2 * radius + 0.5 * np.minimum(lift, 4 * radius)
    ao_amp = 0.6 * np.exp(-lift / (4 * radius))
    model = rig.model(cam)
    for curve_ab, curve_X, width, kind in ((shadow_ab, Xs, radius + 3 * sigma, "shadow"),
                                           (foot_ab, plane.to_3d(foot_ab), 3 * ao_sigma, "ao")):
        uv = model.project(rig.to_camera(curve_X, cam))
        px_per_m = np.median(np.linalg.norm(np.diff(uv, axis=0), axis=1) / np.linalg.norm(np.diff(curve_X, axis=0),
                                                                                          axis=1))
        pix = band_pixels(uv, float(width.max() * px_per_m) + 2, rig.size[::-1])
        q_ab = view.texel[pix[:, 1], pix[:, 0]].astype(float) * tex.dt + [tex.a0, tex.b0]
        near = nearest_on_polyline(curve_ab, q_ab)
        k, tc, d = near["k"], near["tc"], near["d"]
        if kind == "shadow":
            s = sigma[k] * (1 - tc) + sigma[k + 1] * tc
            out[kind] = (pix, 0.45 * (erf((radius - d) / (math.sqrt(2) * s)) + erf((radius + d) / (math.sqrt(2) * s))))
        else:
            s = ao_sigma[k] * (1 - tc) + ao_sigma[k + 1] * tc
            a = ao_amp[k] * (1 - tc) + ao_amp[k + 1] * tc
            out[kind] = (pix, a * np.exp(-0.5 * (np.maximum(d - radius, 0.0) / s) ** 2))
    return out["shadow"], out["ao"]


# ---------------------------------------------------------------------- thread
def _thread_colour(look: ThreadLook, rho: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Thread reflectance (m, 3) at signed cross position ``rho`` (radii) and arc length ``s``."""
    rho = np.clip(rho, -1.0, 1.0)
    phase = 2 * math.pi * (s / look.braid_pitch + look.braid_slant * rho)
    body = 0.5 + 0.5 * np.sqrt(1.0 - rho ** 2)
    tone = 1.0 + 0.08 * np.sin(2 * math.pi * s / look.tone_period + look.tone_phase)
    col = look.colour[None, :] * (body * (1.0 + look.braid_amp * np.cos(phase)) * tone)[:, None]
    hl = look.hl_amp * np.exp(-(((rho - look.hl_offset) / look.hl_width) ** 2)) * (0.55 + 0.45 * np.cos(phase))
    for centre, half, strength in look.glints:  # a flat top over the glint, soft ends, across the whole width
        along = np.clip((half + 0.5 * look.diameter - np.abs(s - centre)) / look.diameter, 0.0, 1.0)
        hl = hl + strength * along * (1.0 - 0.3 * rho ** 2)
    return col + hl[:, None] * np.array([0.85, 0.9, 1.0])


def _piece_ranges(n: int, step_px: float, r_max: float, piece: int = 96) -> list[tuple[int, int]]:
    ov = int(math.ceil((2 * r_max + 4) / max(step_px, 1e-3))) + 2
    return [(max(0, s - ov), min(n, s + piece + ov + 1)) for s in range(0, n - 1, piece)]


def render_tube(uv: np.ndarray, r_px: np.ndarray, depth: np.ndarray, s_arc: np.ndarray, look: ThreadLook,
                layer_gap: float, cap_first: bool = True, open_last: bool = True,
                shape: tuple[int, int] = (HEIGHT, WIDTH)):
    """Rasterise a tube along the projected polyline ``uv`` (n, 2).

    Returns ``(pix (m, 2), cov_front, col_front (m, 3), cov_back, col_back)``: for every
    pixel of the band, the coverage and colour of the nearest visible branch, and of a
    branch hidden behind it (self-crossing) to be composited underneath. ``depth`` (n,) is
    the distance to the camera; branches more than ``layer_gap`` apart in depth occlude. ``shape``:
    the image's (height, width)."""
    n = len(uv)
    r_max = float(r_px.max())
    pix = band_pixels(uv, r_max + 2.0, shape)  # sorted by row (np.nonzero order)
    q_all = pix.astype(float)
    rows = pix[:, 1]
    step_px = float(np.median(np.linalg.norm(np.diff(uv, axis=0), axis=1)))
    entries = {key: [] for key in ("pix", "d", "z", "cov", "rho", "s")}
    for lo, hi in _piece_ranges(n, step_px, r_max):
        P = uv[lo:hi]
        bmin, bmax = P.min(axis=0) - r_max - 2.5, P.max(axis=0) + r_max + 2.5
        r0, r1 = np.searchsorted(rows, [bmin[1], bmax[1]])
        sel = r0 + np.nonzero((q_all[r0:r1, 0] >= bmin[0]) & (q_all[r0:r1, 0] <= bmax[0]))[0]
        if len(sel) == 0:
            continue
        q = q_all[sel]
        near = nearest_on_polyline(P, q)
        k = near["k"] + lo
        t, tc, d = near["t"], near["tc"], near["d"]
        r = r_px[k] * (1 - tc) + r_px[k + 1] * tc
        rho_d = near["side"] * d
        cov = coverage_1d(d, r)
        if cap_first:
            beyond = (k == 0) & (t < 0)
            if beyond.any() and look.cap == "flat":
                axial = -t[beyond] * near["seg"][beyond]
                perp = near["perp"][beyond]
                side = near["side"][beyond]
                rb = r[beyond]
                cut = np.maximum(rb * look.cap_offset + math.tan(look.cap_angle) * side * perp, 0.0)
                cov[beyond] = coverage_1d(perp, rb) * np.clip(cut - axial + 0.5, 0.0, 1.0)
                rho_d[beyond] = side * perp
        if open_last:
            beyond = (k == n - 2) & (t > 1)
            if beyond.any():
                axial = (t[beyond] - 1) * near["seg"][beyond]
                cov[beyond] = coverage_1d(near["perp"][beyond], r[beyond]) * np.clip(0.5 - axial, 0.0, 1.0)
        entries["pix"].append(sel)
        entries["d"].append(d / np.maximum(r, 1e-6))
        entries["z"].append(depth[k] * (1 - tc) + depth[k + 1] * tc)
        entries["cov"].append(cov)
        entries["rho"].append(rho_d / np.maximum(r, 1e-6))
        entries["s"].append(s_arc[k] * (1 - tc) + s_arc[k + 1] * tc)
    e = {key: np.concatenate(v) for key, v in entries.items()}
    uniq, inv = np.unique(e["pix"], return_inverse=True)
    covered = e["cov"] > 0
    zmin = np.full(len(uniq), np.inf)
    np.minimum.at(zmin, inv[covered], e["z"][covered])
    front_ok = covered & (e["z"] <= zmin[inv] + layer_gap)
    back_ok = covered & (e["z"] > zmin[inv] + layer_gap)

    def pick(mask: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        """Per unique pixel, index of the entry with the smallest relative distance (masked
        entries first); returns (unique-pixel positions, entry indices)."""
        primary = np.zeros(len(inv), bool) if mask is None else ~mask
        order = np.lexsort((e["d"], primary, inv))
        first = np.ones(len(order), bool)
        first[1:] = inv[order][1:] != inv[order][:-1]
        idx = order[first]
        return inv[idx], idx

    _, f_idx = pick(front_ok)
    cov_f = e["cov"][f_idx]
    col_f = _thread_colour(look, e["rho"][f_idx], e["s"][f_idx])
    cov_b = np.zeros(len(uniq))
    col_b = np.zeros((len(uniq), 3))
    if back_ok.any():
        sub = np.nonzero(back_ok)[0]
        order = sub[np.lexsort((e["d"][sub], inv[sub]))]
        first = np.ones(len(order), bool)
        first[1:] = inv[order][1:] != inv[order][:-1]
        b_idx = order[first]
        cov_b[inv[b_idx]] = e["cov"][b_idx]
        col_b[inv[b_idx]] = _thread_colour(look, e["rho"][b_idx], e["s"][b_idx]) * 0.8  # in the upper's shade
    pix_u = pix[uniq]
    return pix_u, cov_f, col_f, cov_b, col_b


def composite_tube(img: np.ndarray, irradiance: np.ndarray, layers) -> None:
    """Alpha-composite a ``render_tube`` result onto the radiance image in place."""
    pix, cov_f, col_f, cov_b, col_b = layers
    y, x = pix[:, 1], pix[:, 0]
    irr = irradiance[y, x][:, None]
    bg = img[y, x]
    under = cov_b[:, None] * col_b * irr + (1 - cov_b[:, None]) * bg
    img[y, x] = cov_f[:, None] * col_f * irr + (1 - cov_f[:, None]) * under


def project_tube(rig: Rig, cam: int, X: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Projected centreline (n, 2), projected radius (n,) in pixels (exact: offset points
    perpendicular to the thread and the viewing ray, through the distorted model), depth (n,)."""
    model = rig.model(cam)
    Xc = rig.to_camera(X, cam)
    uv = model.project(Xc)
    tan = np.gradient(Xc, axis=0)
    perp = np.cross(tan, Xc)
    perp /= np.maximum(np.linalg.norm(perp, axis=1, keepdims=True), 1e-18)
    r_px = np.linalg.norm(model.project(Xc + radius * perp) - uv, axis=1)
    return uv, r_px, np.linalg.norm(Xc, axis=1)


# ---------------------------------------------------------------------- camera
_NORMAL_LUT = None


def _gaussian_noise(rng: np.random.Generator, shape: tuple[int, ...]) -> np.ndarray:
    """Standard normal float32 noise via a 16-bit inverse-CDF table (2x faster than
    ``Generator.standard_normal`` for float32; tails cut at 4.3 sigma)."""
    global _NORMAL_LUT
    if _NORMAL_LUT is None:
        from scipy.special import ndtri
        _NORMAL_LUT = ndtri((np.arange(65536) + 0.5) / 65536).astype(np.float32)
    return _NORMAL_LUT[rng.integers(0, 65536, size=shape, dtype=np.uint16)]


def develop(radiance: np.ndarray, photo: Photometry, rng: np.random.Generator) -> np.ndarray:
    """Camera model -> uint8 BGR: exposure, white balance, vignetting, optical blur, an RGGB
    Bayer sensor (one colour per photosite) with signal-dependent noise, 8-bit quantisation
    and edge-aware demosaicing (so noise is spatially correlated and edges get the small
    colour fringes of real single-chip cameras)."""
    height, width = radiance.shape[:2]
    cx, cy = (float(c) for c in photo.vignette_centre)
    dx2 = ((np.arange(width, dtype=np.float32) - cx) ** 2)[None, :]
    dy2 = ((np.arange(height, dtype=np.float32) - cy) ** 2)[:, None]
    vig = 1.0 - float(photo.vignette / (0.25 * (width ** 2 + height ** 2))) * (dx2 + dy2)
    sig = cv2.GaussianBlur(radiance.astype(np.float32, copy=False), (0, 0), photo.blur_sigma)
    gain = (photo.exposure * photo.white_balance).astype(np.float32)  # B, G, R
    raw = np.empty((height, width), np.float32)
    raw[0::2, 0::2] = sig[0::2, 0::2, 2] * gain[2]   # R
    raw[0::2, 1::2] = sig[0::2, 1::2, 1] * gain[1]   # G
    raw[1::2, 0::2] = sig[1::2, 0::2, 1] * gain[1]   # G
    raw[1::2, 1::2] = sig[1::2, 1::2, 0] * gain[0]   # B
    raw *= vig
    np.maximum(raw, 0.0, out=raw)
    std = cv2.sqrt(raw * np.float32(photo.shot_noise) + np.float32(photo.read_noise ** 2))
    raw += _gaussian_noise(rng, raw.shape) * std
    raw *= np.float32(255.0 * photo.gain)
    np.maximum(raw, 0.0, out=raw)
    return cv2.cvtColor(cv2.convertScaleAbs(raw), cv2.COLOR_BayerBG2BGR_EA)  # RGGB mosaic
