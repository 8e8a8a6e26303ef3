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

"""Scenario specifications: one ``ScenarioSpec`` per experiment condition of paper Section IV.

IV-A (left tip/grasp detection): ``1x``, ``2x``, ``noisy_1x``, ``noisy_2x``, ``dark``,
``strong``. IV-C (3D on a tilted tissue): ``tilted``. IV-D (lengths on cloth and tissue,
132 mm shapes, self-intersection): ``cloth_15``, ``cloth_25``, ``cloth_40``, ``tissue_40``,
``circle_132``, ``heart_132``, ``crossing``. Beyond the paper: ``dyed``, brightly dyed threads
(violet, blue, green) on tissue and cloth; what users' data shows: ``glints`` (specular glints
breaking the thread), ``epipolar`` (a thread along the epipolar lines), ``vga`` / ``vga_thin``
(640x480, 3-5 / 2-3 px threads), ``drape`` (a coloured thread on a white drape), ``mm_calib`` (the
calibration files in millimetres), ``far`` (20-25 baselines away).
"""
from __future__ import annotations

from dataclasses import dataclass

TISSUES = ("skin", "vessels")


@dataclass(frozen=True)
class ScenarioSpec:
    name: str
    description: str
    magnification: int = 1
    backgrounds: tuple[str, ...] = TISSUES
    shape: str = "random"                          # random | straight | crossing | circle | heart
    tip_to_grasp_mm: tuple[float, float] = (15.0, 40.0)
    grasp_to_entry_mm: tuple[float, float] = (8.0, 30.0)
    kappa_max_per_mm: float = 1 / 6.0              # tightest bend of a random thread
    lift_prob: float = 0.4                         # chance of each of two lifted sections
    max_lift_mm: float = 3.0
    frayed: bool = False                           # frayed tip + lint near the tip
    fibre_count: tuple[int, int] = (3, 8)          # loose fibres splaying from a frayed tip (high exclusive)
    fibre_length_mm: tuple[float, float] = (0.4, 2.0)
    fibre_radius_mm: tuple[float, float] = (0.012, 0.03)
    fray_mm: float = 1.0                           # the fibres leave the thread within this of the tip
    exposure: tuple[float, float] = (0.85, 1.1)
    specular: tuple[float, float] = (0.6, 1.3)
    read_noise: tuple[float, float] = (1.0 / 255, 2.5 / 255)
    shot_noise: tuple[float, float] = (1e-4, 3e-4)
    gain: tuple[float, float] = (1.0, 1.0)
    surface_tilt_deg: tuple[float, float] = (0.0, 10.0)
    thread_colours: str = "dark"                   # dark | dyed | coloured (``scene.THREAD_COLOURS``)
    thread_diameter_m: tuple[float, float] = (0.20e-3, 0.35e-3)
    image_size: tuple[int, int] = (1536, 1024)     # (width, height) of both cameras
    glints_per_view: tuple[int, int] = (0, 0)      # specular glints across the thread, per image (at least one in all)
    glint_px: tuple[float, float] = (2.0, 8.0)     # their length along the thread in the image
    epipolar_deg: float | None = None              # the tip-grasp chord within this of the epipolar lines
    depth_baselines: tuple[float, float] | None = None  # working distance in baselines (default 4-15)
    calibration_unit: str = "m"                    # the stereo translation's unit in the written files


