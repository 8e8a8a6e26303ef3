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

"""Shared pytest fixtures; puts ``test/helpers`` on ``sys.path`` for the test modules.

``shm_cleanup`` (automatic): at the end of the session, failed or not, the Fast DDS shared-memory
files that killed or crashed processes left in /dev/shm are removed (``ros_env.remove_stale_shm``).

``scene_cache``: session-wide cache of synthetic scenes, ``scene_cache.get(scenario, seed)``
renders a scene once per test session (about a second each) and hands out the same
``Scene`` object afterwards; treat it as read-only (copy images before modifying them).

Test kinds (markers registered in setup.cfg), set here so that no test file needs a marker:
``integration`` for tests that bring up DDS (the node, bag replay, two processes), build with
colcon or need a ROS environment; ``unit`` for everything else (``pytest -m unit``, under a
minute on an idle machine). A test is integration when its file is in ``INTEGRATION_FILES``, its id is in
``INTEGRATION_TESTS``, or its own source, a fixture it uses or its module's top level calls
``ros_env.apply()`` or ``rclpy.init()`` (the rule for every test that starts rclpy); an explicit
``@pytest.mark.integration`` / ``unit`` on a test wins.

``shm_cleanup`` (session, automatic): at the end of the session, the Fast DDS shared-memory
files in /dev/shm that no live process uses or locks (left by a killed child, after a failure
too) are removed (``ros_env.remove_stale_shm``; files younger than 2 s are left to their maker).
"""
from __future__ import annotations

import inspect
import re
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent / "helpers"))

INTEGRATION_FILES = {"test_colcon.py", "test_console_browser.py", "test_dds.py", "test_node.py", "test_node_bag.py",
                     "test_node_faults.py", "test_fuzz.py"}
# tests in otherwise unit files that publish over DDS inside a library call
INTEGRATION_TESTS = {"test_bag.py::test_replay_timing_rate_offset_loop"}
_STARTS_DDS = re.compile(r"\b(ros_env\.apply|rclpy\.init)\(")
_STARTS_DDS_AT_TOP = re.compile(r"^\S.*\b(ros_env\.apply|rclpy\.init)\(", re.MULTILINE)


def _source(obj) -> str:
    try:
        return inspect.getsource(obj)
    except (OSError, TypeError):
        return ""


def _is_integration(item: pytest.Item) -> bool:
    path = Path(str(item.fspath))
    if path.name in INTEGRATION_FILES or f"{path.name}::{item.originalname}" in INTEGRATION_TESTS:
        return True
    fixture_defs = getattr(getattr(item, "_fixtureinfo", None), "name2fixturedefs", {})
    functions = [getattr(item, "function", None)] + [d.func for defs in fixture_defs.values() for d in defs]
    if any(_STARTS_DDS.search(_source(f)) for f in functions):
        return True
    return bool(_STARTS_DDS_AT_TOP.search(_source(getattr(item, "module", None))))


def pytest_collection_modifyitems(config, items):
    for item in items:
        if item.get_closest_marker("integration") or item.get_closest_marker("unit"):
            continue
        item.add_marker(pytest.mark.integration if _is_integration(item) else pytest.mark.unit)


class SceneCache:
    """Memoised ``generate_scene`` (and ``generate_sequence``)."""

    def __init__(self):
        self._scenes = {}
        self._sequences = {}

    def get(self, scenario: str, seed: int = 0):
        from suture_perception.synth import generate_scene

        key = (scenario, int(seed))
        if key not in self._scenes:
            self._scenes[key] = generate_scene(scenario, int(seed))
        return self._scenes[key]

    __call__ = get

    def sequence(self, scenario: str, seed: int, n_frames: int, motion: str = "move"):
        from suture_perception.synth import generate_sequence

        key = (scenario, int(seed), int(n_frames), motion)
        if key not in self._sequences:
            self._sequences[key] = generate_sequence(scenario, int(seed), int(n_frames), motion)
        return self._sequences[key]


@pytest.fixture(scope="session")
def scene_cache() -> SceneCache:
    return SceneCache()


@pytest.fixture(scope="session", autouse=True)
def shm_cleanup():
    yield
    from suture_perception.ros import ros_env

    ros_env.remove_stale_shm()