SCENARIOS: dict[str, ScenarioSpec] = {s.name: s for s in [
    ScenarioSpec("1x", "1X magnification, artificial tissue"),
    ScenarioSpec("2x", "2X magnification, artificial tissue", magnification=2,
                 tip_to_grasp_mm=(15.0, 28.0), grasp_to_entry_mm=(5.0, 12.0), kappa_max_per_mm=1 / 4.0,
                 max_lift_mm=1.5),
    ScenarioSpec("noisy_1x", "1X, frayed tip and lint near the tip", frayed=True),
    ScenarioSpec("noisy_2x", "2X, frayed tip and lint near the tip", magnification=2, frayed=True,
                 tip_to_grasp_mm=(15.0, 28.0), grasp_to_entry_mm=(5.0, 12.0), kappa_max_per_mm=1 / 4.0,
                 max_lift_mm=1.5),
    ScenarioSpec("dark", "1X, low exposure (dim light), more noise", exposure=(0.28, 0.42),
                 read_noise=(2.5 / 255, 4.0 / 255), shot_noise=(4e-4, 8e-4), gain=(1.2, 1.6)),
    ScenarioSpec("strong", "1X, over-exposure and strong specular highlights", exposure=(1.45, 1.9),
                 specular=(2.0, 4.0)),
    ScenarioSpec("tilted", "1X, tissue tilted 25-30 deg, 35 mm tip to grasp", shape="straight",
                 tip_to_grasp_mm=(35.0, 35.0), grasp_to_entry_mm=(8.0, 20.0), kappa_max_per_mm=1 / 40.0,
                 lift_prob=0.0, surface_tilt_deg=(25.0, 30.0)),
    ScenarioSpec("cloth_15", "grained cloth, 15 mm tip to grasp", backgrounds=("cloth",),
                 tip_to_grasp_mm=(15.0, 15.0)),
    ScenarioSpec("cloth_25", "grained cloth, 25 mm tip to grasp", backgrounds=("cloth",),
                 tip_to_grasp_mm=(25.0, 25.0)),
    ScenarioSpec("cloth_40", "grained cloth, 40 mm tip to grasp", backgrounds=("cloth",),
                 tip_to_grasp_mm=(40.0, 40.0), grasp_to_entry_mm=(8.0, 20.0)),
    ScenarioSpec("tissue_40", "artificial tissue, 40 mm tip to grasp", tip_to_grasp_mm=(40.0, 40.0),
                 grasp_to_entry_mm=(8.0, 20.0)),
    ScenarioSpec("circle_132", "132 mm quasi-circle from the exit point (grasp) to the tip", shape="circle",
                 tip_to_grasp_mm=(132.0, 132.0), grasp_to_entry_mm=(0.0, 0.0), lift_prob=0.25,
                 max_lift_mm=2.0),
    ScenarioSpec("heart_132", "132 mm heart shape from the exit point (grasp) to the tip", shape="heart",
                 tip_to_grasp_mm=(132.0, 132.0), grasp_to_entry_mm=(0.0, 0.0), lift_prob=0.25,
                 max_lift_mm=2.0),
    ScenarioSpec("crossing", "self-intersecting loop between the tip and the grasp point", shape="crossing",
                 tip_to_grasp_mm=(35.0, 55.0), grasp_to_entry_mm=(6.0, 15.0), lift_prob=0.0),
    ScenarioSpec("dyed", "1X, violet, blue or green thread on tissue or cloth",
                 backgrounds=TISSUES + ("cloth",), thread_colours="dyed"),
    # what users' data shows (issue #15)
    ScenarioSpec("glints", "1X, strong glints across the thread breaking it for 2-8 px in either image",
                 backgrounds=TISSUES + ("cloth",), glints_per_view=(0, 2), specular=(1.0, 2.0)),
    # (most of it within 15 deg of the epipolar lines; lifts kept low: a lift along them is unobservable)
    ScenarioSpec("epipolar", "1X, a bent thread whose tip-grasp chord runs within 12 deg of the epipolar lines",
                 tip_to_grasp_mm=(20.0, 40.0), kappa_max_per_mm=1 / 20.0, max_lift_mm=1.0, epipolar_deg=12.0),
    ScenarioSpec("vga", "640x480, a 3-5 px thread", image_size=(640, 480), thread_diameter_m=(0.30e-3, 0.42e-3),
                 tip_to_grasp_mm=(15.0, 28.0), grasp_to_entry_mm=(6.0, 12.0)),
    ScenarioSpec("vga_thin", "640x480, a 2-3 px thread", image_size=(640, 480), thread_diameter_m=(0.19e-3, 0.26e-3),
                 tip_to_grasp_mm=(15.0, 28.0), grasp_to_entry_mm=(6.0, 12.0)),
    ScenarioSpec("drape", "1X, a red, violet or blue thread on a white surgical drape", backgrounds=("drape",),
                 thread_colours="coloured"),
    ScenarioSpec("mm_calib", "1X, the calibration files written with the stereo translation in millimetres",
                 calibration_unit="mm"),
    ScenarioSpec("far", "1X, a working distance of 20-25 baselines (a 6-15 mm baseline)", depth_baselines=(20.0, 25.0)),
    ScenarioSpec("frayed_1x", "1X, a frayed tip with long loose strands (a quarter to three quarters of its width)",
                 frayed=True, fibre_count=(4, 10), fibre_length_mm=(1.0, 3.5), fibre_radius_mm=(0.04, 0.08),
                 fray_mm=2.0),
    ScenarioSpec("thick_frayed", "2X, a 12-20 px thread with a frayed tip and long loose fibres", magnification=2,
                 frayed=True, thread_diameter_m=(0.58e-3, 0.85e-3), tip_to_grasp_mm=(15.0, 28.0),
                 grasp_to_entry_mm=(5.0, 12.0), kappa_max_per_mm=1 / 5.0, max_lift_mm=1.5, fibre_count=(4, 10),
                 fibre_length_mm=(1.0, 3.5), fibre_radius_mm=(0.03, 0.08), fray_mm=2.0),
]}
